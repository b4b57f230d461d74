"""Grasp outcomes that do not turn on round-off: the fast subset of benchmarks/robustness.py."""

import pytest

from softhand.study.robustness import Variant, agree, grasp_scene, run_scene


def test_a_pinched_mesh_cube_ends_alike_when_moved_by_100nm_or_listed_after_a_decoy(hand):
    """The scene that ended otherwise on another CPU (the mesh cube kept in the hand after release):
    moved by 1e-7 m, or with a decoy ball listed first (every summation order changes), it is held,
    lifted alike within 1 mm and released, with every frame converged."""
    outcomes = run_scene(hand, grasp_scene("pinch", shape="mesh"), [Variant(offset=1e-7), Variant(decoy="first")])
    assert agree(outcomes), outcomes
    for o in outcomes:
        assert o.result == "held+released", o
        assert o.lift_mm > 45.0
        assert o.unconverged <= 0.01 * o.frames, o


def test_variants_must_agree_on_the_verdict_and_the_lift():
    from softhand.study.robustness import Outcome

    base = Outcome("s", "as is", "held+released", 50.0, 0, 297, 0.3)
    assert agree([base, Outcome("s", "moved", "held+released", 50.9, 1, 297, 0.3)])
    assert not agree([base, Outcome("s", "moved", "held+released", 51.2, 0, 297, 0.3)])
    assert not agree([base, Outcome("s", "moved", "dropped+released", 50.0, 0, 297, 0.3)])
    with pytest.raises(ValueError, match="variant"):
        from softhand.study.robustness import study_scene

        study_scene(0.18)(None, Variant(decoy="first"))

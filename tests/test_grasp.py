"""Grasping with the hand: pad-pinch poses, and a 1 cm cube pinched, lifted, held and dropped."""

import numpy as np
import pytest

import softhand as sh
from softhand.pinch import curled_start, pads, pinch_pose, plan_pinch_lift, run_pinch_lift

CUBE_HALF = 0.005
CUBE_CENTRE = np.array([0.0, CUBE_HALF, -0.12])


def test_pinch_pose_puts_the_pads_across_the_centre(hand):
    centre = np.array([0.02, 0.05, -0.1])
    q, axis = pinch_pose(hand, curled_start(hand), centre, 0.012)
    p, n = pads(hand, q)
    assert abs(axis[1]) < 1e-12 and abs(np.linalg.norm(axis) - 1.0) < 1e-12
    assert np.allclose(p.mean(axis=0), centre, atol=1e-9)
    assert abs((p[1] - p[0]) @ axis - 0.012) < 5e-4
    assert n[0] @ axis > 0.5 and n[1] @ axis < -0.5  # the pads face each other across the gap
    lo, hi = hand.dof_limits[6:].T
    assert np.all((q[6:] >= lo) & (q[6:] <= hi))


def test_pinch_plan_rejects_bad_sizes(hand):
    with pytest.raises(ValueError, match="half_width"):
        plan_pinch_lift(hand, CUBE_CENTRE, -0.005)
    with pytest.raises(ValueError, match="squeeze"):
        plan_pinch_lift(hand, CUBE_CENTRE, 0.005, squeeze=0.006)


def test_a_pinched_1cm_cube_is_lifted_held_without_slip_and_dropped(hand):
    """The grasping issue's acceptance case: 5 g, lifted 5 cm, held 1 s (slip < 1 mm), released."""
    plan = plan_pinch_lift(hand, CUBE_CENTRE, CUBE_HALF)
    cube = sh.Box(half_extents=(CUBE_HALF,) * 3, mass=0.005, position=CUBE_CENTRE, rotation=(0.0, plan.box_yaw, 0.0))
    sim = sh.Simulator(hand, objects=[cube])
    result = run_pinch_lift(sim, plan)
    assert result.lift > 0.048
    assert result.hold_slip < 1e-3
    held = [s for t, s in zip(result.times, result.frame_stats) if plan.hold_at + 0.1 <= t <= plan.open_at]
    assert max(s["max_penetration"] for s in held) <= 5e-4
    assert min(s["normal_force"] for s in held) > 2.0 * 0.005 * 9.81 / sim.friction  # a real grip, not luck
    assert abs(result.final_height - CUBE_HALF) < 5e-4  # back on the floor once the fingers open
    assert all(s["inverted_tets"] == 0 for s in result.frame_stats)


def test_a_6cm_cube_is_grasped_by_the_whole_hand_and_lifted(hand):
    """Thumb against index, middle and ring on the far face; the fingers reach around the box, not
    through it (the pose fit keeps the other bones out)."""
    half = 0.03
    centre = np.array([0.0, half, -0.12])
    plan = plan_pinch_lift(hand, centre, half, squeeze=0.004, fingers=("index", "middle", "ring"))
    cube = sh.Box(half_extents=(half,) * 3, mass=0.05, position=centre, rotation=(0.0, plan.box_yaw, 0.0))
    result = run_pinch_lift(sh.Simulator(hand, objects=[cube]), plan)
    assert result.lift > 0.045
    assert result.hold_slip < 1e-3
    assert abs(result.final_height - half) < 5e-4

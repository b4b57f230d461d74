"""Simulator.get_state / set_state / State.save / State.load: a run continued from a copy of its state,
on a fresh simulator, is bitwise the run that never stopped; contact memory (friction anchors) and
targets included."""

import numpy as np
import pytest

import softhand as sh
from softhand.study.bench import fist_pose, grasp_task


def fist_frames(sim, hand, frames, start=0):
    for f in range(start, start + frames):
        sim.set_target(fist_pose(hand, 0.5 - 0.5 * np.cos(2 * np.pi * f / 60)))
        sim.step()


def test_a_restored_fist_continues_bitwise(hand, tmp_path, device):
    """Bitwise on the CPU; on CUDA the atomic sums' order varies from run to run, so to round-off."""
    straight = sh.Simulator(hand, device=device)
    fist_frames(straight, hand, 40)
    saved = straight.get_state()
    fist_frames(straight, hand, 20, start=40)
    path = tmp_path / "state.npz"
    saved.save(path)
    resumed = sh.Simulator(hand, device=device)
    resumed.set_state(sh.State.load(path))
    assert resumed.frame == 40
    fist_frames(resumed, hand, 20, start=40)
    assert resumed.frame == straight.frame == 60
    tolerance = 0.0 if device == "cpu" else 1e-7  # m
    np.testing.assert_allclose(resumed.vertices(), straight.vertices(), rtol=0, atol=tolerance)
    np.testing.assert_allclose(resumed.bone_transforms(), straight.bone_transforms(), rtol=0, atol=tolerance)


def test_a_restored_pinch_continues_bitwise_with_its_friction_anchors(hand):
    """Mid-pinch (the cube held by friction), the state carries the contacts' anchors: a fresh
    simulator set to it follows the same frames as the original."""
    plan, sim = grasp_task(hand, "pinch")
    sim.reset(plan.target(0.0))
    targets = [plan.target(k * sim.dt) for k in range(170)]
    for q in targets[:150]:
        sim.set_target(q)
        sim.step()
    state = sim.get_state()
    lagged_force = state.arrays["skin_objects_lag_force"].sum() + state.arrays["object_samples_lag_force"].sum()
    assert lagged_force > 0.1  # N: the pads press on the cube, their friction anchors are set
    _, fresh = grasp_task(hand, "pinch")
    fresh.set_state(state.copy())
    for q in targets[150:170]:
        for s in (sim, fresh):
            s.set_target(q)
            s.step()
    np.testing.assert_array_equal(fresh.object_transforms(), sim.object_transforms())
    np.testing.assert_array_equal(fresh.vertices(), sim.vertices())


def test_a_step_reads_state_in_and_writes_all_of_state_out(hand):
    """NewtonSolver.step(state_in, state_out, control) is a function of state_in and the control: mid-pinch,
    two steps from one state into two states that held different data give the same state, and
    state_in is left as it was."""
    plan, sim = grasp_task(hand, "pinch")
    sim.reset(plan.target(0.0))
    for k in range(150):
        sim.set_target(plan.target(k * sim.dt))
        sim.step()
    solver, state_in = sim._solver, sim._state
    before = {k: a.numpy().copy() for k, a in state_in.arrays().items()}
    stale, fresh = sim._states[1 - sim._current], solver.new_state()  # the state a frame back, and the start
    for out in (stale, fresh):
        solver.step(state_in, out, sim.control)
    for name, a in fresh.arrays().items():
        np.testing.assert_array_equal(a.numpy(), stale.arrays()[name].numpy(), err_msg=name)
        np.testing.assert_array_equal(state_in.arrays()[name].numpy(), before[name], err_msg=name)
    assert not np.array_equal(fresh.x.numpy(), before["x"]), "the step moved the hand"
    with pytest.raises(ValueError, match="another state"):
        solver.step(state_in, state_in, sim.control)


def test_bad_states_are_refused_and_change_nothing(hand, tmp_path):
    sim = sh.Simulator(hand)
    sim.step()
    before = sim.get_state()
    with_object = sh.Simulator(hand, objects=[sh.Box(half_extents=(0.01,) * 3, mass=0.01, position=(0.0, 0.1, 0.1))])
    with pytest.raises(ValueError, match="another scene"):
        sim.set_state(with_object.get_state())
    broken = before.copy()
    broken.arrays["x"] = broken.arrays["x"][:-1]
    with pytest.raises(ValueError, match="'x'"):
        sim.set_state(broken)
    broken.arrays["x"] = np.full_like(before.arrays["x"], np.nan)
    with pytest.raises(ValueError, match="non-finite"):
        sim.set_state(broken)
    with pytest.raises(ValueError, match="state"):
        sim.set_state({"x": 1})
    after = sim.get_state()
    assert after.frame == before.frame
    for name, values in before.arrays.items():
        np.testing.assert_array_equal(after.arrays[name], values)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz"):
        sh.State.load(tmp_path / "bad.npz")
    with pytest.raises(FileNotFoundError, match="none.npz"):
        sh.State.load(tmp_path / "none.npz")
    with pytest.raises(ValueError, match="path"):
        before.save(tmp_path / "state.txt")


def test_dt_is_fixed_at_construction(hand):
    sim = sh.Simulator(hand, dt=0.01)
    assert sim.dt == 0.01
    with pytest.raises(AttributeError):
        sim.dt = 0.02

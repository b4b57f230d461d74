"""The soft-hand simulator on the CPU: holding a pose, tracking, limits, robustness, determinism."""

import numpy as np
import pytest
import warp as wp

import softhand as sh
from softhand.hand.kinematics import joint_angles
from softhand.kernels import integrator, linalg, newton, worlds
from softhand.study.bench import fist_pose


def run(sim: sh.Simulator, frames: int, target=None) -> list[dict]:
    stats = []
    for _ in range(frames):
        if target is not None:
            sim.set_target(target(sim.frame) if callable(target) else target)
        sim.step()
        stats.append(sim.stats)
    return stats


def bone_error(sim: sh.Simulator, q: np.ndarray) -> np.ndarray:
    """Distance (m) of each simulated bone's joint from the target pose's."""
    return np.linalg.norm(sim.bone_transforms()[:, :3, 3] - sim.hand.bone_transforms(q)[:, :3, 3], axis=1)


def test_rest_pose_settles_and_stays(hand):
    sim = sh.Simulator(hand)
    stats = run(sim, 60)
    settled = sim.vertices()
    stats += run(sim, 60)
    drift = np.linalg.norm(sim.vertices() - settled, axis=1).max()
    assert drift < 1e-4, f"drift {drift * 1e3:.3f} mm over 60 frames"
    assert all(s["converged"] for s in stats[60:])
    assert np.all(bone_error(sim, hand.zero_pose()) < 2e-3)


def test_energy_never_increases_within_a_solve(hand):
    sim = sh.Simulator(hand)
    fist = fist_pose(hand, 1.0)
    stats = run(sim, 15, lambda f: fist * min(1.0, f / 10.0))
    for s in stats:
        h = s["energy_history"]
        assert len(h) == s["newton_iterations"] + 1
        assert np.all(np.diff(h) <= 1e-12 * np.abs(h).max()), h


def test_fist_is_tracked_within_2mm_without_inverted_tets(hand, device):
    sim = sh.Simulator(hand, device=device)
    fist = fist_pose(hand, 1.0)
    stats = run(sim, 90, lambda f: fist * min(1.0, f / 30.0))
    err = bone_error(sim, fist)
    assert err.max() < 2e-3, f"bone errors (mm): {np.round(err * 1e3, 2)}"
    assert all(s["inverted_tets"] == 0 for s in stats)
    q_sim = joint_angles(hand.skeleton, sim.bone_transforms())
    np.testing.assert_allclose(q_sim[6:], fist[6:], atol=np.radians(5.0))


@pytest.mark.parametrize("past", [0.0, 0.8])
def test_tight_fist_stays_at_the_limits_without_inverted_tets(hand, past):
    """Every flexion DOF at its upper limit, then ``past`` rad beyond it (a tight fist as trackers report
    it): the joints end within 5 degrees of their limits and no tet inverts, not even those of the DIP
    and MCP creases whose nodes ride on two bones (without the volume barrier three did, J down to -0.17)."""
    sim = sh.Simulator(hand)
    lo, hi = hand.dof_limits[6:].T
    flexion = np.array(["flexion" in name for name in hand.dof_names[6:]])
    fist = hand.zero_pose()
    fist[6:][flexion] = hi[flexion] + past
    stats = run(sim, 60, lambda f: fist * min(1.0, (f + 1) / 20.0))
    q_sim = joint_angles(hand.skeleton, sim.bone_transforms())[6:]
    off = np.degrees(np.abs(q_sim - hi))[flexion]
    assert off.max() < 5.0, dict(zip(np.array(hand.dof_names[6:])[flexion], np.round(off, 1)))
    assert max(s["inverted_tets"] for s in stats) == 0
    assert all(s["converged"] for s in stats)


def test_target_past_the_limits_stays_near_the_limits(hand):
    sim = sh.Simulator(hand)
    lo, hi = hand.dof_limits[6:].T
    beyond = hand.zero_pose()
    beyond[6:] = np.where(np.arange(len(lo)) % 2 == 0, hi + np.radians(50.0), lo - np.radians(50.0))
    stats = run(sim, 60, lambda f: beyond * min(1.0, f / 20.0))
    q_sim = joint_angles(hand.skeleton, sim.bone_transforms())[6:]
    excess = np.maximum(q_sim - hi, lo - q_sim)
    assert np.degrees(excess.max()) < 5.0, dict(zip(hand.dof_names[6:], np.round(np.degrees(excess), 1)))
    assert all(s["inverted_tets"] == 0 for s in stats)


def test_a_30cm_jump_of_the_target_recovers_within_a_second(hand):
    sim = sh.Simulator(hand)
    run(sim, 20)
    jumped = hand.zero_pose()
    jumped[0:3] = [0.3, 0.0, 0.0]
    stats = run(sim, 90, jumped)
    assert all(np.all(np.isfinite(sim.vertices())) for _ in [0])
    assert all(np.isfinite(s["energy"]) for s in stats)
    assert bone_error(sim, jumped).max() < 2e-3
    assert stats[-1]["inverted_tets"] == 0


def test_a_reused_matrix_reaches_plain_newtons_state(hand):
    """The default rebuilds the Hessian once per frame near convergence; plain Newton every iteration."""
    fist = fist_pose(hand, 1.0)
    lagged, plain = sh.Simulator(hand), sh.Simulator(hand, settings=sh.SolverSettings(hessian_period=1))
    lagged_stats = run(lagged, 15, lambda f: fist * min(1.0, f / 10.0))
    plain_stats = run(plain, 15, lambda f: fist * min(1.0, f / 10.0))
    assert all(s["converged"] for s in lagged_stats + plain_stats)
    assert all(s["matrix_builds"] == s["newton_iterations"] for s in plain_stats)
    reused = sum(s["newton_iterations"] - s["matrix_builds"] for s in lagged_stats)
    assert reused >= 10, "most frames reuse their first matrix"
    # Both stop within the Newton tolerance (0.1 mm per step) of the same frame solution.
    assert np.abs(lagged.vertices() - plain.vertices()).max() < 3e-4
    assert np.abs(lagged.bone_transforms()[:, :3, 3] - plain.bone_transforms()[:, :3, 3]).max() < 3e-4


def test_cpu_result_is_deterministic(hand):
    fist = fist_pose(hand, 1.0)
    a, b = sh.Simulator(hand), sh.Simulator(hand)
    run(a, 8, lambda f: fist * f / 8.0)
    run(b, 8, lambda f: fist * f / 8.0)
    np.testing.assert_array_equal(a.vertices(), b.vertices())
    np.testing.assert_array_equal(a.bone_transforms(), b.bone_transforms())


def test_bad_arguments_raise(hand):
    with pytest.raises(ValueError, match="dt"):
        sh.Simulator(hand, dt=0.0)
    with pytest.raises(ValueError, match="gravity"):
        sh.Simulator(hand, gravity=(0.0, np.nan, 0.0))
    for device in ["tpu"] + ([] if wp.is_cuda_available() else ["cuda"]):
        with pytest.raises(ValueError, match="device"):
            sh.Simulator(hand, device=device)
    for name, bad in [("dt", True), ("dt", "0.01"), ("dt", None), ("friction", [0.5]), ("floor", "0")]:
        with pytest.raises(ValueError, match=name):
            sh.Simulator(hand, **{name: bad})
    with pytest.raises(ValueError, match="objects"):
        sh.Simulator(hand, objects=sh.Box())  # one object, not a list of them
    with pytest.raises(ValueError, match="material"):
        sh.Simulator(hand, material="soft")
    with pytest.raises(ValueError, match="settings"):
        sh.Simulator(hand, settings={"max_newton": 4})
    sim = sh.Simulator(hand)
    before = sim.vertices()
    with pytest.raises(ValueError, match="q"):
        sim.set_target(np.full(hand.n_dofs, np.nan))
    with pytest.raises(ValueError, match="q"):
        sim.set_target(np.zeros(3))
    with pytest.raises(ValueError, match="q"):
        sim.set_target(["a"] * hand.n_dofs)
    sim.step()
    assert np.all(np.isfinite(sim.vertices())) and np.abs(sim.vertices() - before).max() < 1e-3


def test_bad_settings_raise():
    with pytest.raises(ValueError, match="poisson_ratio"):
        sh.Material(poisson_ratio=0.5)
    with pytest.raises(ValueError, match="youngs_modulus"):
        sh.Material(youngs_modulus=-1.0)
    with pytest.raises(ValueError, match="damping"):
        sh.Material(damping=float("nan"))
    with pytest.raises(ValueError, match="stick_distance"):
        sh.Material(stick_distance=0.0)
    for bad in (True, None, "50e3"):
        with pytest.raises(ValueError, match="youngs_modulus"):
            sh.Material(youngs_modulus=bad)
    assert type(sh.Material(youngs_modulus=np.float32(4e4)).youngs_modulus) is float
    with pytest.raises(ValueError, match="max_cg"):
        sh.SolverSettings(max_cg=0)
    with pytest.raises(ValueError, match="newton_tol"):
        sh.SolverSettings(newton_tol=-1e-3)
    for bad in (0, 2.5, "8", True):
        with pytest.raises(ValueError, match="hessian_period"):
            sh.SolverSettings(hessian_period=bad)
    with pytest.raises(ValueError, match="cg_tol"):
        sh.SolverSettings(cg_tol="0.01")
    for bad in (-0.1, 1.5, float("nan"), True):
        with pytest.raises(ValueError, match="start_extrapolation"):
            sh.SolverSettings(start_extrapolation=bad)
    with pytest.raises(ValueError, match="float32_matvec"):
        sh.SolverSettings(float32_matvec="yes")


def test_reset_places_the_hand_at_a_root_pose(hand):
    sim = sh.Simulator(hand)
    run(sim, 3, fist_pose(hand, 1.0))
    q = hand.zero_pose()
    q[0:3] = [0.1, 0.25, -0.05]
    q[3:6] = [0.0, 0.7, 0.3]
    sim.reset(q)
    assert sim.frame == 0
    np.testing.assert_allclose(sim.bone_transforms(), hand.bone_transforms(q), atol=1e-12)
    run(sim, 10)
    assert bone_error(sim, q).max() < 2e-3


def test_newton_starts_at_the_last_frames_acceleration_without_skin_contacts():
    """Objects resting on the floor (contacts, but none of the skin) keep the extrapolated start."""
    n_nodes, n_bodies, h = 2, 1, 0.01
    rng = np.random.default_rng(3)
    v, vel, omega, v_last, vel_last, omega_last = (rng.normal(size=(k, 3)) for k in (n_nodes, n_bodies, n_bodies) * 2)
    for contacts, skin_contacts, c in ((0.0, 0.0, 1.0), (5.0, 0.0, 1.0), (7.0, 2.0, 0.0)):
        step = wp.zeros(n_nodes + 2 * n_bodies, dtype=wp.vec3d, device="cpu")
        arrays = [wp.array(a, dtype=wp.vec3d, device="cpu") for a in (v, vel, omega, v_last, vel_last, omega_last)]
        stats = wp.array([[0.0, contacts, 0.0, skin_contacts]], dtype=wp.float64, device="cpu")  # one world
        wp.launch(integrator.carried_step, n_nodes + n_bodies, [h, 1.0, worlds.world_layout(n_nodes, n_nodes, n_bodies), *arrays, stats, step], device="cpu")
        want = np.concatenate([h * (v + c * (v - v_last)), h * (vel + c * (vel - vel_last)), h * (omega + c * (omega - omega_last))])
        np.testing.assert_allclose(step.numpy(), want, rtol=1e-14)


@pytest.mark.parametrize("extrapolation, at_least, at_most", [(1.0, 15, 55), (0.0, 0, 0)])
def test_the_extrapolated_start_lets_smooth_motion_converge_in_one_newton_iteration(hand, extrapolation, at_least, at_most):
    """The constant-acceleration start (SolverSettings.start_extrapolation): measured 34 of 90 frames
    of benchmarks/step.py's fist cycle in one iteration (24 of these 55), none with the
    constant-velocity start."""
    sim = sh.Simulator(hand, settings=sh.SolverSettings(start_extrapolation=extrapolation))
    stats = run(sim, 60, lambda f: fist_pose(hand, 0.5 - 0.5 * np.cos(2.0 * np.pi * f / 90.0)))
    one = sum(s["newton_iterations"] == 1 and s["converged"] for s in stats[5:])
    assert at_least <= one <= at_most, f"{one} of 55 frames in one Newton iteration"


def test_a_hand_jerked_toward_a_fist_recovers_with_fresh_elastic_blocks(hand):
    """A hand at rest given the full fist as its target (the fist cycle half a period on): the first
    frame ends at the Newton budget, and every later one converges within 6 iterations (measured 6, 4,
    3, 3, 3, 2, 2, 2, 1). Free frames keep the skin's elastic blocks only at their first iteration,
    after a frame of one (kernels.newton.FREE_ELASTIC_AGE): kept at every rebuild too, frames 1-4
    ended unconverged."""
    sim = sh.Simulator(hand)
    stats = run(sim, 10, lambda f: fist_pose(hand, 1.0))
    assert all(s["converged"] and s["newton_iterations"] <= 6 for s in stats[1:]), [s["newton_iterations"] for s in stats]


@pytest.mark.parametrize(
    "alpha, residual, accepted, contacts, converged",
    [(1.0, 1e-6, 1, 0.0, 1), (0.25, 5e-5, 1, 0.0, 0), (1.0, 1e-6, 1, 3.0, 1), (0.25, 5e-5, 1, 3.0, 0), (2.0**-10, 5e-8, 0, 3.0, 1)],
)
def test_a_frame_converges_on_the_whole_newton_step(alpha, residual, accepted, contacts, converged):
    """The whole step (residual / alpha) must be below the tolerance, with contacts or without: a step
    the line search cut short is no sign of convergence, and a whole step below the tolerance is one,
    even where the line search found no lower energy (round-off near the minimum)."""
    ls = np.zeros((newton.N_LS_SCALARS, 1))  # one world
    ls[newton.ALPHA], ls[newton.RESIDUAL], ls[newton.TOL] = alpha, residual, 1e-4
    nt = np.zeros((newton.N_NEWTON_INTS, 1), dtype=np.int32)
    nt[newton.ACCEPTED], nt[newton.N_MAX], nt[newton.N_CONTINUE] = accepted, 8, 1
    ls, nt = wp.array(ls, dtype=wp.float64, device="cpu"), wp.array(nt, dtype=int, device="cpu")
    history = wp.zeros((9, 1), dtype=wp.float64, device="cpu")
    stats = wp.array([[0.0, contacts, 0.0, contacts]], dtype=wp.float64, device="cpu")
    loop = wp.array([1, 0, 0], dtype=int, device="cpu")  # the world is in the Newton loop
    cg_counters = wp.array(np.full((linalg.N_CG_INTS, 1), 30, dtype=np.int32), dtype=int, device="cpu")
    wp.launch(newton.newton_decide, 1, [ls, nt, history, stats, 8, 30, cg_counters, loop], device="cpu")
    out = nt.numpy()[:, 0]
    assert (out[newton.CONVERGED], out[newton.N_CONTINUE]) == (converged, 1 - converged)
    assert loop.numpy()[newton.LOOP_NEWTON] == 1 - converged, "a world that stops leaves the loop's count"


@pytest.mark.parametrize("cg_budget, goes_on", [(15, 1), (30, 0)])
def test_a_failed_line_search_on_a_small_cg_budget_takes_the_iteration_again_with_the_full_one(cg_budget, goes_on):
    """A contact frame's CG solves get ``max_cg_contact`` (15) iterations; where the line search finds
    no decrease along such a step, the world is not stuck: it stays in the Newton loop with
    ``max_cg`` (30) for the rest of the frame. A failure on the full budget ends the frame, as before."""
    ls = np.zeros((newton.N_LS_SCALARS, 1))  # one world whose 10 halvings found no decrease, far from converged
    ls[newton.ALPHA], ls[newton.RESIDUAL], ls[newton.TOL] = 2.0**-10, 1e-3 * 2.0**-10, 1e-4
    nt = np.zeros((newton.N_NEWTON_INTS, 1), dtype=np.int32)
    nt[newton.ACCEPTED], nt[newton.N_MAX], nt[newton.N_CONTINUE], nt[newton.N_ITER] = 0, 16, 1, 4
    ls, nt = wp.array(ls, dtype=wp.float64, device="cpu"), wp.array(nt, dtype=int, device="cpu")
    cg = np.zeros((linalg.N_CG_INTS, 1), dtype=np.int32)
    cg[linalg.CG_MAX] = cg_budget
    cg = wp.array(cg, dtype=int, device="cpu")
    stats = wp.array([[0.0, 25.0, 0.1, 3.0]], dtype=wp.float64, device="cpu")  # the skin on an object
    loop = wp.array([1, 0, 0], dtype=int, device="cpu")
    history = wp.zeros((17, 1), dtype=wp.float64, device="cpu")
    wp.launch(newton.newton_decide, 1, [ls, nt, history, stats, 8, 30, cg, loop], device="cpu")
    out = nt.numpy()[:, 0]
    assert (out[newton.N_CONTINUE], out[newton.CONVERGED]) == (goes_on, 0)
    assert loop.numpy()[newton.LOOP_NEWTON] == goes_on
    assert cg.numpy()[linalg.CG_MAX, 0] == 30, "the rest of the frame solves with the full budget"
    if goes_on:
        assert out[newton.HESSIAN_DUE] == 1 and out[newton.LS_CONTINUE] == 1, "the iteration is taken again, its line search reset"


def test_the_fist_cycle_stays_within_the_tolerance_of_a_tightly_converged_one(hand):
    """Measured over the whole 95-frame cycle: 0.028 mm at most (0.063 mm with the velocity-only start).
    On the weaker fist of softhand < 2026-12-13 (fingers' PIP and DIP at 50 degrees), a step the line
    search had cut to 1/64 counting as converged had left the skin 0.84 mm off."""
    cycle = lambda f: fist_pose(hand, 0.5 - 0.5 * np.cos(2.0 * np.pi * f / 90.0))  # noqa: E731
    tight = sh.Simulator(hand, settings=sh.SolverSettings(newton_tol=1e-7, cg_tol=1e-8, max_cg=1000, max_newton=30))
    sim = sh.Simulator(hand)
    worst = 0.0
    for f in range(40):
        for s in (tight, sim):
            s.set_target(cycle(f))
            s.step()
        worst = max(worst, np.linalg.norm(sim.vertices() - tight.vertices(), axis=1).max())
    assert worst < 1e-4, f"{worst * 1e3:.3f} mm from the tightly converged state"


def test_each_term_gets_the_hessian_blocks_its_kernel_writes(hand):
    """The solver's pattern is the terms' patterns one after another, and each term's slice of the
    blocks holds what its kernel writes per element (the kernels' *_HESSIAN_BLOCKS); the springs',
    which differ per spring, fill the rest; after them, a sum of the elastic blocks per matrix block."""
    from softhand.kernels import elasticity, floor_contact, joint_axes, object_contact, object_pair_contact

    box = sh.Box(half_extents=(0.01,) * 3, mass=0.01, position=(0.0, 0.1, -0.1))
    ball = sh.Sphere(radius=0.01, mass=0.01, position=(0.05, 0.1, -0.1))
    solver = sh.Simulator(hand, objects=[box, ball])._solver
    m = solver.model
    expected = {
        "tets": len(m.tets) * elasticity.TET_HESSIAN_BLOCKS,
        "axes": len(m.axes.stiffness) * joint_axes.AXIS_HESSIAN_BLOCKS,
        "floor": len(m.sample_body) * floor_contact.FLOOR_HESSIAN_BLOCKS,
        "skin_objects": len(m.skin_nodes) * 2 * object_contact.PAIR_HESSIAN_BLOCKS,
        "object_pairs": len(m.pair_sample) * object_pair_contact.OBJECT_PAIR_HESSIAN_BLOCKS,
    }
    for name, blocks in expected.items():
        assert len(solver.term(name).hessian) == blocks > 0, name
    assert solver.term("object_samples").hessian is None, "its blocks go straight into the matrix"
    assert sum(expected.values()) + solver.springs.n_blocks + solver.nnz == len(solver.hess_values), "the terms' blocks, then a sum per matrix block"
    assert len(solver.elastic_sums) == solver.nnz
    with pytest.raises(KeyError, match="no energy term 'gravity'"):
        solver.term("gravity")


def test_stats_are_the_frames_figures(hand, device):
    """``stats`` comes from one table the frame's graph fills (one copy to the host); its values are
    those of the solver's own arrays after the frame."""
    box = sh.Box(half_extents=(0.01,) * 3, mass=0.01, position=(0.3, 0.01, 0.3))  # on the floor, clear of the hand
    sim = sh.Simulator(hand, objects=[box], device=device)
    run(sim, 3, fist_pose(hand, 0.3))
    solver, state = sim._solver, sim._states[sim._current]
    nt, ls, contact = solver.nt.numpy()[:, 0], solver.ls.numpy()[:, 0], state.contact_stats.numpy()[0]
    s = sim.stats
    assert (s["newton_iterations"], s["matrix_builds"], s["converged"]) == (nt[newton.N_ITER], nt[newton.MATRIX_BUILDS], bool(nt[newton.CONVERGED]))
    assert (s["residual"], s["energy"]) == (ls[newton.RESIDUAL], ls[newton.E0])
    assert s["linear_iterations"] == solver.cg.counters.numpy()[linalg.CG_TOTAL, 0] > 0
    assert (s["max_penetration"], s["contacts"], s["normal_force"]) == (contact[0], int(contact[1]), contact[2])
    assert s["contacts"] > 0, "the box rests on the floor"
    assert s["inverted_tets"] == solver.inverted.numpy()[0]
    np.testing.assert_array_equal(s["energy_history"], solver.energy_history.numpy()[: nt[newton.N_ITER] + 1, 0])

"""A batch of worlds (Simulator(worlds=N), softhand/sim/batch.py) against the same scenes run alone."""

import numpy as np
import pytest
import warp as wp

import softhand as sh
from softhand.study.bench import GRASP_CENTRE_Z, GRASP_TASKS, fist_pose
from softhand.study.pinch import plan_pinch_lift, run_pinch_lift

CPU_TOLERANCE = 1e-9
"""m: world k of a batch against its scene alone, on the CPU (the issue's bound; measured: 0)."""

CUDA_TOLERANCE = 3e-6
"""m: the same on CUDA, where the order of the atomic sums differs between a batch and a scene alone
and from run to run. Measured on an H100 over four runs of the fist cycle below: 0.08-0.7e-6 m for
the full-size worlds, 0.93-1.16e-6 m for the 90 % hand's (490c73f, before the volume barrier: 1.02e-6
in one of two runs); the issue's 1e-6 holds in about half the runs, so a test at 1e-6 would turn on
the atomics' order."""

BONE_REACH = 0.05
"""m: how far from a bone's origin its skin reaches (a phalanx's length and more); a bone frame's
rotation is compared by how far it moves a point this far out (measured on an H100: 3.9e-6 of
rotation, 0.2 um at this reach, with the nodes within the 1e-6 m bound)."""


def assert_bone_frames_close(actual: np.ndarray, expected: np.ndarray, tolerance: float) -> None:
    """Bone transforms (..., 4, 4) alike: origins within ``tolerance`` m, rotations moving a point
    :data:`BONE_REACH` out by at most ``tolerance``."""
    np.testing.assert_allclose(actual[..., :3, 3], expected[..., :3, 3], rtol=0, atol=tolerance)
    np.testing.assert_allclose(actual[..., :3, :3], expected[..., :3, :3], rtol=0, atol=tolerance / BONE_REACH)


def test_each_world_of_a_fist_cycle_matches_its_scene_alone(hand, device):
    """Three worlds, one closing to a 60 % fist and one with the hand scaled to 90 %: every node of every
    world within 1e-9 m (CPU; 3e-6 m on CUDA, :data:`CUDA_TOLERANCE`) of the same scene stepped alone after the 90-frame cycle,
    with the same Newton iterations on the CPU."""
    tolerance = CPU_TOLERANCE if device == "cpu" else CUDA_TOLERANCE
    amounts = (1.0, 0.6, 1.0)
    hands = [hand, hand, hand.scaled(0.9)]
    assert hands[2].length == pytest.approx(0.9 * hand.length)
    batch = sh.Simulator(hands, device=device)
    assert batch.worlds == len(amounts)
    alone = [sh.Simulator(h, device=device) for h in hands]
    apart = 0.0
    for f in range(90):
        poses = np.stack([fist_pose(hand, a * (0.5 - 0.5 * np.cos(2.0 * np.pi * f / 90.0))) for a in amounts])
        batch.set_target(poses)
        batch.step()
        for sim, q in zip(alone, poses):
            sim.set_target(q)
            sim.step()
        if device == "cpu":
            assert list(batch.stats["newton_iterations"]) == [s.stats["newton_iterations"] for s in alone]
        apart = max(apart, np.abs(batch.vertices()[1] - batch.vertices()[0]).max())
    x = batch.vertices()
    assert x.shape == (3, hand.n_vertices, 3)
    for k, sim in enumerate(alone):
        assert np.abs(x[k] - sim.vertices()).max() <= tolerance
        assert_bone_frames_close(batch.bone_transforms()[k], sim.bone_transforms(), tolerance)
    assert apart > 5e-3, "the 60 % fist is another motion"
    extent = np.ptp(x, axis=1).max(axis=1)
    assert extent[2] == pytest.approx(0.9 * extent[0], rel=0.02), "world 2's hand is the smaller one"


@pytest.mark.slow
def test_each_world_of_a_pinch_matches_its_scene_alone(hand):
    """Four pinches of a 1 cm cube through its lift: world 1 squeezes less (another target), world 2's
    cube is twice as heavy and less grippy (another cube). Every world's nodes and cube within 1e-9 m
    of its scene alone, and each cube lifted off the floor as alone."""
    half, mass, fingers, squeeze = GRASP_TASKS["pinch"]
    centre = np.array([0.0, half, GRASP_CENTRE_Z])
    plans = [plan_pinch_lift(hand, centre, half, squeeze=s, fingers=fingers) for s in (squeeze, 0.8 * squeeze)]
    plan_of = [plans[0], plans[1], plans[0], plans[0]]
    cubes = [
        sh.Box(half_extents=(half,) * 3, mass=m, position=centre, rotation=(0.0, plans[0].box_yaw, 0.0), friction=mu)
        for m, mu in ((mass, 0.8), (mass, 0.8), (2.0 * mass, 0.6), (mass, 0.8))
    ]
    cubes[1] = sh.Box(half_extents=(half,) * 3, mass=mass, position=centre, rotation=(0.0, plans[1].box_yaw, 0.0), friction=0.8)
    duration = 1.5  # closed, and lifted 4 cm
    batch = sh.Simulator(hand, objects=[[c] for c in cubes])
    assert batch.worlds == 4
    batch.reset(np.stack([p.target(0.0) for p in plan_of]))
    start = batch.object_transforms()[:, 0, 1, 3]
    for frame in range(int(round(duration / batch.dt))):
        batch.set_target(np.stack([p.target(frame * batch.dt) for p in plan_of]))
        batch.step()
    for k, (plan, cube) in enumerate(zip(plan_of, cubes)):
        sim = sh.Simulator(hand, objects=[cube])
        result = run_pinch_lift(sim, plan, duration=duration)
        assert np.abs(batch.vertices()[k] - sim.vertices()).max() <= CPU_TOLERANCE
        np.testing.assert_allclose(batch.object_transforms()[k], sim.object_transforms(), rtol=0, atol=CPU_TOLERANCE)
        lifted = batch.object_transforms()[k, 0, 1, 3] - start[k]
        assert lifted == pytest.approx(result.final_height - start[k], abs=CPU_TOLERANCE)
        assert lifted > 0.02, f"world {k}: the cube rose {lifted * 1e3:.1f} mm"


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(wp.config, "enable_cpu_blocks"), reason="this Warp runs a CPU thread block as one thread")
def test_the_cuda_path_of_a_batch_on_cpu_thread_blocks_steps_as_the_cpu_path(hand, monkeypatch):
    """A batch's CUDA-only launches (tiled refill, mat-vec of several rows a block, tiled CG, the
    element kernels' CUDA blocks) run on the CPU with real thread blocks (``wp.config.enable_cpu_blocks``,
    every ``is_cuda`` answering True): two worlds, one hand at 90 %, four fist frames, against the plain
    CPU path. The same Newton iterations; nodes within 1e-9 m (only the order of the sums differs);
    with CUDA's float32 copy of the matrix for the mat-vecs, within the CUDA bound."""
    from softhand.kernels import launch, linalg
    from softhand.sim.terms import fused_energy

    def run(cuda_path: bool, float32: bool = False) -> tuple[np.ndarray, list]:
        for module in (launch, linalg, fused_energy):
            monkeypatch.setattr(module, "is_cuda", lambda device: cuda_path)
        monkeypatch.setattr(wp.config, "enable_cpu_blocks", cuda_path)
        sim = sh.Simulator([hand, hand.scaled(0.9)], settings=sh.SolverSettings(float32_matvec=float32))
        assert (sim._solver.matvec_values is not None) == float32
        iterations = []
        for f in range(4):
            sim.set_target(np.stack([fist_pose(hand, a * f / 4) for a in (1.0, 0.6)]))
            sim.step()
            iterations.append(list(sim.stats["newton_iterations"]))
        return sim.vertices(), iterations

    want_x, want_iterations = run(False)
    got_x, got_iterations = run(True)
    assert got_iterations == want_iterations
    assert np.abs(got_x - want_x).max() <= CPU_TOLERANCE
    float32_x, _ = run(True, float32=True)
    assert np.abs(float32_x - want_x).max() <= CUDA_TOLERANCE
    assert np.abs(want_x[0] - hand.rest_vertices).max() > 1e-3, "the hands moved"


def test_set_target_writes_each_worlds_bone_targets_by_its_own_skeleton(hand, device):
    """The device kinematics of set_target (kernels/pose_targets.py) against softhand.hand.kinematics:
    three worlds, one at 80 % size, each its own pose; every bone's target centre of mass and axes."""
    from softhand.hand.kinematics import bone_transforms

    rng = np.random.default_rng(3)
    hands = [hand, hand.scaled(0.8), hand]
    sim = sh.Simulator(hands, device=device)
    lo, hi = hand.dof_limits[6:].T
    q = np.stack([np.concatenate([rng.normal(scale=0.05, size=3), rng.normal(size=3), rng.uniform(lo, hi)]) for _ in hands])
    sim.set_target(q)
    com, axes = sim.control.bone_com.numpy().reshape(3, 16, 3), sim.control.bone_axes.numpy().reshape(3, 16, 3, 3)
    for k, h in enumerate(hands):
        T = bone_transforms(h.skeleton, q[k])
        R = T[:, :3, :3]
        np.testing.assert_allclose(com[k], T[:, :3, 3] - np.einsum("bij,bj->bi", R, sim._joint_minus_com[k]), rtol=0, atol=1e-13)
        np.testing.assert_allclose(axes[k], np.transpose(R, (0, 2, 1)), rtol=0, atol=1e-13)
    assert np.abs(com[1] - com[0]).max() > 1e-2, "the small hand's bones are elsewhere"


def test_per_world_inputs_are_checked(hand):
    with pytest.raises(ValueError, match="worlds"):
        sh.Simulator(hand, worlds=0)
    with pytest.raises(ValueError, match="do not agree"):
        sh.Simulator([hand, hand], worlds=3)
    box = sh.Box(half_extents=(0.01,) * 3, mass=0.01, position=(0.0, 0.01, -0.12))
    ball = sh.Sphere(radius=0.01, mass=0.01, position=(0.0, 0.01, -0.12))
    with pytest.raises(ValueError, match="same kinds"):
        sh.Simulator(hand, objects=[[box], [ball]])
    sim = sh.Simulator(hand, worlds=2)
    with pytest.raises(ValueError, match="q"):
        sim.set_target(np.zeros((3, hand.skeleton.n_dofs)))
    before = sim.vertices()
    bad = np.tile(hand.zero_pose(), (2, 1))
    bad[1, 7] = np.nan
    with pytest.raises(ValueError, match="finite"):
        sim.set_target(bad)
    sim.step()
    assert sim.stats["newton_iterations"].shape == (2,)
    np.testing.assert_allclose(sim.vertices(), before, atol=1e-3)  # the bad target changed nothing

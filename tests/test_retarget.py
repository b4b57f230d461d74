"""Retargeting (paper §3.1): the solver's kinematics, accuracy on own and foreign hands, real recordings,
limits, smoothness, tracking loss, left/right, the batch path and bad input."""

from pathlib import Path

import numpy as np
import pytest
import warp as wp

import softhand as sh
from softhand.hand.anthropometry import TIP_ORDER
from softhand.hand.kinematics import exp_so3, log_so3
from softhand.kernels import retarget_kernels as rk
from softhand.retarget.quality import FIRST_RELEASE_WEIGHTS, assess
from softhand.retarget.retargeter import tracked_joint_angles
from softhand.study.synthetic_hand import SyntheticHand, varied_proportions
from tests.conftest import random_pose

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def need(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"shared tracking data {path} is absent (tests read ../shared/data beside the checkout)")
    return path


def within_limits(hand: sh.Hand, q: np.ndarray) -> bool:
    lo, hi = hand.dof_limits.T
    return bool(np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12))


def thumb_index(tips: np.ndarray) -> float:
    return float(np.linalg.norm(tips[0] - tips[1]))


def tracked_gap(rt: sh.Retargeter, tracked: sh.TrackedHand) -> float:
    """The scaled tracked thumb-index distance: what the simulated hand should reproduce."""
    return rt.scale * thumb_index(tracked.fingertips)


def test_solver_kinematics_match_softhand_kinematics(hand):
    rt = sh.Retargeter(hand)
    m = rt._solver.model
    rng = np.random.default_rng(5)
    qs = np.array([random_pose(hand, rng) for _ in range(6)])
    qs[0, 3:6] = [np.pi - 1e-3, 0.0, 0.0]  # near a half turn of the root
    n = len(qs)
    z = lambda shape, dtype=wp.float64: wp.zeros(shape, dtype=dtype, device="cpu")  # noqa: E731
    tips, jac = z((n, 5), wp.vec3d), z((n, 15, 27))
    wp.launch(
        rk.fingertips_and_jacobian,
        dim=n,
        inputs=[*m[:6], m[8], m[9], wp.array(qs, dtype=wp.float64, device="cpu"), z((n, 16), wp.mat33d), z((n, 16), wp.vec3d),
                z((n, 21), wp.vec3d)],  # fmt: skip
        outputs=[tips, jac],
        device="cpu",
    )
    for k, q in enumerate(qs):
        np.testing.assert_allclose(tips.numpy()[k], hand.fingertips(q), atol=1e-14)
        np.testing.assert_allclose(jac.numpy()[k], hand.fingertip_jacobian(q), atol=1e-14)


@pytest.mark.parametrize("side", ["right", "left"])
def test_own_fingertips_are_recovered(hand, side):
    sim = hand if side == "right" else sh.mirror_hand(hand)
    rt = sh.Retargeter(sim)
    rt.calibrate(sh.TrackedHand.from_pose(sim, sim.zero_pose()))
    assert rt.scale == pytest.approx(1.0, abs=1e-12)
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(12):
        q_true = random_pose(sim, rng)
        rt.reset()  # a cold start each time: the first-frame initialisation must find the basin
        q = rt.retarget(sh.TrackedHand.from_pose(sim, q_true))
        err = np.linalg.norm(sim.fingertips(q) - sim.fingertips(q_true), axis=1)
        np.testing.assert_allclose(err, rt.last_stats["fingertip_error"], atol=1e-9)
        worst = max(worst, err.max())
        assert within_limits(sim, q)
    assert worst < 0.5e-3


def test_foreign_hands_ours_beats_naive_and_keeps_pinches(hand):
    """Tracked hands of other sizes and skeletons (mobile metacarpals, oblique axes), both sides."""
    rng = np.random.default_rng(2)
    ours_err, naive_err, pinch_err = [], [], []
    for trial, length in enumerate(np.linspace(0.16, 0.205, 4)):
        syn = SyntheticHand(length, varied_proportions(rng), side=("right", "left")[trial % 2])
        poses = [syn.pinch_pose(rng.uniform(0.0, 0.015), rng) for _ in range(5)]
        poses += [syn.random_pose(rng) for _ in range(5)]
        for strategy, errors in (("ours", ours_err), ("naive", naive_err)):
            rt = sh.Retargeter(hand, strategy)
            rt.calibrate(syn.tracked(syn.open_pose()))
            assert rt.scale == pytest.approx(hand.length / length, rel=0.1)
            for k, pose in enumerate(poses):
                tracked = syn.tracked(pose)
                rt.reset()
                q = rt.retarget(tracked)
                assert within_limits(hand, q)
                errors.append(rt.last_stats["fingertip_error"].mean())
                if strategy == "ours" and k < 5:
                    pinch_err.append(abs(thumb_index(hand.fingertips(q)) - tracked_gap(rt, tracked)))
    ours, naive = np.mean(ours_err), np.mean(naive_err)
    print(f"mean fingertip error: ours {ours * 1e3:.3f} mm, naive {naive * 1e3:.2f} mm; "
          f"worst pinch error {max(pinch_err) * 1e3:.3f} mm")  # fmt: skip
    assert naive > 3 * ours, (ours, naive)
    assert max(pinch_err) < 1e-3


def leap_run(hand, path, strategy):
    frames = sh.read_tracking(need(path), format="leap")
    rt = sh.Retargeter(hand, strategy)
    sim, user = [], []
    for f in frames:
        q = rt.retarget(f)
        assert within_limits(hand, q)
        sim.append(thumb_index(hand.fingertips(q)))
        user.append(tracked_gap(rt, f))
    return np.array(sim), np.array(user)


@pytest.mark.parametrize("name", ["pinch-57fps.json", "pinch.json"])
def test_real_leap_pinches_are_followed(hand, name):
    sim, user = leap_run(hand, DATA / "leap" / name, "ours")
    assert np.corrcoef(sim, user)[0, 1] > 0.999
    assert np.max(np.abs(sim - user)) < 1e-3
    # The pinch closes when the user's closes, and opens when it opens.
    closed, opened = user < np.quantile(user, 0.1), user > np.quantile(user, 0.9)
    assert sim[closed].max() < sim[opened].min()
    naive_sim, _ = leap_run(hand, DATA / "leap" / name, "naive")
    assert np.median(np.abs(naive_sim - user)) > 3 * np.median(np.abs(sim - user))


def test_quest_left_poses_drive_the_right_hand(hand):
    poses = sh.read_tracking(need(DATA / "openxr" / "quest_hand_poses_left.json"), format="openxr")
    pinch, point, relaxed = poses
    rt = sh.Retargeter(hand)
    rt.calibrate(relaxed)
    for tracked in poses:
        rt.reset()
        q = rt.retarget(tracked)
        assert within_limits(hand, q)
        gap = tracked_gap(rt, tracked)
        assert abs(thumb_index(hand.fingertips(q)) - gap) < (1e-4 if gap < 0.03 else 1e-3)  # the pinch term
        assert rt.last_stats["fingertip_error"][:2].max() < 1.5e-3  # thumb and index (measured <= 1.06 mm)
        # The other tips within 10 mm; those beyond reach_tolerance are named (measured: up to 8.8 mm,
        # ring and pinky, with the root held within 5 degrees of the tracked palm).
        err = rt.last_stats["fingertip_error"]
        assert err.max() < 10e-3
        assert rt.last_stats["out_of_reach"] == [d for d, e in zip(TIP_ORDER, err) if e > rt.reach_tolerance]
    rt.reset()
    assert thumb_index(hand.fingertips(rt.retarget(pinch))) < 0.004
    # The right hand reaches the left user's fingertips mirrored x -> -x and scaled about the wrist.
    mirrored = point.mirrored()
    want = mirrored.wrist + rt.scale * (mirrored.fingertips - mirrored.wrist)
    rt.reset()  # static captures, not a sequence: no temporal prior from the pinch
    reached = hand.fingertips(rt.retarget(point))
    np.testing.assert_allclose(reached[:2], want[:2], atol=1.5e-3)
    np.testing.assert_allclose(reached, want, atol=10e-3)


def test_left_tracked_hand_drives_a_right_hand_as_its_mirror_image(hand):
    syn = SyntheticHand(0.18, side="left")
    tracked = syn.tracked(syn.pinch_pose(0.005, np.random.default_rng(4)))
    right, left = sh.Retargeter(hand), sh.Retargeter(sh.mirror_hand(hand))
    q_right, q_left = right.retarget(tracked), left.retarget(tracked)
    mirror = np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(hand.fingertips(q_right) * mirror, sh.mirror_hand(hand).fingertips(q_left), atol=1e-6)


def smooth_sequence(syn: SyntheticHand, rng, frames: int = 90) -> list[sh.TrackedHand]:
    a, b = syn.random_pose(rng), syn.random_pose(rng)
    s = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, frames))
    return [syn.tracked(a + (b - a) * t) for t in s]


def pose_steps(q: np.ndarray) -> np.ndarray:
    """Per frame: the largest joint-angle change or root turn (geodesic, rad) since the last frame."""
    turn = [np.linalg.norm(log_so3(exp_so3(a).T @ exp_so3(b))) for a, b in zip(q[:-1, 3:6], q[1:, 3:6])]
    return np.maximum(np.abs(np.diff(q[:, 6:], axis=0)).max(axis=1), turn)


@pytest.mark.parametrize("seed", range(8))
def test_smooth_input_gives_smooth_output(hand, seed):
    """Pinch, open, pinch again, on a foreign hand: no branch switch, no jump, tips within reach."""
    rng = np.random.default_rng(seed)
    syn = SyntheticHand(rng.uniform(0.16, 0.205), varied_proportions(rng))
    pinch, other = syn.pinch_pose(0.0, rng), syn.random_pose(rng)
    other[:6] = pinch[:6] + 0.3 * (other[:6] - pinch[:6])
    blend = 0.5 - 0.5 * np.cos(np.linspace(0.0, 2 * np.pi, 120))
    poses = np.array([pinch + (other - pinch) * t for t in blend])
    rt = sh.Retargeter(hand)
    q, prior = [], []
    for p in poses:
        q.append(rt.retarget(syn.tracked(p)))
        prior.append(rt.last_stats["tracked_pose"])
    step, tracked_step = (np.abs(np.diff(np.array(a)[:, 6:], axis=0)) for a in (q, prior))
    # A branch switch: a joint turns > 15 degrees in a frame while the tracked one turns < 5.
    assert not np.any((step > np.radians(15)) & (tracked_step < np.radians(5)))
    # The input turns its joints <= 1.3 degrees a frame; measured output <= 6.6 (a ring finger out of
    # reach), else <= 3.9.
    assert np.degrees(step.max()) < 8.0
    assert pose_steps(np.array(q)).max() < np.radians(8.0)


def test_tracking_loss_holds_the_last_good_pose(hand):
    rng = np.random.default_rng(9)
    frames = smooth_sequence(SyntheticHand(0.18), rng, frames=12)
    rt = sh.Retargeter(hand)
    lost = sh.TrackedHand.invalid()
    assert np.array_equal(rt.retarget(lost), hand.zero_pose())  # nothing good seen yet: the rest pose
    assert rt.last_stats["held"]
    q_prev = None
    for k, f in enumerate(frames):
        if k in (4, 5, 9):
            joints = f.joints.copy()
            joints[7] = np.nan
            f = sh.TrackedHand(joints, f.side)
        q = rt.retarget(f)
        if k in (4, 5, 9):
            np.testing.assert_array_equal(q, q_prev)
            assert rt.last_stats["held"] and rt.last_stats["iterations"] == 0
            assert np.all(np.isnan(rt.last_stats["fingertip_error"]))
        else:
            assert not rt.last_stats["held"] and rt.last_stats["iterations"] >= 1
            assert rt.last_stats["fingertip_error"][:2].max() < 1e-3
            assert rt.last_stats["fingertip_error"].max() < rt.reach_tolerance
        q_prev = q


def test_stats(hand):
    rt = sh.Retargeter(hand)
    q_true = hand.zero_pose()
    for finger in ("index", "middle", "ring", "pinky"):  # hyperextended past the -15 degree limit
        q_true[hand.dof_names.index(f"{finger}_mcp_flexion")] = np.radians(-40)
    q_true[hand.dof_names.index("middle_pip_flexion")] = np.radians(40)
    q = rt.retarget(sh.TrackedHand.from_pose(hand, q_true))
    st = rt.last_stats
    assert set(st) >= {"iterations", "seconds", "fingertip_error", "active_limits"}
    # Wall time is reported, not bounded here: a first call may include compiling the kernel.
    assert 1 <= st["iterations"] <= 30 and st["seconds"] > 0.0
    assert st["fingertip_error"].shape == (5,) and not st["held"]
    lo, hi = hand.dof_limits.T
    at_limit = {hand.dof_names[j] for j in np.flatnonzero((q == lo) | (q == hi))}
    assert set(st["active_limits"]) == at_limit
    assert "index_mcp_flexion" in at_limit and "middle_pip_flexion" not in at_limit


def test_batch_matches_one_stream_at_a_time(hand, device):
    rng = np.random.default_rng(10)
    streams = [smooth_sequence(SyntheticHand(L, varied_proportions(rng)), rng, frames=6) for L in (0.165, 0.2, 0.18)]
    streams[1][3] = sh.TrackedHand.invalid()
    batch = sh.Retargeter(hand, device=device)
    batch.calibrate(streams[0][0])
    got = np.array([batch.retarget_batch([s[t] for s in streams]) for t in range(6)])
    assert batch.last_stats["fingertip_error"].shape == (3, 5)
    assert list(batch.last_stats["held"]) == [False, False, False]
    for k, stream in enumerate(streams):
        single = sh.Retargeter(hand)  # on the CPU: the reference for every device
        single.calibrate(streams[0][0])
        want = np.array([single.retarget(f) for f in stream])
        np.testing.assert_allclose(got[:, k], want, atol=1e-12 if device == "cpu" else 1e-9)


@pytest.mark.parametrize("strategy", ["ours", "naive"])
def test_batch_with_a_scale_per_stream_matches_each_user_calibrated_alone(hand, strategy):
    """retarget_batch(..., scales): three users of other sizes, each calibrated by a retargeter of
    its own; the batch at their scales gives each one's poses (bitwise on the CPU)."""
    rng = np.random.default_rng(11)
    streams = [smooth_sequence(SyntheticHand(L, varied_proportions(rng)), rng, frames=5) for L in (0.16, 0.21, 0.185)]
    alone = [sh.Retargeter(hand, strategy) for _ in streams]
    scales = [rt.calibrate(s[0]) for rt, s in zip(alone, streams)]
    assert np.ptp(scales) > 0.1
    batch = sh.Retargeter(hand, strategy)
    got = np.array([batch.retarget_batch([s[t] for s in streams], scales) for t in range(5)])
    for k, (rt, stream) in enumerate(zip(alone, streams)):
        np.testing.assert_array_equal(got[:, k], np.array([rt.retarget(f) for f in stream]))
    assert batch.scale == 1.0, "the batch's own scale is left alone"
    with pytest.raises(ValueError, match="scales"):
        batch.retarget_batch([s[0] for s in streams], scales[:2])
    with pytest.raises(ValueError, match="scales"):
        batch.retarget_batch([s[0] for s in streams], [1.0, -1.0, 1.0])


def test_naive_recovers_its_own_poses_exactly(hand):
    rng = np.random.default_rng(12)
    rt = sh.Retargeter(hand, "naive")
    for _ in range(4):
        q_true = random_pose(hand, rng)
        rt.reset()  # unrelated poses, not a sequence (one after another they would be glitches)
        q = rt.retarget(sh.TrackedHand.from_pose(hand, q_true))
        np.testing.assert_allclose(q, q_true, atol=1e-9)
        assert rt.last_stats["fingertip_error"].max() < 1e-9


def test_bad_input_raises(hand):
    with pytest.raises(ValueError, match="strategy"):
        sh.Retargeter(hand, strategy="magic")
    with pytest.raises(ValueError, match="tip_weights"):
        sh.Retargeter(hand, tip_weights=(1, 1, 1))
    with pytest.raises(ValueError, match="temporal"):
        sh.Retargeter(hand, temporal=-1.0)
    with pytest.raises(ValueError, match="hand"):
        sh.Retargeter("hand")
    for device in ["tpu"] + ([] if wp.is_cuda_available() else ["cuda"]):  # Warp raises RuntimeError for the second
        with pytest.raises(ValueError, match="device"):
            sh.Retargeter(hand, device=device)
    for name, bad in [("temporal", None), ("pose_prior", "x"), ("max_iterations", 2.7), ("max_iterations", np.inf),
                      ("max_speed", 0.0), ("frame_dt", -1.0), ("pinch_weight", np.nan)]:  # fmt: skip
        with pytest.raises(ValueError, match=name):
            sh.Retargeter(hand, **{name: bad})
    rt = sh.Retargeter(hand)
    with pytest.raises(ValueError, match="tracked"):
        rt.retarget(np.zeros((21, 3)))
    with pytest.raises(ValueError, match="tracked"):
        rt.retarget_batch([])
    with pytest.raises(ValueError, match="open_palm"):
        rt.calibrate(sh.TrackedHand.invalid())
    with pytest.raises(ValueError, match="open_palm"):
        rt.calibrate(sh.TrackedHand(np.zeros((21, 3))))  # runtimes report unlocated joints at zero
    assert rt.scale == 1.0


def test_a_hand_whose_joints_span_no_palm_is_tracking_loss(hand):
    """All joints at zero (how runtimes report unlocated joints) or the wrist on the knuckles: the
    palm frame is undefined, so the hand is invalid and the retargeter holds its last good pose."""
    zeros = sh.TrackedHand(np.zeros((21, 3)))
    assert not zeros.valid
    joints = sh.TrackedHand.from_pose(hand, hand.zero_pose()).joints.copy()
    joints[0] = joints[[5, 9, 13, 17]].mean(axis=0)
    assert not sh.TrackedHand(joints).valid
    rt = sh.Retargeter(hand)
    first = rt.retarget(zeros)  # the first frame: nothing to hold but the retargeter's start
    assert np.all(np.isfinite(first)) and rt.last_stats["held"]
    q_true = hand.zero_pose()
    q_true[7] = 0.3
    good = rt.retarget(sh.TrackedHand.from_pose(hand, q_true))
    np.testing.assert_allclose(rt.retarget(zeros), good)
    assert rt.last_stats["held"]


def test_prior_kernel_matches_numpy_reference(hand):
    """The fit's prior (the tracked hand's own angles, root on its palm frame) against numpy."""
    syn = SyntheticHand(0.19, varied_proportions(np.random.default_rng(3)))
    rt = sh.Retargeter(hand)
    rest_frame = sh.TrackedHand.from_pose(hand, hand.zero_pose()).palm_frame()[0]
    rng = np.random.default_rng(8)
    for _ in range(4):
        tracked = syn.tracked(syn.random_pose(rng))
        rt.reset()
        rt.retarget(tracked)
        prior = rt.last_stats["tracked_pose"]
        w = tracked.wrist
        scaled = tracked.scaled(rt.scale)
        frame = scaled.palm_frame()[0] @ rest_frame.T
        want = tracked_joint_angles(hand, scaled, frame)
        np.testing.assert_allclose(prior[6:], want[6:], atol=1e-12)
        np.testing.assert_allclose(prior[:3], w, atol=1e-12)
        np.testing.assert_allclose(exp_so3(prior[3:6]), frame, atol=1e-12)


@pytest.mark.parametrize("name, cold_warm_frames", [("pinch-57fps.json", 0), ("pinch.json", 8)])
def test_leap_pose_looks_like_the_users(hand, name, cold_warm_frames):
    """The fit keeps the tips and the look of the user's hand (issue #16's targets), and a cold and a
    warm solve of one frame agree. Measured here: tip error 0.92 / 0.17 mm, gap 0.00 / 0.01 mm, wrist
    2.1 / 0.7 mm, palm 3.0 / 0.6 degrees, PIP/DIP/IP 6.0 / 3.9 degrees; cold and warm within 0.5
    degrees on pinch-57fps and on all but the last 6 frames of pinch.json, where the user's thumb
    straightens and the warm fit keeps it flexed at the MCP (tip error 0.8 mm; the cold one 1.0 mm)."""
    frames = sh.read_tracking(need(DATA / "leap" / name), format="leap")
    rt, cold = sh.Retargeter(hand), sh.Retargeter(hand)
    s = assess(rt, frames, cold).summary()
    assert s["tip_mm"] < 1.0 and s["gap_mm"] < 0.1
    assert s["wrist_mm"] < 5.0 and s["palm_deg"] < 5.0 and s["flexion_deg"] < 8.0
    assert s["parked_frames"] == 0 and s["switches"] == 0 and s["out_of_reach_frames"] == 0
    assert s["cold_warm_over_5"] <= cold_warm_frames
    v01 = assess(sh.Retargeter(hand, **FIRST_RELEASE_WEIGHTS), frames).summary()
    assert v01["wrist_mm"] > 1.5 * s["wrist_mm"]  # the first release's fit floats the hand


def test_a_splay_beyond_reach_is_reported_and_degrades_smoothly(hand):
    """The user's index abducts past the simulated hand's 20 degree limit: its tip falls behind
    steadily, last_stats names it once it is out of reach, and it does not drag the hand along."""
    rt = sh.Retargeter(hand)
    j = hand.dof_names.index("index_mcp_abduction")
    errors, poses, unreached = [], [], []
    for angle in np.radians(np.linspace(0.0, 60.0, 61)):  # 1 degree a frame
        q_user = hand.zero_pose()
        q_user[j] = -angle  # toward the thumb
        poses.append(rt.retarget(sh.TrackedHand.from_pose(hand, q_user)))
        errors.append(rt.last_stats["fingertip_error"])
        unreached.append(rt.last_stats["out_of_reach"])
    errors, poses = np.array(errors), np.array(poses)
    index = errors[:, 1]
    assert index[:21].max() < 1e-6 and index[-1] > 40e-3
    assert np.diff(index).min() > -0.3e-3 and np.diff(index).max() < 2.5e-3  # falls behind steadily
    assert unreached == [["index"] if e > rt.reach_tolerance else [] for e in index]
    # The hand stays: the palm turns at most its 5 degree margin, the other tips stay within 3 mm.
    assert np.degrees(np.linalg.norm(poses[:, 3:6], axis=1)).max() < 5.5
    assert np.delete(errors, 1, axis=1).max() < 3e-3
    # Measured: every joint moves <= 2 degrees a frame, except the index PIP once, 0.4 -> 11 degrees
    # at 23 degrees of splay, where the straight finger gives way to a bent one (a fold of the fit).
    assert np.abs(np.diff(poses[:, 6:], axis=0)).max() < np.radians(12.0)

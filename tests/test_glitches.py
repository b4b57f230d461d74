"""Tracker glitches (issue #16): implausible frames and jumps are held, a hand that reappears far away
is re-placed, and bad poses are refused; each case ends with the hand intact."""

from pathlib import Path

import numpy as np
import pytest

import softhand as sh
from softhand.hand.kinematics import tips_of_transforms

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
RECORDING = DATA / "leap" / "pinch-57fps.json"
FRAMES = 60
GLITCH = 20  # the first frame of each glitch
SETTLE = 18  # frames after the glitch: 0.2 s at 90 Hz


@pytest.fixture(scope="module")
def frames():
    if not RECORDING.is_file():
        pytest.skip(f"shared tracking data {RECORDING} is absent (tests read ../shared/data beside the checkout)")
    return sh.resample(sh.read_tracking(RECORDING, format="leap"), 1.0 / 90.0)[:FRAMES]


def replay(hand, frames):
    """Retarget and simulate ``frames``; per frame: held, re-placed, inverted tets, simulated tips and
    target tips."""
    rt = sh.Retargeter(hand)
    sim = sh.Simulator(hand)
    sim.reset(rt.retarget(frames[0]))
    rt.reset()
    log = {"held": [], "glitch": [], "replaced": [], "inverted": [], "tips": [], "target": []}
    for f in frames:
        q = rt.retarget(f)
        sim.set_target(q)
        sim.step()
        for key, value in (("held", rt.last_stats["held"]), ("glitch", rt.last_stats["glitch"]),
                           ("replaced", sim.stats["replaced"]), ("inverted", sim.stats["inverted_tets"]),
                           ("tips", tips_of_transforms(hand.skeleton, sim.bone_transforms())), ("target", hand.fingertips(q))):  # fmt: skip
            log[key].append(value)
    return {k: np.array(v) for k, v in log.items()}


@pytest.fixture(scope="module")
def clean(hand, frames):
    return replay(hand, frames)


def moved(frame: sh.TrackedHand, offset) -> sh.TrackedHand:
    return sh.TrackedHand(frame.joints + np.asarray(offset), frame.side, timestamp=frame.timestamp)


def test_the_clean_replay_is_intact(clean):
    assert not clean["held"].any() and not clean["replaced"].any() and clean["inverted"].max() == 0


def test_frames_at_1e30_are_held(hand, frames, clean):
    """Two frames with the fingertips at 1e30 m (an implausible hand: tracking loss)."""
    glitchy = list(frames)
    for k in (GLITCH, GLITCH + 1):
        joints = frames[k].joints.copy()
        joints[[4, 8, 12, 16, 20]] = 1e30
        glitchy[k] = sh.TrackedHand(joints, frames[k].side, timestamp=frames[k].timestamp)
        assert not glitchy[k].valid
    run = replay(hand, glitchy)
    assert list(np.flatnonzero(run["held"])) == [GLITCH, GLITCH + 1]
    assert run["inverted"].max() == 0 and not run["replaced"].any()
    after = GLITCH + 1 + SETTLE
    assert np.abs(run["tips"][after:] - clean["tips"][after:]).max() < 1e-3


def test_a_one_frame_teleport_is_held(hand, frames, clean):
    """The tracker puts the hand 1 m away for one frame (90 m/s): a glitch, held."""
    glitchy = list(frames)
    glitchy[GLITCH] = moved(frames[GLITCH], (1.0, 0.0, 0.0))
    run = replay(hand, glitchy)
    assert list(np.flatnonzero(run["held"])) == [GLITCH] and list(np.flatnonzero(run["glitch"])) == [GLITCH]
    assert run["inverted"].max() == 0 and not run["replaced"].any()
    after = GLITCH + SETTLE
    assert np.abs(run["tips"][after:] - clean["tips"][after:]).max() < 1e-3


def test_a_hand_that_reappears_far_away_is_re_placed(hand, frames, clean):
    """Tracking is lost for 10 frames and the hand comes back 40 cm away: the simulated hand is moved
    there rigidly instead of being dragged through space."""
    shift = np.array([0.0, 0.1, -0.4 + 0.0])
    shift *= 0.4 / np.linalg.norm(shift)
    glitchy = list(frames[:GLITCH])
    glitchy += [sh.TrackedHand.invalid(f.side, f.timestamp) for f in frames[GLITCH : GLITCH + 10]]
    glitchy += [moved(f, shift) for f in frames[GLITCH + 10 :]]
    run = replay(hand, glitchy)
    back = GLITCH + 10
    assert list(np.flatnonzero(run["replaced"])) == [back]
    assert run["inverted"].max() == 0
    after = back + SETTLE
    np.testing.assert_allclose(run["tips"][after:], clean["tips"][after:] + shift, atol=1e-3)


def test_a_target_that_jumps_re_places_the_hand(hand):
    """Driven directly: a target 1 m away and back moves the hand there and back rigidly."""
    sim = sh.Simulator(hand)
    q = hand.zero_pose()
    sim.step()
    rest = sim.vertices()
    far = q.copy()
    far[0] += 1.0
    for target, offset in ((far, 1.0), (q, 0.0)):
        sim.set_target(target)
        sim.step()
        assert sim.stats["replaced"] and sim.stats["inverted_tets"] == 0
        np.testing.assert_allclose(sim.vertices()[:, 0] - rest[:, 0], offset, atol=1e-3)
    sim.set_target(q)
    sim.step()
    assert not sim.stats["replaced"]
    with pytest.raises(ValueError, match="replace_distance"):
        sh.Simulator(hand, replace_distance=0.0)


@pytest.mark.parametrize(
    "bad, match",
    [
        (lambda q: q.astype(bool), "real"),
        (lambda q: q.astype(complex), "real"),
        (lambda q: np.where(np.arange(len(q)) == 0, 1e30, q), "root"),
        (lambda q: np.where(np.arange(len(q)) == 10, 1e30, q), "angle"),
        (lambda q: np.where(np.arange(len(q)) == 0, np.nan, q), "finite"),
    ],
)
def test_set_target_and_reset_refuse_bad_poses(hand, bad, match):
    sim, twin = sh.Simulator(hand), sh.Simulator(hand)
    sim.step()
    for call in (sim.set_target, sim.reset):
        with pytest.raises(ValueError, match=match):
            call(bad(hand.zero_pose()))
    sim.step()
    twin.step()
    twin.step()
    np.testing.assert_array_equal(sim.vertices(), twin.vertices())  # untouched by the refused calls
    assert sim.stats["inverted_tets"] == 0


def test_calibrate_refuses_an_implausible_hand(hand):
    rt = sh.Retargeter(hand)
    joints = sh.TrackedHand.from_pose(hand, hand.zero_pose()).joints
    for bad in (joints * 1e30, joints * 3.0, joints * 0.2):  # 1e30 m, 0.64 m and 0.04 m long
        with pytest.raises(ValueError, match="open_palm"):
            rt.calibrate(sh.TrackedHand(bad))
    assert rt.scale == 1.0

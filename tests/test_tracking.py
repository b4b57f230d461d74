"""Tracked hands: the OpenXR, Leap Motion and MediaPipe readers, recordings, tracking loss, bad input."""

import json
from pathlib import Path

import numpy as np
import pytest

import softhand as sh
from softhand.study.synthetic_hand import SyntheticHand

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
LEAP_57 = DATA / "leap" / "pinch-57fps.json"
LEAP_OLD = DATA / "leap" / "pinch.json"
QUEST = DATA / "openxr" / "quest_hand_poses_left.json"


def need(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"shared tracking data {path} is absent (tests read ../shared/data beside the checkout)")
    return path


@pytest.fixture(scope="module")
def positions26() -> np.ndarray:
    """OpenXR joint positions of a synthetic hand in a random pose."""
    syn = SyntheticHand(0.19)
    return syn.positions(syn.random_pose(np.random.default_rng(3)))


def test_openxr_layouts_agree(positions26):
    p = positions26
    T = np.tile(np.eye(4), (26, 1, 1))
    T[:, :3, 3] = p
    quat = np.concatenate([p, np.tile([0.0, 0.0, 0.0, 1.0], (26, 1))], axis=1)
    hands = [sh.TrackedHand.from_openxr(x) for x in (p, T, quat, p[1:], T[1:])]
    for h in hands:
        assert h.valid and h.side == "right"
        np.testing.assert_array_equal(h.joints, hands[0].joints)
    h = hands[0]
    np.testing.assert_array_equal(h.wrist, p[1])
    np.testing.assert_array_equal(h.fingertips, p[[5, 10, 15, 20, 25]])
    np.testing.assert_array_equal(h.finger_bases, p[[7, 12, 17, 22]])
    np.testing.assert_array_equal(h.thumb_base, p[2])
    np.testing.assert_array_equal(h.chain("ring"), p[17:21])
    np.testing.assert_array_equal(h.chain("thumb"), p[2:6])


def test_openxr_radius_side_and_validity(positions26):
    radius = np.linspace(0.02, 0.005, 26)
    h = sh.TrackedHand.from_openxr(positions26, radius=radius, side="left")
    assert h.side == "left" and h.radii.shape == (21,) and h.radii[0] == radius[1]
    flags = np.ones(26, bool)
    flags[0] = False  # PALM is not used
    assert sh.TrackedHand.from_openxr(positions26, valid=flags).valid
    flags[9] = False  # an index joint untracked
    assert not sh.TrackedHand.from_openxr(positions26, valid=flags).valid
    assert not sh.TrackedHand.from_openxr(positions26, valid=False).valid
    p = positions26.copy()
    p[12] = np.nan
    lost = sh.TrackedHand.from_openxr(p)
    assert not lost.valid and "invalid" in repr(lost)


@pytest.mark.parametrize(
    "bad, arg",
    [
        (np.zeros((24, 3)), "transforms_or_positions"),
        (np.zeros((26, 2)), "transforms_or_positions"),
        (np.zeros((26, 3, 4)), "transforms_or_positions"),
        (np.zeros((26, 4, 4)), "transforms_or_positions"),  # bottom row not (0, 0, 0, 1): not row-major
        (np.zeros((26, 7)), "transforms_or_positions"),  # zero quaternions
    ],
)
def test_openxr_bad_input_names_the_argument(bad, arg):
    with pytest.raises(ValueError, match=arg):
        sh.TrackedHand.from_openxr(bad)


def test_bad_side_radius_and_flags_raise(positions26):
    with pytest.raises(ValueError, match="side"):
        sh.TrackedHand.from_openxr(positions26, side="up")
    with pytest.raises(ValueError, match="radius"):
        sh.TrackedHand.from_openxr(positions26, radius=np.ones(21))
    with pytest.raises(ValueError, match="valid"):
        sh.TrackedHand.from_openxr(positions26, valid=np.ones(3, bool))
    with pytest.raises(ValueError, match="joints"):
        sh.TrackedHand(np.zeros((20, 3)))
    with pytest.raises(ValueError, match="joints"):
        sh.TrackedHand([["a", "b", "c"]] * 21)
    for bad in ("False", None, 0):
        with pytest.raises(ValueError, match="valid"):
            sh.TrackedHand(positions26[:21], valid=bad)
    with pytest.raises(ValueError, match="valid"):
        sh.TrackedHand.from_openxr(positions26, valid=["no"] * 26)
    with pytest.raises(ValueError, match="digit"):
        sh.TrackedHand.from_openxr(positions26).chain("toe")


def test_mediapipe_turns_y_down_into_y_up(positions26):
    h = sh.TrackedHand.from_openxr(positions26)
    landmarks = h.joints * np.array([1.0, -1.0, -1.0])  # as MediaPipe would report them
    m = sh.TrackedHand.from_mediapipe(landmarks, side="right")
    np.testing.assert_allclose(m.joints, h.joints)
    with pytest.raises(ValueError, match="landmarks"):
        sh.TrackedHand.from_mediapipe(np.zeros((20, 3)))


def test_mirroring_and_palm_frame(hand):
    rest = sh.TrackedHand.from_pose(hand, hand.zero_pose())
    R, origin = rest.palm_frame()
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # Fingers along -Z, back of the hand up: the palm frame of the rest hand is near the identity.
    assert np.degrees(np.arccos((np.trace(R) - 1) / 2)) < 10
    left = rest.mirrored()
    assert left.side == "left" and left.mirrored().side == "right"
    np.testing.assert_array_equal(left.mirrored().joints, rest.joints)
    RL, _ = left.palm_frame()
    np.testing.assert_allclose(RL, np.diag([-1.0, 1.0, 1.0]) @ R @ np.diag([-1.0, 1.0, 1.0]), atol=1e-12)


def test_length_is_pose_invariant(hand):
    rng = np.random.default_rng(0)
    lengths = [sh.TrackedHand.from_pose(hand, q).length for q in (hand.zero_pose(), *[
        np.concatenate([rng.normal(size=6), rng.uniform(*hand.dof_limits[6:].T)]) for _ in range(3)])]  # fmt: skip
    np.testing.assert_allclose(lengths, lengths[0], rtol=1e-12)
    assert lengths[0] == pytest.approx(hand.length, rel=0.015)


def test_leap_frame_in_metres_with_carpals():
    frame = json.loads(need(LEAP_57).read_text())["frames"][0]
    h = sh.TrackedHand.from_leap(frame)
    assert h.valid and h.side == "right"
    thumb = next(p for p in frame["pointables"] if p["id"] % 10 == 0)
    np.testing.assert_allclose(h.thumb_base, np.array(thumb["mcpPosition"]) / 1000)
    np.testing.assert_allclose(h.fingertips[0], np.array(thumb["btipPosition"]) / 1000)
    carps = [np.array(p["carpPosition"]) / 1000 for p in frame["pointables"] if p["id"] % 10 != 0]
    np.testing.assert_allclose(h.wrist, np.mean(carps, axis=0))
    assert 0.14 < h.length < 0.21
    # Without carpals (older frames) the wrist comes from the hand direction: within 2 cm of the carpals.
    for p in frame["pointables"]:
        p.pop("carpPosition")
    assert np.linalg.norm(sh.TrackedHand.from_leap(frame).wrist - h.wrist) < 0.02


def test_leap_hand_selection_and_loss():
    frame = json.loads(need(LEAP_57).read_text())["frames"][0]
    assert sh.TrackedHand.from_leap(frame, side="right").valid
    left = sh.TrackedHand.from_leap(frame, side="left")
    assert not left.valid and left.side == "left"
    assert not sh.TrackedHand.from_leap({"hands": [], "pointables": []}).valid
    assert not sh.TrackedHand.from_leap({**frame, "pointables": frame["pointables"][:4]}).valid
    with pytest.raises(ValueError, match="frame"):
        sh.TrackedHand.from_leap([frame])


def test_read_leap_recordings():
    new = sh.read_tracking(need(LEAP_57), format="leap")
    old = sh.read_tracking(need(LEAP_OLD), format="leap")
    assert len(new) == 133 and len(old) == 307
    assert all(f.valid and f.side == "right" for f in new + old)
    # The tracker fits one skeleton per recording: bone lengths are constant.
    assert np.ptp([f.length for f in new]) < 1e-6
    gap = np.array([np.linalg.norm(f.fingertips[0] - f.fingertips[1]) for f in new])
    assert gap.min() == pytest.approx(0.0075, abs=2e-4) and gap.max() == pytest.approx(0.092, abs=1e-3)


def test_read_quest_poses():
    poses = sh.read_tracking(need(QUEST), format="openxr")
    assert len(poses) == 3 and all(p.side == "left" and p.valid for p in poses)
    assert np.linalg.norm(poses[0].fingertips[0] - poses[0].fingertips[1]) == pytest.approx(0.0021, abs=1e-4)
    assert poses[0].radii is not None
    with pytest.raises(ValueError, match="side"):
        sh.read_tracking(QUEST, format="openxr", side="right")


def test_read_npy_and_json_layouts(tmp_path, positions26):
    frames = np.stack([positions26, np.full((26, 3), np.nan), positions26 + 0.01])
    np.save(tmp_path / "xr.npy", frames)
    got = sh.read_tracking(tmp_path / "xr.npy", format="openxr", side="left")
    assert [f.valid for f in got] == [True, False, True] and got[0].side == "left"
    landmarks = sh.TrackedHand.from_openxr(positions26).joints
    np.save(tmp_path / "mp.npy", np.stack([landmarks, landmarks]))
    assert len(sh.read_tracking(tmp_path / "mp.npy", format="mediapipe")) == 2
    (tmp_path / "mp.json").write_text(json.dumps({"hand": "left", "frames": [landmarks.tolist(), None]}))
    mp = sh.read_tracking(tmp_path / "mp.json", format="mediapipe")
    assert [f.valid for f in mp] == [True, False] and mp[0].side == "left"
    (tmp_path / "xr.json").write_text(json.dumps({"frames": [{"positions": positions26.tolist(), "valid": False}]}))
    assert not sh.read_tracking(tmp_path / "xr.json", format="openxr")[0].valid


def test_read_tracking_bad_input(tmp_path):
    with pytest.raises(FileNotFoundError, match="path"):
        sh.read_tracking(tmp_path / "none.json", format="leap")
    (tmp_path / "a.txt").write_text("{}")
    with pytest.raises(ValueError, match="format"):
        sh.read_tracking(tmp_path / "a.txt", format="vicon")
    with pytest.raises(ValueError, match="path"):
        sh.read_tracking(tmp_path / "a.txt", format="leap")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="path"):
        sh.read_tracking(tmp_path / "bad.json", format="leap")
    np.save(tmp_path / "bad.npy", np.zeros((4, 20, 3)))
    with pytest.raises(ValueError, match="path"):
        sh.read_tracking(tmp_path / "bad.npy", format="mediapipe")
    with pytest.raises(ValueError, match="path"):
        sh.read_tracking(tmp_path / "bad.npy", format="openxr")
    with pytest.raises(ValueError, match="path"):
        sh.read_tracking(None, format="leap")
    # Another format's file, or entries of the wrong kind: a ValueError naming the path, not a TypeError.
    (tmp_path / "leapish.json").write_text('{"frames": [{"hands": [{"type": "right"}], "pointables": [{}]}]}')
    (tmp_path / "poses_list.json").write_text('{"hand": "left", "poses": [[0, 0, 0]]}')
    (tmp_path / "hands_number.json").write_text('{"frames": [{"hands": 5}]}')
    for name, format in [("leapish.json", "mediapipe"), ("poses_list.json", "openxr"), ("hands_number.json", "leap")]:
        with pytest.raises(ValueError, match="path"):
            sh.read_tracking(tmp_path / name, format=format)
    np.savez(tmp_path / "archive.npz", a=np.zeros(3))
    (tmp_path / "archive.npz").rename(tmp_path / "archive.npy")
    with pytest.raises(ValueError, match="path"):
        sh.read_tracking(tmp_path / "archive.npy", format="openxr")


class _Landmark:
    """Stand-in for MediaPipe's landmark (``.x .y .z``)."""

    def __init__(self, x, y, z):
        self.x, self.y, self.z = x, y, z


class _LandmarkList:
    """Stand-in for the Solutions API's LandmarkList (``.landmark``)."""

    def __init__(self, rows):
        self.landmark = [_Landmark(*r) for r in rows]


class _Classification:
    def __init__(self, label):
        self.label, self.score = label, 0.98


class _ClassificationList:
    """Stand-in for the Solutions API's handedness (``.classification[0].label``)."""

    def __init__(self, label):
        self.classification = [_Classification(label)]


class _Category:
    """Stand-in for the Tasks API's handedness entry (``.category_name``)."""

    def __init__(self, name):
        self.category_name, self.score, self.index = name, 0.98, 0 if name == "Right" else 1


def test_mediapipe_results_as_users_get_them(positions26):
    """``multi_hand_world_landmarks[i]`` / ``hand_world_landmarks[i]`` and the handedness objects."""
    rows = sh.TrackedHand.from_openxr(positions26).joints * np.array([1.0, -1.0, -1.0])
    want = sh.TrackedHand.from_mediapipe(rows, side="left")
    for landmarks in (_LandmarkList(rows), [_Landmark(*r) for r in rows]):
        for side in ("left", "Left", _ClassificationList("Left"), [_Category("Left")], _Category("Left")):
            got = sh.TrackedHand.from_mediapipe(landmarks, side=side, timestamp=0.5)
            np.testing.assert_allclose(got.joints, want.joints)
            assert got.side == "left" and got.valid and got.timestamp == 0.5
    assert sh.TrackedHand.from_mediapipe(_LandmarkList(rows), [_Category("Right")]).side == "right"
    with pytest.raises(ValueError, match="side"):
        sh.TrackedHand.from_mediapipe(rows, side=_ClassificationList("Up"))
    with pytest.raises(ValueError, match="landmarks"):
        sh.TrackedHand.from_mediapipe(_LandmarkList(rows[:20]))


def test_implausible_hands_are_tracking_loss(positions26):
    joints = sh.TrackedHand.from_openxr(positions26).joints
    assert sh.TrackedHand(joints).valid
    for bad in (joints * 1e30, joints + [2e3, 0.0, 0.0], joints * 3.0, joints * 0.3):
        assert not sh.TrackedHand(bad).valid
    with pytest.raises(ValueError, match="joints"):
        sh.TrackedHand(np.ones((21, 3), dtype=bool))
    with pytest.raises(ValueError, match="joints"):
        sh.TrackedHand(joints.astype(complex))


def test_timestamps_from_recordings(tmp_path, positions26):
    leap = sh.read_tracking(need(LEAP_OLD), format="leap")
    times = np.array([f.timestamp for f in leap])
    assert times[-1] - times[0] == pytest.approx(2.688371, abs=1e-6)  # microseconds in the file
    assert 1.0 / np.median(np.diff(times)) == pytest.approx(114, abs=2)
    np.save(tmp_path / "xr.npy", np.stack([positions26] * 3))
    assert [f.timestamp for f in sh.read_tracking(tmp_path / "xr.npy", format="openxr")] == [None] * 3
    assert [f.timestamp for f in sh.read_tracking(tmp_path / "xr.npy", format="openxr", fps=50)] == [0.0, 0.02, 0.04]
    rows = sh.TrackedHand.from_openxr(positions26).joints.tolist()
    (tmp_path / "mp.json").write_text(json.dumps({"fps": 30, "frames": [rows, None, rows]}))
    got = sh.read_tracking(tmp_path / "mp.json", format="mediapipe", fps=60)  # the file's rate wins
    assert [f.timestamp for f in got] == pytest.approx([0.0, 1 / 30, 2 / 30])
    (tmp_path / "xr.json").write_text(json.dumps({"frames": [{"positions": positions26.tolist(), "timestamp": t}
                                                             for t in (1.0, 0.5)]}))  # fmt: skip
    with pytest.raises(ValueError, match="backwards"):
        sh.read_tracking(tmp_path / "xr.json", format="openxr")
    with pytest.raises(ValueError, match="fps"):
        sh.read_tracking(tmp_path / "xr.npy", format="openxr", fps=-1)


def test_resampling_a_114_hz_recording_keeps_its_duration():
    leap = sh.read_tracking(need(LEAP_OLD), format="leap")
    dt = 1.0 / 90.0
    out = sh.resample(leap, dt)
    span = leap[-1].timestamp - leap[0].timestamp
    assert abs((len(out) - 1) * dt - span) < dt
    assert np.allclose(np.diff([f.timestamp for f in out]), dt)
    # Joints are interpolated between the recorded frames around each time.
    k = 37
    t = out[k].timestamp
    i = np.searchsorted([f.timestamp for f in leap], t) - 1
    a = (t - leap[i].timestamp) / (leap[i + 1].timestamp - leap[i].timestamp)
    np.testing.assert_allclose(out[k].joints, (1 - a) * leap[i].joints + a * leap[i + 1].joints, atol=1e-12)


def test_resampling_keeps_tracking_loss_and_needs_timestamps(positions26):
    h = sh.TrackedHand.from_openxr(positions26)
    frames = [h.at(0.0), sh.TrackedHand.invalid("right", 0.1), h.at(0.2), h.at(0.3)]
    out = sh.resample(frames, 0.05)
    assert len(out) == 7
    assert [f.valid for f in out] == [True, False, False, False, True, True, True]
    with pytest.raises(ValueError, match="timestamps"):
        sh.resample([h, h], 0.01)
    with pytest.raises(ValueError, match="dt"):
        sh.resample(frames, 0.0)
    with pytest.raises(ValueError, match="frames"):
        sh.resample([], 0.01)

"""Tracked hands from real trackers (OpenXR / WebXR, Leap Motion, MediaPipe) in one common joint set.

Every tracker is reduced to the 21 joints MediaPipe also uses, in metres in the tracker's world frame:
wrist, then per digit (thumb, index, middle, ring, pinky) four joints from the palm to the tip. For the
thumb they are CMC, MCP, IP, tip; for the long fingers MCP, PIP, DIP, tip. The fingertips are skin tips,
like OpenXR's ``*_TIP`` joints. Retargeting needs only these positions, so every format is treated
alike (joint orientations, where a tracker gives them, are checked but not used).

Each tracker's conversion to these joints lives in its own module (:mod:`~softhand.tracking.leap`,
:mod:`~softhand.tracking.openxr`, :mod:`~softhand.tracking.mediapipe`); the ``from_*`` constructors
here call them, and :mod:`~softhand.tracking.recordings` reads whole recordings.

A tracked hand with NaN joints, joints flagged untracked, or a frame without a hand is *invalid*
(tracking loss): ``TrackedHand.valid`` is False and the retargeter holds its last good pose.

Left and right: each TrackedHand keeps the side the tracker reported and its coordinates as measured.
A left tracked hand driving a right simulated hand (or vice versa) is mirrored x -> -x first
(:meth:`TrackedHand.mirrored`); see :class:`softhand.retarget.retargeter.Retargeter`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from softhand.checks import float_array, number
from softhand.hand.anthropometry import FINGER_BONE_START, TIP_ORDER

if TYPE_CHECKING:
    from softhand.hand.model import Hand

N_JOINTS = 21
DIGIT_JOINTS = {name: np.arange(1 + 4 * k, 5 + 4 * k) for k, name in enumerate(TIP_ORDER)}
"""Rows of each digit's chain (palm to tip) in the 21-joint layout."""
TIP_ROWS = np.array([4, 8, 12, 16, 20])
BASE_ROWS = np.array([5, 9, 13, 17])  # index, middle, ring, pinky MCP
SIDES = ("right", "left")

MAX_COORDINATE = 1e3
"""m: a tracked joint farther than this from the tracker's origin is a glitch (the hand is invalid)."""
HAND_LENGTH_RANGE = (0.08, 0.35)
"""m: the lengths (wrist to middle fingertip along the bones) a tracked hand may have; a frame
outside them is a glitch (the hand is invalid)."""


def check_side(side: str, name: str = "side") -> str:
    """``side`` if it is ``"right"`` or ``"left"``; the error names ``name``."""
    if side not in SIDES:
        raise ValueError(f"{name} must be 'right' or 'left', got {side!r}")
    return side


class TrackedHand:
    """One tracked hand in one frame: 21 joints (metres, tracker world frame), its side, validity.

    Build one with :meth:`from_openxr`, :meth:`from_leap`, :meth:`from_mediapipe` or
    :meth:`from_pose`; the constructor takes the common layout directly.

    Args:
        joints: (21, 3) wrist then thumb CMC, MCP, IP, tip, then MCP, PIP, DIP, tip of index, middle,
            ring and pinky, metres. NaN anywhere makes the hand invalid.
        side: ``"right"`` or ``"left"``.
        valid: False for tracking loss (also forced False by non-finite joints, and by joints that span
            no palm: wrist on the knuckles, or the knuckles in one point, as runtimes report unlocated
            joints at zero).
        radii: optional (21,) joint radii, metres.
        timestamp: optional time of the frame, seconds (any origin; recordings keep theirs).

    A hand is also invalid where it cannot be a hand: joints farther than :data:`MAX_COORDINATE`
    from the origin, or a length (:attr:`length`) outside :data:`HAND_LENGTH_RANGE` (tracker
    glitches report such frames as tracked).
    """

    def __init__(
        self,
        joints: np.ndarray,
        side: str = "right",
        valid: bool = True,
        radii: np.ndarray | None = None,
        timestamp: float | None = None,
    ):
        arr = float_array("joints", joints, (N_JOINTS, 3), finite=False)
        self.side = check_side(side)
        arr.setflags(write=False)
        self.joints = arr
        plausible = bool(np.all(np.isfinite(arr))) and bool(np.all(np.abs(arr) <= MAX_COORDINATE))
        plausible = plausible and HAND_LENGTH_RANGE[0] <= self.length <= HAND_LENGTH_RANGE[1]
        self.valid = bool(bool_flags("valid", valid).all()) and plausible and _spans_a_palm(arr)
        if radii is not None:
            radii = float_array("radii", radii, (N_JOINTS,), finite=False)
            radii.setflags(write=False)
        self.radii = radii
        self.timestamp = None if timestamp is None else number("timestamp", timestamp)

    # --- the joint set ------------------------------------------------------------------------
    @property
    def wrist(self) -> np.ndarray:
        """(3,) wrist centre, metres."""
        return self.joints[0].copy()

    @property
    def fingertips(self) -> np.ndarray:
        """(5, 3) skin fingertips, thumb, index, middle, ring, pinky, metres."""
        return self.joints[TIP_ROWS].copy()

    @property
    def finger_bases(self) -> np.ndarray:
        """(4, 3) MCP joints of index, middle, ring and pinky, metres."""
        return self.joints[BASE_ROWS].copy()

    @property
    def thumb_base(self) -> np.ndarray:
        """(3,) thumb CMC joint, metres."""
        return self.joints[1].copy()

    def chain(self, digit: str) -> np.ndarray:
        """(4, 3) joints of ``digit`` (a name of ``TIP_ORDER``) from the palm to the tip, metres."""
        if digit not in DIGIT_JOINTS:
            raise ValueError(f"digit must be one of {', '.join(TIP_ORDER)}, got {digit!r}")
        return self.joints[DIGIT_JOINTS[digit]].copy()

    @property
    def length(self) -> float:
        """Hand length (wrist to middle MCP plus the middle finger's bones), metres; pose-invariant."""
        c = self.joints[[0, *DIGIT_JOINTS["middle"]]]
        return float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum())

    def mirrored(self) -> "TrackedHand":
        """The mirror image x -> -x, with the other side's label."""
        other = "left" if self.side == "right" else "right"
        return TrackedHand(self.joints * np.array([-1.0, 1.0, 1.0]), other, self.valid, self.radii, self.timestamp)

    def palm_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (3, 3) and origin (3,) of the palm frame, see :func:`palm_frame`."""
        return palm_frame(self.joints[0], self.joints[BASE_ROWS], self.side)

    def __repr__(self) -> str:
        state = f"length={self.length:.3f} m" if self.valid else "invalid"
        return f"TrackedHand(side={self.side!r}, {state})"

    # --- constructors -------------------------------------------------------------------------
    @classmethod
    def invalid(cls, side: str = "right", timestamp: float | None = None) -> "TrackedHand":
        """A frame with no usable hand (tracking loss)."""
        return cls(np.full((N_JOINTS, 3), np.nan), side, valid=False, timestamp=timestamp)

    def scaled(self, scale: float) -> "TrackedHand":
        """The hand scaled by ``scale`` about its wrist (what the retargeter fits to)."""
        w = self.joints[0]
        return TrackedHand(w + scale * (self.joints - w), self.side, self.valid, self.radii, self.timestamp)

    def at(self, timestamp: float | None) -> "TrackedHand":
        """The same hand with another ``timestamp`` (seconds)."""
        return TrackedHand(self.joints, self.side, self.valid, self.radii, timestamp)

    @classmethod
    def from_openxr(
        cls,
        transforms_or_positions: Any,
        radius: Any = None,
        side: str = "right",
        valid: Any = True,
        timestamp: float | None = None,
    ) -> "TrackedHand":
        """An OpenXR ``XR_EXT_hand_tracking`` hand (26 joints, PALM first) or a WebXR one (25, no PALM).

        Args:
            transforms_or_positions: per joint, in the runtime's order, either (J, 4, 4) row-major
                joint-to-world matrices (translation in the last column), (J, 7) poses
                ``(x, y, z, qx, qy, qz, qw)`` (metres, unit quaternion, scalar last as in ``XrPosef``),
                or (J, 3) positions; J = 26 or 25. Metres, world (reference space) frame.
            radius: None, or (J,) joint radii in metres (``XrHandJointLocationEXT::radius``).
            side: ``"right"`` or ``"left"``.
            valid: False, or a (J,) bool array of per-joint position-valid flags; any False joint
                makes the hand invalid.
            timestamp: optional time of the frame, seconds (``XrHandJointsLocateInfoEXT::time``).
        """
        from softhand.tracking import openxr

        return openxr.tracked_hand(transforms_or_positions, radius, side, valid, timestamp)

    @classmethod
    def from_leap(cls, frame: dict, side: str | None = None) -> "TrackedHand":
        """One LeapJS / Leap WebSocket frame (protocol 6): millimetres in the device frame -> metres.

        The device frame is kept as the world frame (right-handed, +Y up from the device, +Z toward
        the user). The frame's ``timestamp`` (microseconds) becomes the hand's, in seconds. Leap
        reports true left and right hands (``hands[i].type``); the result carries that side. With
        ``side`` None the first hand of the frame is taken, otherwise the first of that side; a frame
        without one is tracking loss.

        Leap's thumb metacarpal has zero length (``carpPosition == mcpPosition``): its thumb "MCP",
        "PIP" and "DIP" are the anatomical CMC, MCP and IP. Tips are ``btipPosition`` (the end of the
        distal bone) where present, else ``tipPosition`` (older frames; about 5 mm shorter). The wrist
        is the mean of the long fingers' ``carpPosition`` (metacarpal bases); older frames without it
        get the wrist from the hand's ``direction``, behind the middle MCP at the default proportions.
        """
        from softhand.tracking import leap

        return leap.tracked_hand(frame, side)

    @classmethod
    def from_mediapipe(cls, landmarks: Any, side: Any = "right", timestamp: float | None = None) -> "TrackedHand":
        """MediaPipe Hands' 21 world landmarks of one hand (metres, origin near the hand's centre).

        Args:
            landmarks: a (21, 3) array, or MediaPipe's own result for one hand: a landmark list with
                ``.landmark`` (Solutions API, ``results.multi_hand_world_landmarks[i]``) or a sequence
                of 21 landmarks with ``.x .y .z`` (Tasks API, ``result.hand_world_landmarks[i]``).
            side: ``"right"`` or ``"left"``, or MediaPipe's handedness of that hand: its label
                (``"Right"``/``"Left"``), a classification list (``results.multi_handedness[i]``) or a
                category list (``result.handedness[i]``); the top entry's label is taken as is.
            timestamp: optional time of the frame, seconds.

        MediaPipe's world frame follows the image (+X right, +Y down, +Z away from the camera); it is
        turned half a turn about X (y -> -y, z -> -z, a rotation, so a left hand stays a left hand) to
        give +Y up. The label must name the hand as its landmarks show it: the Tasks API labels the
        subject's hand in an unmirrored image (a mirrored image inverts both); the older Solutions
        API assumes a mirrored selfie image, so swap its label for an unmirrored camera.
        """
        from softhand.tracking import mediapipe

        return mediapipe.tracked_hand(landmarks, side, timestamp)

    @classmethod
    def from_pose(cls, hand: "Hand", q: np.ndarray) -> "TrackedHand":
        """The joints of the simulated ``hand`` at pose ``q``, as a tracked hand of its side."""
        origins = hand.bone_transforms(q)[:, :3, 3]
        tips = hand.fingertips(q)
        joints = [origins[0]]
        for k, digit in enumerate(TIP_ORDER):
            b = FINGER_BONE_START[digit]
            joints += [origins[b], origins[b + 1], origins[b + 2], tips[k]]
        return cls(np.array(joints), hand.side)


def bool_flags(name: str, value) -> np.ndarray:
    """``value`` as a bool array: True / False or an array of them (numpy bools too), nothing else
    (the string ``"False"`` would otherwise be true)."""
    flags = np.asarray(value)
    if flags.dtype != np.bool_:
        raise ValueError(f"{name} must be True, False or an array of bools, got {value!r}")
    return flags


PALM_SPAN = 1e-4
"""m: the least distance from the wrist to the knuckles' centre, and across the knuckles, of a
tracked hand that counts as valid (the palm frame is undefined below it)."""


def _spans_a_palm(joints: np.ndarray) -> bool:
    bases = joints[BASE_ROWS]
    depth = joints[0] - bases.mean(axis=0)
    across = bases[3] - bases[0]
    depth_length = float(np.linalg.norm(depth))
    if not depth_length > PALM_SPAN:
        return False
    return bool(np.linalg.norm(across - (across @ depth) / depth_length**2 * depth) > PALM_SPAN)


def palm_frame(wrist: np.ndarray, finger_bases: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
    """The palm frame of a hand: rotation (3, 3) with the axes as columns, and origin (the wrist).

    +Z points from the four finger MCPs back to the wrist, +X across the knuckles (index to pinky for
    a right hand, pinky to index for a left one), +Y = Z x X out of the back of the hand; for a rest
    hand of softhand (fingers along -Z, back up) it is close to the identity. Batched: ``wrist``
    (..., 3) and ``finger_bases`` (..., 4, 3) give rotations (..., 3, 3).
    """
    z = wrist - finger_bases.mean(axis=-2)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    across = finger_bases[..., 3, :] - finger_bases[..., 0, :]
    x = across if side == "right" else -across
    x = x - np.sum(x * z, axis=-1, keepdims=True) * z
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    # Z x X written out: np.cross costs more than the rest of the frame for one hand.
    y = np.stack([z[..., 1] * x[..., 2] - z[..., 2] * x[..., 1], z[..., 2] * x[..., 0] - z[..., 0] * x[..., 2],
                  z[..., 0] * x[..., 1] - z[..., 1] * x[..., 0]], axis=-1)  # fmt: skip
    return np.stack([x, y, z], axis=-1), np.array(wrist, dtype=np.float64)

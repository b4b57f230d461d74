"""Tracked hands from real trackers (OpenXR / WebXR, Leap Motion, MediaPipe) in one common joint set.

Every tracker is reduced to the 21 joints MediaPipe also uses, in metres in the tracker's world frame:
wrist, then per digit (thumb, index, middle, ring, pinky) four joints from the palm to the tip. For the
thumb they are CMC, MCP, IP, tip; for the long fingers MCP, PIP, DIP, tip. The fingertips are skin tips,
like OpenXR's ``*_TIP`` joints. Retargeting needs only these positions, so every format is treated
alike (joint orientations, where a tracker gives them, are checked but not used).

A tracked hand with NaN joints, joints flagged untracked, or a frame without a hand is *invalid*
(tracking loss): ``TrackedHand.valid`` is False and the retargeter holds its last good pose.

Left and right: each TrackedHand keeps the side the tracker reported and its coordinates as measured.
A left tracked hand driving a right simulated hand (or vice versa) is mirrored x -> -x first
(:meth:`TrackedHand.mirrored`); see :class:`softhand.retarget.retargeter.Retargeter`.
"""

from __future__ import annotations

import json
import os
import textwrap
import tokenize
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from softhand.checks import file_path, float_array, number
from softhand.hand.anthropometry import DEFAULT_PROPORTIONS, FINGER_BONE_START, TIP_ORDER

if TYPE_CHECKING:
    from softhand.hand.model import Hand

N_JOINTS = 21
DIGIT_JOINTS = {name: np.arange(1 + 4 * k, 5 + 4 * k) for k, name in enumerate(TIP_ORDER)}
"""Rows of each digit's chain (palm to tip) in the 21-joint layout."""
TIP_ROWS = np.array([4, 8, 12, 16, 20])
BASE_ROWS = np.array([5, 9, 13, 17])  # index, middle, ring, pinky MCP
SIDES = ("right", "left")
FORMATS = ("leap", "openxr", "mediapipe")

# OpenXR XR_EXT_hand_tracking (26 joints: PALM, WRIST, thumb x4, then 5 per finger from the metacarpal
# base). The long fingers' metacarpal-base joints are not used: the simulated palm is one rigid bone.
_OPENXR26_ROWS = np.array([1, 2, 3, 4, 5, 7, 8, 9, 10, 12, 13, 14, 15, 17, 18, 19, 20, 22, 23, 24, 25])
_MM = 1e-3
MAX_COORDINATE = 1e3
"""m: a tracked joint farther than this from the tracker's origin is a glitch (the hand is invalid)."""
HAND_LENGTH_RANGE = (0.08, 0.35)
"""m: the lengths (wrist to middle fingertip along the bones) a tracked hand may have; a frame
outside them is a glitch (the hand is invalid)."""


def _check_side(side: str, name: str = "side") -> str:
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
        self.side = _check_side(side)
        arr.setflags(write=False)
        self.joints = arr
        plausible = bool(np.all(np.isfinite(arr))) and bool(np.all(np.abs(arr) <= MAX_COORDINATE))
        plausible = plausible and HAND_LENGTH_RANGE[0] <= self.length <= HAND_LENGTH_RANGE[1]
        self.valid = bool(_flags("valid", valid).all()) and plausible and _spans_a_palm(arr)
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
        _check_side(side)
        name = "transforms_or_positions"
        arr = float_array(name, transforms_or_positions, finite=False)
        if arr.ndim < 2 or arr.shape[0] not in (25, 26) or arr.shape[1:] not in ((4, 4), (7,), (3,)):
            raise ValueError(f"{name} must have shape (26|25, 4, 4), (26|25, 7) or (26|25, 3), got {arr.shape}")
        n = arr.shape[0]
        if arr.shape[1:] == (4, 4):
            bottom = arr[:, 3, :]
            ok = np.all(np.isfinite(bottom), axis=1)
            if not np.allclose(bottom[ok], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
                raise ValueError(f"{name}: 4x4 transforms must be row-major with bottom row (0, 0, 0, 1)")
            positions = arr[:, :3, 3]
        elif arr.shape[1:] == (7,):
            qn = np.linalg.norm(arr[:, 3:], axis=1)
            ok = np.isfinite(qn)
            if np.any(np.abs(qn[ok] - 1.0) > 1e-3):
                raise ValueError(f"{name}: the quaternions (qx, qy, qz, qw) of (J, 7) poses must be unit length")
            positions = arr[:, :3]
        else:
            positions = arr
        rows = _OPENXR26_ROWS if n == 26 else _OPENXR26_ROWS - 1
        flags = _flags("valid", valid)
        if flags.shape not in ((), (n,)):
            raise ValueError(f"valid must be a bool or have shape ({n},), got {flags.shape}")
        flags = np.broadcast_to(flags, (n,))
        radii = None
        if radius is not None:
            r = float_array("radius", radius, (n,), finite=False)
            radii = r[rows]
        return cls(positions[rows], side, bool(np.all(flags[rows])), radii, timestamp)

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
        if not isinstance(frame, dict):
            raise ValueError(f"frame must be a dict (one LeapJS frame), got {type(frame).__name__}")
        if side is not None:
            _check_side(side)
        stamp = frame.get("timestamp")
        stamp = None if stamp is None else number("frame's timestamp", stamp) * 1e-6
        hands = frame.get("hands") or []
        hands = [h for h in hands if side is None or h.get("type") == side]
        if not hands:
            return cls.invalid(side or "right", stamp)
        h = hands[0]
        hand_side = h.get("type", side or "right")
        _check_side(hand_side, "frame's hands[].type")
        digits: dict[int, dict] = {}
        for p in frame.get("pointables") or []:
            if p.get("handId") == h.get("id") and not p.get("tool", False):
                # Frames without "type": Leap finger ids are hand id * 10 + type.
                digits[int(p.get("type", int(p.get("id", -1)) % 10))] = p
        try:
            chains = [
                [d["mcpPosition"], d["pipPosition"], d["dipPosition"], d.get("btipPosition", d["tipPosition"])]
                for d in (digits[k] for k in range(5))
            ]
            joints = np.array(chains, dtype=np.float64).reshape(20, 3) * _MM
            if all("carpPosition" in digits[k] for k in range(1, 5)):
                wrist = np.mean([digits[k]["carpPosition"] for k in range(1, 5)], axis=0) * _MM
            else:
                wrist = _wrist_from_direction(joints, np.asarray(h["direction"], dtype=np.float64))
        except (KeyError, ValueError, TypeError):
            return cls.invalid(hand_side, stamp)
        confident = float(h.get("confidence", 1.0)) > 0.0
        return cls(np.vstack([wrist, joints]), hand_side, valid=confident, timestamp=stamp)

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
        arr = float_array("landmarks", _landmark_rows(landmarks), (N_JOINTS, 3), finite=False)
        return cls(arr * np.array([1.0, -1.0, -1.0]), _mediapipe_side(side), timestamp=timestamp)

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


def _landmark_rows(landmarks: Any) -> Any:
    """MediaPipe landmark objects (``.landmark`` lists or sequences of ``.x .y .z``) as rows; anything
    else unchanged (an array)."""
    points = getattr(landmarks, "landmark", landmarks)
    if isinstance(points, (str, bytes, dict, np.ndarray)) or not hasattr(points, "__len__"):
        return landmarks
    if len(points) and all(hasattr(p, "x") and hasattr(p, "y") and hasattr(p, "z") for p in points):
        return [[p.x, p.y, p.z] for p in points]
    return landmarks


def _mediapipe_side(side: Any) -> str:
    """``side`` ("right"/"left", or a MediaPipe handedness label, classification or category list)."""
    label = side
    if hasattr(label, "classification"):  # Solutions API ClassificationList
        label = label.classification[0] if len(label.classification) else None
    elif isinstance(label, (list, tuple)) and label:  # Tasks API list of Category
        label = label[0]
    label = getattr(label, "category_name", getattr(label, "label", label))
    if isinstance(label, str) and label.lower() in SIDES:
        return label.lower()
    raise ValueError(f"side must be 'right', 'left' or a MediaPipe handedness ('Right'/'Left'), got {side!r}")


def _flags(name: str, value) -> np.ndarray:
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


def _wrist_from_direction(joints20: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Wrist behind the middle MCP along the hand direction, at the default palm-to-finger ratio."""
    middle = joints20[8:12]  # middle MCP..tip in the 20 digit joints
    finger = np.linalg.norm(np.diff(middle, axis=0), axis=1).sum()
    f = DEFAULT_PROPORTIONS.fingers["middle"]
    palm = finger * f.mcp[2] / sum(f.phalanges)
    return middle[0] - palm * direction / np.linalg.norm(direction)


# --- recordings ----------------------------------------------------------------------------------
TRACKING_FORMATS = (*FORMATS, "auto")
"""The ``format`` values of :func:`read_tracking`: a tracker's, or ``"auto"`` to tell it from the content."""
_FORMAT_NAMES = {"leap": "a Leap", "openxr": "an OpenXR", "mediapipe": "a MediaPipe"}
_OPENXR_FRAME_KEYS = ("transforms", "poses", "positions")
_PROBLEM_WIDTH = 120
"""characters: the most of a problem that an error of :func:`read_tracking` quotes (an entry's repr
can be a whole array)."""
_UNREADABLE = (OSError, ValueError, TypeError, RecursionError, tokenize.TokenError)
"""What reading a damaged file raises: numpy's ``.npy`` header parser lets ``ast``'s and
``tokenize``'s errors through, and mapping a truncated file is a ValueError."""
_MALFORMED = (ValueError, TypeError, AttributeError, KeyError, IndexError, OverflowError, RecursionError)
"""What reading a recording's entries raises where they are of the wrong kind: another format's, a
null, text for numbers, a number too large for an id, nesting too deep for a repr."""


def read_tracking(
    path: str | os.PathLike, format: str, side: str | None = None, fps: float | None = None
) -> list[TrackedHand]:
    """Read a whole recording as one :class:`TrackedHand` per frame (invalid ones for tracking loss).

    Layouts (``format``):
        ``"leap"``: JSON ``{"frames": [frame, ...]}`` (LeapJS playback recordings, decoded) or a bare
        list of frames; each frame as :meth:`TrackedHand.from_leap`. ``side`` picks the hand
        (None: the first hand of each frame).

        ``"openxr"``: ``.npy`` of shape (F, 26|25, 4, 4), (F, 26|25, 7) or (F, 26|25, 3) (NaN frames are
        tracking loss); or ``.json`` ``{"hand": "left"|"right", "frames": [frame, ...]}`` or
        ``{"hand": ..., "poses": {name: frame, ...}}`` (Meta's IWER hand-pose files), where a frame is a
        list of joints, null (no hand), or ``{"transforms"|"poses"|"positions": joints,
        "radius"|"radii": (J,), "valid": bool}``. Joints as :meth:`TrackedHand.from_openxr`.

        ``"mediapipe"``: ``.npy`` of shape (F, 21, 3) world landmarks, or ``.json``
        ``{"hand": ..., "frames": [(21, 3) list or null, ...]}``; as :meth:`TrackedHand.from_mediapipe`.

        ``"auto"``: the format the content shows. A ``.npy`` of (F, 26|25, ...) joints as above is
        OpenXR, one of (F, 21, 3) MediaPipe. In JSON the first frame that is not null decides: an
        object with ``"hands"`` or ``"pointables"`` is a Leap frame; in a ``"frames"``/``"poses"``
        object, an object with ``"transforms"``, ``"poses"`` or ``"positions"`` or a list of 25 or 26
        joints is an OpenXR frame, a list of 21 a MediaPipe one.

    For ``.npy`` files, which carry no side, ``side`` gives it (default ``"right"``); for JSON files
    with a ``"hand"`` entry, ``side`` (if given) must agree with it.

    Timestamps (seconds, :attr:`TrackedHand.timestamp`): Leap frames' ``timestamp`` (microseconds);
    for OpenXR and MediaPipe JSON, a frame object's ``"timestamp"`` or the file's ``"timestamps"``
    list (seconds) or ``"fps"``. A recording without them gets frame k at k / ``fps`` (Hz) if
    ``fps`` is given, else none. ``fps`` does not override timestamps a file has.

    Errors: a missing file is a ``FileNotFoundError`` and one that may not be read a
    ``PermissionError``, both naming the path. A file that holds no recording of ``format`` (empty,
    truncated, not UTF-8, JSON nested too deeply, an array of text or of another shape, no frames,
    another tracker's entries) is a one-line ``ValueError`` ``path: '<path>': <problem>`` that never
    quotes more than a line of the content. A file whose content looks like another format's (by
    the rules of ``"auto"``) is refused with ``path: '<path>': not an OpenXR recording; this looks
    like a Leap recording; use format 'leap' (or 'auto')``.
    """
    if format not in TRACKING_FORMATS:
        raise ValueError(f"format must be one of {', '.join(map(repr, TRACKING_FORMATS))}, got {format!r}")
    if side is not None:
        _check_side(side)
    if fps is not None:
        fps = number("fps", fps, positive=True)
    p = file_path("path", path)
    if not p.is_file():
        raise FileNotFoundError(f"path: no tracking file at {str(p)!r}")
    data = _load_recording(p)
    detected = _detect_format(data)
    if format == "auto" and detected is None:
        raise _file_error(p, "no Leap, OpenXR or MediaPipe frames found; "
                             "name the format ('leap', 'openxr', 'mediapipe') to see why")  # fmt: skip
    if detected is not None and format not in ("auto", detected):
        hint = f"; this looks like {_FORMAT_NAMES[detected]} recording; use format {detected!r} (or 'auto')"
        raise _file_error(p, f"not {_FORMAT_NAMES[format]} recording", hint)
    try:
        return _frames_of(data, detected or format, side, fps)
    except _MALFORMED as e:
        name = _FORMAT_NAMES[detected or format]
        problem = e if isinstance(e, ValueError) else f"not {name} recording ({type(e).__name__}: {e})"
        note = f" (format 'auto' took it for {name} recording)" if format == "auto" else ""
        raise _file_error(p, problem, note) from None


def _file_error(p: Path, problem: object, note: str = "") -> ValueError:
    """The one-line ``ValueError`` ``path: '<p>': <problem><note>``, the problem with its whitespace
    collapsed and shortened to :data:`_PROBLEM_WIDTH` characters."""
    return ValueError(f"path: {str(p)!r}: {textwrap.shorten(str(problem), _PROBLEM_WIDTH, placeholder=' ...')}{note}")


def _load_recording(p: Path) -> Any:
    """The array of the ``.npy`` file ``p`` or the value of the JSON one; a file that cannot be read
    or parsed is a ``ValueError`` naming it (a ``PermissionError`` where it may not be read). The
    ``.npy`` is memory-mapped first, so a header that promises more data than the file holds is
    refused before anything is allocated, and object arrays (pickles) are refused."""
    suffix = p.suffix.lower()
    if suffix not in (".json", ".npy"):
        raise _file_error(p, "a recording must be a .json or .npy file")
    if p.stat().st_size == 0:
        raise _file_error(p, "the file is empty")
    try:
        if suffix == ".npy":
            return np.array(np.lib.format.open_memmap(p, mode="r"))
        with open(p, "rb") as f:
            raw = f.read()
    except PermissionError:
        raise PermissionError(f"path: {str(p)!r}: not readable (permission denied)") from None
    except _UNREADABLE as e:
        raise _file_error(p, f"not a readable {suffix} file, damaged or truncated ({e})") from None
    try:
        return json.loads(raw.decode("utf-8-sig"))
    except UnicodeDecodeError as e:
        raise _file_error(p, f"not UTF-8 text, so not JSON ({e})") from None
    except RecursionError:
        raise _file_error(p, "JSON nested too deeply to be a recording") from None
    except ValueError as e:  # json.JSONDecodeError, or an integer of over 4300 digits
        raise _file_error(p, f"not valid JSON, damaged or truncated ({e})") from None


def _detect_format(data: Any) -> str | None:
    """The format whose recording ``data`` (a ``.npy`` array or a JSON value) looks like, or None;
    the rules are ``"auto"``'s in :func:`read_tracking`."""
    if isinstance(data, np.ndarray):
        return _array_format(data.shape)
    leap = _first_frame(_leap_frames(data))
    if isinstance(leap, dict) and ("hands" in leap or "pointables" in leap):
        return "leap"
    first = _first_frame(_json_frames(data))
    if isinstance(first, dict) and any(k in first for k in _OPENXR_FRAME_KEYS):
        return "openxr"
    return {N_JOINTS: "mediapipe", 25: "openxr", 26: "openxr"}.get(len(first)) if isinstance(first, list) else None


def _array_format(shape: tuple[int, ...]) -> str | None:
    """The format whose ``.npy`` layout an array of ``shape`` has (see :func:`read_tracking`), or None."""
    if len(shape) >= 3 and shape[1] in (25, 26) and shape[2:] in ((4, 4), (7,), (3,)):
        return "openxr"
    return "mediapipe" if shape[1:] == (N_JOINTS, 3) else None


def _leap_frames(data: Any) -> list | None:
    """The frames of a Leap JSON recording: the bare list or the object's ``"frames"``; else None."""
    frames = data.get("frames") if isinstance(data, dict) else data
    return frames if isinstance(frames, list) else None


def _json_frames(data: Any) -> list | None:
    """The frames of an OpenXR or MediaPipe JSON recording: the object's ``"frames"`` list or the
    values of its ``"poses"``; else None."""
    frames = data.get("frames", data.get("poses")) if isinstance(data, dict) else None
    frames = list(frames.values()) if isinstance(frames, dict) else frames
    return frames if isinstance(frames, list) else None


def _first_frame(frames: list | None) -> Any:
    """The first frame of ``frames`` that is not null (None if there is none)."""
    return next((f for f in frames or () if f is not None), None)


def _frames_of(data: Any, format: str, side: str | None, fps: float | None) -> list[TrackedHand]:
    """The frames, with their timestamps, of the loaded recording ``data`` read as ``format``."""
    if isinstance(data, np.ndarray):
        if format == "leap":
            raise ValueError("a Leap recording is a .json file, not .npy")
        frames = _timed(_frames_from_array(data, format, side or "right"), None, fps)
    elif format == "leap":
        leap = _leap_frames(data)
        if leap is None:
            raise ValueError("has no list of Leap frames (a bare list or 'frames')")
        frames = _timed([TrackedHand.from_leap(f, side) for f in leap], None, fps)
    else:
        frames = _frames_from_json(data, format, side)
        file_fps, stamps = data.get("fps"), data.get("timestamps")
        if stamps is None and file_fps is not None:
            stamps = np.arange(len(frames)) / number("the file's 'fps'", file_fps, positive=True)
        frames = _timed(frames, stamps, fps)
    if not frames:
        raise ValueError("the recording holds no frames")
    return frames


def _timed(frames: list[TrackedHand], stamps, fps: float | None) -> list[TrackedHand]:
    """``frames`` with the file's ``stamps`` (seconds, one per frame) where they have none, else
    with k / ``fps``; frames that carry their own timestamps keep them. Timestamps must not fall."""
    if stamps is not None:
        stamps = float_array("the file's 'timestamps'", stamps)
        if stamps.shape != (len(frames),):
            raise ValueError(f"the file's 'timestamps' must hold one time per frame ({len(frames)}), got {stamps.shape}")
    elif fps is not None:
        stamps = np.arange(len(frames)) / fps
    if stamps is not None:
        frames = [f if f.timestamp is not None else f.at(float(t)) for f, t in zip(frames, stamps)]
    times = [f.timestamp for f in frames if f.timestamp is not None]
    if np.any(np.diff(times) < 0):
        raise ValueError("the recording's timestamps go backwards")
    return frames


def _frames_from_array(data: np.ndarray, format: str, side: str) -> list[TrackedHand]:
    """The frames of a ``.npy`` recording of ``format`` (``"openxr"`` or ``"mediapipe"``)."""
    if data.dtype.kind not in "fiu":
        raise ValueError(f"holds {data.dtype.name} values, not real numbers")
    if _array_format(data.shape) != format:
        layout = "(F, 26|25, 3|7|4x4) OpenXR joints" if format == "openxr" else "(F, 21, 3) MediaPipe landmarks"
        raise ValueError(f"must hold {layout}, got shape {data.shape}")
    if format == "openxr":
        return [TrackedHand.from_openxr(f, side=side) for f in data]
    return [TrackedHand.from_mediapipe(f, side) for f in data]


def _frames_from_json(data: Any, format: str, side: str | None) -> list[TrackedHand]:
    """The frames of a JSON recording of ``format`` (``"openxr"`` or ``"mediapipe"``), without the
    file's timestamps."""
    frames = _json_frames(data)
    if frames is None:
        raise ValueError("must be a JSON object with a 'frames' list (or 'poses')")
    file_side = data.get("hand", side or "right")
    _check_side(file_side, "the file's 'hand'")
    if side is not None and side != file_side:
        raise ValueError(f"side {side!r} disagrees with the file's 'hand', {file_side!r}")
    out = []
    for f in frames:
        if f is None:
            out.append(TrackedHand.invalid(file_side))
        elif format == "mediapipe":
            out.append(TrackedHand.from_mediapipe(f, file_side))
        elif isinstance(f, dict):
            joints = next((f[k] for k in _OPENXR_FRAME_KEYS if k in f), None)
            if joints is None:
                raise ValueError("has a frame without 'transforms', 'poses' or 'positions'")
            radius = f.get("radius", f.get("radii"))
            out.append(TrackedHand.from_openxr(joints, radius, file_side, f.get("valid", True), f.get("timestamp")))
        else:
            out.append(TrackedHand.from_openxr(f, side=file_side))
    return out

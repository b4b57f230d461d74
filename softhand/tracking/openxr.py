"""OpenXR ``XR_EXT_hand_tracking`` (26 joints, PALM first) and WebXR (25, no PALM) hands and
recordings: ``.npy`` joint arrays and JSON files (Meta's IWER hand-pose files among them)."""

from __future__ import annotations

from typing import Any

import numpy as np

from softhand.checks import float_array
from softhand.tracking.tracked_hand import TrackedHand, bool_flags, check_side
from softhand.tracking.tracker_format import TrackerFormat, first_frame, json_frame_list, json_frames, json_side

ROWS_OF_26 = np.array([1, 2, 3, 4, 5, 7, 8, 9, 10, 12, 13, 14, 15, 17, 18, 19, 20, 22, 23, 24, 25])
"""The 21 common joints among OpenXR's 26 (PALM, WRIST, thumb x4, then 5 per finger from the
metacarpal base): the long fingers' metacarpal bases are not used, the simulated palm is one bone."""
FRAME_KEYS = ("transforms", "poses", "positions")
"""The keys a JSON frame object gives its joints under."""
JOINT_LAYOUTS = ((4, 4), (7,), (3,))


def tracked_hand(transforms_or_positions: Any, radius: Any = None, side: str = "right", valid: Any = True,
                 timestamp: float | None = None) -> TrackedHand:  # fmt: skip
    """:meth:`TrackedHand.from_openxr`."""
    check_side(side)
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
    rows = ROWS_OF_26 if n == 26 else ROWS_OF_26 - 1
    flags = bool_flags("valid", valid)
    if flags.shape not in ((), (n,)):
        raise ValueError(f"valid must be a bool or have shape ({n},), got {flags.shape}")
    flags = np.broadcast_to(flags, (n,))
    radii = None
    if radius is not None:
        r = float_array("radius", radius, (n,), finite=False)
        radii = r[rows]
    return TrackedHand(positions[rows], side, bool(np.all(flags[rows])), radii, timestamp)



def _looks_like(data: Any) -> bool:
    if isinstance(data, np.ndarray):
        return data.ndim >= 3 and data.shape[1] in (25, 26) and data.shape[2:] in JOINT_LAYOUTS
    first = first_frame(json_frames(data))
    if isinstance(first, dict):
        return any(k in first for k in FRAME_KEYS)
    return isinstance(first, list) and len(first) in (25, 26)


def _from_array(data: np.ndarray, side: str) -> list[TrackedHand]:
    return [tracked_hand(f, side=side) for f in data]


def _from_json(data: Any, side: str | None) -> list[TrackedHand]:
    frames, file_side = json_frame_list(data), json_side(data, side)
    out = []
    for f in frames:
        if f is None:
            out.append(TrackedHand.invalid(file_side))
        elif isinstance(f, dict):
            joints = next((f[k] for k in FRAME_KEYS if k in f), None)
            if joints is None:
                raise ValueError("has a frame without 'transforms', 'poses' or 'positions'")
            radius = f.get("radius", f.get("radii"))
            out.append(tracked_hand(joints, radius, file_side, f.get("valid", True), f.get("timestamp")))
        else:
            out.append(tracked_hand(f, side=file_side))
    return out


FORMAT = TrackerFormat("openxr", "an OpenXR", _looks_like, _from_array, "(F, 26|25, 3|7|4x4) OpenXR joints", _from_json, file_times=True)

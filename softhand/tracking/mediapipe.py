"""MediaPipe Hands' 21 world landmarks (Solutions and Tasks APIs) and recordings of them: ``.npy``
arrays and JSON files."""

from __future__ import annotations

from typing import Any

import numpy as np

from softhand.checks import float_array
from softhand.tracking.tracked_hand import N_JOINTS, SIDES, TrackedHand
from softhand.tracking.tracker_format import TrackerFormat, first_frame, json_frame_list, json_frames, json_side


def tracked_hand(landmarks: Any, side: Any = "right", timestamp: float | None = None) -> TrackedHand:
    """:meth:`TrackedHand.from_mediapipe`."""
    arr = float_array("landmarks", _landmark_rows(landmarks), (N_JOINTS, 3), finite=False)
    return TrackedHand(arr * np.array([1.0, -1.0, -1.0]), _mediapipe_side(side), timestamp=timestamp)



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


def _looks_like(data: Any) -> bool:
    if isinstance(data, np.ndarray):
        return data.shape[1:] == (N_JOINTS, 3)
    first = first_frame(json_frames(data))
    return isinstance(first, list) and len(first) == N_JOINTS


def _from_array(data: np.ndarray, side: str) -> list[TrackedHand]:
    return [tracked_hand(f, side) for f in data]


def _from_json(data: Any, side: str | None) -> list[TrackedHand]:
    frames, file_side = json_frame_list(data), json_side(data, side)
    return [TrackedHand.invalid(file_side) if f is None else tracked_hand(f, file_side) for f in frames]


FORMAT = TrackerFormat("mediapipe", "a MediaPipe", _looks_like, _from_array, "(F, 21, 3) MediaPipe landmarks", _from_json, file_times=True)

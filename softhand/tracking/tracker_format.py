"""``TrackerFormat``: what softhand knows of one tracker's recordings, one module per tracker
(:mod:`~softhand.tracking.leap`, :mod:`~softhand.tracking.openxr`, :mod:`~softhand.tracking.mediapipe`),
and the helpers their JSON layouts share."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from softhand.tracking.tracked_hand import TrackedHand, check_side


@dataclass(frozen=True)
class TrackerFormat:
    """One tracker's recordings, as :func:`softhand.tracking.recordings.read_tracking` reads them.

    Attributes:
        name: the ``format`` value (``"leap"``, ...).
        label: the format in a sentence (``"a Leap"``): ``"not a Leap recording"``.
        looks_like: True if a loaded recording (a ``.npy`` array or a JSON value) has this format's layout.
        from_array: the frames of a ``.npy`` recording and the side to give them, or None where
            the tracker has no such files.
        array_layout: the ``.npy`` layout in words, for errors (``"(F, 21, 3) MediaPipe landmarks"``).
        from_json: the frames of a JSON recording and the ``side`` asked for (None: the file's).
        file_times: the JSON file's ``"timestamps"`` / ``"fps"`` entries apply (Leap frames carry their own).
    """

    name: str
    label: str
    looks_like: Callable[[Any], bool]
    from_array: Callable[[np.ndarray, str], list[TrackedHand]] | None
    array_layout: str
    from_json: Callable[[Any, str | None], list[TrackedHand]]
    file_times: bool


def json_frames(data: Any) -> list | None:
    """The frames of an OpenXR or MediaPipe JSON recording: the object's ``"frames"`` list or the
    values of its ``"poses"``; else None."""
    frames = data.get("frames", data.get("poses")) if isinstance(data, dict) else None
    frames = list(frames.values()) if isinstance(frames, dict) else frames
    return frames if isinstance(frames, list) else None


def first_frame(frames: list | None) -> Any:
    """The first frame of ``frames`` that is not null (None if there is none)."""
    return next((f for f in frames or () if f is not None), None)


def json_side(data: dict, side: str | None) -> str:
    """The side of a JSON recording: its ``"hand"`` entry, which ``side`` (if given) must agree with."""
    file_side = data.get("hand", side or "right")
    check_side(file_side, "the file's 'hand'")
    if side is not None and side != file_side:
        raise ValueError(f"side {side!r} disagrees with the file's 'hand', {file_side!r}")
    return file_side


def json_frame_list(data: Any) -> list:
    """:func:`json_frames`, or a ``ValueError`` saying the layout is wrong."""
    frames = json_frames(data)
    if frames is None:
        raise ValueError("must be a JSON object with a 'frames' list (or 'poses')")
    return frames

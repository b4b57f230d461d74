"""Reading whole tracking recordings (``read_tracking``): the file, its format (named, or told from the
content by each tracker's :class:`~softhand.tracking.tracker_format.TrackerFormat`), its frames and
their timestamps, and one-line errors for files that hold no recording."""

from __future__ import annotations

import json
import os
import textwrap
import tokenize
from pathlib import Path
from typing import Any

import numpy as np

from softhand.checks import file_path, float_array, number
from softhand.tracking import leap, mediapipe, openxr
from softhand.tracking.tracked_hand import TrackedHand, check_side
from softhand.tracking.tracker_format import TrackerFormat

FORMATS: dict[str, TrackerFormat] = {f.name: f for f in (leap.FORMAT, openxr.FORMAT, mediapipe.FORMAT)}
"""The trackers whose recordings softhand reads, in the order ``"auto"`` tries them."""
TRACKING_FORMATS = (*FORMATS, "auto")
"""The ``format`` values of :func:`read_tracking`: a tracker's, or ``"auto"`` to tell it from the content."""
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
        check_side(side)
    if fps is not None:
        fps = number("fps", fps, positive=True)
    p = file_path("path", path)
    if not p.is_file():
        raise FileNotFoundError(f"path: no tracking file at {str(p)!r}")
    data = _load_recording(p)
    detected = next((f.name for f in FORMATS.values() if f.looks_like(data)), None)
    if format == "auto" and detected is None:
        raise _file_error(p, "no Leap, OpenXR or MediaPipe frames found; "
                             "name the format ('leap', 'openxr', 'mediapipe') to see why")  # fmt: skip
    if detected is not None and format not in ("auto", detected):
        hint = f"; this looks like {FORMATS[detected].label} recording; use format {detected!r} (or 'auto')"
        raise _file_error(p, f"not {FORMATS[format].label} recording", hint)
    try:
        return _frames_of(data, detected or format, side, fps)
    except _MALFORMED as e:
        name = FORMATS[detected or format].label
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


def _frames_of(data: Any, name: str, side: str | None, fps: float | None) -> list[TrackedHand]:
    """The frames, with their timestamps, of the loaded recording ``data`` read as format ``name``."""
    tracker = FORMATS[name]
    if isinstance(data, np.ndarray):
        if tracker.from_array is None:
            raise ValueError(f"{tracker.label} recording is a .json file, not .npy")
        if data.dtype.kind not in "fiu":
            raise ValueError(f"holds {data.dtype.name} values, not real numbers")
        if not tracker.looks_like(data):
            raise ValueError(f"must hold {tracker.array_layout}, got shape {data.shape}")
        frames = _timed(tracker.from_array(data, side or "right"), None, fps)
    else:
        frames = tracker.from_json(data, side)
        stamps = None
        if tracker.file_times:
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

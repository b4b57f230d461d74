"""A tracked recording resampled to the simulator's time step, so that a replay keeps the recording's
duration whatever the tracker's rate (Leap 57-114 Hz, Quest 60-90 Hz, a webcam's 30 Hz)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from softhand.checks import number
from softhand.tracking.tracked_hand import TrackedHand


def resample(frames: Sequence[TrackedHand], dt: float) -> list[TrackedHand]:
    """``frames`` at a fixed step: frame k at t0 + k ``dt`` (s) up to the last timestamp.

    Each new frame's joints are interpolated linearly between the two recorded frames around its
    time (a recorded frame at exactly that time is taken as it is); where either of the two is
    tracking loss, or they are of different sides, the new frame is tracking loss too. Every frame
    needs a ``timestamp`` (:func:`~softhand.read_tracking` gives them, or its ``fps``).
    """
    dt = number("dt", dt, positive=True)
    if isinstance(frames, TrackedHand) or not all(isinstance(f, TrackedHand) for f in frames):
        raise ValueError("frames must be a sequence of TrackedHand")
    if len(frames) == 0:
        raise ValueError("frames must hold at least one TrackedHand")
    if any(f.timestamp is None for f in frames):
        raise ValueError("frames need timestamps to be resampled (read_tracking(..., fps=...) gives them)")
    times = np.array([f.timestamp for f in frames])
    if np.any(np.diff(times) < 0):
        raise ValueError("frames: the timestamps go backwards")
    count = int(np.floor((times[-1] - times[0]) / dt + 1e-9)) + 1
    out = []
    for k in range(count):
        t = times[0] + k * dt
        i = min(int(np.searchsorted(times, t, side="right")) - 1, len(frames) - 1)
        before = frames[i]
        if times[i] == t or i + 1 == len(frames):
            out.append(before.at(t))
            continue
        after = frames[i + 1]
        if not (before.valid and after.valid) or before.side != after.side:
            out.append(TrackedHand.invalid(before.side, t))
            continue
        a = (t - times[i]) / (times[i + 1] - times[i])
        out.append(TrackedHand((1.0 - a) * before.joints + a * after.joints, before.side, timestamp=t))
    return out

"""Leap Motion hands and recordings: LeapJS / Leap WebSocket frames (protocol 6, millimetres)."""

from __future__ import annotations

from typing import Any

import numpy as np

from softhand.checks import number
from softhand.hand.anthropometry import DEFAULT_PROPORTIONS
from softhand.tracking.tracked_hand import TrackedHand, check_side
from softhand.tracking.tracker_format import TrackerFormat, first_frame

_MM = 1e-3


def tracked_hand(frame: dict, side: str | None = None) -> TrackedHand:
    """:meth:`TrackedHand.from_leap`."""
    if not isinstance(frame, dict):
        raise ValueError(f"frame must be a dict (one LeapJS frame), got {type(frame).__name__}")
    if side is not None:
        check_side(side)
    stamp = frame.get("timestamp")
    stamp = None if stamp is None else number("frame's timestamp", stamp) * 1e-6
    hands = frame.get("hands") or []
    hands = [h for h in hands if side is None or h.get("type") == side]
    if not hands:
        return TrackedHand.invalid(side or "right", stamp)
    h = hands[0]
    hand_side = h.get("type", side or "right")
    check_side(hand_side, "frame's hands[].type")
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
        return TrackedHand.invalid(hand_side, stamp)
    confident = float(h.get("confidence", 1.0)) > 0.0
    return TrackedHand(np.vstack([wrist, joints]), hand_side, valid=confident, timestamp=stamp)



def _wrist_from_direction(joints20: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Wrist behind the middle MCP along the hand direction, at the default palm-to-finger ratio."""
    middle = joints20[8:12]  # middle MCP..tip in the 20 digit joints
    finger = np.linalg.norm(np.diff(middle, axis=0), axis=1).sum()
    f = DEFAULT_PROPORTIONS.fingers["middle"]
    palm = finger * f.mcp[2] / sum(f.phalanges)
    return middle[0] - palm * direction / np.linalg.norm(direction)


def _frames(data: Any) -> list | None:
    """The frames of a Leap JSON recording: the bare list or the object's ``"frames"``; else None."""
    frames = data.get("frames") if isinstance(data, dict) else data
    return frames if isinstance(frames, list) else None


def _looks_like(data: Any) -> bool:
    first = None if isinstance(data, np.ndarray) else first_frame(_frames(data))
    return isinstance(first, dict) and ("hands" in first or "pointables" in first)


def _from_json(data: Any, side: str | None) -> list[TrackedHand]:
    frames = _frames(data)
    if frames is None:
        raise ValueError("has no list of Leap frames (a bare list or 'frames')")
    return [tracked_hand(f, side) for f in frames]


FORMAT = TrackerFormat("leap", "a Leap", _looks_like, None, "", _from_json, file_times=False)

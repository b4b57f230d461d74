"""A tracked recording replayed through retargeting and simulation into USD, at the recording's speed.

:func:`replay_recording` resamples the recording to the simulator's step (so the USD lasts as long as
the recording), retargets and simulates every step and records it; it reports per-frame times and
what it held or re-placed. ``softhand replay`` and ``benchmarks/replay.py`` are built on it.
"""

from __future__ import annotations

import contextlib
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from softhand.checks import integer, number
from softhand.hand.kinematics import tips_of_transforms
from softhand.hand.model import Hand
from softhand.io.usd import UsdRecorder
from softhand.retarget.retargeter import Retargeter
from softhand.sim.simulator import Simulator
from softhand.tracking.resampling import resample
from softhand.tracking.tracked_hand import TrackedHand


@dataclass
class ReplayResult:
    """What a replay did. Times per simulated frame in ms; distances in m."""

    dt: float  # s, the simulator's step
    recorded_frames: int
    recorded_seconds: float
    frames: int  # simulated frames
    lost: int  # frames without a plausible tracked hand (held)
    glitches: int  # frames held because the joints moved faster than max_speed
    max_speed: float  # m/s, the retargeter's
    replaced: int  # frames where the simulated hand was moved onto a jumped target
    unconverged: int
    inverted_tets: int  # most in any frame
    retarget_ms: np.ndarray
    simulate_ms: np.ndarray
    record_ms: np.ndarray
    newton_iterations: np.ndarray
    fingertip_error: np.ndarray  # (F, 5) retargeting, NaN where held
    pinch: np.ndarray  # (F, 3) thumb-index distance: scaled tracked (NaN where held), target, simulated
    notes: list[str] = field(default_factory=list)

    @property
    def total_ms(self) -> np.ndarray:
        return self.retarget_ms + self.simulate_ms + self.record_ms


@dataclass
class ReplayStart:
    """What a replay starts from (:func:`prepare_replay`)."""

    recorded: list[TrackedHand]  # the recording, timestamped (one frame per step where it had none)
    steps: list[TrackedHand]  # resampled to the simulator's step
    retargeter: Retargeter  # calibrated on the first tracked frame
    start: np.ndarray  # the pose there, where the simulated hand starts at rest
    notes: list[str]


def prepare_replay(recorded: Sequence[TrackedHand], hand: Hand, dt: float, strategy: str = "ours", frames: int | None = None) -> ReplayStart:
    """``recorded`` timestamped (one frame per ``dt`` where it has none), resampled to ``dt`` and cut to
    ``frames``, and a retargeter calibrated on its first tracked frame. A ``ValueError`` if no frame
    holds a tracked hand."""
    recorded = list(recorded)
    if not any(f.valid for f in recorded):
        raise ValueError("recorded: the recording has no frame with a tracked hand")
    notes = []
    if recorded[0].timestamp is None:
        notes.append(f"no timestamps: one recorded frame per {dt * 1e3:.2f} ms step")
        recorded = [f.at(k * dt) for k, f in enumerate(recorded)]
    steps = resample(recorded, dt)[:frames]
    valid = [f for f in steps if f.valid]
    if not valid:
        raise ValueError(f"recorded: no tracked hand in the first {len(steps)} frames")
    rt = Retargeter(hand, strategy=strategy, frame_dt=dt)
    rt.calibrate(valid[0])
    start = rt.retarget(valid[0])
    rt.reset()
    return ReplayStart(recorded, steps, rt, start, notes)


def replay_recording(
    recorded: Sequence[TrackedHand],
    hand: Hand,
    out: str | Path | None,
    *,
    strategy: str = "ours",
    dt: float = 1.0 / 90.0,
    device: str = "cpu",
    tetmesh: bool = False,
    frames: int | None = None,
    progress: bool = False,
    pinch: bool = False,
) -> ReplayResult:
    """Replay ``recorded`` (frames with timestamps, or one per ``dt`` if they have none) on ``hand``.

    Args:
        recorded: the tracked frames (:func:`~softhand.read_tracking`).
        hand: the simulated hand.
        out: the ``.usda``/``.usdc`` file to stream the replay to (:class:`~softhand.io.usd.UsdRecorder`), or None.
        strategy: the retargeting strategy, ``"ours"`` or ``"naive"``.
        dt: the simulator's step, s; the recording is resampled to it (:func:`~softhand.resample`).
        device: Warp device.
        tetmesh: also record the tetrahedral mesh.
        frames: simulate only the first this many frames.
        progress: show a progress bar on stderr.
        pinch: also log the thumb–index distances (``ReplayResult.pinch``; else NaN), for plots.
    """
    dt = number("dt", dt, positive=True)
    if frames is not None:
        integer("frames", frames)
    begin = prepare_replay(recorded, hand, dt, strategy, frames)
    recorded, steps, rt, notes = begin.recorded, begin.steps, begin.retargeter, begin.notes
    sim = Simulator(hand, dt=dt, device=device)
    sim.reset(begin.start)
    log: dict[str, list] = {k: [] for k in ("rt", "sim", "rec", "newton", "tips", "pinch")}
    glitches = replaced = unconverged = inverted = 0
    if progress:
        from tqdm import tqdm

        steps_iter = tqdm(steps, desc="replay", unit="frame", file=sys.stderr)
    else:
        steps_iter = steps
    recording = UsdRecorder(out, sim, tetmesh=tetmesh) if out is not None else contextlib.nullcontext()
    with recording as rec:  # closed on an error or Ctrl-C too: what was recorded is kept
        for tracked in steps_iter:
            start = time.perf_counter()
            q = rt.retarget(tracked)
            log["rt"].append((time.perf_counter() - start) * 1e3)
            st = rt.last_stats
            glitches += st["glitch"]
            sim.set_target(q)
            sim.step()
            replaced += sim.stats["replaced"]
            unconverged += not sim.stats["converged"]
            inverted = max(inverted, sim.stats["inverted_tets"])
            log["sim"].append(sim.stats["seconds"] * 1e3)
            log["newton"].append(sim.stats["newton_iterations"])
            start = time.perf_counter()
            if rec is not None:
                rec.record(tracked=tracked, target=q)
            log["rec"].append((time.perf_counter() - start) * 1e3)
            log["tips"].append(st["fingertip_error"])
            if pinch:
                user = rt.scale * tracked.fingertips if not st["held"] else np.full((5, 3), np.nan)
                tips = (user, hand.fingertips(q), tips_of_transforms(hand.skeleton, sim.bone_transforms()))
                log["pinch"].append([np.linalg.norm(t[0] - t[1]) for t in tips])
            else:
                log["pinch"].append([np.nan] * 3)
    return ReplayResult(
        dt=dt,
        recorded_frames=len(recorded),
        recorded_seconds=recorded[-1].timestamp - recorded[0].timestamp,
        frames=len(steps),
        lost=sum(not f.valid for f in steps),
        glitches=int(glitches),
        max_speed=rt.max_speed,
        replaced=int(replaced),
        unconverged=int(unconverged),
        inverted_tets=int(inverted),
        retarget_ms=np.array(log["rt"]),
        simulate_ms=np.array(log["sim"]),
        record_ms=np.array(log["rec"]),
        newton_iterations=np.array(log["newton"]),
        fingertip_error=np.array(log["tips"]),
        pinch=np.array(log["pinch"]),
        notes=notes,
    )

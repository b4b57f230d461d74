"""Many recordings replayed in batches of worlds (``softhand replay-many``), in this process or as Ray tasks.

Recordings are taken in sorted order, ``worlds`` at a time; each batch is one :class:`Simulator` with
a world per recording (each its own scale, all retargeted in one launch a frame), stepped until its longest recording ends
(a world whose recording has ended keeps its last target). Per recording it writes a USD (or, with
``states``, a compact ``.npz`` of bone transforms, fingertips and contact figures per frame), and a
summary row: frames, held and re-placed frames, the deepest penetration, the most inverted tets, the
batch's wall seconds, or the error that stopped it (the other recordings go on). On Ray each batch is
one task (one GPU, ``num_gpus=1``, on CUDA; else one CPU), retried once; the results equal this
process's, batch for batch.
"""

from __future__ import annotations

import contextlib
import csv
import glob
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softhand.checks import integer, number
from softhand.files import write_atomically
from softhand.hand.kinematics import tips_of_transforms
from softhand.hand.model import Hand, load_hand
from softhand.io.usd import UsdRecorder
from softhand.replay import ReplayStart, prepare_replay
from softhand.retarget.retargeter import Retargeter
from softhand.sim.simulator import Simulator, WorldView
from softhand.tracking.recordings import read_tracking

SUMMARY_COLUMNS = ("recording", "frames", "held", "replaced", "max_penetration_m", "inverted_tets", "seconds", "error")
"""The summary CSV's columns (``held``: frames without a plausible tracked hand or held as a glitch)."""


def find_recordings(where: str) -> list[Path]:
    """The recordings ``where`` names: every file in a folder, or the files a glob matches, sorted."""
    path = Path(where)
    found = sorted(p for p in path.iterdir() if p.is_file() and not p.name.startswith(".")) if path.is_dir() else sorted(
        Path(p) for p in glob.glob(where) if Path(p).is_file())  # fmt: skip
    if not found:
        raise FileNotFoundError(f"recordings: no recording files in {where!r}")
    return found


@dataclass
class _Stream:
    """One recording of a batch: where it came from, and its resampled frames and retargeter."""

    path: Path
    replay: ReplayStart


def replay_batch(
    paths: list[str | Path],
    format: str,
    out_dir: str | Path,
    *,
    hand: Hand | str | None = None,
    states: bool = False,
    dt: float = 1.0 / 90.0,
    device: str = "cpu",
    strategy: str = "ours",
    frames: int | None = None,
) -> list[dict]:
    """Replay ``paths`` as one batch of worlds into ``out_dir``; a summary row per recording
    (:data:`SUMMARY_COLUMNS`). ``hand``: a Hand, a hand ``.npz`` path, or None for the shipped hand."""
    hand = hand if isinstance(hand, Hand) else load_hand(hand)
    out_dir = Path(out_dir)
    rows, streams = {}, []
    for p in map(Path, paths):
        try:
            streams.append(_Stream(p, prepare_replay(read_tracking(p, format), hand, dt, strategy, frames)))
        except (ValueError, OSError) as error:  # a bad recording is reported; the others go on
            rows[p] = _row(p, error=f"{type(error).__name__}: {error}")
    if streams:
        rows.update(_simulate(streams, hand, out_dir, states, dt, device))
    return [rows[Path(p)] for p in paths]


def _row(path: Path, **values) -> dict:
    return {"recording": str(path), "frames": 0, "held": 0, "replaced": 0, "max_penetration_m": 0.0, "inverted_tets": 0, "seconds": 0.0, "error": "", **values}


def _simulate(streams: list[_Stream], hand: Hand, out_dir: Path, states: bool, dt: float, device: str) -> dict:
    start_time = time.perf_counter()
    W = len(streams)
    sim = Simulator(hand, dt=dt, device=device, worlds=W)
    q = np.stack([s.replay.start for s in streams])
    sim.reset(q)
    views = [WorldView(sim, k) for k in range(W)]
    # One retargeter solves every world's frame in one launch, each at its recording's own scale.
    retargeter = Retargeter(hand, strategy=streams[0].replay.retargeter.strategy, frame_dt=dt, device=device)
    scales = [s.replay.retargeter.scale for s in streams]
    lengths = [len(s.replay.steps) for s in streams]
    held, replaced, depth, inverted = np.zeros(W, int), np.zeros(W, int), np.zeros(W), np.zeros(W, int)
    logs: list[dict[str, list]] = [{"bone_transforms": [], "fingertips": [], "contacts": []} for _ in streams]
    with contextlib.ExitStack() as stack:  # every recorder is closed on an error too: what was recorded is kept
        recorders = None if states else [stack.enter_context(UsdRecorder(out_dir / f"{s.path.stem}.usda", v)) for s, v in zip(streams, views)]
        for f in range(max(lengths)):
            going = [k for k in range(W) if f < lengths[k]]
            # A world whose recording has ended repeats its last frame; its result is not used.
            poses = retargeter.retarget_batch([s.replay.steps[min(f, n - 1)] for s, n in zip(streams, lengths)], scales)
            q[going] = poses[going]
            held[going] += retargeter.last_stats["held"][going]
            sim.set_target(q)
            sim.step()
            transforms = None if recorders is not None else sim.bone_transforms().reshape(W, -1, 4, 4)  # every world's in one read
            for k in going:
                st = views[k].stats
                replaced[k] += bool(st["replaced"])
                depth[k] = max(depth[k], float(st["max_penetration"]))
                inverted[k] = max(inverted[k], int(st["inverted_tets"]))
                if recorders is not None:
                    recorders[k].record(tracked=streams[k].replay.steps[f], target=q[k].copy())
                else:
                    logs[k]["bone_transforms"].append(transforms[k])
                    logs[k]["fingertips"].append(tips_of_transforms(hand.skeleton, transforms[k]))
                    logs[k]["contacts"].append([float(st[n]) for n in ("max_penetration", "contacts", "normal_force")])
    if states:
        for s, log in zip(streams, logs):
            arrays = {name: np.array(v) for name, v in log.items()}
            write_atomically(out_dir / f"{s.path.stem}.npz", lambda tmp, a=arrays: np.savez_compressed(tmp, **a))
    seconds = time.perf_counter() - start_time
    return {
        s.path: _row(s.path, frames=lengths[k], held=int(held[k]), replaced=int(replaced[k]), max_penetration_m=float(depth[k]),
                     inverted_tets=int(inverted[k]), seconds=seconds)  # fmt: skip
        for k, s in enumerate(streams)
    }


def batches(paths: list[Path], worlds: int) -> list[list[Path]]:
    """``paths`` in runs of ``worlds`` (the last may be shorter)."""
    integer("worlds", worlds)
    return [paths[i : i + worlds] for i in range(0, len(paths), worlds)]


def replay_many(
    paths: list[Path], format: str, out_dir: str | Path, *, worlds: int = 16, ray_address: str | None = None, use_ray: bool = False,
    progress=None, **options,
) -> list[dict]:  # fmt: skip
    """Replay ``paths`` in batches of ``worlds`` (:func:`replay_batch`, ``options`` its keywords), in
    this process or (``use_ray``) as Ray tasks on the cluster at ``ray_address`` (None: a local Ray);
    ``progress(rows_done, total)`` after each batch. Writes nothing but the recordings' outputs."""
    number("dt", options.get("dt", 1.0 / 90.0), positive=True)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = batches(paths, worlds)
    if not use_ray:
        rows = []
        for run in runs:
            rows += replay_batch(run, format, out_dir, **options)
            if progress:
                progress(len(rows), len(paths))
        return rows
    return _replay_on_ray(runs, format, out_dir, ray_address, progress, len(paths), options)


def _replay_on_ray(runs, format, out_dir, address, progress, total, options) -> list[dict]:
    try:
        import ray
    except ImportError as error:
        raise ValueError('ray: Ray is not installed; pip install "softhand[distributed]"') from error
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
    gpus = 1 if str(options.get("device", "cpu")).startswith("cuda") else 0
    task = ray.remote(num_gpus=gpus, num_cpus=1, max_retries=1, retry_exceptions=True)(replay_batch)
    pending = {task.remote([str(p) for p in run], format, str(out_dir), **options): run for run in runs}
    done_rows: dict[Path, dict] = {}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            run = pending.pop(ref)
            try:
                for row in ray.get(ref):
                    done_rows[Path(row["recording"])] = row
            except Exception as error:  # the task failed twice: its recordings are reported, the rest go on
                for p in run:
                    done_rows[p] = _row(p, error=f"{type(error).__name__}: {error}".splitlines()[0])
            if progress:
                progress(len(done_rows), total)
    return [done_rows[p] for run in runs for p in run]


def write_summary(path: str | Path, rows: list[dict]) -> None:
    """The summary CSV (:data:`SUMMARY_COLUMNS`), written atomically."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS)
            w.writeheader()
            w.writerows(rows)

    write_atomically(path, write)


def print_progress(done: int, total: int) -> None:
    print(f"replay-many: {done}/{total} recordings", file=sys.stderr, flush=True)

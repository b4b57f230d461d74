"""Memory and time of recording to USD: the process's resident memory while ``UsdRecorder`` records a
long run (the default hand, tetrahedral mesh included), and the milliseconds each ``record`` takes.

    python benchmarks/recording_memory.py [--frames 1800] [--tetmesh]

The simulation is a slow finger wave without contact (a cheap step; the recorder's cost does not
depend on it). Linux (reads /proc/self/status).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import softhand as sh


def resident_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1800, help="frames to record (1800: 20 s at 90 Hz)")
    parser.add_argument("--tetmesh", action="store_true", help="also record the tetrahedral mesh")
    args = parser.parse_args()
    hand = sh.load_hand()
    sim = sh.Simulator(hand)
    q = hand.zero_pose()
    pip = hand.dof_names.index("index_pip_flexion")
    checkpoints = {args.frames // 10, args.frames // 2, args.frames}
    with tempfile.TemporaryDirectory() as folder:
        rec = sh.UsdRecorder(Path(folder) / "run.usda", sim, tetmesh=args.tetmesh)
        seconds, memory = [], {}
        for frame in range(1, args.frames + 1):
            q[pip] = 0.6 + 0.5 * np.sin(0.05 * frame)
            sim.set_target(q)
            sim.step()
            start = time.perf_counter()
            rec.record(target=q)
            seconds.append(time.perf_counter() - start)
            if frame in checkpoints:
                memory[frame] = resident_mb()
        start = time.perf_counter()
        rec.close()
        close_s = time.perf_counter() - start
        size = sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file()) / 1e6
    ms = np.array(seconds) * 1e3
    first, last = min(memory), max(memory)
    growth = (memory[last] - memory[first]) * 1024.0 / (last - first)
    print(f"recorded {args.frames} frames (tetmesh {args.tetmesh}): record {ms.mean():.2f} ms mean, "
          f"{np.median(ms):.2f} median, {ms.max():.1f} max (a flush); close {close_s * 1e3:.0f} ms; files {size:.1f} MB")  # fmt: skip
    print("resident memory " + ", ".join(f"{memory[f]:.0f} MB at frame {f}" for f in sorted(memory))
          + f": {growth:.1f} KB per frame from frame {first} to {last}")  # fmt: skip


if __name__ == "__main__":
    main()

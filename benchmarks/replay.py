"""Replay of the shared Leap recordings at 90 Hz: retarget + simulate + record, ms per frame.

    python benchmarks/replay.py [--device cpu] [--repeats 2]

Each recording is resampled to dt = 1/90 s (``softhand.replay_recording``), the default hand retargets
and simulates every step and a ``.usdc`` is recorded (into a temporary folder). Real time at 90 Hz is
11.1 ms per frame. Repeats alternate the recordings; the first run of a process also compiles the
kernels, so it is left out.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
from pathlib import Path

import numpy as np

import softhand as sh
from softhand.replay import replay_recording

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
RECORDINGS = ("pinch-57fps.json", "pinch.json")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    paths = [DATA / "leap" / name for name in RECORDINGS if (DATA / "leap" / name).is_file()]
    if not paths:
        raise SystemExit(f"no recordings: {DATA} is absent")
    hand = sh.load_hand()
    print(f"softhand replay benchmark on {args.device} ({platform.processor() or platform.machine()}), "
          f"default hand {hand.n_tets} tets, dt 1/90 s")  # fmt: skip
    print(f"{'recording':20s} {'frames':>6s}  {'retarget':>8s} {'simulate':>8s} {'record':>7s} {'total':>6s} "
          f"{'p95':>6s}  Newton  held replaced inverted")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        replay_recording(sh.read_tracking(paths[0], format="leap"), hand, None, device=args.device, frames=5)
        for _ in range(args.repeats):
            for path in paths:
                r = replay_recording(sh.read_tracking(path, format="leap"), hand, Path(tmp) / "r.usdc", device=args.device)
                t = r.total_ms
                print(f"{path.name:20s} {r.frames:6d}  {r.retarget_ms.mean():8.2f} {r.simulate_ms.mean():8.2f} "
                      f"{r.record_ms.mean():7.2f} {t.mean():6.2f} {np.quantile(t, 0.95):6.2f}  "
                      f"{r.newton_iterations.mean():6.2f} {r.lost + r.glitches:5d} {r.replaced:8d} {r.inverted_tets:8d}")  # fmt: skip


if __name__ == "__main__":
    main()

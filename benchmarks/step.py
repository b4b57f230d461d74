"""Frame time of the soft-hand simulator: median, p95 and mean ms per frame, Newton and CG iterations.

    python benchmarks/step.py [--device cpu|cuda] [--resolutions coarse default fine] [--frames 90]

The hand follows a target that closes from the flat hand to a fist and opens again (one cycle over
``--frames`` frames at 90 Hz); the first frames (compilation, graph capture) are not timed. Prints a
markdown table; timings are wall-clock per ``Simulator.step`` (which waits for the device).
"""

from __future__ import annotations

import argparse
import os
import platform

import warp as wp

import softhand as sh
from softhand.study.bench import time_fist_cycle


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--resolutions", nargs="+", default=["coarse", "default", "fine"])
    parser.add_argument("--frames", type=int, default=90)
    parser.add_argument("--warmup", type=int, default=5)
    args = parser.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    dev = wp.get_device(args.device)
    name = dev.name if dev.is_cuda else f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    print(f"# step: device {args.device} ({name}), {args.frames} frames after {args.warmup} warm-up\n")
    print("| hand | tets | median ms | p95 ms | mean ms | Newton its | matrix builds | CG its / frame | residual m | inverted |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for res in args.resolutions:
        r = time_fist_cycle(sh.load_hand(resolution=res), args.device, args.frames, args.warmup)
        print(
            f"| {res} | {r['tets']} | {r['median_ms']:.2f} | {r['p95_ms']:.2f} | {r['mean_ms']:.2f} | {r['newton']:.1f} | {r['matrix_builds']:.1f} | {r['cg']:.0f} | "
            f"{r['residual']:.1e} | {r['inverted']} |",
            flush=True,
        )


if __name__ == "__main__":
    main()

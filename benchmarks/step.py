"""Frame time of the soft-hand simulator: median and p95 ms per frame, Newton and CG iterations.

    python benchmarks/step.py [--device cpu|cuda] [--resolutions coarse default fine] [--frames 90]

The hand follows a target that closes from the flat hand to a fist and opens again (one cycle over
``--frames`` frames at 90 Hz); the first frames (compilation, graph capture) are not timed. Prints a
markdown table; timings are wall-clock per ``Simulator.step`` (which waits for the device).
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np
import warp as wp

import softhand as sh


def fist_target(hand: sh.Hand, s: float) -> np.ndarray:
    """A pose between the flat hand (s = 0) and a fist (s = 1)."""
    q = hand.zero_pose()
    flex = {"mcp_flexion": 80.0, "pip_flexion": 95.0, "dip_flexion": 60.0, "cmc_flexion": 30.0, "ip_flexion": 50.0}
    for i, name in enumerate(hand.dof_names):
        for joint, deg in flex.items():
            if name.endswith(joint):
                q[i] = np.radians(deg) * s
    return q


def run(hand: sh.Hand, device: str, frames: int, warmup: int) -> dict:
    sim = sh.Simulator(hand, device=device)
    seconds, newton_its, cg_its, residual = [], [], [], []
    for f in range(warmup + frames):
        s = 0.5 - 0.5 * np.cos(2.0 * np.pi * f / frames)
        sim.set_target(fist_target(hand, s))
        sim.step()
        if f >= warmup:
            st = sim.stats
            seconds.append(st["seconds"])
            newton_its.append(st["newton_iterations"])
            cg_its.append(st["linear_iterations"])
            residual.append(st["residual"])
    ms = np.array(seconds) * 1e3
    return {
        "tets": hand.n_tets,
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "newton": float(np.mean(newton_its)),
        "cg": float(np.mean(cg_its)),
        "residual": float(np.median(residual)),
        "inverted": sim.stats["inverted_tets"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--resolutions", nargs="+", default=["coarse", "default", "fine"])
    parser.add_argument("--frames", type=int, default=90)
    parser.add_argument("--warmup", type=int, default=5)
    args = parser.parse_args()
    wp.config.quiet = True
    dev = wp.get_device(args.device)
    name = dev.name if dev.is_cuda else f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    print(f"# step: device {args.device} ({name}), {args.frames} frames after {args.warmup} warm-up\n")
    print("| hand | tets | median ms | p95 ms | Newton its | CG its / frame | residual m | inverted |")
    print("|---|---|---|---|---|---|---|---|")
    for res in args.resolutions:
        r = run(sh.load_hand(resolution=res), args.device, args.frames, args.warmup)
        print(
            f"| {res} | {r['tets']} | {r['median_ms']:.1f} | {r['p95_ms']:.1f} | {r['newton']:.1f} | {r['cg']:.0f} | "
            f"{r['residual']:.1e} | {r['inverted']} |",
            flush=True,
        )


if __name__ == "__main__":
    main()

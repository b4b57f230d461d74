"""Where a CUDA frame's time goes: each kernel's device time and launch count per frame, against the
captured frame's wall-clock time.

    python benchmarks/step_profile.py [--resolution default] [--frames 30]

The hand runs the fist cycle of ``benchmarks/step.py``. The profiled frames launch the solver's kernels
one by one (not the captured graph, whose nodes Warp's activity timer does not see), so their loops
read their conditions on the host; the kernels' device times are the same, and the difference between
their sum and the graph's frame time is what the graph's launches and conditional nodes cost. CUDA
only.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np
import warp as wp

import softhand as sh
from softhand.bench import fist_pose


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--resolution", default="default")
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--top", type=int, default=20)
    args = parser.parse_args()
    if not wp.get_device(args.device).is_cuda:
        raise SystemExit("step_profile needs a CUDA device (Warp's activity timer is CUDA only)")
    wp.config.log_level = wp.LOG_WARNING
    hand = sh.load_hand(resolution=args.resolution)
    sim = sh.Simulator(hand, device=args.device)
    n = args.frames

    def target(f: int) -> np.ndarray:
        return fist_pose(hand, 0.5 - 0.5 * np.cos(2.0 * np.pi * f / n))

    graph_ms, launched_ms = [], []
    per_kernel: dict[str, list[float]] = collections.defaultdict(lambda: [0.0, 0])
    solver = sim._solver
    for f in range(5 + 2 * n):
        sim.set_target(target(f))
        if f < 5 + n:  # the captured graph, as Simulator.step runs it
            sim.step()
            if f >= 5:
                graph_ms.append(sim.stats["seconds"] * 1e3)
            continue
        with wp.ScopedDevice(args.device):
            wp.synchronize_device()
            wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
            start = time.perf_counter()
            solver.frame(sim.dt, sim.material.damping, sim.gravity)
            wp.synchronize_device()
            launched_ms.append((time.perf_counter() - start) * 1e3)
            for r in wp.timing_end():
                entry = per_kernel[r.name.split("(")[0]]
                entry[0] += r.elapsed
                entry[1] += 1
    total = sum(e[0] for e in per_kernel.values()) / n
    launches = sum(e[1] for e in per_kernel.values()) / n
    print(f"# step_profile: {args.resolution} hand ({hand.n_tets} tets) on {wp.get_device(args.device).name}\n")
    print(f"- captured graph: median {np.median(graph_ms):.2f} ms per frame")
    print(f"- launched one by one: median {np.median(launched_ms):.2f} ms per frame")
    print(f"- kernels' device time: {total:.2f} ms per frame in {launches:.0f} launches\n")
    print("| kernel | ms per frame | launches per frame | us per launch |")
    print("|---|---|---|---|")
    for name, (ms, count) in sorted(per_kernel.items(), key=lambda kv: -kv[1][0])[: args.top]:
        print(f"| {name} | {ms / n:.3f} | {count / n:.1f} | {1e3 * ms / count:.1f} |")


if __name__ == "__main__":
    main()

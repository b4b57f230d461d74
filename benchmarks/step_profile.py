"""Where a CUDA frame's time goes: each kernel's device time and launch count per frame, against the
captured frame's wall-clock time.

    python benchmarks/step_profile.py [--scene fist|pinch|grasp] [--resolution default] [--frames 90] [--worlds 1]

``fist`` is the fist cycle of ``benchmarks/step.py``; ``pinch`` and ``grasp`` are the scripted tasks of
``benchmarks/pinch.py``, profiled while the fingers are on the cube. Frames alternate: even frames run
the captured graph (timed, as ``Simulator.step`` runs it), odd frames launch the solver's kernels one
by one under Warp's activity timer (which does not see a graph's nodes; their loops read their
conditions on the host). A timed launch carries ~6 us of the timer's own cost, so the difference between
the kernels' sum and the graph's frame time is not all launch overhead. CUDA only.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np
import warp as wp

import softhand as sh
from softhand.study.bench import fist_cycle_targets, grasp_task


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--resolution", default="default")
    parser.add_argument("--scene", choices=["fist", "pinch", "grasp"], default="fist")
    parser.add_argument("--frames", type=int, default=90, help="profiled frames (as many again run the graph)")
    parser.add_argument("--top", type=int, default=20)
    parser.add_argument("--worlds", type=int, default=1, help="fist only: a batch of worlds, each a quarter cycle after the last")
    args = parser.parse_args()
    if not wp.get_device(args.device).is_cuda:
        raise SystemExit("step_profile needs a CUDA device (Warp's activity timer is CUDA only)")
    wp.config.log_level = wp.LOG_WARNING
    hand = sh.load_hand(resolution=args.resolution)
    n = args.frames
    if args.scene == "fist":
        sim = sh.Simulator(hand, worlds=args.worlds, device=args.device)
        first = 5
        targets = [fist_cycle_targets(hand, f, args.worlds, period=n) for f in range(first + 2 * n)]
    else:
        plan, sim = grasp_task(hand, args.scene, args.device)
        first = int(plan.close_at / sim.dt)
        n = min(n, int((plan.open_at - plan.close_at) / sim.dt) // 2)
        targets = [plan.target(f * sim.dt) for f in range(first + 2 * n)]
        sim.reset(targets[0])

    graph_ms, launched_ms = [], []
    per_kernel: dict[str, list[float]] = collections.defaultdict(lambda: [0.0, 0])
    solver = sim._solver
    for f, target in enumerate(targets):
        sim.set_target(target)
        if f < first or (f - first) % 2 == 0:
            sim.step()
            if f >= first:
                graph_ms.append(sim.stats["seconds"] * 1e3)
            continue
        with wp.ScopedDevice(args.device):
            wp.synchronize_device()
            wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
            start = time.perf_counter()
            k = sim._current  # the simulator's state pair: step from one into the other, then swap
            solver.step(sim._states[k], sim._states[1 - k], sim.control)
            sim._current = 1 - k
            wp.synchronize_device()
            launched_ms.append((time.perf_counter() - start) * 1e3)
            for r in wp.timing_end():
                entry = per_kernel[r.name.split("(")[0].removeprefix("forward kernel ")]
                entry[0] += r.elapsed
                entry[1] += 1
    total = sum(e[0] for e in per_kernel.values()) / n
    launches = sum(e[1] for e in per_kernel.values()) / n
    print(f"# step_profile: {args.scene}, {args.worlds} world(s), {args.resolution} hand ({hand.n_tets} tets) on {wp.get_device(args.device).name}\n")
    print(f"- captured graph: median {np.median(graph_ms):.2f} ms per frame")
    print(f"- launched one by one: median {np.median(launched_ms):.2f} ms per frame")
    print(f"- kernels' device time: {total:.2f} ms per frame in {launches:.0f} launches\n")
    print("| kernel | ms per frame | launches per frame | us per launch |")
    print("|---|---|---|---|")
    for name, (ms, count) in sorted(per_kernel.items(), key=lambda kv: -kv[1][0])[: args.top]:
        print(f"| {name} | {ms / n:.3f} | {count / n:.1f} | {1e3 * ms / count:.1f} |")


if __name__ == "__main__":
    main()

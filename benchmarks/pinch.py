"""Grasping with contact: a thumb-index pad pinch of a 1 cm, 5 g cube, a whole-hand grasp of a 6 cm,
50 g cube, or of a 3 cm, 300 g one: approach, close, lift 5 cm, hold 1 s, open.

    python benchmarks/pinch.py [--task pinch|grasp|heavy] [--device cpu] [--resolution default] [--squeeze M]

The grip puts the thumb pad face to face with the index pad (pinch), with the index, middle and ring
pads (grasp) or with the index and middle pads (heavy) across the cube (softhand.study.pinch). Prints
the cube's height over time, the lift, the slip during the hold, where the cube ends, and frame time
and iterations with the fingers on the cube.
These are the grasping issue's acceptance scenarios.
"""

from __future__ import annotations

import argparse

import warp as wp

import softhand as sh
from softhand.study.bench import GRASP_TASKS, grasp_summary, run_grasp_task


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--task", default="pinch", choices=sorted(GRASP_TASKS))
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--resolution", default="default", choices=sh.RESOLUTIONS)
    parser.add_argument("--squeeze", type=float, default=None, help="m each pad's target lies inside the cube")
    args = parser.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    hand = sh.load_hand(resolution=args.resolution)
    plan, result = run_grasp_task(hand, args.task, args.device, args.squeeze)
    for k in range(0, len(result.times), 15):
        s = result.frame_stats[k]
        print(f"t {result.times[k]:4.2f} s  cube height {result.box_positions[k, 1] * 1e3:6.1f} mm  "
              f"contacts {s['contacts']:3d}  normal force {s['normal_force']:5.2f} N  penetration {s['max_penetration'] * 1e3:.2f} mm")
    g = grasp_summary(plan, result)
    half, mass = GRASP_TASKS[args.task][:2]
    print(f"\n{args.task}: {2 * half * 1e3:.0f} mm, {mass * 1e3:.0f} g cube; {hand.n_tets} tets on {args.device}")
    print(f"lift {g['lift_mm']:.1f} mm of {plan.lift * 1e3:.0f} mm; slip during the 1 s hold {g['slip_mm']:.2f} mm; "
          f"cube centre at {result.final_height * 1e3:.1f} mm after opening")
    print(f"holding: penetration {g['penetration_mm']:.2f} mm max, normal force {g['grip_force_n']:.2f} N mean")
    print(f"with the fingers on the cube ({plan.close_at}-{plan.open_at} s): median {g['median_ms']:.1f} ms per frame, "
          f"p95 {g['p95_ms']:.1f} ms, mean {g['mean_ms']:.1f} ms, Newton {g['newton']:.1f}, CG {g['cg']:.0f} per frame, "
          f"unconverged frames {g['unconverged']} of {g['frames']}")


if __name__ == "__main__":
    main()

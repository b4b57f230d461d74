"""Grasping with contact: a thumb-index pad pinch of a 1 cm, 5 g cube, or a whole-hand grasp of a 6 cm,
50 g cube: approach, close, lift 5 cm, hold 1 s, open.

    python benchmarks/pinch.py [--task pinch|grasp] [--device cpu] [--resolution default] [--squeeze M]

The grip puts the thumb pad face to face with the index pad (pinch) or with the index, middle and ring
pads (grasp) across the cube (softhand.pinch). Prints the cube's height over time, the lift, the slip
during the hold, where the cube ends, and frame time and iterations with contact (0.8-2.6 s). These are
the grasping issue's acceptance scenarios.
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp

import softhand as sh
from softhand.pinch import plan_pinch_lift, run_pinch_lift

TASKS = {
    # half width (m), mass (kg), fingers against the thumb, default squeeze (m)
    "pinch": (0.005, 0.005, ("index",), 0.0035),
    "grasp": (0.03, 0.05, ("index", "middle", "ring"), 0.004),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="pinch", choices=sorted(TASKS))
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--resolution", default="default", choices=sh.RESOLUTIONS)
    parser.add_argument("--squeeze", type=float, default=None, help="m each pad's target lies inside the cube")
    args = parser.parse_args()
    wp.config.quiet = True
    half, mass, fingers, squeeze = TASKS[args.task]
    centre = np.array([0.0, half, -0.12])
    hand = sh.load_hand(resolution=args.resolution)
    plan = plan_pinch_lift(hand, centre, half, squeeze=squeeze if args.squeeze is None else args.squeeze, fingers=fingers)
    cube = sh.Box(half_extents=(half,) * 3, mass=mass, position=centre, rotation=(0.0, plan.box_yaw, 0.0), friction=0.8)
    sim = sh.Simulator(hand, objects=[cube], device=args.device)
    result = run_pinch_lift(sim, plan)
    for k in range(0, len(result.times), 15):
        s = result.frame_stats[k]
        print(f"t {result.times[k]:4.2f} s  cube height {result.box_positions[k, 1] * 1e3:6.1f} mm  "
              f"contacts {s['contacts']:3d}  normal force {s['normal_force']:5.2f} N  penetration {s['max_penetration'] * 1e3:.2f} mm")
    grip = [s for t, s in zip(result.times, result.frame_stats) if plan.close_at <= t < plan.open_at]
    held = [s for t, s in zip(result.times, result.frame_stats) if plan.hold_at + 0.1 <= t < plan.open_at]
    ms = np.array([s["seconds"] * 1e3 for s in grip])
    print(f"\n{args.task}: {2 * half * 1e3:.0f} mm, {mass * 1e3:.0f} g cube; {hand.n_tets} tets on {sim.device}")
    print(f"lift {result.lift * 1e3:.1f} mm of {plan.lift * 1e3:.0f} mm; slip during the 1 s hold {result.hold_slip * 1e3:.2f} mm; "
          f"cube centre at {result.final_height * 1e3:.1f} mm after opening")
    print(f"holding: penetration {max(s['max_penetration'] for s in held) * 1e3:.2f} mm max, normal force "
          f"{np.mean([s['normal_force'] for s in held]):.2f} N mean")
    print(f"with contact (0.8-2.6 s): median {np.median(ms):.1f} ms per frame, p95 {np.percentile(ms, 95):.1f} ms, "
          f"Newton {np.mean([s['newton_iterations'] for s in grip]):.1f}, CG {np.mean([s['linear_iterations'] for s in grip]):.0f} per frame, "
          f"unconverged frames {sum(not s['converged'] for s in grip)} of {len(grip)}")


if __name__ == "__main__":
    main()

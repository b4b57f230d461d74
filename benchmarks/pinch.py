"""A thumb-index pad pinch of a 1 cm, 5 g cube: approach, close, lift 5 cm, hold 1 s, open.

    python benchmarks/pinch.py [--device cpu] [--squeeze 0.0035] [--resolution default]

The pinch pose puts the thumb and index pads face to face across the cube (softhand.pinch). Prints the
cube's height over time, the lift, the slip during the hold, where the cube ends, and frame time and
iterations with contact (0.8-2.6 s). This is the grasping issue's acceptance scenario.
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp

import softhand as sh
from softhand.pinch import plan_pinch_lift, run_pinch_lift

CUBE_HALF = 0.005
CUBE_CENTRE = np.array([0.0, CUBE_HALF, -0.12])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--resolution", default="default", choices=sh.RESOLUTIONS)
    parser.add_argument("--squeeze", type=float, default=0.0035, help="m each pad's target lies inside the cube")
    args = parser.parse_args()
    wp.config.quiet = True
    hand = sh.load_hand(resolution=args.resolution)
    plan = plan_pinch_lift(hand, CUBE_CENTRE, CUBE_HALF, squeeze=args.squeeze)
    cube = sh.Box(half_extents=(CUBE_HALF,) * 3, mass=0.005, position=CUBE_CENTRE, rotation=(0.0, plan.box_yaw, 0.0), friction=0.8)
    sim = sh.Simulator(hand, objects=[cube], device=args.device)
    result = run_pinch_lift(sim, plan)
    for k in range(0, len(result.times), 15):
        s = result.frame_stats[k]
        print(f"t {result.times[k]:4.2f} s  cube height {result.box_positions[k, 1] * 1e3:6.1f} mm  "
              f"contacts {s['contacts']:3d}  normal force {s['normal_force']:5.2f} N  penetration {s['max_penetration'] * 1e3:.2f} mm")
    grip = [s for t, s in zip(result.times, result.frame_stats) if plan.close_at <= t < plan.open_at]
    held = [s for t, s in zip(result.times, result.frame_stats) if plan.hold_at + 0.1 <= t < plan.open_at]
    ms = np.array([s["seconds"] * 1e3 for s in grip])
    print(f"\n{hand.n_tets} tets on {sim.device}")
    print(f"lift {result.lift * 1e3:.1f} mm of {plan.lift * 1e3:.0f} mm; slip during the 1 s hold {result.hold_slip * 1e3:.2f} mm; "
          f"cube centre at {result.final_height * 1e3:.1f} mm after opening")
    print(f"holding: penetration {max(s['max_penetration'] for s in held) * 1e3:.2f} mm max, normal force "
          f"{np.mean([s['normal_force'] for s in held]):.2f} N mean")
    print(f"with contact (0.8-2.6 s): median {np.median(ms):.1f} ms per frame, p95 {np.percentile(ms, 95):.1f} ms, "
          f"Newton {np.mean([s['newton_iterations'] for s in grip]):.1f}, CG {np.mean([s['linear_iterations'] for s in grip]):.0f} per frame, "
          f"unconverged frames {sum(not s['converged'] for s in grip)} of {len(grip)}")


if __name__ == "__main__":
    main()

"""Grip force against squeeze: how hard the hand holds a cube as its target pads press deeper into it.

    python benchmarks/grip.py [--size 0.03] [--mass 0.3] [--squeezes 0.002 0.004 ...] [--device cpu]
                              [--grasp-fingers index middle]

A user squeezes harder when a thing is heavy: the squeeze is how far inside the cube each pad's
target lies (softhand.study.pinch.plan_pinch_lift), and the tracking springs turn it into grip. For a thumb
and index pinch and a grasp (thumb against index and middle, :data:`GRIPS`) of one cube, each
squeeze runs the scripted approach, close, 5 cm lift, 1 s hold and release, and prints the mean
normal force in the hold, the lift, the slip in the hold and the deepest contact. Default hand.
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp

import softhand as sh
from softhand.study.bench import GRASP_CENTRE_Z, grasp_summary
from softhand.study.pinch import plan_pinch_lift, run_pinch_lift

GRIPS = {"pinch": ("index",), "grasp": ("index", "middle")}
"""The fingers against the thumb. Three fingers' pads (about 18 mm apart) do not fit on a 3 cm face:
planned, the index's and ring's pads lie 3-5 mm past its edges and the cube is not gripped below a
10 mm squeeze, so the grasp here is thumb against index and middle (``--grasp-fingers`` for others)."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--size", type=float, default=0.03, help="m, the cube's edge")
    parser.add_argument("--mass", type=float, default=0.3, help="kg")
    parser.add_argument("--squeezes", type=float, nargs="+", default=[0.002, 0.004, 0.006, 0.008, 0.01], help="m")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--grasp-fingers", nargs="+", default=list(GRIPS["grasp"]), help="the grasp's fingers against the thumb")
    args = parser.parse_args()
    grips = {**GRIPS, "grasp": tuple(args.grasp_fingers)}
    wp.config.log_level = wp.LOG_WARNING
    hand = sh.load_hand()
    half = 0.5 * args.size
    centre = np.array([0.0, half, GRASP_CENTRE_Z])
    print(f"{args.size * 1e3:.0f} mm, {args.mass * 1e3:.0f} g cube, default hand, {args.device}\n")
    print("| grip | squeeze mm | grip force N | lift mm | slip in the hold mm | deepest contact held mm | frames at the Newton budget |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, fingers in grips.items():
        for squeeze in args.squeezes:
            plan = plan_pinch_lift(hand, centre, half, squeeze=squeeze, fingers=fingers)
            cube = sh.Box(half_extents=(half,) * 3, mass=args.mass, position=centre, rotation=(0.0, plan.box_yaw, 0.0))
            result = run_pinch_lift(sh.Simulator(hand, objects=[cube], device=args.device), plan)
            g = grasp_summary(plan, result)
            print(f"| {name} | {squeeze * 1e3:.0f} | {g['grip_force_n']:.2f} | {g['lift_mm']:.1f} | {g['slip_mm']:.2f} | "
                  f"{g['penetration_mm']:.2f} | {sum(not s['converged'] for s in result.frame_stats)} of {len(result.frame_stats)} |", flush=True)


if __name__ == "__main__":
    main()

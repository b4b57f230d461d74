"""Robustness of grasp outcomes: each scene run with its object moved by 0 to 1 um and with a decoy
object before or after it in the object list; every run of a scene must end alike.

    python benchmarks/robustness.py [--scenes pinch grasp heavy mesh sphere tip tip-sphere set-down sweep study] [--offsets 0 1e-9 ...]

Scenes: the 1 cm cube's pad pinch, the 6 cm cube's whole-hand grasp, the 3 cm, 300 g cube's grasp
(thumb against index and middle), the pad pinch of a 1 cm cube
given as a mesh and of a 12 mm ball, the tip pinch of the 1 cm cube and of the 12 mm ball (each: lift,
hold, release onto the floor), the 1 cm cube pinched and set down on a 3 cm one, the 2 m/s palm-first
sweep over a 1 cm cube, and the quick study's trials of the "ours" strategy (3 users, fine and gross; their cube's start moved, no
decoy). Prints a row per run (verdict, lift, frames at the Newton budget, deepest contact) and per
scene whether its runs agree (one verdict, lifts within 1 mm). Default hand, CPU.
"""

from __future__ import annotations

import argparse
import platform
import time

import warp as wp

import softhand as sh
from softhand.study.experiment import QUICK_LENGTHS
from softhand.study.robustness import OFFSETS, Variant, agree, grasp_scene, run_scene, set_down_scene, study_scene, sweep_scene

SCENES = {
    "pinch": lambda: [grasp_scene("pinch")],
    "grasp": lambda: [grasp_scene("grasp")],
    "heavy": lambda: [grasp_scene("heavy")],
    "mesh": lambda: [grasp_scene("pinch", shape="mesh")],
    "sphere": lambda: [grasp_scene("pinch", shape="sphere")],
    "tip": lambda: [grasp_scene("pinch", tip=True)],
    "tip-sphere": lambda: [grasp_scene("pinch", shape="sphere", tip=True)],
    "set-down": lambda: [set_down_scene],
    "sweep": lambda: [sweep_scene],
    "study": lambda: [study_scene(length, task) for task in ("fine", "gross") for length in QUICK_LENGTHS],
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--scenes", nargs="+", choices=list(SCENES), default=list(SCENES))
    parser.add_argument("--offsets", nargs="+", type=float, default=list(OFFSETS), help="m the object is moved in each run")
    args = parser.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    hand = sh.load_hand()
    print(f"softhand robustness: default hand, CPU ({platform.processor() or platform.machine()}), Warp {wp.__version__}\n")
    print("| scene | run | verdict | lift mm | frames at the Newton budget | deepest contact mm |")
    print("| --- | --- | --- | --- | --- | --- |")
    verdicts = []
    for name in args.scenes:
        for scene in SCENES[name]():
            variants = [Variant(offset=o) for o in args.offsets]
            if name != "study":
                variants += [Variant(decoy="first"), Variant(decoy="last")]
            start = time.perf_counter()
            outcomes = run_scene(hand, scene, variants)
            for o in outcomes:
                print(f"| {o.scene} | {o.variant} | {o.result} | {o.lift_mm:.2f} | {o.unconverged} of {o.frames} | {o.max_penetration_mm:.2f} |", flush=True)
            verdicts.append((outcomes[0].scene, agree(outcomes), time.perf_counter() - start))
    print()
    for scene, same, seconds in verdicts:
        print(f"{scene}: {'runs agree' if same else 'RUNS DIFFER'} ({seconds:.0f} s)")
    raise SystemExit(0 if all(same for _, same, _ in verdicts) else 1)


if __name__ == "__main__":
    main()

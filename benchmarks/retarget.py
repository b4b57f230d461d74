"""Retargeting figures: speed, fingertip and pinch error, and how much the pose looks like the user's.

    python benchmarks/retarget.py [--device cpu] [--hands 6] [--batch 1,16,64,256]

Data: synthetic tracked hands of other sizes and skeletons (softhand.study.synthetic_hand: 0.16-0.205 m,
varied proportions, mobile metacarpals, oblique flexion axes) doing pinch / open motions, and, where
``../shared/data`` is beside the checkout, the real Leap Motion pinch recordings and the Quest poses.
Strategies: ``ours`` (the default Retargeter), ``naive`` (joint copy), and ``v0.1`` (ours with the
first release's weights: no pose prior, limit or root margins, pinch term or robust tip loss, the root
loosely tied; its abduction-to-zero term is gone, and a cold frame starts from the tracked pose).
Figures (softhand.retarget.quality): fingertip error (simulated tip to scaled tracked tip), gap error
(|simulated - scaled tracked thumb-index distance| where the tracked one is < 30 mm), wrist offset and
palm angle (for ours and v0.1 over the frames with every tip within reach), PIP/DIP/IP angle error
against the tracked hand's own angles, frames with a joint parked at a limit the tracked joint is not
near, branch switches, frames where a warm and a cold solve differ by > 5 degrees, frames with a tip
out of reach (> 3 mm).
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
import warp as wp

import softhand as sh
from softhand.kernels import retarget_kernels as rk
from softhand.retarget.quality import FIRST_RELEASE_WEIGHTS, assess
from softhand.study.synthetic_hand import SyntheticHand, varied_proportions

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
STRATEGIES = {"ours": ("ours", {}), "naive": ("naive", {}), "v0.1": ("ours", FIRST_RELEASE_WEIGHTS)}


def synthetic_recordings(count: int, frames: int = 120, seed: int = 0) -> list[tuple[str, list, sh.TrackedHand]]:
    """(name, frames, open-palm frame) of foreign hands pinching, opening and pinching again."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        length = 0.16 + 0.045 * k / max(count - 1, 1)
        syn = SyntheticHand(length, varied_proportions(rng), side=("right", "left")[k % 2])
        pinch, other = syn.pinch_pose(rng.uniform(0.0, 0.01), rng), syn.random_pose(rng)
        other[:6] = pinch[:6] + 0.3 * (other[:6] - pinch[:6])
        blend = 0.5 - 0.5 * np.cos(np.linspace(0.0, 2 * np.pi, frames))
        out.append((f"synthetic {length:.3f} m {syn.side}", [syn.tracked(pinch + (other - pinch) * t) for t in blend],
                    syn.tracked(syn.open_pose())))  # fmt: skip
    return out


def run(hand: sh.Hand, strategy: str, frames: list, open_palm: sh.TrackedHand | None, device: str) -> dict:
    kind, weights = STRATEGIES[strategy]
    rts = [sh.Retargeter(hand, kind, device=device, **weights) for _ in range(2)]
    for rt in rts:
        if open_palm is not None:
            rt.calibrate(open_palm)
    rts[0].retarget(frames[0])  # compiles, outside the timing
    rts[0].reset()
    return assess(rts[0], frames, rts[1]).summary(within_reach=kind == "ours")


HEADER = (f"{'data':26s} {'strat':5s} {'ms mean':>7s} {'p95':>5s}  {'tip mm':>6s}  {'gap mm':>6s} {'max':>5s}"
          f"  {'wrist mm':>8s} {'max':>5s}  {'palm deg':>8s} {'max':>5s}  {'flex deg':>8s}  parked switch"
          f"  {'cold!=warm (max deg)':>20s}  unreached")  # fmt: skip


def report(name: str, results: dict[str, dict]) -> None:
    for strategy, r in results.items():
        print(
            f"{name:26s} {strategy:5s} {r['ms_mean']:7.3f} {r['ms_p95']:5.2f}  {r['tip_mm']:6.2f}  {r['gap_mm']:6.2f}"
            f" {r['gap_max_mm']:5.2f}  {r['wrist_mm']:8.2f} {r['wrist_max_mm']:5.1f}  {r['palm_deg']:8.2f}"
            f" {r['palm_max_deg']:5.1f}  {r['flexion_deg']:8.2f}  {r['parked_frames']:6d} {r['switches']:6d}"
            f"  {r['cold_warm_over_5']:10d} ({r['cold_warm_max_deg']:5.1f})  {r['out_of_reach_frames']:9d}"
        )


def kinematics_speed(hand: sh.Hand, device: str, repeats: int = 200) -> None:
    """The numpy reference Jacobian against the solver's own FK + Jacobian kernel, one pose."""
    q = hand.zero_pose()
    start = time.perf_counter()
    for _ in range(repeats):
        hand.fingertip_jacobian(q)
    numpy_ms = (time.perf_counter() - start) / repeats * 1e3
    rt = sh.Retargeter(hand, device=device)
    m = rt._solver.model
    z = lambda shape, dtype=wp.float64: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
    cmd = wp.launch(
        rk.fingertips_and_jacobian,
        dim=1,
        inputs=[*m[:6], m[8], m[9], wp.array(q[None], dtype=wp.float64, device=device), z((1, 16), wp.mat33d),
                z((1, 16), wp.vec3d), z((1, 21), wp.vec3d)],  # fmt: skip
        outputs=[z((1, 5), wp.vec3d), z((1, 15, 27))],
        device=device,
        record_cmd=True,
    )
    cmd.launch()
    wp.synchronize_device(device)
    start = time.perf_counter()
    for _ in range(repeats):
        cmd.launch()
    wp.synchronize_device(device)
    kernel_ms = (time.perf_counter() - start) / repeats * 1e3
    print(f"fingertips + Jacobian, one pose: numpy kinematics {numpy_ms:.3f} ms, Warp kernel launch {kernel_ms:.4f} ms")


def batch_speed(hand: sh.Hand, sizes: list[int], device: str, frames: int = 30) -> None:
    """retarget_batch: n independent streams per call (one thread per hand)."""
    recordings = synthetic_recordings(4, frames=frames, seed=1)
    print("\nbatch (ours): streams  ms/call  us/hand/frame  mean iterations")
    for n in sizes:
        streams = [recordings[k % len(recordings)][1] for k in range(n)]
        rt = sh.Retargeter(hand, device=device)
        rt.calibrate(recordings[0][2])
        rt.retarget_batch([s[0] for s in streams])
        seconds, its = [], []
        for t in range(1, frames):
            start = time.perf_counter()
            rt.retarget_batch([s[t] for s in streams])
            seconds.append(time.perf_counter() - start)
            its.append(rt.last_stats["iterations"].mean())
        ms = np.median(seconds) * 1e3
        print(f"{n:21d} {ms:8.3f} {ms * 1e3 / n:14.2f} {np.mean(its):16.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--hands", type=int, default=6, help="synthetic recordings")
    parser.add_argument("--batch", default="1,16,64,256", help="stream counts of the batch benchmark")
    args = parser.parse_args()
    hand = sh.load_hand()
    print(f"softhand retargeting on {args.device} ({platform.processor() or platform.machine()}, "
          f"{len(__import__('os').sched_getaffinity(0))} cores), sim hand {hand.length:.3f} m {hand.side}")  # fmt: skip
    sh.Retargeter(hand, device=args.device).retarget(sh.TrackedHand.from_pose(hand, hand.zero_pose()))  # compile
    kinematics_speed(hand, args.device)
    print("\n" + HEADER)
    datasets = [(name, frames, open_palm) for name, frames, open_palm in synthetic_recordings(args.hands)]
    for path in (DATA / "leap" / "pinch-57fps.json", DATA / "leap" / "pinch.json"):
        if path.is_file():
            datasets.append((f"Leap {path.name}", sh.read_tracking(path, format="leap"), None))
    for name, frames, open_palm in datasets:
        report(name, {s: run(hand, s, frames, open_palm, args.device) for s in STRATEGIES})
    quest = DATA / "openxr" / "quest_hand_poses_left.json"
    if quest.is_file():
        poses = sh.read_tracking(quest, format="openxr")
        for pose, label in zip(poses, ("pinch", "point", "relaxed")):
            # Static captures: each one is a first frame (a cold start).
            report(f"Quest {label} (cold)", {s: run(hand, s, [pose], poses[2], args.device) for s in STRATEGIES})
    else:
        print(f"(no real recordings: {DATA} is absent)")
    batch_speed(hand, [int(x) for x in args.batch.split(",")], args.device)


if __name__ == "__main__":
    main()

"""Throughput of a batch of worlds (``Simulator(worlds=N)``): hand-frames per second against N.

    python benchmarks/batch.py [--device cpu|cuda] [--worlds 1 16 64 256 1024 4096] [--frames 45]
                               [--scenes fist pinch] [--separate] [--float32-matvec]

Two scenes in every world: the fist cycle (the default hand closing to a fist and opening, a cycle of
90 frames, each world a quarter-cycle apart so that their targets differ) and the 1 cm cube pinch
(softhand.study.bench's "pinch" task, timed from the start of the close, 0.8 s, on: contact in every
frame). The first frames (compilation, graph capture) are not timed. Prints a markdown table: hand-frames
per second (worlds x frames / wall seconds), ms per batch frame, device memory per world, and a
roofline line: the bytes a frame must move at least (the matrix and vectors of every CG iteration,
the element arrays of every Newton iteration, the Hessian blocks of every matrix build; measured
counts of the worst world) against the card's memory
bandwidth. ``--separate`` also times N separate one-world simulators (the CPU comparison).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import fields, is_dataclass

import numpy as np
import warp as wp

import softhand as sh
from softhand.study.bench import GRASP_CENTRE_Z, GRASP_TASKS, fist_cycle_targets
from softhand.study.pinch import plan_pinch_lift

PEAK_BANDWIDTH = {"H100": 3.35e12, "H200": 4.8e12}
"""B/s of HBM by card name (NVIDIA's data sheets, SXM parts)."""


def device_bytes(root) -> int:
    """Bytes of every device array ``root`` (a simulator, or one of its energy terms) holds, each once:
    for a simulator its model, states, control and solver scratch. A view of another array (a slice,
    such as each term's share of the solver's Hessian blocks) holds none of its own."""
    seen: set[int] = set()

    def walk(obj, depth: int = 0) -> int:
        if isinstance(obj, wp.array):
            if id(obj) in seen or obj.ptr is None or obj.deleter is None:
                return 0
            seen.add(id(obj))
            return obj.capacity
        if depth > 4:
            return 0
        if isinstance(obj, dict):
            return sum(walk(v, depth + 1) for v in obj.values())
        if isinstance(obj, (list, tuple)):
            return sum(walk(v, depth + 1) for v in obj)
        if is_dataclass(obj) and not isinstance(obj, type):
            return sum(walk(getattr(obj, f.name), depth + 1) for f in fields(obj))
        if hasattr(obj, "__dict__") and type(obj).__module__.startswith("softhand"):
            return sum(walk(v, depth + 1) for v in vars(obj).values())
        return 0

    return walk(root)


def frame_bytes(sim: sh.Simulator, newton: float, cg: float, builds: float) -> float:
    """The bytes one batch frame moves at least: per CG iteration the matrix (the values its mat-vecs
    read, float32 or float64, and the columns) and seven block vectors; per Newton iteration every
    term's element arrays (its Hessian blocks, a view of the solver's, aside); per matrix build the
    blocks of the terms but the skin's elastic ones and the kept elastic sums twice (written, then
    gathered) and the matrix values (the elastic blocks' rebuilds, fewer, are not counted)."""
    s = sim._solver
    matrix = s.nnz * (9 * (4 if s.matvec_values is not None else 8) + 4)
    vectors = 7 * s.n_blocks * 3 * 8
    terms = sum(device_bytes(t) for t in s.terms)
    refilled = s.hess_values.capacity - sum(t.hessian.capacity for t in s.terms if t.elastic and t.hessian is not None)
    return cg * (matrix + vectors) + newton * terms + builds * (2 * refilled + s.nnz * 9 * 8)


def fist_scene(hand, worlds: int, device: str, settings: sh.SolverSettings):
    sim = sh.Simulator(hand, worlds=worlds, device=device, settings=settings)
    return sim, lambda frame: fist_cycle_targets(hand, frame, worlds)


def pinch_scene(hand, worlds: int, device: str, settings: sh.SolverSettings):
    half, mass, fingers, squeeze = GRASP_TASKS["pinch"]
    centre = np.array([0.0, half, GRASP_CENTRE_Z])
    plan = plan_pinch_lift(hand, centre, half, squeeze=squeeze, fingers=fingers)
    cube = sh.Box(half_extents=(half,) * 3, mass=mass, position=centre, rotation=(0.0, plan.box_yaw, 0.0), friction=0.8)
    sim = sh.Simulator(hand, objects=[cube], worlds=worlds, device=device, settings=settings)
    sim.reset(plan.target(0.0))
    start = int(round(plan.close_at / sim.dt))

    def target(frame: int) -> np.ndarray:
        return plan.target((start + frame) * sim.dt)

    for frame in range(-start, 0):  # approach and descend untimed: the timed frames grip
        sim.set_target(target(frame))
        sim.step()
    return sim, target


SCENES = {"fist": fist_scene, "pinch": pinch_scene}


def run(sim, target, frames: int, warmup: int) -> dict:
    for f in range(warmup):
        sim.set_target(target(f))
        sim.step()
    newton, cg, builds = [], [], []
    start = time.perf_counter()
    for f in range(warmup, warmup + frames):
        sim.set_target(target(f))
        sim.step()
        newton.append(np.max(sim.stats["newton_iterations"]))
        cg.append(np.max(sim.stats["linear_iterations"]))
        builds.append(np.max(sim.stats["matrix_builds"]))
    seconds = time.perf_counter() - start
    return {"seconds": seconds, "newton": float(np.mean(newton)), "cg": float(np.mean(cg)), "builds": float(np.mean(builds))}


def separate(hand, scene: str, worlds: int, device: str, settings: sh.SolverSettings, frames: int, warmup: int) -> float:
    """Hand-frames per second of ``worlds`` one-world simulators stepped one after another."""
    sims = [SCENES[scene](hand, 1, device, settings) for _ in range(worlds)]
    for sim, target in sims:
        for f in range(warmup):
            sim.set_target(target(f))
            sim.step()
    start = time.perf_counter()
    for f in range(warmup, warmup + frames):
        for sim, target in sims:
            sim.set_target(target(f))
            sim.step()
    return worlds * frames / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--worlds", type=int, nargs="+", default=[1, 16, 64, 256, 1024, 4096])
    parser.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    parser.add_argument("--frames", type=int, default=45)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--separate", action="store_true", help="also time N separate one-world simulators")
    parser.add_argument("--float32-matvec", action="store_true", help="CG's mat-vecs on a float32 copy of the matrix (CUDA)")
    args = parser.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    dev = wp.get_device(args.device)
    name = dev.name if dev.is_cuda else f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    peak = next((b for card, b in PEAK_BANDWIDTH.items() if card in name), None)
    hand = sh.load_hand()
    settings = sh.SolverSettings(float32_matvec=args.float32_matvec)
    matrix = "float32 mat-vec copy" if args.float32_matvec and dev.is_cuda else "float64 matrix"
    print(f"# batch: device {args.device} ({name}), {args.frames} frames after {args.warmup} warm-up, default hand, {matrix}\n")
    columns = "| scene | worlds | hand-frames/s | ms / batch frame | Newton its (worst world) | CG its (worst) | MB / world | GB/frame (min) | GB/s | of peak |"
    if args.separate:
        columns += " separate sims, hand-frames/s |"
    print(columns)
    print("|" + "---|" * (columns.count("|") - 1))
    for scene in args.scenes:
        for worlds in args.worlds:
            sim, target = SCENES[scene](hand, worlds, args.device, settings)
            r = run(sim, target, args.frames, args.warmup)
            rate = worlds * args.frames / r["seconds"]
            moved = frame_bytes(sim, r["newton"], r["cg"], r["builds"])
            bandwidth = moved * args.frames / r["seconds"]
            share = f"{bandwidth / peak:.1%}" if peak and dev.is_cuda else "-"
            line = (
                f"| {scene} | {worlds} | {rate:,.0f} | {1e3 * r['seconds'] / args.frames:.2f} | {r['newton']:.1f} | {r['cg']:.0f} | "
                f"{device_bytes(sim) / worlds / 1e6:.2f} | {moved / 1e9:.3f} | {bandwidth / 1e9:.1f} | {share} |"
            )
            if args.separate:
                line += f" {separate(hand, scene, worlds, args.device, settings, args.frames, args.warmup):,.0f} |"
            print(line, flush=True)
            del sim


if __name__ == "__main__":
    main()

"""The same kernels on the CPU and on CUDA: the renderer, batch retargeting, a fist cycle and a pinch.

    python benchmarks/cuda_check.py [--device cuda]

Runs each piece on ``cpu`` and on ``--device`` and prints how far apart the results are, with the time
each took (after a first, compiling run; the pinch's time includes fitting its grip). The fist cycle
has no contact, so its two results differ only by the order of CUDA's atomic sums (1.2e-10 m
measured on an H100 and an H200); it checks the CUDA-only kernels of the solve (the mat-vec over
rows in blocks, the CG update and start summed per block). Needs only Warp and numpy (no USD, no
trimesh).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import warp as wp

import softhand as sh
from softhand.io.render import Floor, Scene, frame_camera, render_scene
from softhand.study.bench import fist_pose, grasp_task
from softhand.study.synthetic_hand import SyntheticHand


def timed(fn, *args):
    fn(*args)  # compile and warm up
    start = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - start


def render(hand: sh.Hand, device: str) -> np.ndarray:
    scene = Scene(
        vertices=hand.rest_vertices + [0.0, 0.03, 0.0],
        faces=hand.surface_faces,
        face_material=np.zeros(len(hand.surface_faces), dtype=np.int32),
        n_objects=0,
        floor=Floor(0.0, np.array([-0.2, -0.3]), np.array([0.2, 0.1])),
        frame=0.0,
    )
    lo, hi = scene.bounds()
    return render_scene(scene, frame_camera(lo, hi, 640, 480), device)


def retarget(hand: sh.Hand, device: str) -> np.ndarray:
    user = SyntheticHand(0.18)
    rng = np.random.default_rng(0)
    tracked = [user.tracked(user.pinch_pose(0.01 + 0.001 * k, rng)) for k in range(64)]
    rt = sh.Retargeter(hand, device=device)
    rt.calibrate(user.tracked(user.open_pose()))
    return rt.retarget_batch(tracked)


def fist(hand: sh.Hand, device: str) -> np.ndarray:
    sim = sh.Simulator(hand, device=device)
    for f in range(30):
        sim.set_target(fist_pose(hand, 0.5 - 0.5 * np.cos(2.0 * np.pi * f / 30)))
        sim.step()
    return sim.vertices().ravel()


def pinch(hand: sh.Hand, device: str) -> np.ndarray:
    plan, sim = grasp_task(hand, "pinch", device)
    sim.reset(plan.target(0.0))
    for f in range(int(1.4 / sim.dt)):  # through the close and into the lift
        sim.set_target(plan.target(f * sim.dt))
        sim.step()
    return np.concatenate([sim.object_transforms()[0, :3, 3], sim.vertices().ravel()])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--device", default="cuda")
    args = parser.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    hand = sh.load_hand()
    for name, fn in (("render 640x480", render), ("retarget 64 hands", retarget), ("fist 30 frames", fist), ("pinch 126 frames", pinch)):
        a, ta = timed(fn, hand, "cpu")
        b, tb = timed(fn, hand, args.device)
        diff = np.abs(a.astype(np.float64) - b.astype(np.float64))
        print(f"{name:18s} cpu {ta * 1e3:8.1f} ms  {args.device} {tb * 1e3:8.1f} ms  max |difference| {diff.max():.3g}  "
              f"({np.mean(diff > 0) * 100:.2f}% of values differ)")
        if fn is pinch:
            print(f"{'':18s} cube centre {a[:3].round(4)} m on cpu, {np.linalg.norm(a[:3] - b[:3]) * 1e3:.2f} mm apart; "
                  f"skin nodes at most {diff[3:].max() * 1e3:.2f} mm apart")


if __name__ == "__main__":
    main()

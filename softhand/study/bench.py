"""Timed runs of the simulator for ``softhand bench`` and ``benchmarks/``: a hand closing to a fist and
opening (no contact), and a scripted grasp of a cube (contact). Wall-clock milliseconds per
:meth:`softhand.Simulator.step`, which waits for the device."""

from __future__ import annotations

import numpy as np

from softhand.hand.model import Hand
from softhand.sim.objects import Box
from softhand.sim.simulator import Simulator
from softhand.study.pinch import PinchLift, PinchLiftResult, plan_pinch_lift, run_pinch_lift

FIST_DEG = {
    "finger": {"mcp_flexion": 80.0, "pip_flexion": 95.0, "dip_flexion": 60.0},
    "thumb": {"cmc_flexion": 30.0, "mcp_flexion": 40.0, "ip_flexion": 50.0},
}
"""Degrees of each flexion DOF in the fist (index to pinky alike; all within the joint limits)."""
GRASP_TASKS = {
    # half width (m), mass (kg), fingers against the thumb, squeeze (m)
    "pinch": (0.005, 0.005, ("index",), 0.0025),
    "grasp": (0.03, 0.05, ("index", "middle", "ring"), 0.004),
    "heavy": (0.015, 0.3, ("index", "middle"), 0.004),
}
"""The 1 cm, 5 g cube pinched by thumb and index; the 6 cm, 50 g cube grasped by the whole hand; the
3 cm, 300 g cube grasped by thumb against index and middle (three pads do not fit on its face)."""
GRASP_CENTRE_Z = -0.12
"""m: where the cube stands (x = 0)."""


def fist_pose(hand: Hand, s: float) -> np.ndarray:
    """A pose between the flat hand (s = 0) and a fist (s = 1)."""
    q = hand.zero_pose()
    for i, name in enumerate(hand.dof_names):
        digit, _, joint = name.partition("_")
        deg = FIST_DEG["thumb" if digit == "thumb" else "finger"].get(joint)
        if deg is not None:
            q[i] = np.radians(deg) * s
    return q


def fist_cycle_targets(hand: Hand, frame: int, worlds: int, period: int = 90) -> np.ndarray:
    """The fist cycle's targets at ``frame`` for a batch, (worlds, n_dofs): world k runs the cycle of
    ``period`` frames a quarter period (22 frames at 90) after world k - 1, four phases in turn, so that
    neighbouring worlds' targets differ."""
    phases = np.arange(min(worlds, 4)) * (period // 4)
    poses = np.stack([fist_pose(hand, 0.5 - 0.5 * np.cos(2.0 * np.pi * (frame + p) / period)) for p in phases])
    return poses[np.arange(worlds) % len(phases)]


def summarise(stats: list[dict]) -> dict:
    """Median, p95 and mean ms per frame, mean Newton iterations, matrix builds and CG iterations,
    median residual, frames at the iteration budget. (Where frames take one or two Newton iterations
    the median is one class's time; the mean is the throughput.)"""
    ms = np.array([s["seconds"] for s in stats]) * 1e3
    return {
        "frames": len(stats),
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "mean_ms": float(np.mean(ms)),
        "newton": float(np.mean([s["newton_iterations"] for s in stats])),
        "matrix_builds": float(np.mean([s["matrix_builds"] for s in stats])),
        "cg": float(np.mean([s["linear_iterations"] for s in stats])),
        "residual": float(np.median([s["residual"] for s in stats])),
        "unconverged": int(sum(not s["converged"] for s in stats)),
        "inverted": int(max(s["inverted_tets"] for s in stats)),
    }


def time_fist_cycle(hand: Hand, device: str = "cpu", frames: int = 90, warmup: int = 5) -> dict:
    """Close to a fist and open over ``frames`` frames after ``warmup`` untimed ones (compilation and
    graph capture); :func:`summarise` of the timed frames, plus ``tets``."""
    if int(frames) < 1 or int(warmup) < 0:
        raise ValueError(f"frames must be positive and warmup non-negative, got {frames!r}, {warmup!r}")
    sim = Simulator(hand, device=device)
    stats = []
    for f in range(warmup + frames):
        sim.set_target(fist_pose(hand, 0.5 - 0.5 * np.cos(2.0 * np.pi * f / frames)))
        sim.step()
        if f >= warmup:
            stats.append(sim.stats)
    return {"tets": hand.n_tets, **summarise(stats)}


def grasp_task(hand: Hand, task: str = "pinch", device: str = "cpu", squeeze: float | None = None) -> tuple[PinchLift, Simulator]:
    """The plan of one of :data:`GRASP_TASKS` and a simulator holding its cube, turned to the grip."""
    if task not in GRASP_TASKS:
        raise ValueError(f"task must be one of {', '.join(GRASP_TASKS)}, got {task!r}")
    half, mass, fingers, default_squeeze = GRASP_TASKS[task]
    centre = np.array([0.0, half, GRASP_CENTRE_Z])
    plan = plan_pinch_lift(hand, centre, half, squeeze=default_squeeze if squeeze is None else squeeze, fingers=fingers)
    cube = Box(half_extents=(half,) * 3, mass=mass, position=centre, rotation=(0.0, plan.box_yaw, 0.0), friction=0.8)
    return plan, Simulator(hand, objects=[cube], device=device)


def run_grasp_task(hand: Hand, task: str = "pinch", device: str = "cpu", squeeze: float | None = None) -> tuple[PinchLift, PinchLiftResult]:
    """Plan and run one of :data:`GRASP_TASKS` (approach, close, lift 5 cm, hold 1 s, open)."""
    plan, sim = grasp_task(hand, task, device, squeeze)
    return plan, run_pinch_lift(sim, plan)


def grasp_summary(plan: PinchLift, result: PinchLiftResult) -> dict:
    """:func:`summarise` of the frames with the fingers on the cube (close to open), and the lift, the
    slip in the hold, the largest penetration and the mean grip force in the hold."""
    times = result.times
    grip = [s for t, s in zip(times, result.frame_stats) if plan.close_at <= t < plan.open_at]
    held = [s for t, s in zip(times, result.frame_stats) if plan.hold_at + 0.1 <= t < plan.open_at]
    return {
        **summarise(grip),
        "lift_mm": result.lift * 1e3,
        "slip_mm": result.hold_slip * 1e3,
        "penetration_mm": max(s["max_penetration"] for s in held) * 1e3,
        "grip_force_n": float(np.mean([s["normal_force"] for s in held])),
    }

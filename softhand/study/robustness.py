"""Robustness of grasp outcomes as a measured property: a scene run again with its start moved by
1 nm to 1 um, or with its list of objects permuted, must end the same way.

Each scene is a function ``(hand, variant) -> Outcome``. A variant either moves the scene's object
(the grasped cube, or the swept one) by ``offset`` metres along :data:`OFFSET_DIRECTION` before the
first frame, or adds a still :data:`decoy` ball far from the hand before or after it in the object
list (which changes every summation order of the solve). ``softhand`` itself is deterministic on one
CPU; round-off differs between CPUs and devices, and these variants stand in for that.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from softhand.hand.kinematics import exp_so3, log_so3
from softhand.hand.model import Hand
from softhand.hand.tetmesh import winding_numbers
from softhand.sim.objects import Box, MeshObject, Sphere
from softhand.sim.simulator import Simulator
from softhand.study.bench import GRASP_CENTRE_Z, GRASP_TASKS, grasp_summary
from softhand.study.pinch import plan_pinch_lift, plan_tip_pinch_lift, run_pinch_lift, time_ramp

OFFSETS = (0.0, 1e-9, 1e-8, 1e-7, 1e-6)
"""m: how far each perturbed run moves the scene's object."""
OFFSET_DIRECTION = np.array([0.6, 0.0, 0.8])
"""The horizontal unit direction the object is moved along."""
LIFT_TOLERANCE = 1e-3
"""m: perturbed runs' lifts must agree within this."""


@dataclass(frozen=True)
class Variant:
    """How a run differs from the scene's own: the object moved ``offset`` m, and a decoy ball in the
    object list (``decoy``: ``None``, ``"first"`` or ``"last"``)."""

    offset: float = 0.0
    decoy: str | None = None

    @property
    def label(self) -> str:
        if self.decoy is not None:
            return f"decoy {self.decoy}"
        return "as is" if self.offset == 0.0 else f"moved {self.offset:.0e} m"


VARIANTS = tuple(Variant(offset=o) for o in OFFSETS) + (Variant(decoy="first"), Variant(decoy="last"))


@dataclass(frozen=True)
class Outcome:
    """How one run of a scene ended.

    Attributes:
        scene, variant: what ran.
        result: the scene's verdict (e.g. ``"held+released"``, ``"pushed"``, ``"success"``); runs of one
            scene must agree on it.
        lift_mm: how high the object rose, mm (NaN where the scene lifts nothing).
        unconverged: frames that ended at the Newton budget; frames: frames stepped.
        max_penetration_mm: the deepest contact of any frame, mm.
    """

    scene: str
    variant: str
    result: str
    lift_mm: float
    unconverged: int
    frames: int
    max_penetration_mm: float


def decoy() -> Sphere:
    """A 2 cm, 10 g ball resting on the floor 30 cm from every scene's hand."""
    return Sphere(radius=0.01, mass=0.01, position=(0.3, 0.01, 0.3))


def _objects(body, variant: Variant) -> list:
    if variant.decoy == "first":
        return [decoy(), body]
    if variant.decoy == "last":
        return [body, decoy()]
    return [body]


def _moved(position: np.ndarray, variant: Variant) -> np.ndarray:
    return np.asarray(position, dtype=float) + variant.offset * OFFSET_DIRECTION


def _frame_figures(stats: list[dict]) -> tuple[int, int, float]:
    return (sum(not s["converged"] for s in stats), len(stats), max(s["max_penetration"] for s in stats) * 1e3)


SHAPES = ("box", "mesh", "sphere")
"""What :func:`grasp_scene` grips: the task's cube, the cube given as a triangle mesh, or a ball 2 mm
wider than the cube (the 1 cm pinch's ball is 12 mm across), resting on the floor."""


def grasp_scene(task: str, shape: str = "box", tip: bool = False) -> Callable[[Hand, Variant], Outcome]:
    """A scene of one of :data:`softhand.study.bench.GRASP_TASKS` (approach, close, lift 5 cm, hold 1 s,
    open) with the object ``shape`` (:data:`SHAPES`); ``tip``: a tip pinch (finger ends 2 mm into
    the object, :func:`softhand.study.pinch.plan_tip_pinch_lift`) instead of the pads. The grip is
    planned for the object's own centre and half width. Its verdict joins ``held`` (lifted at least
    4.5 cm, slip under 1 mm in the hold) or ``dropped``, and ``released`` (back on the floor within
    0.5 mm) or ``kept``."""
    if shape not in SHAPES:
        raise ValueError(f"shape must be one of {', '.join(SHAPES)}, got {shape!r}")

    def run(hand: Hand, variant: Variant) -> Outcome:
        half, mass, fingers, squeeze = GRASP_TASKS[task]
        if shape == "sphere":
            half += 0.001
        centre = np.array([0.0, half, GRASP_CENTRE_Z])
        if tip:
            plan = plan_tip_pinch_lift(hand, centre, half)
        else:
            plan = plan_pinch_lift(hand, centre, half, squeeze=squeeze, fingers=fingers)
        where, turn = _moved(centre, variant), (0.0, plan.box_yaw, 0.0)
        if shape == "mesh":
            import trimesh

            body = MeshObject(mesh=trimesh.creation.box(extents=(2.0 * half,) * 3), mass=mass, position=where, rotation=turn)
        elif shape == "sphere":
            body = Sphere(radius=half, mass=mass, position=where)
        else:
            body = Box(half_extents=(half,) * 3, mass=mass, position=where, rotation=turn)
        objects = _objects(body, variant)
        sim = Simulator(hand, objects=objects)
        result = run_pinch_lift(sim, plan, box=objects.index(body))
        g = grasp_summary(plan, result)
        held = result.lift > 0.045 and result.hold_slip < 1e-3
        released = abs(result.final_height - where[1]) < 5e-4
        verdict = f"{'held' if held else 'dropped'}+{'released' if released else 'kept'}"
        name = f"{'tip ' if tip else ''}{task}{'' if shape == 'box' else f' ({shape})'}"
        return Outcome(name, variant.label, verdict, g["lift_mm"], *_frame_figures(result.frame_stats))

    return run


SET_DOWN_CARRY = 0.07
"""m along +x that :func:`set_down_scene` carries the pinched cube, over the big cube's centre."""


def set_down_scene(hand: Hand, variant: Variant) -> Outcome:
    """The 1 cm, 5 g cube pinched and lifted 5 cm (as in the pinch scene), carried 7 cm over a 3 cm,
    100 g cube, lowered until the lowest finger end reaches the big cube's top, let go (it drops the
    last millimetres), and the hand raised 5 cm. Verdict ``stacked`` (the small cube comes to rest
    on the big one: its bottom within 0.5 mm of the big cube's top, its centre over the top face) or
    ``fell`` (anywhere else). The variant moves the small cube."""
    half, mass, fingers, squeeze = GRASP_TASKS["pinch"]
    big_half = 0.015
    centre = np.array([0.0, half, GRASP_CENTRE_Z])
    plan = plan_pinch_lift(hand, centre, half, squeeze=squeeze, fingers=fingers)
    small = Box(half_extents=(half,) * 3, mass=mass, position=_moved(centre, variant), rotation=(0.0, plan.box_yaw, 0.0))
    big_centre = centre + [SET_DOWN_CARRY, big_half - half, 0.0]
    big = Box(half_extents=(big_half,) * 3, mass=0.1, position=big_centre)
    objects = _objects(small, variant) + [big]
    k = objects.index(small)
    # The pinching finger ends reach below the small cube's bottom: they, not the cube, meet the top first.
    below = max(0.0, centre[1] - half - float(hand.fingertips(plan.pinched)[:, 1].min()))
    lower = plan.lift - 2.0 * big_half - below
    carry_at, lower_at, open_at, raise_at, end = plan.hold_at, plan.hold_at + 0.6, plan.hold_at + 1.0, plan.hold_at + 1.2, plan.hold_at + 2.2

    def target(t: float) -> np.ndarray:
        if t < carry_at:
            return plan.target(t)
        q = plan.pinched + (plan.opened - plan.pinched) * time_ramp(t, open_at, raise_at)
        q[0] += SET_DOWN_CARRY * time_ramp(t, carry_at, lower_at)
        q[1] += plan.lift - lower * time_ramp(t, lower_at, open_at) + plan.lift * time_ramp(t, raise_at, raise_at + 0.4)
        return q

    sim = Simulator(hand, objects=objects)
    sim.reset(target(0.0))
    start, highest, stats = sim.object_transforms()[k, 1, 3], 0.0, []
    for f in range(int(round(end / sim.dt))):
        sim.set_target(target(f * sim.dt))
        sim.step()
        stats.append(sim.stats)
        highest = max(highest, sim.object_transforms()[k, 1, 3])
    p = sim.object_transforms()[k, :3, 3]
    top = big_centre[1] + big_half
    on_top = abs(p[1] - half - top) < 5e-4 and np.all(np.abs(p[[0, 2]] - big_centre[[0, 2]]) < big_half)
    return Outcome("set down on a cube", variant.label, "stacked" if on_top else "fell", (highest - start) * 1e3, *_frame_figures(stats))


SWEEP_SPEED = 2.0
"""m/s of the palm-first sweep."""


def sweep_scene(hand: Hand, variant: Variant) -> Outcome:
    """The hand, fingers down and palm first, sweeps 15 cm at 2 m/s (22 mm a frame) over a 1 cm cube
    standing where the middle finger passes. Verdict ``pushed`` (the cube's centre never inside the
    hand, and carried along) or ``swallowed`` / ``left``."""
    turn = exp_so3(np.array([-np.pi / 2.0, 0.0, 0.0]))
    rest = hand.rest_vertices @ turn.T
    q = hand.zero_pose()
    q[3:6] = log_so3(turn)
    q[0:3] = [0.0, 0.002 - rest[:, 1].min(), -0.05 - rest[:, 2].max()]
    half = 0.005
    cube = Box(half_extents=(half,) * 3, mass=0.005, position=_moved([hand.fingertips(q)[2][0], half, 0.0], variant))
    objects = _objects(cube, variant)
    k = objects.index(cube)
    sim = Simulator(hand, objects=objects)
    sim.reset(q)
    travel, z0 = 0.15, q[2]
    inside, stats = 0.0, []
    for f in range(int((travel / SWEEP_SPEED + 0.1) / sim.dt)):
        target = q.copy()
        target[2] = z0 + SWEEP_SPEED * min(f * sim.dt, travel / SWEEP_SPEED)
        sim.set_target(target)
        sim.step()
        stats.append(sim.stats)
        centre = sim.object_transforms()[k, :3, 3]
        inside = max(inside, float(winding_numbers([centre], sim.vertices(), hand.surface_faces)[0]))
    verdict = "swallowed" if inside >= 0.5 else ("pushed" if centre[2] > half else "left")
    return Outcome("sweep 2 m/s", variant.label, verdict, float("nan"), *_frame_figures(stats))


def study_scene(length: float, task: str = "fine", strategy: str = "ours") -> Callable[[Hand, Variant], Outcome]:
    """One trial of the quick study (``softhand experiment --quick``) for the user of hand ``length``
    (m): the cube's start moved by the variant's offset (a decoy is not possible here: the trial
    builds its own one-cube scene). Verdict: the trial's attempts' outcomes and ``success`` or
    ``failure``."""
    from softhand.study.experiment import trial_rng
    from softhand.study.scenario import make_task, make_user, user_grip
    from softhand.study.trial import run_trial

    def run(hand: Hand, variant: Variant) -> Outcome:
        if variant.decoy is not None:
            raise ValueError("variant: the study's trial takes no decoy")
        user = make_user(length)
        base = make_task(task)
        grip = user_grip(hand, user, base)
        start = _moved([base.start[0], 0.0, base.start[1]], variant)
        moved = dataclasses.replace(base, start=(float(start[0]), float(start[2])))
        result = run_trial(hand, user, moved, strategy, rng=trial_rng(0, length, task, 0), grip=grip)
        verdict = f"{'+'.join(result.outcomes)}: {'success' if result.success else 'failure'}"
        unconverged = int(np.count_nonzero(~result.converged))
        return Outcome(f"study {task} {length:.3f} m {strategy}", variant.label, verdict, result.max_lift_mm, unconverged,
                       len(result.converged), result.max_penetration_mm)  # fmt: skip

    return run


def run_scene(hand: Hand, scene: Callable[[Hand, Variant], Outcome], variants: Sequence[Variant] = VARIANTS) -> list[Outcome]:
    """Every variant of one scene."""
    return [scene(hand, v) for v in variants]


def agree(outcomes: Sequence[Outcome]) -> bool:
    """True when the runs of one scene end alike: one verdict, lifts within :data:`LIFT_TOLERANCE`."""
    lifts = np.array([o.lift_mm for o in outcomes])
    lifts = lifts[np.isfinite(lifts)]
    spread = float(np.ptp(lifts)) if lifts.size else 0.0
    return len({o.result for o in outcomes}) == 1 and spread <= LIFT_TOLERANCE * 1e3

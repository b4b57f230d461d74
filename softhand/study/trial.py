"""One simulated trial of the pick-and-drop task (:mod:`softhand.study.scenario`): the user's tracked frames
are retargeted, simulated with full contact and optionally recorded to USD; each attempt is then judged
(success, not gripped, dropped, missed, not released), with the grasp gap, slips and penetration.
"""

from __future__ import annotations

import contextlib
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from softhand.hand.kinematics import log_so3, tips_of_transforms
from softhand.hand.model import Hand
from softhand.io.usd import UsdRecorder
from softhand.retarget.retargeter import STRATEGIES, Retargeter
from softhand.sim.objects import Box
from softhand.sim.simulator import Simulator
from softhand.study.pinch import carried_pads
from softhand.study.scenario import (
    HOLDING_PHASES,
    RELEASED_PHASES,
    PickAndDropTask,
    SyntheticUser,
    UserGrip,
    plan_attempt,
    tracked_frames,
    user_grip,
)

TRIAL_DT = 1.0 / 90.0  # s: one simulated frame per tracked frame

LIFTED = 0.005
"""m: the cube counts as lifted once its lowest point is this high above the floor."""
IN_HAND_MARGIN = 0.01
"""m: the cube is in the hand while its centre is within its half diagonal plus this of the simulated
pads' midpoint and it is off the floor."""
DROP_CLEARANCE = 0.01
"""m: a lifted cube that leaves the hand while the user means its bottom to be at least this high is
dropped (lower down, a cube sagging onto the floor during the lowering is only a slip)."""
SLIP_DISTANCE, SLIP_ANGLE = 0.003, np.radians(15.0)
"""A hold slips when the cube moves this far (m) or turns this much (rad) relative to the palm."""
AT_REST_SPEED, ON_FLOOR = 0.02, 0.0015
"""m/s and m: the cube is at rest when slower than this, on the floor when its lowest point is lower."""
OUTCOMES = ("success", "not_gripped", "dropped", "missed", "not_released")
"""How an attempt ends: at B; never lifted; lifted and lost before the release; let go but resting
away from B; still in the hand or moving at the end."""


@dataclass
class TrialResult:
    """One pick-and-drop trial: the per-trial metrics and per-frame records (SI units unless named).

    Attributes:
        strategy, task: the retargeting strategy and the task's name.
        hand_length: the user's hand length, m.
        scale: the retargeter's scale s.
        success: the cube was let go and rests within ``success_radius`` of B at the end.
        time_s: from the first frame to the moment the cube came to rest at B for good, s (NaN unless
            success).
        grasp_gap_mm: median over the holding phases (lift, carry, lower) of the distance between the
            simulated thumb and index pads minus the cube's size, mm (negative: the pads press into
            it; the fingertip points of a pad pinch sit a finger radius beyond the faces, so the pads
            are the measure of the grip).
        max_penetration_mm: the largest skin-object penetration of any frame, mm.
        pad_opposition_deg: median over the holding phases of the angle between the thumb pad's
            normal and the reversed index pad's normal (0: the pads face each other), degrees.
        drops: holds that lost the cube in the air before the user let go (:data:`DROP_CLEARANCE`).
        slips: holds in which the cube moved (> 3 mm) or turned (> 15 deg) relative to the palm.
        attempts: attempts made (the user tries again after a failed one, up to ``max_attempts``).
        outcomes: per attempt, one of :data:`OUTCOMES`.
        max_lift_mm: the highest the cube's lowest point rose above the floor, mm.
        max_grip_turn_deg: the most the cube turned relative to the palm while in the hand, degrees.
        final_distance_mm: horizontal distance of the cube's centre from B at the end, mm.
        wall_seconds: wall time of the trial, s.
        time, attempt, phase: (F,) per frame: time (s), attempt index, phase name.
        cube_position: (F, 3) the cube's centre, m; cube_rotation: (F, 3, 3).
        grip_centre: (F, 3) where the user means the gripped cube's centre to be, m.
        sim_pads, pad_normals: (F, 2, 3) the simulated thumb and index pads (m) and their normals.
        target_pads: (F, 2, 3) the pads of the target pose, m.
        sim_tips, virtual_tips: (F, 2, 3) thumb and index fingertips of the simulated hand and the
            scaled tracked ones (the retargeting's features), m.
        palm_rotation: (F, 3, 3) the simulated palm bone's orientation.
        penetration: (F,) m; step_seconds: (F,) wall time of each simulation step, s.
        converged: (F,) whether each frame met the Newton tolerance (``Simulator.stats``).
    """

    strategy: str
    task: str
    hand_length: float
    scale: float
    success: bool
    time_s: float
    grasp_gap_mm: float
    max_penetration_mm: float
    pad_opposition_deg: float
    drops: int
    slips: int
    attempts: int
    outcomes: tuple[str, ...]
    max_lift_mm: float
    max_grip_turn_deg: float
    final_distance_mm: float
    wall_seconds: float
    time: np.ndarray = field(repr=False)
    attempt: np.ndarray = field(repr=False)
    phase: np.ndarray = field(repr=False)
    cube_position: np.ndarray = field(repr=False)
    cube_rotation: np.ndarray = field(repr=False)
    grip_centre: np.ndarray = field(repr=False)
    sim_pads: np.ndarray = field(repr=False)
    pad_normals: np.ndarray = field(repr=False)
    target_pads: np.ndarray = field(repr=False)
    sim_tips: np.ndarray = field(repr=False)
    virtual_tips: np.ndarray = field(repr=False)
    palm_rotation: np.ndarray = field(repr=False)
    penetration: np.ndarray = field(repr=False)
    step_seconds: np.ndarray = field(repr=False)
    converged: np.ndarray = field(repr=False)

    @property
    def pad_gap(self) -> np.ndarray:
        """(F,) the distance between the simulated thumb and index pads, m."""
        return np.linalg.norm(self.sim_pads[:, 1] - self.sim_pads[:, 0], axis=1)


class _FrameLog:
    """Per-frame records of a trial, appended after each step."""

    def __init__(self) -> None:
        self.rows: dict[str, list] = {}

    def append(self, **values) -> None:
        for k, v in values.items():
            self.rows.setdefault(k, []).append(v)

    def __len__(self) -> int:
        return len(self.rows.get("time", ()))

    def arrays(self, start: int = 0) -> dict[str, np.ndarray]:
        return {k: np.asarray(v[start:]) for k, v in self.rows.items()}


def _lowest_point(task: PickAndDropTask, rotation: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Height (m) of the cube's lowest corner for (..., 3, 3) rotations and (..., 3) centres."""
    return centre[..., 1] - 0.5 * task.cube_size * np.abs(rotation[..., 1, :]).sum(axis=-1)


class _AttemptReview:
    """What one attempt did to the cube: lifted, held, dropped, slipped, came to rest at B."""

    def __init__(self, task: PickAndDropTask, frames: dict[str, np.ndarray], dt: float) -> None:
        pos, rot, phase = frames["cube_position"], frames["cube_rotation"], frames["phase"]
        lowest = _lowest_point(task, rot, pos)
        pinch = frames["sim_pads"].mean(axis=1)
        reach = 0.5 * np.sqrt(3.0) * task.cube_size + IN_HAND_MARGIN
        in_hand = (lowest > ON_FLOOR) & (np.linalg.norm(pos - pinch, axis=1) < reach)
        holding = np.isin(phase, HOLDING_PHASES)
        released = np.isin(phase, RELEASED_PHASES)
        self.lift = float(max(lowest.max(initial=0.0), 0.0))
        lifted = holding & (lowest > LIFTED)
        self.lifted = bool(lifted.any())
        aloft = frames["grip_centre"][:, 1] - 0.5 * task.cube_size > DROP_CLEARANCE
        after_lift = np.cumsum(lifted) > 0
        self.dropped = bool(np.any(holding & after_lift & aloft & ~in_hand))
        # Motion in the grip: the cube's pose in the palm's frame, from the first lifted frame on.
        held = np.flatnonzero(holding & in_hand & (lowest > LIFTED))
        self.slipped, self.grip_turn = False, 0.0
        if len(held):
            palm = frames["palm_rotation"][held]
            local_pos = np.einsum("fji,fj->fi", palm, pos[held] - pinch[held])
            local_rot = np.einsum("fji,fjk->fik", palm, rot[held])
            moved = np.linalg.norm(local_pos - local_pos[0], axis=1).max()
            turned = max(np.linalg.norm(log_so3(local_rot[0].T @ R)) for R in local_rot)
            self.grip_turn = float(turned)
            self.slipped = bool(moved > SLIP_DISTANCE or turned > SLIP_ANGLE)
        speed = np.r_[np.inf, np.linalg.norm(np.diff(pos, axis=0), axis=1) / dt]
        goal = np.array([task.goal[0], task.goal[1]])
        off_goal = np.linalg.norm(pos[:, [0, 2]] - goal, axis=1)
        resting = released & (lowest < ON_FLOOR) & (speed < AT_REST_SPEED)
        at_goal = resting & (off_goal < task.success_radius)
        self.final_distance = float(off_goal[-1])
        self.at_rest = bool(resting[-1])
        self.success = bool(at_goal[-1])
        # The cube came to rest at B for good at the start of the last run of at-goal frames.
        self.rest_frame = len(at_goal) - int(np.argmin(at_goal[::-1])) if not at_goal.all() else 0
        if not self.lifted:
            self.outcome = "success" if self.success else "not_gripped"
        elif self.success:
            self.outcome = "success"
        elif self.dropped:
            self.outcome = "dropped"
        elif not self.at_rest:
            self.outcome = "not_released"
        else:
            self.outcome = "missed"


def run_trial(
    hand: Hand,
    user: SyntheticUser,
    task: PickAndDropTask,
    strategy: str,
    device: str = "cpu",
    recorder_path=None,
    rng: np.random.Generator | None = None,
    max_attempts: int = 2,
    grip: UserGrip | None = None,
    max_frames: int | None = None,
    progress: bool = False,
) -> TrialResult:
    """Simulate one pick-and-drop trial of ``user`` with the retargeting ``strategy`` (full contact).

    The retargeter is calibrated on the user's open palm; each tracked frame is retargeted, set as the
    simulator's target and stepped (one frame per tracked frame, ``dt`` = 1/90 s); the first frame
    places the simulated hand at its target's root, fingers flat, above the cube. With
    ``recorder_path`` (.usda / .usdc) the trial is written to USD (tracked joints and target included).
    ``rng`` draws the user's timing, tracker noise and jitter (seed it for a reproducible trial).
    ``grip`` is the user's :class:`UserGrip` for this task and hand (None: fitted here, a few seconds;
    pass it to reuse it across strategies and trials). ``max_frames`` cuts the trial short after that
    many frames (a quick look; the cut attempt is judged as it stands). ``progress`` shows a bar of
    the frames simulated (tqdm, on stderr).
    """
    if not isinstance(hand, Hand):
        raise ValueError(f"hand must be a softhand.Hand, got {type(hand).__name__}")
    if not isinstance(user, SyntheticUser):
        raise ValueError(f"user must be a softhand.study.scenario.SyntheticUser, got {type(user).__name__}")
    if user.hand.side != hand.side:
        raise ValueError(f"user: a {user.hand.side} hand cannot steer the {hand.side} simulated hand in this task")
    if not isinstance(task, PickAndDropTask):
        raise ValueError(f"task must be a softhand.study.scenario.PickAndDropTask, got {type(task).__name__}")
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {', '.join(map(repr, STRATEGIES))}, got {strategy!r}")
    if int(max_attempts) < 1:
        raise ValueError(f"max_attempts must be at least 1, got {max_attempts!r}")
    if max_frames is not None and (isinstance(max_frames, bool) or int(max_frames) < 1):
        raise ValueError(f"max_frames must be a positive number of frames or None, got {max_frames!r}")
    if grip is not None and not isinstance(grip, UserGrip):
        raise ValueError(f"grip must be a softhand.study.scenario.UserGrip or None, got {type(grip).__name__}")
    rng = np.random.default_rng() if rng is None else rng
    wall_start = time.perf_counter()
    rt = Retargeter(hand, strategy, device=device)
    scale = rt.calibrate(user.hand.tracked(user.hand.open_pose()))
    grip = user_grip(hand, user, task) if grip is None else grip
    if abs(grip.scale - scale) > 1e-9 * scale:
        raise ValueError(f"grip: fitted for scale {grip.scale:.6f}, but this user and hand calibrate to {scale:.6f}")
    half = 0.5 * task.cube_size
    cube = Box(half_extents=(half, half, half), mass=task.cube_mass, position=task.cube_centre_start,
               friction=task.friction)  # fmt: skip
    sim = Simulator(hand, objects=[cube], friction=task.friction, dt=TRIAL_DT, device=device)
    log = _FrameLog()
    reviews: list[_AttemptReview] = []
    start_point, start_time = None, 0.0
    recording = UsdRecorder(recorder_path, sim) if recorder_path is not None else contextlib.nullcontext()
    bar = tqdm(total=0, desc="simulate", unit="frame", file=sys.stderr, disable=not progress)
    with recording as recorder, bar:  # the recording is closed on an error or Ctrl-C too: the frames so far are kept
        for attempt in range(int(max_attempts)):
            cube_pose = sim.object_transforms()[0]
            plan = plan_attempt(user, grip, task, cube_pose[:3, 3], cube_pose[:3, :3], rng, start_point)
            times, frames = tracked_frames(user, plan, sim.dt, rng, start_time)
            bar.total += len(times) if max_frames is None else min(len(times), max_frames - len(log))
            bar.refresh()
            first = len(log)
            for t, tracked in zip(times, frames):
                if max_frames is not None and len(log) >= max_frames:
                    break
                q = rt.retarget(tracked)
                if sim.frame == 0:
                    sim.reset(q)
                sim.set_target(q)
                sim.step()
                if recorder is not None:
                    recorder.record(tracked=tracked, target=q)
                bar.update()
                bones = sim.bone_transforms()
                cube_pose = sim.object_transforms()[0]
                pads, normals = carried_pads(hand, bones)
                wrist = tracked.wrist
                log.append(
                    time=t, attempt=attempt, phase=plan.phase_at(t - start_time),
                    cube_position=cube_pose[:3, 3], cube_rotation=cube_pose[:3, :3],
                    grip_centre=plan.centre_at(t - start_time)[0], sim_pads=pads, pad_normals=normals, target_pads=carried_pads(hand, hand.bone_transforms(q))[0],
                    sim_tips=tips_of_transforms(hand.skeleton, bones)[:2],
                    virtual_tips=wrist + scale * (tracked.fingertips[:2] - wrist),
                    palm_rotation=bones[0, :3, :3], penetration=sim.stats["max_penetration"],
                    step_seconds=sim.stats["seconds"], converged=sim.stats["converged"],
                )  # fmt: skip
            review = _AttemptReview(task, log.arrays(first), sim.dt)
            reviews.append(review)
            if review.success or not review.at_rest or (max_frames is not None and len(log) >= max_frames):
                break  # done, or the cube is not lying still anywhere to be picked up again
            start_point, start_time = plan.centres[-1], float(times[-1] + sim.dt)
    return _result(user, task, strategy, scale, sim.dt, log.arrays(), reviews, time.perf_counter() - wall_start)


def _result(user: SyntheticUser, task: PickAndDropTask, strategy: str, scale: float, dt: float,
            frames: dict[str, np.ndarray], reviews: list[_AttemptReview], wall_seconds: float) -> TrialResult:  # fmt: skip
    last = reviews[-1]
    last_start = int(np.argmax(frames["attempt"] == len(reviews) - 1))
    time_s = (last_start + last.rest_frame + 1) * dt if last.success else float("nan")
    holding = np.isin(frames["phase"], HOLDING_PHASES)
    pads, normals = frames["sim_pads"][holding], frames["pad_normals"][holding]
    gap = np.linalg.norm(pads[:, 1] - pads[:, 0], axis=1) - task.cube_size
    opposition = np.arccos(np.clip(-np.einsum("fi,fi->f", normals[:, 0], normals[:, 1]), -1.0, 1.0))
    return TrialResult(
        strategy=strategy,
        task=task.name,
        hand_length=user.length,
        scale=float(scale),
        success=last.success,
        time_s=float(time_s),
        grasp_gap_mm=float(np.median(gap) * 1e3) if holding.any() else float("nan"),
        max_penetration_mm=float(frames["penetration"].max() * 1e3),
        pad_opposition_deg=float(np.degrees(np.median(opposition))) if holding.any() else float("nan"),
        drops=sum(r.dropped for r in reviews),
        slips=sum(r.slipped for r in reviews),
        attempts=len(reviews),
        outcomes=tuple(r.outcome for r in reviews),
        max_lift_mm=max(r.lift for r in reviews) * 1e3,
        max_grip_turn_deg=float(np.degrees(max(r.grip_turn for r in reviews))),
        final_distance_mm=last.final_distance * 1e3,
        wall_seconds=float(wall_seconds),
        **frames,
    )

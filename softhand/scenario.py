"""The paper's pick-and-drop task (§4) with a synthetic tracked user, simulated one trial at a time.

A user pinches a cube with thumb and index at A on the floor, lifts it, carries it to B and drops it
there (paper Fig. 4: a 6 cm cube for gross and a 1 cm cube for fine manipulation). Here the user is a
:class:`~softhand.tracking_synthetic.SyntheticHand` of their own length and proportions (OpenXR joints,
mobile metacarpals, oblique axes), moved along a reach–pinch–lift–carry–drop trajectory in that hand's
own joint space; its joints go through a noisy tracker, the :class:`~softhand.retarget.Retargeter` and
the full-contact :class:`~softhand.simulator.Simulator`.

Modelling choices (the same for both strategies: the user does not know which one runs):

* **The grip the user sees.** In VR the user holds no physical cube: they shape their hand until the
  *virtual* hand grips the cube. The virtual grip is a pad-to-pad pinch of the simulated hand
  (:func:`softhand.pinch.plan_pinch_lift`: thumb and index pads facing each other across the cube,
  each ``squeeze`` inside its face, default 3.5 mm as in the pinch benchmark; the other fingers
  curled away). Pressing the rounded finger ends together instead wedges a small cube out, in the
  simulation as in reality, so a user who watches the virtual hand uses its pads.
* **Visual guidance with a scaled hand.** The retargeter scales the tracked hand about its wrist by
  ``s = simulated size / user size`` (its calibration), so the user's model of the virtual hand is
  their own hand scaled by ``s``. The user poses their own hand (wrist, palm orientation and every
  joint, within their ranges) so that this scaled hand overlays the virtual pinch: thumb and index
  tips on the virtual hand's tips (weight 1000), the other joints as near as their morphology allows
  (weight 1). Their own thumb-index gap is therefore about 1/s of the virtual one, and their wrist
  sits where the scaled pinch lands on the cube. "ours" reproduces the scaled fingertips (to < 0.1 mm);
  under "naive" the simulated fingers land elsewhere and the user does not correct for it within an
  attempt.
* **Retries.** After an attempt in which the cube does not end at B, the user (who sees the virtual
  cube) goes back to where it lies and tries again, up to ``max_attempts``; time to completion counts
  from the start of the first attempt.
* **Tracker.** Each joint gets Gaussian noise of ``tracker_noise`` m per coordinate per frame; each
  frame samples the user's motion at its nominal time plus Gaussian ``frame_jitter`` s; each phase of
  the motion lasts its nominal duration times a factor uniform in ``1 +- timing_variation``.

Masses: the 1 cm cube weighs 5 g (the pinch benchmark's cube), the 6 cm cube 30 g (a light box,
139 kg/m^3, like balsa or a cardboard box): thumb and index must hold it by friction alone.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .hand import Hand, load_hand
from .kinematics import axis_angle_matrix, exp_so3, log_so3
from .objects import Box
from .pinch import PinchLift, pad_frames, plan_pinch_lift
from .retarget import STRATEGIES, Retargeter
from .simulator import Simulator
from .tracking import TIP_ROWS, TrackedHand
from .tracking_synthetic import SYNTHETIC_DOF_NAMES, SyntheticHand, varied_proportions
from .usd import UsdRecorder

PHASES = ("hover", "reach", "close", "lift", "carry", "lower", "release", "retreat", "settle")
"""The phases of one attempt, in order (an attempt after the first starts with ``return``)."""
RETURN_PHASE = "return"
HOLDING_PHASES = ("lift", "carry", "lower")
"""Phases in which the user means to hold the cube."""
RELEASED_PHASES = ("release", "retreat", "settle")

READY_POSE_DEG = {
    # The user's pinch-ready hand, where their pose fit starts: thumb opposed, index half curled,
    # the other fingers curled away (as softhand.pinch.curled_start for the simulated hand).
    "thumb_cmc_abduction": 35, "thumb_cmc_flexion": 15, "thumb_mcp_flexion": 15, "thumb_ip_flexion": 15,
    "index_mcp_flexion": 40, "index_pip_flexion": 40, "index_dip_flexion": 20,
    "middle_mcp_flexion": 60, "middle_pip_flexion": 80, "middle_dip_flexion": 50,
    "ring_mcp_flexion": 65, "ring_pip_flexion": 85, "ring_dip_flexion": 50,
    "pinky_mcp_flexion": 70, "pinky_pip_flexion": 85, "pinky_dip_flexion": 50,
}  # fmt: skip
AIM_TIP_WEIGHT = 1000.0
"""Weight of the thumb and index tips against 1 for each other joint when the user overlays their
scaled hand on the virtual grip (they watch the fingertips that pinch)."""
AIM_REGULARISATION = 1e-3
"""m per rad of pull toward the ready pose in that fit (keeps joints the overlay does not fix natural)."""


# --- the task -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Timing:
    """Nominal duration of each phase of an attempt, seconds (see :data:`PHASES`).

    ``hover`` holds the open hand above the cube while the simulated fingers curl from the flat rest
    pose; ``return_`` (attempts after the first) moves back above the cube.
    """

    hover: float = 0.35
    reach: float = 0.45
    close: float = 0.3
    lift: float = 0.35
    carry: float = 0.6
    lower: float = 0.3
    release: float = 0.2
    retreat: float = 0.3
    settle: float = 0.4
    return_: float = 0.6

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"timing.{name} must be a positive duration in seconds, got {value!r}")


@dataclass(frozen=True)
class PickAndDropTask:
    """Pick a cube at A on the floor (y = 0) with thumb and index, carry it to B and drop it there.

    Attributes:
        name: ``"fine"`` or ``"gross"`` (or any label).
        cube_size: edge length, m.
        cube_mass: kg.
        start, goal: A and B as (x, z) on the floor, m; the cube starts centred on A, axis-aligned.
        lift_height: how high the user lifts the cube's bottom for the carry, m.
        drop_height: height of the cube's bottom above the floor when the user lets go, m.
        approach_height: height of the grip's centre above the cube's top where the reach starts
            and the retreat ends, m.
        open_clearance: how far outside the cube's faces the open pads are, m.
        success_radius: the cube's centre must rest within this horizontal distance of B, m.
        friction: Coulomb coefficient of the cube with the skin and the floor.
        timing: the nominal phase durations.
    """

    name: str
    cube_size: float
    cube_mass: float
    start: tuple[float, float] = (-0.06, 0.0)
    goal: tuple[float, float] = (0.06, 0.0)
    lift_height: float = 0.03
    drop_height: float = 0.005
    approach_height: float = 0.06
    open_clearance: float = 0.008
    success_radius: float = 0.01
    friction: float = 0.8
    timing: Timing = field(default_factory=Timing)

    def __post_init__(self) -> None:
        for name in ("cube_size", "cube_mass", "lift_height", "approach_height", "open_clearance", "success_radius"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive number (SI units), got {value!r}")
        if not (np.isfinite(self.drop_height) and 0.0 <= self.drop_height < self.lift_height):
            raise ValueError(f"drop_height must be in [0, lift_height), got {self.drop_height!r}")
        if not (np.isfinite(self.friction) and self.friction >= 0.0):
            raise ValueError(f"friction must be a non-negative number, got {self.friction!r}")
        for name in ("start", "goal"):
            xz = np.asarray(getattr(self, name), dtype=np.float64)
            if xz.shape != (2,) or not np.all(np.isfinite(xz)):
                raise ValueError(f"{name} must be 2 finite numbers (x, z) in metres, got {getattr(self, name)!r}")
        if not isinstance(self.timing, Timing):
            raise ValueError(f"timing must be a softhand.scenario.Timing, got {type(self.timing).__name__}")

    def floor_point(self, xz, height: float = 0.0) -> np.ndarray:
        """(3,) the point ``height`` m above the floor point (x, z)."""
        return np.array([xz[0], height, xz[1]], dtype=np.float64)

    @property
    def cube_centre_start(self) -> np.ndarray:
        """(3,) the cube's centre at rest on A, m."""
        return self.floor_point(self.start, 0.5 * self.cube_size)


TASKS = {
    "fine": PickAndDropTask("fine", cube_size=0.01, cube_mass=0.005),
    "gross": PickAndDropTask("gross", cube_size=0.06, cube_mass=0.03),
}
"""The paper's two manipulation conditions: a 1 cm cube (fine) and a 6 cm cube (gross)."""


def make_task(name: str, **changes) -> PickAndDropTask:
    """The task ``"fine"`` or ``"gross"`` of :data:`TASKS`, with any field changed (e.g. ``timing``)."""
    if name not in TASKS:
        raise ValueError(f"task must be one of {', '.join(map(repr, TASKS))}, got {name!r}")
    return replace(TASKS[name], **changes)


def reference_centre(task: PickAndDropTask) -> np.ndarray:
    """(3,) where grips are planned: the cube's centre standing at the world origin, m."""
    return np.array([0.0, 0.5 * task.cube_size, 0.0])


def virtual_grip(hand: Hand, task: PickAndDropTask, squeeze: float) -> PinchLift:
    """The simulated hand's pad pinch of the task's cube standing at :func:`reference_centre` (its
    ``opened`` and ``pinched`` poses and horizontal grip ``axis``): what the user means the virtual hand
    to do. The pads close to ``cube_size - 2 squeeze`` apart and open ``open_clearance`` outside."""
    half = 0.5 * task.cube_size
    return plan_pinch_lift(hand, reference_centre(task), half, squeeze=squeeze, clearance=task.open_clearance)


# --- the user -----------------------------------------------------------------------------------
@dataclass
class SyntheticUser:
    """A tracked user: their hand, how hard they pinch, and their tracker's noise.

    Attributes:
        hand: the user's own hand (its length, proportions and kinematics).
        squeeze: how far inside each cube face the user means the virtual pads to close, m.
        tracker_noise: standard deviation of each tracked joint coordinate per frame, m.
        frame_jitter: standard deviation of each frame's sampling time, s.
        timing_variation: each phase lasts its nominal time times uniform(1 - v, 1 + v).
    """

    hand: SyntheticHand
    squeeze: float = 0.0035
    tracker_noise: float = 0.0003
    frame_jitter: float = 0.003
    timing_variation: float = 0.15

    def __post_init__(self) -> None:
        if not isinstance(self.hand, SyntheticHand):
            raise ValueError(f"hand must be a softhand SyntheticHand, got {type(self.hand).__name__}")
        for name in ("squeeze", "tracker_noise", "frame_jitter"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a non-negative number (SI units), got {value!r}")
        if not (np.isfinite(self.timing_variation) and 0.0 <= self.timing_variation < 1.0):
            raise ValueError(f"timing_variation must be in [0, 1), got {self.timing_variation!r}")

    @property
    def length(self) -> float:
        """The user's hand length, m."""
        return self.hand.length

    def ready_pose(self) -> np.ndarray:
        """The pinch-ready hand at the origin (:data:`READY_POSE_DEG`)."""
        pose = self.hand.open_pose()
        for name, deg in READY_POSE_DEG.items():
            pose[SYNTHETIC_DOF_NAMES.index(name)] = np.radians(deg)
        return pose

    def overlay(self, target: TrackedHand, scale: float, start: np.ndarray, iterations: int = 200) -> np.ndarray:
        """The user's pose whose hand, scaled by ``scale`` about its wrist, best overlays ``target``
        (the 21 joints of the virtual hand; thumb and index tips weighted :data:`AIM_TIP_WEIGHT`).

        Levenberg–Marquardt from ``start`` (its root translation is not used) on the root rotation and
        joint angles: numerical derivatives, joints held at the user's range limits when pushed past
        them, the wrist at the weighted best place for each rotation and set of angles.
        """
        weights = np.ones(len(target.joints))
        weights[TIP_ROWS[:2]] = AIM_TIP_WEIGHT
        row_weight = np.sqrt(weights)[:, None]
        goal = target.joints
        ready = self.ready_pose()
        lo, hi = self.hand._ranges()

        def placed(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            at_origin = pose.copy()
            at_origin[:3] = 0.0
            local = scale * self.hand.tracked(at_origin).joints  # the wrist is the origin
            wrist = weights @ (goal - local) / weights.sum()
            at_origin[:3] = wrist
            return at_origin, wrist + local

        def residual(x: np.ndarray) -> np.ndarray:
            pose = np.r_[0.0, 0.0, 0.0, x]
            return np.concatenate([(row_weight * (placed(pose)[1] - goal)).ravel(),
                                   AIM_REGULARISATION * (pose - ready)[6:]])  # fmt: skip

        x_lo, x_hi = np.r_[[-np.inf] * 3, lo], np.r_[[np.inf] * 3, hi]
        x = np.clip(np.asarray(start, dtype=np.float64)[3:], x_lo, x_hi)
        damping = 1e-6
        for _ in range(iterations):
            r = residual(x)
            J = np.empty((len(r), len(x)))
            for j in range(len(x)):
                probe = x.copy()
                probe[j] += 1e-7
                J[:, j] = (residual(probe) - r) / 1e-7
            JTJ, JTr = J.T @ J, J.T @ r
            # Joints at a range limit that the descent direction pushes further out are held there.
            free = ~(((x <= x_lo) & (JTr > 0.0)) | ((x >= x_hi) & (JTr < 0.0)))
            A, g = JTJ[np.ix_(free, free)], JTr[free]
            while damping < 1e3:  # raise the damping until the cost falls
                trial = x.copy()
                trial[free] -= np.linalg.solve(A + damping * np.diag(np.diag(A) + 1e-12), g)
                trial = np.clip(trial, x_lo, x_hi)
                cost = residual(trial) @ residual(trial)
                if cost < r @ r:
                    break
                damping *= 10.0
            else:
                break
            done = r @ r - cost < 1e-10 * (r @ r)
            x, damping = trial, max(damping / 10.0, 1e-9)
            if done:
                break
        return placed(np.r_[0.0, 0.0, 0.0, x])[0]


@dataclass(frozen=True)
class UserGrip:
    """A user's open and closed hand for one task, at :func:`reference_centre` (their own poses,
    ``SYNTHETIC_DOF_NAMES``), and the virtual grip they overlay (``virtual``; its ``axis`` is the
    horizontal thumb-to-index direction)."""

    opened: np.ndarray
    closed: np.ndarray
    virtual: PinchLift
    scale: float


def fit_user_grip(user: SyntheticUser, hand: Hand, virtual: PinchLift, scale: float) -> UserGrip:
    """The user's hands that overlay (scaled by ``scale``) the simulated hand's pinched and opened
    poses of ``virtual`` (:meth:`SyntheticUser.overlay`), the closed one first."""
    start = user.ready_pose()
    start[:6] = virtual.pinched[:6]
    closed = user.overlay(TrackedHand.from_pose(hand, virtual.pinched), scale, start)
    opened = user.overlay(TrackedHand.from_pose(hand, virtual.opened), scale, closed)
    return UserGrip(opened, closed, virtual, float(scale))


def user_grip(hand: Hand, user: SyntheticUser, task: PickAndDropTask, virtual: PinchLift | None = None) -> UserGrip:
    """The user's grip of ``task`` for the simulated ``hand``: the retargeter's calibration scale for
    the user's open palm (the same for both strategies) and :func:`fit_user_grip` onto ``virtual``
    (None: :func:`virtual_grip` with the user's squeeze)."""
    scale = Retargeter(hand, "naive").calibrate(user.hand.tracked(user.hand.open_pose()))
    virtual = virtual_grip(hand, task, user.squeeze) if virtual is None else virtual
    return fit_user_grip(user, hand, virtual, scale)


def cube_face_yaw(cube_rotation: np.ndarray, axis: np.ndarray) -> float:
    """The turn about +Y (rad, smallest of four) that takes the horizontal grip ``axis`` onto a face
    normal of the cube (rotation (3, 3); the face axis nearest to vertical is the one it stands on)."""
    axes = np.asarray(cube_rotation).T  # rows: the cube's face axes in the world
    vertical = int(np.argmax(np.abs(axes[:, 1])))
    yaws = []
    for k in range(3):
        if k == vertical:
            continue
        for sign in (1.0, -1.0):
            n = sign * axes[k]
            # angle about +Y from axis to n: atan2((axis x n) . y, axis . n) in the floor plane
            yaws.append(np.arctan2(axis[2] * n[0] - axis[0] * n[2], axis[0] * n[0] + axis[2] * n[2]))
    return float(min(yaws, key=abs))


# --- the trajectory -----------------------------------------------------------------------------
def _min_jerk(u: np.ndarray | float) -> np.ndarray | float:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


@dataclass
class UserTrajectory:
    """One attempt of the user: keyframes of the grip's centre and of the grip's closure, in time.

    Between keyframes both move on minimum-jerk profiles. At time t the user's pose is their open
    grip blended toward their closed grip by ``closure(t)`` (0 open, 1 closed), turned by ``yaw``
    about +Y and moved so that the reference cube centre goes to ``centre(t)``: the scaled hand grips
    a cube centred there.

    Attributes:
        user: the user.
        grip: their grip for this task.
        yaw: the turn toward the cube's faces, rad.
        times: (K,) keyframe times from the attempt's start, s.
        centres: (K, 3) where the gripped cube's centre is meant to be, m.
        closures: (K,) grip closure at each keyframe.
        phases: (K - 1,) the phase name of each interval.
        reference: (3,) the reference cube centre of ``grip``, m.
    """

    user: SyntheticUser
    grip: UserGrip
    yaw: float
    times: np.ndarray
    centres: np.ndarray
    closures: np.ndarray
    phases: tuple[str, ...]
    reference: np.ndarray

    @property
    def duration(self) -> float:
        """Length of the attempt, s."""
        return float(self.times[-1])

    def _interval(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.phases) - 1))

    def phase_at(self, t: float) -> str:
        """The phase name at time ``t`` (s from the attempt's start)."""
        return self.phases[self._interval(t)]

    def centre_at(self, t: float) -> tuple[np.ndarray, float]:
        """(the grip centre (3,) m, the closure) at time ``t``."""
        k = self._interval(t)
        u = _min_jerk((t - self.times[k]) / (self.times[k + 1] - self.times[k]))
        centre = self.centres[k] + u * (self.centres[k + 1] - self.centres[k])
        return centre, float(self.closures[k] + u * (self.closures[k + 1] - self.closures[k]))

    def pose(self, t: float) -> np.ndarray:
        """The user's pose (``SYNTHETIC_DOF_NAMES``) at time ``t`` s from the attempt's start."""
        centre, closure = self.centre_at(t)
        pose = self.grip.opened + closure * (self.grip.closed - self.grip.opened)
        turn = axis_angle_matrix(np.array([0.0, 1.0, 0.0]), self.yaw)
        pose[:3] = centre + turn @ (pose[:3] - self.reference)
        pose[3:6] = log_so3(turn @ exp_so3(pose[3:6]))
        return pose

    def virtual_tips(self, t: float) -> np.ndarray:
        """(2, 3) the user's thumb and index tips at ``t`` scaled about their wrist: where they mean the
        virtual fingertips to be, m."""
        joints = self.user.hand.tracked(self.pose(t)).joints
        return joints[0] + self.grip.scale * (joints[TIP_ROWS[:2]] - joints[0])


def plan_attempt(
    user: SyntheticUser,
    grip: UserGrip,
    task: PickAndDropTask,
    cube_position: np.ndarray,
    cube_rotation: np.ndarray,
    rng: np.random.Generator,
    start_point: np.ndarray | None = None,
) -> UserTrajectory:
    """The user's next attempt at the cube lying at ``cube_position`` (its centre, m) turned by
    ``cube_rotation`` (3, 3); ``start_point`` is the grip centre the attempt starts from (None: the
    first attempt, which starts hovering above the cube).

    The grip turns to the cube's nearest pair of faces and closes around its centre; the lift, carry
    and lowering carry that centre to ``drop_height`` above B; the retreat rises by the approach height.
    """
    half = 0.5 * task.cube_size
    yaw = cube_face_yaw(cube_rotation, grip.virtual.axis)
    grip_at = np.array([cube_position[0], half, cube_position[2]])
    above = grip_at + [0.0, half + task.approach_height, 0.0]
    goal = task.floor_point(task.goal, half + task.drop_height)
    carried = np.array([goal[0], half + task.lift_height, goal[2]])
    t = task.timing
    keys = [] if start_point is None else [(RETURN_PHASE, t.return_, np.asarray(start_point, dtype=np.float64), 0.0)]
    keys += [
        ("hover", t.hover, above, 0.0),
        ("reach", t.reach, above, 0.0),
        ("close", t.close, grip_at, 0.0),
        ("lift", t.lift, grip_at, 1.0),
        ("carry", t.carry, grip_at + [0.0, task.lift_height, 0.0], 1.0),
        ("lower", t.lower, carried, 1.0),
        ("release", t.release, goal, 1.0),
        ("retreat", t.retreat, goal, 0.0),
        ("settle", t.settle, goal + [0.0, half + task.approach_height, 0.0], 0.0),
    ]
    # Each key is (phase, duration, grip centre at its start, closure at its start); the last one holds.
    durations = np.array([d for _, d, _, _ in keys]) * (1.0 + user.timing_variation * rng.uniform(-1.0, 1.0, len(keys)))
    times = np.concatenate([[0.0], np.cumsum(durations)])
    centres = np.array([c for _, _, c, _ in keys] + [keys[-1][2]])
    closures = np.array([c for _, _, _, c in keys] + [keys[-1][3]])
    return UserTrajectory(user, grip, yaw, times, centres, closures, tuple(k[0] for k in keys), reference_centre(task))


def tracked_frames(user: SyntheticUser, trajectory: UserTrajectory, dt: float, rng: np.random.Generator,
                   start_time: float = 0.0) -> tuple[np.ndarray, list[TrackedHand]]:  # fmt: skip
    """The tracker's frames of one attempt, one every ``dt`` s: (F,) nominal times (from
    ``start_time``) and the tracked hands, each sampled at its time plus jitter, with joint noise."""
    nominal = np.arange(0.0, trajectory.duration, dt)
    frames = []
    for t in nominal:
        sample = float(np.clip(t + user.frame_jitter * rng.standard_normal(), 0.0, trajectory.duration))
        joints = user.hand.positions(trajectory.pose(sample))
        joints = joints + user.tracker_noise * rng.standard_normal(joints.shape)
        frames.append(TrackedHand.from_openxr(joints, side=user.hand.side))
    return start_time + nominal, frames


# --- one trial ----------------------------------------------------------------------------------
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

    @property
    def pad_gap(self) -> np.ndarray:
        """(F,) the distance between the simulated thumb and index pads, m."""
        return np.linalg.norm(self.sim_pads[:, 1] - self.sim_pads[:, 0], axis=1)


def simulated_tips(hand: Hand, bone_transforms: np.ndarray) -> np.ndarray:
    """(5, 3) the fingertips carried by the simulated bones (``Simulator.bone_transforms()``), m."""
    sk = hand.skeleton
    T = bone_transforms[sk.tip_bones]
    return T[:, :3, 3] + np.einsum("kij,kj->ki", T[:, :3, :3], sk.tip_local)


def simulated_pads(hand: Hand, bone_transforms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(2, 3) thumb and index pads carried by the simulated bones, m, and (2, 3) their normals
    (the pads of :func:`softhand.pinch.pad_frames`)."""
    bones, points, normals = pad_frames(hand)
    R, t = bone_transforms[bones, :3, :3], bone_transforms[bones, :3, 3]
    return t + np.einsum("kij,kj->ki", R, points), np.einsum("kij,kj->ki", R, normals)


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
) -> TrialResult:
    """Simulate one pick-and-drop trial of ``user`` with the retargeting ``strategy`` (full contact).

    The retargeter is calibrated on the user's open palm; each tracked frame is retargeted, set as the
    simulator's target and stepped (one frame per tracked frame, ``dt`` = 1/90 s); the first frame
    places the simulated hand at its target's root, fingers flat, above the cube. With
    ``recorder_path`` (.usda / .usdc) the trial is written to USD (tracked joints and target included).
    ``rng`` draws the user's timing, tracker noise and jitter (seed it for a reproducible trial).
    ``grip`` is the user's :class:`UserGrip` for this task and hand (None: fitted here, a few seconds;
    pass it to reuse it across strategies and trials). ``max_frames`` cuts the trial short after that
    many frames (a quick look; the cut attempt is judged as it stands).
    """
    if not isinstance(hand, Hand):
        raise ValueError(f"hand must be a softhand.Hand, got {type(hand).__name__}")
    if not isinstance(user, SyntheticUser):
        raise ValueError(f"user must be a softhand.scenario.SyntheticUser, got {type(user).__name__}")
    if user.hand.side != hand.side:
        raise ValueError(f"user: a {user.hand.side} hand cannot steer the {hand.side} simulated hand in this task")
    if not isinstance(task, PickAndDropTask):
        raise ValueError(f"task must be a softhand.scenario.PickAndDropTask, got {type(task).__name__}")
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {', '.join(map(repr, STRATEGIES))}, got {strategy!r}")
    if int(max_attempts) < 1:
        raise ValueError(f"max_attempts must be at least 1, got {max_attempts!r}")
    if max_frames is not None and (isinstance(max_frames, bool) or int(max_frames) < 1):
        raise ValueError(f"max_frames must be a positive number of frames or None, got {max_frames!r}")
    if grip is not None and not isinstance(grip, UserGrip):
        raise ValueError(f"grip must be a softhand.scenario.UserGrip or None, got {type(grip).__name__}")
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
    sim = Simulator(hand, objects=[cube], friction=task.friction, device=device)
    log = _FrameLog()
    reviews: list[_AttemptReview] = []
    start_point, start_time = None, 0.0
    recording = UsdRecorder(recorder_path, sim) if recorder_path is not None else contextlib.nullcontext()
    with recording as recorder:  # a failed trial writes no USD file
        for attempt in range(int(max_attempts)):
            cube_pose = sim.object_transforms()[0]
            plan = plan_attempt(user, grip, task, cube_pose[:3, 3], cube_pose[:3, :3], rng, start_point)
            times, frames = tracked_frames(user, plan, sim.dt, rng, start_time)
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
                bones = sim.bone_transforms()
                cube_pose = sim.object_transforms()[0]
                pads, normals = simulated_pads(hand, bones)
                wrist = tracked.wrist
                log.append(
                    time=t, attempt=attempt, phase=plan.phase_at(t - start_time),
                    cube_position=cube_pose[:3, 3], cube_rotation=cube_pose[:3, :3],
                    grip_centre=plan.centre_at(t - start_time)[0], sim_pads=pads, pad_normals=normals, target_pads=simulated_pads(hand, hand.bone_transforms(q))[0],
                    sim_tips=simulated_tips(hand, bones)[:2],
                    virtual_tips=wrist + scale * (tracked.fingertips[:2] - wrist),
                    palm_rotation=bones[0, :3, :3], penetration=sim.stats["max_penetration"],
                    step_seconds=sim.stats["seconds"],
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


def make_user(length: float, seed: int = 0, **options) -> SyntheticUser:
    """The synthetic user of hand length ``length`` (m): a right hand with their own proportions
    (:func:`~softhand.tracking_synthetic.varied_proportions`, drawn from ``seed`` and the length, so
    one length and seed always give the same user); ``options`` go to :class:`SyntheticUser`."""
    length = float(length)
    if not (np.isfinite(length) and 0.1 <= length <= 0.3):
        raise ValueError(f"length must be a hand length in metres between 0.1 and 0.3, got {length!r}")
    rng = np.random.default_rng([int(seed), round(length * 1e4)])
    return SyntheticUser(SyntheticHand(length, varied_proportions(rng)), **options)


# --- the demo -----------------------------------------------------------------------------------
def run_demo(
    out: str = "softhand_demo.usda",
    length: float = 0.17,
    task: str = "fine",
    strategy: str = "ours",
    device: str = "cpu",
    seed: int = 0,
    hand: Hand | None = None,
    object_size: float | None = None,
    frames: int | None = None,
) -> TrialResult:
    """One trial recorded to USD: a synthetic user (``length`` m, their own proportions and skeleton)
    reaches, pinches the cube of ``task``, lifts, carries and drops it (one attempt). ``object_size``
    (m) changes the cube's edge (its mass stays the task's); ``frames`` cuts the trial short."""
    user = make_user(length, seed)
    rng = np.random.default_rng([int(seed), round(float(length) * 1e4)])
    chosen = make_task(task) if object_size is None else make_task(task, cube_size=object_size)
    return run_trial(load_hand() if hand is None else hand, user, chosen, strategy, device=device,
                     recorder_path=out, rng=rng, max_attempts=1, max_frames=frames)  # fmt: skip


def add_demo_arguments(parser) -> None:
    """The options of ``softhand demo`` (for :func:`demo_main`), on an ``argparse`` parser."""
    parser.add_argument("--out", default="softhand_demo.usda", help="output .usda or .usdc")
    parser.add_argument("--length", type=float, default=0.17, help="the synthetic user's hand length in metres")
    parser.add_argument("--task", choices=tuple(TASKS), default="fine", help="fine: 1 cm cube, gross: 6 cm cube")
    parser.add_argument("--strategy", choices=STRATEGIES, default="ours")
    parser.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    parser.add_argument("--seed", type=int, default=0, help="seeds the user's proportions and motion noise")
    parser.add_argument("--object-size", type=float, metavar="M", help="the cube's edge in metres (default: the task's, 0.01 or 0.06)")
    parser.add_argument("--frames", type=int, help="stop after this many frames (default: the whole trial, about 290)")


def demo_main(args) -> None:
    """``softhand demo``: :func:`run_demo` with the options of :func:`add_demo_arguments`; prints the trial."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    if args.frames is not None and args.frames < 1:
        raise ValueError(f"--frames must be a positive number of frames, got {args.frames}")
    if args.object_size is not None and not (np.isfinite(args.object_size) and args.object_size > 0.0):
        raise ValueError(f"--object-size must be a positive edge length in metres, got {args.object_size:g}")
    r = run_demo(args.out, args.length, args.task, args.strategy, args.device, args.seed, object_size=args.object_size, frames=args.frames)
    print(f"softhand demo: {r.task} cube, strategy {r.strategy}, user hand {r.hand_length * 100:.1f} cm "
          f"(scale {r.scale:.3f}), {len(r.time)} frames in {r.wall_seconds:.1f} s")  # fmt: skip
    print(f"  outcome         {r.outcomes[0]}; cube lifted {r.max_lift_mm:.1f} mm, ends {r.final_distance_mm:.1f} mm from B")
    print(f"  grasp gap       {r.grasp_gap_mm:.2f} mm (simulated thumb-index pad distance minus cube size, median while holding)")
    print(f"  penetration     {r.max_penetration_mm:.2f} mm at most")
    print(f"  output          {args.out}")

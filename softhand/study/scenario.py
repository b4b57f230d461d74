"""The paper's pick-and-drop task (§4) with a synthetic tracked user, simulated one trial at a time.

A user pinches a cube with thumb and index at A on the floor, lifts it, carries it to B and drops it
there (paper Fig. 4: a 6 cm cube for gross and a 1 cm cube for fine manipulation). Here the user is a
:class:`~softhand.study.synthetic_hand.SyntheticHand` of their own length and proportions (OpenXR joints,
mobile metacarpals, oblique axes), moved along a reach–pinch–lift–carry–drop trajectory in that hand's
own joint space; its joints go through a noisy tracker, the :class:`~softhand.retarget.retargeter.Retargeter` and
the full-contact :class:`~softhand.sim.simulator.Simulator`.

Modelling choices (the same for both strategies: the user does not know which one runs):

* **The grip the user sees.** In VR the user holds no physical cube: they shape their hand until the
  *virtual* hand grips the cube. The virtual grip is a pad-to-pad pinch of the simulated hand
  (:func:`softhand.study.pinch.plan_pinch_lift`: thumb and index pads facing each other across the cube,
  each ``squeeze`` inside its face, the user's, default 3.5 mm; the other fingers
  curled away): the grip a user who watches the virtual hand makes on a small cube.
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

from dataclasses import dataclass, field, replace

import numpy as np

from softhand.hand.kinematics import axis_angle_matrix, exp_so3, log_so3
from softhand.hand.model import Hand
from softhand.retarget.retargeter import Retargeter
from softhand.study.pinch import PinchLift, plan_pinch_lift
from softhand.study.synthetic_hand import SYNTHETIC_DOF_NAMES, SyntheticHand, varied_proportions
from softhand.tracking.tracked_hand import TIP_ROWS, TrackedHand

PHASES = ("hover", "reach", "close", "lift", "carry", "lower", "release", "retreat", "settle")
"""The phases of one attempt, in order (an attempt after the first starts with ``return``)."""
RETURN_PHASE = "return"
HOLDING_PHASES = ("lift", "carry", "lower")
"""Phases in which the user means to hold the cube."""
RELEASED_PHASES = ("release", "retreat", "settle")

READY_POSE_DEG = {
    # The user's pinch-ready hand, where their pose fit starts: thumb opposed, index half curled,
    # the other fingers curled away (as softhand.study.pinch.curled_start for the simulated hand).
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
            raise ValueError(f"timing must be a softhand.study.scenario.Timing, got {type(self.timing).__name__}")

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
        lo, hi = self.hand.joint_ranges()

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


def make_user(length: float, seed: int = 0, **options) -> SyntheticUser:
    """The synthetic user of hand length ``length`` (m): a right hand with their own proportions
    (:func:`~softhand.study.synthetic_hand.varied_proportions`, drawn from ``seed`` and the length, so
    one length and seed always give the same user); ``options`` go to :class:`SyntheticUser`."""
    length = float(length)
    if not (np.isfinite(length) and 0.1 <= length <= 0.3):
        raise ValueError(f"length must be a hand length in metres between 0.1 and 0.3, got {length!r}")
    rng = np.random.default_rng([int(seed), round(length * 1e4)])
    return SyntheticUser(SyntheticHand(length, varied_proportions(rng)), **options)

"""Pad-to-pad pinch poses of the simulated hand: the thumb's and index finger's pads facing each other
across an object (for tests, benchmarks and scripted grasps).

A pinch held on the pads is stable: the pads are nearly flat and soft, so an object between them
touches over an area. A tip pinch (:func:`plan_tip_pinch_lift`) presses the rounded finger *ends* on
the object instead.

A pad is the palmar skin point over the end of the distal phalanx's bone (the bone's axis end offset by
the tip radius toward the palm); its normal is that bone's palmar direction.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from softhand.hand.anthropometry import N_BONES
from softhand.hand.kinematics import axis_angle_matrix, exp_so3, log_so3
from softhand.hand.model import Hand
from softhand.hand.skin import round_box_sdf

PINCH_DIGITS = ("thumb", "index")
NORMAL_WEIGHT = 0.01
"""m per unit of pad-normal misalignment in the fit: a 0.1 rad tilt of a pad weighs like 1 mm (the
thumb cannot fully oppose the index within its limits, so the pads stay ~25 degrees off facing)."""
DEPTH_WEIGHT = 20.0
"""Weight of each pad's depth error against the fit's other residuals: every pad's target lies as deep
as the squeeze asks, not traded for the pads' facing (at weight 1 a grasp's middle pad stayed 3-5 mm
short on a 3 cm cube, and a pinch of the turned hand 1.9 mm short at a 3.5 mm squeeze)."""
REGULARISATION = 1e-3
"""m per rad of pull toward the starting pose, which keeps the other DOFs where they were."""
FACE_MARGIN = 0.005
"""m: with a box given, :func:`pinch_pose` keeps each of several fingers' pads about this far inside its
face's edges, a penalty that the grasp's opposition and clearance trade against (on a 3 cm face up to
0.9 mm less); at 2.5 mm a pad on a 3 cm face still pressed on the edge, and the grasp was weaker."""
FACE_WEIGHT = 10.0
"""Weight of a pad's distance past its face's edge against the fit's other residuals (m)."""
GRASP_CLEARANCE_WEIGHT = 3.0
"""Weight of the other bones' clearance from the box in a grasp (several fingers; 1 in a pinch). At 1
the index's and middle's middle phalanges lay 6-7 mm into a 3 cm cube, met it before the pads and
turned it 18 degrees in the close, and the grasp was weaker than a pinch up to a 5 mm squeeze."""
GRASP_OPPOSITION_WEIGHT = 20.0
"""Weight of the thumb pad's offset across the grip axis from the fingers' middle pad in a grasp (1 in
a pinch): with the bones kept clear, a lightly weighted offset leaves the pads off each other's line
(the cube pivots between them and falls out). A pinch keeps 1 for both: with these weights the study's
6 cm cube stayed wedged in the hand after the release in 10 of 30 trials."""
BONE_SAMPLES = 6
"""Points per bone axis kept out of the box by :func:`pinch_pose`."""
FD_STEP = 1e-7
"""rad (or m) of the finite differences."""
TIP_DAMPING = 1e-6
"""m^2 of Levenberg damping in :func:`tip_pose`'s fit."""


def _distal_bone(hand: Hand, digit: str) -> int:
    return int(hand.skeleton.tip_bones[hand.tip_names.index(digit)])


@functools.lru_cache(maxsize=16)
def pad_frames(hand: Hand, digits: tuple[str, ...] = PINCH_DIGITS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bones (D,), pad points (D, 3), pad normals (D, 3)) of ``digits`` in their bone frames (m),
    read-only. Cached: a hand never changes, and the fit and every logged frame ask for them."""
    q0 = hand.zero_pose()
    tips = hand.fingertips(q0)
    jac = hand.fingertip_jacobian(q0)
    bones, points, normals = [], [], []
    for digit in digits:
        b = _distal_bone(hand, digit)
        k = hand.tip_names.index(digit)
        distal_dof = hand.dof_names.index(f"{digit}_{'ip' if digit == 'thumb' else 'dip'}_flexion")
        palmar = jac[3 * k : 3 * k + 3, distal_dof]  # flexing moves the tip toward the palm
        palmar /= np.linalg.norm(palmar)
        end = hand.bone_ends[b]
        radius = np.linalg.norm(tips[k] - end)
        bones.append(b)
        points.append(end + radius * palmar - hand.joint_positions[b])  # rest frames are world-aligned
        normals.append(palmar)
    frames = np.array(bones), np.array(points), np.array(normals)
    for a in frames:
        a.setflags(write=False)
    return frames


def carried_pads(hand: Hand, bone_transforms: np.ndarray, digits: tuple[str, ...] = PINCH_DIGITS) -> tuple[np.ndarray, np.ndarray]:
    """World positions (D, 3) and outward normals (D, 3) of the pads of ``digits`` carried by the
    bones' (16, 4, 4) transforms (a pose's, or a simulation's ``Simulator.bone_transforms()``)."""
    bones, points, normals = pad_frames(hand, digits)
    R, t = bone_transforms[bones, :3, :3], bone_transforms[bones, :3, 3]
    return t + np.einsum("kij,kj->ki", R, points), np.einsum("kij,kj->ki", R, normals)


def pads(hand: Hand, q: np.ndarray, digits: tuple[str, ...] = PINCH_DIGITS) -> tuple[np.ndarray, np.ndarray]:
    """World positions (D, 3) and outward normals (D, 3) of the pads of ``digits`` at pose ``q``."""
    return carried_pads(hand, hand.bone_transforms(q), digits)


def _smallest_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation by the smallest angle that takes unit vector a to unit vector b."""
    cross = np.cross(a, b)
    sine = np.linalg.norm(cross)
    if sine < 1e-12:
        return np.eye(3)
    return axis_angle_matrix(cross / sine, np.arctan2(sine, float(a @ b)))


def _levelling(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(horizontal unit vector nearest ``axis``, the smallest rotation taking ``axis`` onto it)."""
    level = np.array([axis[0], 0.0, axis[2]])
    level /= np.linalg.norm(level)
    return level, _smallest_rotation(axis, level)


def _bone_samples(hand: Hand, skip: set[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bones, bone-frame points, radii) along the axis of every bone not in ``skip``."""
    bones, points, radii = [], [], []
    for b in range(N_BONES):
        if b in skip:
            continue
        for t in np.linspace(0.0, 1.0, BONE_SAMPLES):
            bones.append(b)
            points.append(t * (hand.bone_ends[b] - hand.joint_positions[b]))
            radii.append(hand.bone_radii[b])
    return np.array(bones), np.array(points), np.array(radii)


def pinch_pose(
    hand: Hand,
    start: np.ndarray,
    centre: np.ndarray,
    gap: float,
    fingers: tuple[str, ...] = ("index",),
    box_half_extents: np.ndarray | None = None,
    iterations: int = 60,
    turn_hand: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """A pose whose thumb pad faces the pads of ``fingers`` ``gap`` metres away across ``centre``, and
    the grip axis (unit, horizontal, from the thumb pad toward the fingers' pads).

    With one finger (the default, the index) this is a pinch; with several, the fingers' pads lie on
    the plane ``gap`` from the thumb's, as on the far face of a box held in the whole hand. Each pad's
    depth is weighted :data:`DEPTH_WEIGHT`; in a grasp the thumb's opposition
    :data:`GRASP_OPPOSITION_WEIGHT` and the bones' clearance (below) :data:`GRASP_CLEARANCE_WEIGHT`.
    The angles of the thumb and ``fingers`` nearest to ``start``'s are fitted with the root held
    (damped Gauss–Newton on finite-difference Jacobians, joint limits by clipping), and with
    ``turn_hand`` the root's rotation too; the other fingers keep ``start``'s angles. The hand is then
    turned rigidly, by the smallest rotation, until the grip axis is horizontal (so that a box standing
    on the floor can be gripped by two faces), and moved until the midpoint between the thumb's pad
    and the fingers' mean pad is at ``centre``.

    With ``box_half_extents`` (3,) (m; x along the grip axis, y up), the bones other than the gripping
    distal phalanges are also kept out of that box centred between the pads (a big box must be reached
    around, not through).
    """
    start = np.asarray(start, dtype=np.float64)
    centre = np.asarray(centre, dtype=np.float64).reshape(3)
    if not np.isfinite(gap) or gap < 0.0:
        raise ValueError(f"gap must be a non-negative distance in metres, got {gap!r}")
    fingers = tuple(fingers)
    if not fingers or any(f not in hand.tip_names[1:] for f in fingers):
        raise ValueError(f"fingers must name some of {hand.tip_names[1:]}, got {fingers!r}")
    if not isinstance(turn_hand, bool):
        raise ValueError(f"turn_hand must be True or False, got {turn_hand!r}")
    digits = ("thumb", *fingers)
    clearance_weight, opposition_weight = (GRASP_CLEARANCE_WEIGHT, GRASP_OPPOSITION_WEIGHT) if len(fingers) > 1 else (1.0, 1.0)
    free = np.array([n.startswith(digits) for n in hand.dof_names])
    free[3:6] = turn_hand
    lo, hi = hand.dof_limits.T

    def grip_axis(n: np.ndarray) -> np.ndarray:
        axis = n[0] - n[1:].mean(axis=0)
        return axis / np.linalg.norm(axis)

    if box_half_extents is not None:
        box_half_extents = np.asarray(box_half_extents, dtype=np.float64).reshape(3)
        sample_bones, sample_points, sample_radii = _bone_samples(hand, set(pad_frames(hand, digits)[0]))

    def box_local(points: np.ndarray, p: np.ndarray, axis: np.ndarray) -> np.ndarray:
        """``points`` (pose frame) in the frame of the box between the pads ``p``: x along the level
        grip axis, y up, z across."""
        level, turn = _levelling(axis)
        up = np.array([0.0, 1.0, 0.0])
        box_axes = turn.T @ np.stack([level, up, np.cross(level, up)], axis=1)  # columns, pose frame
        return (points - 0.5 * (p[0] + p[1:].mean(axis=0))) @ box_axes

    def clearance(q: np.ndarray, p: np.ndarray, axis: np.ndarray) -> np.ndarray:
        if box_half_extents is None:
            return np.zeros(0)
        T = hand.bone_transforms(q)[sample_bones]
        points = T[:, :3, 3] + np.einsum("kij,kj->ki", T[:, :3, :3], sample_points)
        depth = round_box_sdf(box_local(points, p, axis), np.zeros(3), box_half_extents, 0.0) - sample_radii
        return clearance_weight * np.minimum(depth, 0.0)

    def on_faces(p: np.ndarray, axis: np.ndarray) -> np.ndarray:
        """How far each pad lies beyond its face's edges less FACE_MARGIN, along the face (m)."""
        along = np.abs(box_local(p, p, axis)[:, [2, 1]])
        return FACE_WEIGHT * np.maximum(along - (box_half_extents[[2, 1]] - FACE_MARGIN), 0.0).ravel()

    def residual(q: np.ndarray, keep_on_faces: bool) -> np.ndarray:
        p, n = pads(hand, q, digits)
        axis = grip_axis(n)
        across = DEPTH_WEIGHT * ((p[1:] - p[0]) @ axis - gap)
        offset = p[1:].mean(axis=0) - p[0]
        sideways = offset - (offset @ axis) * axis  # the thumb sits opposite the fingers' middle
        facing = NORMAL_WEIGHT * (n[1:] + n[0]).ravel()
        faces = on_faces(p, axis) if keep_on_faces else np.zeros(0)
        opposed = opposition_weight * sideways
        return np.concatenate([across, opposed, facing, clearance(q, p, axis), faces, REGULARISATION * (q - start)[free]])

    def fit(q: np.ndarray, keep_on_faces: bool) -> np.ndarray:
        """Levenberg–Marquardt on :func:`residual` from ``q``."""
        q = q.copy()
        damping = 1e-6
        for _ in range(iterations):
            r = residual(q, keep_on_faces)
            J = np.empty((len(r), free.sum()))
            for col, dof in enumerate(np.flatnonzero(free)):
                dq = q.copy()
                dq[dof] += FD_STEP
                J[:, col] = (residual(dq, keep_on_faces) - r) / FD_STEP
            JTJ, JTr = J.T @ J, J.T @ r
            while damping < 1.0:  # raise the damping until the cost falls
                trial = q.copy()
                trial[free] = np.clip(q[free] - np.linalg.solve(JTJ + damping * np.eye(len(JTr)), JTr), lo[free], hi[free])
                if np.sum(residual(trial, keep_on_faces) ** 2) < r @ r:
                    break
                damping *= 10.0
            else:
                break
            converged = np.abs(trial - q).max() < 1e-9
            q, damping = trial, max(damping / 10.0, 1e-9)
            if converged:
                break
        return q

    # Several fingers' pads must also stay on the far face, where the free fit spreads them past its
    # edges (on a 3 cm box, index and middle 20 mm either side of the centre). That joins the fit
    # only then, from the free fit's end: from the start, its kinks led the fit of three fingers on
    # a 6 cm box off to a worse pose.
    q = fit(start, False)
    p, n = pads(hand, q, digits)
    if box_half_extents is not None and len(fingers) > 1 and on_faces(p, grip_axis(n)).max() > 0.0:
        q = fit(q, True)
        p, n = pads(hand, q, digits)
    level, turn = _levelling(grip_axis(n))
    q[3:6] = log_so3(turn @ exp_so3(q[3:6]))
    q[0:3] = turn @ (q[0:3] - 0.5 * (p[0] + p[1:].mean(axis=0))) + centre
    return q, level


CURLED_DEG = (
    ("index_mcp_flexion", 40.0), ("index_pip_flexion", 45.0), ("index_dip_flexion", 20.0), ("thumb_cmc_flexion", 20.0),
    *((f"{finger}_{joint}_flexion", deg) for finger in ("middle", "ring", "pinky") for joint, deg in (("mcp", 60.0), ("pip", 80.0), ("dip", 50.0))),
)  # fmt: skip
"""Joint angles (degrees) of the pinch's starting guess: index half curled, the others out of the way."""


def curled_start(hand: Hand) -> np.ndarray:
    """A pose with the index half curled toward the thumb and the other fingers curled into the palm."""
    q = hand.zero_pose()
    for name, deg in CURLED_DEG:
        q[hand.dof_names.index(name)] = np.radians(deg)
    return q


def time_ramp(t: float, t0: float, t1: float) -> float:
    """0 before ``t0``, 1 after ``t1`` (s), linear between: how far a scripted motion has got."""
    return float(np.clip((t - t0) / (t1 - t0), 0.0, 1.0))


@dataclass(frozen=True)
class PinchLift:
    """A scripted pad pinch of a box standing on the floor: curl the fingers from flat high above it,
    come down with them open, close, lift, hold, open (times in seconds, distances in metres).

    Build it with :func:`plan_pinch_lift`; ``target(t)`` is the pose to hand to
    :meth:`softhand.Simulator.set_target` at time t, and ``box_yaw`` the box's rotation about +Y that
    turns two of its faces toward the pads.
    """

    opened: np.ndarray
    pinched: np.ndarray
    axis: np.ndarray
    box_yaw: float
    approach: float = 0.08
    lift: float = 0.05
    descend_at: float = 0.4
    close_at: float = 0.8
    lift_at: float = 1.1
    hold_at: float = 1.6
    open_at: float = 2.6
    open_time: float = 0.2

    def target(self, t: float) -> np.ndarray:
        """The target pose at time t (s)."""

        def raised(q: np.ndarray, dy: float) -> np.ndarray:
            q = q.copy()
            q[1] += dy
            return q

        if t < self.descend_at:  # the fingers curl from flat (the pose :func:`run_pinch_lift` resets to)
            q = raised(self.opened, self.approach)
            q[6:] *= time_ramp(t, 0.0, 0.75 * self.descend_at)
            return q
        if t < self.close_at:
            return raised(self.opened, self.approach * (1.0 - time_ramp(t, self.descend_at, self.close_at)))
        if t < self.lift_at:
            return self.opened + (self.pinched - self.opened) * time_ramp(t, self.close_at, self.lift_at)
        if t < self.open_at:
            return raised(self.pinched, self.lift * time_ramp(t, self.lift_at, self.hold_at))
        s = time_ramp(t, self.open_at, self.open_at + self.open_time)
        return raised(self.pinched + (self.opened - self.pinched) * s, self.lift)


def plan_pinch_lift(
    hand: Hand,
    centre: np.ndarray,
    half_width: float,
    squeeze: float = 0.0025,
    fingers: tuple[str, ...] = ("index",),
    clearance: float = 0.008,
) -> PinchLift:
    """Plan a :class:`PinchLift` of a box ``2 half_width`` wide whose centre is at ``centre`` (m), held
    between the thumb and ``fingers`` (the index: a pinch; more fingers: a grasp).

    The pads close to ``2 (half_width - squeeze)`` apart: ``squeeze`` is how far each pad's target lies
    inside the box, which sets the grip force through the tracking springs (the default, 2.5 mm,
    holds a 1 cm, 5 g cube with 7.2 N, its edges 0.22 mm into the pads; 9.0 N, 0.27 mm at 3.5 mm). They open to
    ``clearance`` outside the box on either side. The hand's rotation is fitted first, with the pads on
    the faces (``pinch_pose(..., turn_hand=True)``): held as it comes, the hand reaches over the box's
    top to its far face, and the fingers' middle phalanges press into the box beside the pads. Both
    poses are fitted from that pose, so the turn does not depend on the squeeze.
    """
    if not np.isfinite(half_width) or half_width <= 0.0:
        raise ValueError(f"half_width must be a positive distance in metres, got {half_width!r}")
    if not np.isfinite(squeeze) or not 0.0 <= squeeze < half_width:
        raise ValueError(f"squeeze must be in [0, half_width), got {squeeze!r}")
    if not np.isfinite(clearance) or clearance <= 0.0:
        raise ValueError(f"clearance must be a positive distance in metres, got {clearance!r}")
    box = np.full(3, half_width)
    turned, _ = pinch_pose(hand, curled_start(hand), centre, 2.0 * half_width, fingers, box, turn_hand=True)
    opened, _ = pinch_pose(hand, turned, centre, 2.0 * (half_width + clearance), fingers, box)
    pinched, axis = pinch_pose(hand, opened, centre, 2.0 * (half_width - squeeze), fingers, box)
    return PinchLift(
        opened=opened,
        pinched=pinched,
        axis=axis,
        box_yaw=float(np.arctan2(-axis[2], axis[0])),
        approach=max(0.08, 2.0 * half_width + 0.05),  # the curling fingers stay clear of the box
    )


def tip_pose(hand: Hand, start: np.ndarray, centre: np.ndarray, gap: float, axis: np.ndarray, iterations: int = 60) -> np.ndarray:
    """A pose whose thumb and index fingertips (the skin tips, ``Hand.fingertips``) lie ``gap`` metres
    apart on the line through ``centre`` along the unit ``axis``, the finger *ends* facing each other
    (a tip pinch). The thumb's and index's angles nearest to ``start``'s are fitted with the root's
    rotation held (damped Gauss–Newton on ``Hand.fingertip_jacobian``, joint limits by clipping);
    then the root moves the tips' midpoint onto ``centre``."""
    if not np.isfinite(gap) or gap < 0.0:
        raise ValueError(f"gap must be a non-negative distance in metres, got {gap!r}")
    axis = np.asarray(axis, dtype=np.float64).reshape(3)
    q = np.asarray(start, dtype=np.float64).copy()
    lo, hi = hand.dof_limits.T
    free = np.array([n.startswith(PINCH_DIGITS) for n in hand.dof_names])
    for _ in range(iterations):
        tips = hand.fingertips(q)[:2]
        J = hand.fingertip_jacobian(q)[:6][:, free]
        middle = tips.mean(axis=0)
        r = (tips - np.stack([middle - 0.5 * gap * axis, middle + 0.5 * gap * axis])).ravel()
        q[free] = np.clip(q[free] - np.linalg.solve(J.T @ J + TIP_DAMPING * np.eye(free.sum()), J.T @ r), lo[free], hi[free])
    q[0:3] += np.asarray(centre, dtype=np.float64).reshape(3) - hand.fingertips(q)[:2].mean(axis=0)
    return q


def plan_tip_pinch_lift(hand: Hand, centre: np.ndarray, half_width: float, squeeze: float = 0.002, clearance: float = 0.008) -> PinchLift:
    """Plan a tip pinch of a box ``2 half_width`` wide centred at ``centre`` (m): the thumb's and
    index's finger ends on two opposite faces, ``squeeze`` inside them, the grip axis level; the same
    approach, lift, hold and release as :func:`plan_pinch_lift`'s pad pinch (whose grip axis, box
    turn and open pose it starts from)."""
    pad = plan_pinch_lift(hand, centre, half_width, clearance=clearance)  # checks half_width and clearance
    if not np.isfinite(squeeze) or not 0.0 <= squeeze < half_width:
        raise ValueError(f"squeeze must be in [0, half_width), got {squeeze!r}")
    return PinchLift(
        opened=tip_pose(hand, pad.opened, centre, 2.0 * (half_width + clearance), pad.axis),
        pinched=tip_pose(hand, pad.pinched, centre, 2.0 * (half_width - squeeze), pad.axis),
        axis=pad.axis,
        box_yaw=pad.box_yaw,
        approach=pad.approach,
    )


@dataclass(frozen=True)
class PinchLiftResult:
    """What happened in :func:`run_pinch_lift` (metres, seconds; per-frame arrays over the run).

    Attributes:
        times: (F,) time at the end of each frame.
        box_positions: (F, 3) the box's centre.
        lift: highest rise of the box above its start.
        hold_slip: largest displacement of the box in the index fingertip's bone frame during the hold,
            from 0.1 s after the lift stops until the fingers open.
        final_height: the box centre's height at the end.
        frame_stats: each frame's ``sim.stats`` (without the energy history).
    """

    times: np.ndarray
    box_positions: np.ndarray
    lift: float
    hold_slip: float
    final_height: float
    frame_stats: list


def run_pinch_lift(sim, plan: PinchLift, duration: float = 3.3, box: int = 0, on_frame=None) -> PinchLiftResult:
    """Drive ``sim`` (a :class:`softhand.Simulator` holding the box as object ``box``, the box turned
    by ``plan.box_yaw``) through ``plan`` for ``duration`` seconds from the open pose above the box.

    ``on_frame()``, if given, is called after every step (e.g. a recorder's ``record``).
    """
    index_bone = _distal_bone(sim.hand, "index")
    start = plan.target(0.0)
    sim.reset(start)
    start_height = sim.object_transforms()[box, 1, 3]
    times, positions, local, stats = [], [], [], []
    for frame in range(int(round(duration / sim.dt))):
        t = frame * sim.dt
        sim.set_target(plan.target(t))
        sim.step()
        if on_frame is not None:
            on_frame()
        p = sim.object_transforms()[box, :3, 3]
        T = sim.bone_transforms()[index_bone]
        times.append(t + sim.dt)
        positions.append(p)
        local.append(T[:3, :3].T @ (p - T[:3, 3]))
        stats.append({k: v for k, v in sim.stats.items() if k != "energy_history"})
    times, positions, local = np.array(times), np.array(positions), np.array(local)
    hold = (times >= plan.hold_at + 0.1) & (times <= plan.open_at)
    slip = float(np.linalg.norm(local[hold] - local[hold][0], axis=1).max()) if hold.any() else float("nan")
    return PinchLiftResult(
        times=times,
        box_positions=positions,
        lift=float(positions[:, 1].max() - start_height),
        hold_slip=slip,
        final_height=float(positions[-1, 1]),
        frame_stats=stats,
    )

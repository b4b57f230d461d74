"""Pose retargeting from a tracked hand to the simulated hand (paper §3.1), and the naive baseline.

``Retargeter(hand, strategy="ours")`` fits the simulated hand's pose so that its fingertips reach the
tracked fingertips scaled about the tracked wrist (paper eq. 1): weighted fingertip misfit (heavier on
thumb and index) plus a small regulariser, under the joint limits, by constrained Gauss–Newton with
active limits, Lagrange multipliers and a Schur complement (eq. 2). The whole per-frame solve of a
hand is one thread of the Warp kernel ``kernels.retarget_kernels.fingertip_fit``, so the same code
retargets one hand per frame (:meth:`Retargeter.retarget`) or many at once
(:meth:`Retargeter.retarget_batch`), on the CPU or CUDA.

``strategy="naive"`` is the paper's baseline: align the palms on the four finger MCP joints, keep the
simulated hand's own thumb base, copy the tracked bone directions joint by joint into the DOFs.

Left and right: a tracked hand of the other side than the simulated hand is mirrored x -> -x before
anything else, so a left user drives a right simulated hand as its mirror image in the world's x = 0
plane. To drive a hand of the user's own side, retarget onto ``softhand.mirror_hand(hand)``.
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np
import warp as wp

from kernels import retarget_kernels as rk

from . import kinematics
from .anthropometry import FINGER_BONE_START, TIP_ORDER
from .checks import float_array, integer, number, warp_device
from .hand import Hand
from .skeleton import N_ROOT_DOFS, PARENTS
from .tracking import BASE_ROWS, TIP_ROWS, TrackedHand, palm_frame

STRATEGIES = ("ours", "naive")
BOX_ROWS = np.r_[0, 5:21]
"""Joints whose palm-frame bounding box calibrates the scale: the wrist and the four long fingers (the
thumb's open pose differs too much between trackers and users)."""


class Retargeter:
    """Turns tracked hands into target poses ``q`` of ``hand`` (world frame, metres and radians).

    Args:
        hand: the simulated hand.
        strategy: ``"ours"`` (constrained Gauss–Newton fingertip fit) or ``"naive"``.
        tip_weights: (5,) diagonal of W, thumb..pinky (dimensionless).
        temporal: weight of |q - q_prev|^2 on the joint angles, m^2/rad^2 (tip misfit is in m^2).
        spatial: weight of the squared difference of neighbouring flexion angles of a digit
            (MCP-PIP, PIP-DIP; thumb MCP-IP), m^2/rad^2: smooth interphalangeal angles.
        abduction: weight of the squared MCP abduction angles, m^2/rad^2. With the MCP flexed
            toward 90 degrees abduction turns into a twist the fingertip barely sees; this keeps it
            near neutral there instead of swinging between its limits.
        root_translation: weight tying the root to the tracked wrist, dimensionless (m^2/m^2).
        root_rotation: weight tying the root rotation to the tracked palm frame, m^2/rad^2.
        max_iterations: Gauss–Newton iterations per frame at most.
        tolerance: stop when a full Gauss–Newton step would move no fingertip by more than this
            (linearised), metres.
        device: Warp device of the solver (``"cpu"``, ``"cuda:0"``).

    The first valid frame starts from the naive pose (a pose derived from the tracked joints, close to
    the right basin: from the flat hand a pinch fit first extends the index away); later frames start
    from the previous solution. Invalid frames (tracking loss) return the last good pose.
    """

    def __init__(
        self,
        hand: Hand,
        strategy: str = "ours",
        *,
        tip_weights: Sequence[float] = (10.0, 10.0, 1.0, 1.0, 1.0),
        temporal: float = 1e-4,
        spatial: float = 1e-6,
        abduction: float = 1e-5,
        root_translation: float = 1e-2,
        root_rotation: float = 1e-4,
        max_iterations: int = 30,
        tolerance: float = 1e-5,
        device: str | None = "cpu",
    ) -> None:
        if not isinstance(hand, Hand):
            raise ValueError(f"hand must be a softhand.Hand, got {type(hand).__name__}")
        if strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {', '.join(map(repr, STRATEGIES))}, got {strategy!r}")
        w = float_array("tip_weights", tip_weights, (5,))
        if np.any(w <= 0):
            raise ValueError(f"tip_weights must be 5 positive numbers, got {tip_weights!r}")
        for name, value in (("temporal", temporal), ("spatial", spatial), ("abduction", abduction),
                            ("root_translation", root_translation),
                            ("root_rotation", root_rotation), ("tolerance", tolerance)):  # fmt: skip
            number(name, value, minimum=0.0)
        integer("max_iterations", max_iterations)
        self.hand = hand
        self.strategy = strategy
        self.device = warp_device("device", device)
        self._scale: float | None = None
        self._rest = TrackedHand.from_pose(hand, hand.zero_pose())
        self._rest_frame = self._rest.palm_frame()[0]
        self._solver = None
        if strategy == "ours":
            self._solver = _FitSolver(hand, w, temporal, spatial, abduction, root_translation, root_rotation,
                                      int(max_iterations), tolerance, self.device)  # fmt: skip
        self._streams: dict[int, _Streams] = {}
        self.last_stats: dict = {}

    # --- calibration --------------------------------------------------------------------------
    @property
    def scale(self) -> float:
        """Uniform scale applied to the tracked hand about its wrist (1.0 until calibrated)."""
        return 1.0 if self._scale is None else self._scale

    def calibrate(self, open_palm: TrackedHand) -> float:
        """Set :attr:`scale` so that the tracked open hand's bounding box matches the simulated one's.

        The boxes are taken in each hand's palm frame over the wrist and the long fingers' joints;
        the scale is the ratio of their diagonals. Without a call, the first valid frame sets the
        scale from the ratio of hand lengths (wrist to middle fingertip along the bones).
        """
        if not isinstance(open_palm, TrackedHand):
            raise ValueError(f"open_palm must be a TrackedHand, got {type(open_palm).__name__}")
        if not open_palm.valid:
            raise ValueError("open_palm must be a valid tracked hand (it is marked as tracking loss, or its joints span no palm)")
        tracked = self._same_side(open_palm)
        self._scale = _box_diagonal(self._rest) / _box_diagonal(tracked)
        return self._scale

    # --- retargeting --------------------------------------------------------------------------
    def retarget(self, tracked: TrackedHand) -> np.ndarray:
        """The target pose (n_dofs,) of the simulated hand for one tracked frame.

        ``last_stats`` then holds ``iterations`` (Gauss–Newton iterations, 0 for naive or held
        frames), ``seconds``, ``fingertip_error`` ((5,) metres, simulated tip to scaled tracked tip,
        NaN for held frames), ``active_limits`` (names of DOFs at a limit), ``held`` (tracking loss).
        """
        if not isinstance(tracked, TrackedHand):
            raise ValueError(f"tracked must be a TrackedHand, got {type(tracked).__name__}")
        q = self._run([tracked], stream_count=1)[0]
        stats = self.last_stats
        self.last_stats = {
            "iterations": int(stats["iterations"][0]),
            "seconds": stats["seconds"],
            "fingertip_error": stats["fingertip_error"][0],
            "active_limits": stats["active_limits"][0],
            "held": bool(stats["held"][0]),
        }
        return q

    def retarget_batch(self, tracked: Sequence[TrackedHand]) -> np.ndarray:
        """Target poses (n, n_dofs) for the next frame of each of n independent streams at once.

        Element k continues stream k (its warm start and temporal prior are stream k's previous
        frame), so call it with the same n every frame; with ``strategy="ours"`` all n hands are
        solved by one kernel launch, one thread per hand. ``last_stats`` holds arrays: iterations
        (n,), fingertip_error (n, 5), held (n,), active_limits (a list per hand), seconds (total).
        """
        if isinstance(tracked, TrackedHand) or not all(isinstance(t, TrackedHand) for t in tracked):
            raise ValueError("tracked must be a sequence of TrackedHand")
        if len(tracked) == 0:
            raise ValueError("tracked must hold at least one TrackedHand")
        return self._run(list(tracked), stream_count=len(tracked))

    def reset(self) -> None:
        """Forget the previous frames (warm starts, held poses); keep the scale."""
        self._streams.clear()

    # --- internals ----------------------------------------------------------------------------
    def _same_side(self, tracked: TrackedHand) -> TrackedHand:
        return tracked if tracked.side == self.hand.side else tracked.mirrored()

    def _run(self, tracked: list[TrackedHand], stream_count: int) -> np.ndarray:
        start_time = time.perf_counter()
        n = len(tracked)
        streams = self._streams.get(stream_count)
        if streams is None:
            streams = self._streams[stream_count] = _Streams(n, self.hand.n_dofs)
        hands = [self._same_side(t) for t in tracked]
        valid = np.array([t.valid for t in hands])
        if self._scale is None and valid.any():
            first = hands[int(np.argmax(valid))]
            self._scale = self._rest.length / first.length
        s = self.scale
        joints = np.stack([t.joints for t in hands])
        joints[~valid] = self._rest.joints  # keeps the arithmetic finite; those hands are not solved
        frame_rot, wrist = palm_frame(joints[:, 0], joints[:, BASE_ROWS], self.hand.side)
        frame_rot = frame_rot @ self._rest_frame.T
        targets = wrist[:, None, :] + s * (joints[:, TIP_ROWS] - wrist[:, None, :])
        iterations = np.zeros(n, dtype=np.int64)
        errors = np.full((n, 5), np.nan)
        active: list[list[str]] = [[] for _ in range(n)]
        if self._solver is None:
            for k in np.flatnonzero(valid):
                q = naive_pose(self.hand, _scaled(hands[k], s))
                streams.q[k], streams.good[k] = q, True
                errors[k] = np.linalg.norm(self.hand.fingertips(q) - targets[k], axis=1)
                active[k] = self._at_limits(q)
        elif valid.any():
            warm = streams.good.copy()
            for k in np.flatnonzero(valid & ~warm):
                streams.q_local[k] = _to_frame(naive_pose(self.hand, _scaled(hands[k], s)), frame_rot[k], wrist[k])
            result = self._solver.solve(targets, frame_rot, wrist, streams.q_local, valid, warm)
            q_world, q_local, iterations[:], errors[:] = result
            streams.q[valid], streams.q_local[valid], streams.good[valid] = q_world[valid], q_local[valid], True
            active = [self._at_limits(q) if v else [] for q, v in zip(q_world, valid)]
        iterations[~valid] = 0
        errors[~valid] = np.nan
        self.last_stats = {
            "iterations": iterations,
            "seconds": time.perf_counter() - start_time,
            "fingertip_error": errors,
            "active_limits": active,
            "held": ~valid,
        }
        return streams.q.copy()

    def _at_limits(self, q: np.ndarray) -> list[str]:
        lo, hi = self.hand.dof_limits.T
        at = (q <= lo) | (q >= hi)
        return [self.hand.dof_names[j] for j in np.flatnonzero(at)]


class _Streams:
    """Per-stream state: last good world pose, its solver-frame twin, whether a good frame was seen."""

    def __init__(self, n: int, n_dofs: int) -> None:
        self.q = np.zeros((n, n_dofs))  # the rest pose until a first good frame
        self.q_local = np.zeros((n, n_dofs))
        self.good = np.zeros(n, dtype=bool)


class _FitSolver:
    """Device arrays and the recorded launch of the fitting kernel, for a number of hands."""

    def __init__(self, hand: Hand, tip_weights, temporal, spatial, abduction, root_translation, root_rotation,
                 max_iterations: int, tolerance: float, device) -> None:  # fmt: skip
        sk = hand.skeleton
        self.device = device
        n_dofs = sk.n_dofs
        starts = np.searchsorted(sk.dof_bones, np.arange(17)).astype(np.int32)
        tip_of_bone = np.full(16, -1)
        for k, digit in enumerate(TIP_ORDER):
            tip_of_bone[FINGER_BONE_START[digit] : FINGER_BONE_START[digit] + 3] = k
        smooth = _smoothing_pairs(hand.dof_names)
        abducts = np.array(["mcp_abduction" in name for name in hand.dof_names])
        self.fixed_weight = np.r_[[root_translation] * 3, [root_rotation] * 3, np.where(abducts[6:], abduction, 0.0)]
        self.temporal_weight = np.r_[np.zeros(N_ROOT_DOFS), np.full(n_dofs - N_ROOT_DOFS, temporal)]
        rest = sk.joint_positions
        arr = lambda a, dtype: wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)  # noqa: E731
        self.model = [
            arr(np.maximum(PARENTS, 0), int),
            arr(rest - rest[np.maximum(PARENTS, 0)], wp.vec3d),
            arr(starts, int),
            arr(sk.dof_axes, wp.vec3d),
            arr(sk.dof_bones, int),
            arr(tip_of_bone[sk.dof_bones], int),
            arr(sk.dof_limits[:, 0], wp.float64),
            arr(sk.dof_limits[:, 1], wp.float64),
            arr(sk.tip_bones, int),
            arr(sk.tip_local, wp.vec3d),
        ]
        self.objective = [
            arr(tip_weights, wp.float64),
            arr(smooth[:, 0], int),
            arr(smooth[:, 1], int),
            arr(np.full(len(smooth), spatial), wp.float64),
            1e-12,  # damping: keeps the normal matrix definite at singular poses (straight fingers)
            max_iterations,
            tolerance,
        ]
        self.n_dofs = n_dofs
        self._n = 0

    def _allocate(self, n: int) -> None:
        d, nd = self.device, self.n_dofs
        z = lambda shape, dtype=wp.float64: wp.zeros(shape, dtype=dtype, device=d)  # noqa: E731
        self.target, self.frame_rot, self.frame_pos = z((n, 5), wp.vec3d), z(n, wp.mat33d), z(n, wp.vec3d)
        self.prior, self.prior_weight, self.start, self.solve_flag = z((n, nd)), z((n, nd)), z((n, nd)), z(n, int)
        scratch = [
            z((n, 5), wp.vec3d), z((n, 16), wp.mat33d), z((n, 16), wp.vec3d), z((n, nd - N_ROOT_DOFS), wp.vec3d),
            z((n, 5), wp.vec3d), z((n, 15, nd)), z((n, nd, nd)), z((n, nd)), z((n, nd, nd)), z((n, nd + 1, nd)),
            z((n, nd, nd)), z((n, 1, nd)), z((n, nd), int), z((n, nd), int), z((n, nd)),
        ]  # fmt: skip
        self.q_local, self.q_world = z((n, nd)), z((n, nd))
        self.iterations, self.error = z(n, int), z((n, 5))
        self._inputs = [self.target, self.frame_rot, self.frame_pos, self.prior, self.prior_weight, self.start,
                        self.solve_flag]  # fmt: skip
        self._outputs = [self.q_world, self.q_local, self.iterations, self.error]
        self._input_views = [a.numpy() for a in self._inputs] if d.is_cpu else []
        self._output_views = [a.numpy() for a in self._outputs] if d.is_cpu else []
        self.launch = wp.launch(
            rk.fingertip_fit,
            dim=n,
            inputs=[*self.model, *self.objective, *self._inputs, *scratch],
            outputs=[self.q_local, self.q_world, self.iterations, self.error],
            device=d,
            record_cmd=True,
        )
        self._n = n

    def solve(self, targets, frame_rot, frame_pos, start, solve, warm) -> tuple[np.ndarray, ...]:
        """World poses, solver-frame poses, iterations and per-tip errors of n hands.

        ``start`` (n, n_dofs) in the solver frame; ``warm`` (n,) says that ``start`` is the previous
        frame's pose, which the temporal term then pulls toward (a first frame has none).
        """
        n = len(targets)
        if n != self._n:
            self._allocate(n)
        # The root is tied to the tracked palm frame (the solver frame's origin); the abductions to 0;
        # the joints, on warm frames, to the previous pose: all one quadratic about a blended prior.
        temporal = warm[:, None] * self.temporal_weight
        weight = self.fixed_weight + temporal
        prior = np.divide(temporal * start, weight, out=start.copy(), where=weight > 0)
        inputs = (targets, frame_rot, frame_pos, prior, weight, start, solve.astype(np.int32))
        if self.device.is_cpu:
            for view, src in zip(self._input_views, inputs):
                view[...] = src  # CPU arrays share memory with their numpy views: no copy through Warp
        else:
            for dst, src in zip(self._inputs, inputs):
                dst.assign(src)
        self.launch.launch()
        outputs = self._output_views or [a.numpy() for a in self._outputs]
        q_world, q_local, iterations, error = (a.copy() for a in outputs)
        return q_world, q_local, iterations, error


def _smoothing_pairs(dof_names: Sequence[str]) -> np.ndarray:
    """(P, 2) pose indices of neighbouring flexion DOFs of each digit (spatial regulariser)."""
    pairs = []
    for digit in TIP_ORDER:
        chain = ("mcp_flexion", "ip_flexion") if digit == "thumb" else ("mcp_flexion", "pip_flexion", "dip_flexion")
        idx = [dof_names.index(f"{digit}_{j}") for j in chain]
        pairs += list(zip(idx[:-1], idx[1:]))
    return np.array(pairs, dtype=np.int32)


def _box_diagonal(tracked: TrackedHand) -> float:
    rot, origin = tracked.palm_frame()
    local = (tracked.joints[BOX_ROWS] - origin) @ rot
    return float(np.linalg.norm(np.ptp(local, axis=0)))


def _scaled(tracked: TrackedHand, s: float) -> TrackedHand:
    w = tracked.joints[0]
    return TrackedHand(w + s * (tracked.joints - w), tracked.side)


def _to_frame(q: np.ndarray, rot: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """A world pose expressed in the solver frame (world from solver: ``rot``, ``origin``)."""
    out = q.copy()
    out[:3] = rot.T @ (q[:3] - origin)
    out[3:6] = kinematics.log_so3(rot.T @ kinematics.exp_so3(q[3:6]))
    return out


def naive_pose(hand: Hand, tracked: TrackedHand) -> np.ndarray:
    """The paper's naive retargeting of ``tracked`` (same side as ``hand``, already scaled).

    The palm is the rigid fit of the simulated finger MCPs onto the tracked ones (their centroids
    coincide; the wrist joins the rotation fit, since four knuckles on a nearly straight line leave
    the turn about that line undetermined), so the thumb base sits where the simulated hand's own
    dimensions put it; then, parent before child, each bone's
    tracked direction is expressed in the simulated parent bone's frame and turned into that joint's
    angles (two-DOF joints: the first angle about the first axis, the rest about the second), each
    clamped to its limits.
    """
    sk = hand.skeleton
    sim_bases = sk.joint_positions[[FINGER_BONE_START[f] for f in TIP_ORDER[1:]]]
    rot = _rotation_fit(np.vstack([sim_bases, sk.joint_positions[0]]), np.vstack([tracked.finger_bases, tracked.wrist]))
    trans = tracked.finger_bases.mean(axis=0) - rot @ sim_bases.mean(axis=0)
    q = hand.zero_pose()
    q[:3], q[3:6] = trans, kinematics.log_so3(rot)
    lo, hi = sk.dof_limits[N_ROOT_DOFS:].T
    rest_dirs = hand.bone_ends - sk.joint_positions
    bone_rot = {0: rot}
    for digit in TIP_ORDER:
        chain = tracked.chain(digit)
        for level in range(3):
            b = FINGER_BONE_START[digit] + level
            R = bone_rot[int(PARENTS[b])]
            v = R.T @ (chain[level + 1] - chain[level])
            d0 = rest_dirs[b] / np.linalg.norm(rest_dirs[b])
            for d in np.flatnonzero(sk.dof_bones == b):
                a = sk.dof_axes[d]
                angle = float(np.clip(np.arctan2(v @ np.cross(a, d0), v @ d0), lo[d], hi[d]))
                q[N_ROOT_DOFS + d] = angle
                turn = kinematics.axis_angle_matrix(a, angle)
                v = turn.T @ v
                R = R @ turn  # the bone's rotation as forward kinematics composes it
            bone_rot[b] = R
    return q


def _rotation_fit(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The rotation R minimising |R (src - mean) - (dst - mean)|^2 (Kabsch)."""
    u, _, vt = np.linalg.svd((dst - dst.mean(axis=0)).T @ (src - src.mean(axis=0)))
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt

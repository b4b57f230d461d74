"""Pose retargeting from a tracked hand to the simulated hand (paper §3.1), and the naive baseline.

``Retargeter(hand, strategy="ours")`` fits the simulated hand's pose so that its fingertips reach the
tracked fingertips scaled about the tracked wrist (paper eq. 1: weighted fingertip misfit, heavier on
thumb and index, plus a thumb–index offset term for pinches) while it keeps the look of the user's
hand (a prior toward the tracked hand's own joint angles, the root tied to the tracked palm, joints
kept off limits the user's are not near), under the joint limits, by constrained Gauss–Newton with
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

from softhand.checks import float_array, integer, number, warp_device
from softhand.hand import kinematics
from softhand.hand.anthropometry import FINGER_BONE_START, N_BONES, TIP_ORDER
from softhand.hand.model import Hand
from softhand.hand.skeleton import N_ROOT_DOFS, PARENTS
from softhand.kernels import retarget_kernels as rk
from softhand.tracking.tracked_hand import DIGIT_JOINTS, TIP_ROWS, TrackedHand

STRATEGIES = ("ours", "naive")
DISTAL_FLEXIONS = ("pip_flexion", "dip_flexion", "thumb_ip_flexion")
"""Suffixes of the interphalangeal flexion DOF names."""
SHAPE_DOFS = DISTAL_FLEXIONS + ("mcp_abduction",)
"""Suffixes of the DOF names weighted by ``shape_prior``."""
BOX_ROWS = np.r_[0, 5:21]
"""Joints whose palm-frame bounding box calibrates the scale: the wrist and the four long fingers (the
thumb's open pose differs too much between trackers and users)."""


class Retargeter:
    """Turns tracked hands into target poses ``q`` of ``hand`` (world frame, metres and radians).

    Args:
        hand: the simulated hand.
        strategy: ``"ours"`` (constrained Gauss–Newton fingertip fit) or ``"naive"``.
        tip_weights: (5,) diagonal of W, thumb..pinky (dimensionless).
        pinch_weight: weight of the misfit of the thumb tip's offset from the index tip
            (dimensionless, like ``tip_weights``) while the tracked gap is below 30 mm, fading to zero
            at 60 mm (``kernels.retarget_kernels.PINCH_RANGE``): a pinch keeps its gap where the tips
            cannot both be reached.
        pose_prior: weight of |q - q_tracked|^2 on the joint angles, m^2/rad^2 (tip misfit is in
            m^2), where q_tracked is the tracked hand's own angles (the naive mapping, root on the
            tracked palm): the fingertips fix 3 of each digit's 4-5 DOFs, this fixes the rest so
            that the pose looks like the user's and a cold and a warm solve agree.
        shape_prior: the same weight on the DOFs that shape a digit (:data:`SHAPE_DOFS`: PIP, DIP
            and thumb IP flexions, MCP abductions), m^2/rad^2. Heavier than ``pose_prior``: where a
            simulated digit is longer or shorter than the user's, its MCP and CMC flexions take up the
            difference, the finger keeps the user's curl and does not fold at a joint that has two
            equal ways to fold (an IP hyperextended or flexed, an MCP abducted left or right).
        temporal: weight of |q - q_prev|^2 on the joint angles, m^2/rad^2.
        spatial: weight of the squared difference of neighbouring flexion angles of a digit
            (MCP-PIP, PIP-DIP; thumb MCP-IP), m^2/rad^2: smooth interphalangeal angles.
        root_translation: weight tying the root to the tracked wrist, dimensionless (m^2/m^2).
        root_rotation: weight tying the root rotation to the tracked palm frame, m^2/rad^2.
        limit_weight: weight of the squared depth into a joint limit's margin, m^2/rad^2, where the
            tracked joint is not as near that limit (a joint is not parked at a limit the user's is
            not near).
        limit_margin: width of that margin inside each limit, radians.
        max_iterations: Gauss–Newton iterations per frame at most.
        tolerance: stop when a full Gauss–Newton step would move no fingertip by more than this
            (linearised), metres.
        reach_tolerance: a tip farther than this from its target after the fit is reported out of
            reach (``last_stats["out_of_reach"]``), metres. The tip misfits are Huber losses that
            turn linear beyond it: a tip out of reach pulls with a bounded force.
        wrist_margin: how far the root may stray from the tracked wrist before a stiff penalty
            (``kernels.retarget_kernels.WRIST_STIFFNESS``) holds it, metres.
        palm_margin: how far the root may turn from the tracked palm frame before a stiff penalty
            holds it, radians: the simulated hand stays on the user's even where a tip cannot be
            reached (a splay beyond the abduction limits).
        max_speed: a tracked frame whose joints moved faster than this since the last accepted frame
            is a tracker glitch and is held like tracking loss, m/s.
        frame_dt: seconds between frames without a ``timestamp`` (for ``max_speed``).
        device: Warp device of the solver (``"cpu"``, ``"cuda:0"``).

    Every frame starts from the tracked hand's own pose (cold: the first frame, or after
    :meth:`reset`) or from the previous solution (warm). Invalid frames (tracking loss: no hand, NaN,
    a hand outside ``tracking.HAND_LENGTH_RANGE`` or joints beyond ``tracking.MAX_COORDINATE``) and
    glitches return the last good pose.
    """

    def __init__(
        self,
        hand: Hand,
        strategy: str = "ours",
        *,
        tip_weights: Sequence[float] = (10.0, 10.0, 1.0, 1.0, 1.0),
        pinch_weight: float = 100.0,
        pose_prior: float = 1e-5,
        shape_prior: float = 1e-4,
        temporal: float = 1e-6,
        spatial: float = 1e-6,
        root_translation: float = 2.0,
        root_rotation: float = 2e-3,
        limit_weight: float = 1e-3,
        limit_margin: float = np.radians(10.0),
        max_iterations: int = 30,
        tolerance: float = 1e-5,
        reach_tolerance: float = 3e-3,
        wrist_margin: float = 5e-3,
        palm_margin: float = np.radians(5.0),
        max_speed: float = 10.0,
        frame_dt: float = 1.0 / 90.0,
        device: str | None = "cpu",
    ) -> None:
        if not isinstance(hand, Hand):
            raise ValueError(f"hand must be a softhand.Hand, got {type(hand).__name__}")
        if strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {', '.join(map(repr, STRATEGIES))}, got {strategy!r}")
        w = float_array("tip_weights", tip_weights, (5,))
        if np.any(w <= 0):
            raise ValueError(f"tip_weights must be 5 positive numbers, got {tip_weights!r}")
        for name, value in (("pinch_weight", pinch_weight), ("pose_prior", pose_prior), ("shape_prior", shape_prior), ("temporal", temporal), ("spatial", spatial),
                            ("root_translation", root_translation), ("root_rotation", root_rotation),
                            ("limit_weight", limit_weight), ("limit_margin", limit_margin),
                            ("tolerance", tolerance), ("reach_tolerance", reach_tolerance),
                            ("wrist_margin", wrist_margin), ("palm_margin", palm_margin)):  # fmt: skip
            number(name, value, minimum=0.0)
        integer("max_iterations", max_iterations)
        self.max_speed = number("max_speed", max_speed, positive=True)
        self.frame_dt = number("frame_dt", frame_dt, positive=True)
        self.reach_tolerance = float(reach_tolerance)
        self.hand = hand
        self.strategy = strategy
        self.device = warp_device("device", device)
        self._scale: float | None = None
        self._rest = TrackedHand.from_pose(hand, hand.zero_pose())
        self._solver = None
        if strategy == "ours":
            self._solver = _FitSolver(hand, w, pose_prior, shape_prior, temporal, spatial, root_translation, root_rotation,
                                      limit_weight, limit_margin, pinch_weight, reach_tolerance, wrist_margin,
                                      palm_margin, int(max_iterations), tolerance, self.device)  # fmt: skip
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
        NaN for held frames), ``active_limits`` (names of DOFs at a limit), ``out_of_reach`` (names of
        the digits whose tip stayed farther than ``reach_tolerance`` from its target), ``held``
        (tracking loss or a glitch: the last good pose was returned), ``glitch`` (held because the
        joints moved faster than ``max_speed``) and ``tracked_pose`` ((n_dofs,) the tracked hand's own
        pose in the simulated hand's DOFs: the prior; NaN where not solved).
        """
        if not isinstance(tracked, TrackedHand):
            raise ValueError(f"tracked must be a TrackedHand, got {type(tracked).__name__}")
        q = self._run([tracked], stream_count=1)[0]
        stats = {key: (value if key == "seconds" else value[0]) for key, value in self.last_stats.items()}
        stats["iterations"], stats["held"], stats["glitch"] = int(stats["iterations"]), bool(stats["held"]), bool(stats["glitch"])
        self.last_stats = stats
        return q

    def retarget_batch(self, tracked: Sequence[TrackedHand], scales: Sequence[float] | None = None) -> np.ndarray:
        """Target poses (n, n_dofs) for the next frame of each of n independent streams at once.

        Element k continues stream k (its warm start, temporal prior and glitch check are stream k's
        previous frame), so call it with the same n every frame; with ``strategy="ours"`` all n hands
        are solved by one kernel launch, one thread per hand. ``scales`` (n,) gives each stream its
        own user's scale (each calibrated on its own, e.g. by a retargeter of its own); None: this
        retargeter's :attr:`scale` for all. ``last_stats`` holds the entries of :meth:`retarget` as
        arrays (lists of names) over the hands; ``seconds`` is the total.
        """
        if isinstance(tracked, TrackedHand) or not all(isinstance(t, TrackedHand) for t in tracked):
            raise ValueError("tracked must be a sequence of TrackedHand")
        if len(tracked) == 0:
            raise ValueError("tracked must hold at least one TrackedHand")
        if scales is not None:
            scales = float_array("scales", scales, (len(tracked),))
            if np.any(scales <= 0.0):
                raise ValueError("scales must be positive (one per stream)")
        return self._run(list(tracked), stream_count=len(tracked), scales=scales)

    def reset(self) -> None:
        """Forget the previous frames (warm starts, held poses, the glitch check); keep the scale."""
        self._streams.clear()

    # --- internals ----------------------------------------------------------------------------
    def _same_side(self, tracked: TrackedHand) -> TrackedHand:
        return tracked if tracked.side == self.hand.side else tracked.mirrored()

    def _run(self, tracked: list[TrackedHand], stream_count: int, scales: np.ndarray | None = None) -> np.ndarray:
        start_time = time.perf_counter()
        n = len(tracked)
        streams = self._streams.get(stream_count)
        if streams is None:
            streams = self._streams[stream_count] = _Streams(n, self.hand.n_dofs)
        hands = [self._same_side(t) for t in tracked]
        joints = np.stack([t.joints for t in hands])
        valid = np.array([t.valid for t in hands])
        glitch = streams.glitches(joints, valid, [t.timestamp for t in hands], self.max_speed, self.frame_dt)
        valid &= ~glitch
        if scales is None and self._scale is None and valid.any():
            first = hands[int(np.argmax(valid))]
            self._scale = self._rest.length / first.length
        s = np.full(n, self.scale) if scales is None else scales
        joints[~valid] = self._rest.joints  # keeps the arithmetic finite; those hands are not solved
        iterations = np.zeros(n, dtype=np.int64)
        errors = np.full((n, 5), np.nan)
        tracked_pose = np.full((n, self.hand.n_dofs), np.nan)
        if self._solver is None:
            for k in np.flatnonzero(valid):
                scaled = hands[k].scaled(s[k])
                q = naive_pose(self.hand, scaled)
                streams.q[k] = q
                errors[k] = np.linalg.norm(self.hand.fingertips(q) - scaled.fingertips, axis=1)
        elif valid.any():
            mode = np.where(valid, np.where(streams.good, 2, 1), 0)
            q_world, q_local, tracked_pose[:], iterations[:], errors[:] = self._solver.solve(
                joints, s, streams.q_local, mode
            )
            streams.q[valid], streams.q_local[valid] = q_world[valid], q_local[valid]
        streams.good |= valid
        streams.accept(joints, valid)
        iterations[~valid] = 0
        errors[~valid] = np.nan
        tracked_pose[~valid] = np.nan
        self.last_stats = {
            "iterations": iterations,
            "seconds": time.perf_counter() - start_time,
            "fingertip_error": errors,
            "active_limits": [self._at_limits(q) if v else [] for q, v in zip(streams.q, valid)],
            "out_of_reach": [[TIP_ORDER[i] for i in np.flatnonzero(e > self.reach_tolerance)] for e in errors],
            "held": ~valid,
            "glitch": glitch,
            "tracked_pose": tracked_pose,
        }
        return streams.q.copy()

    def _at_limits(self, q: np.ndarray) -> list[str]:
        lo, hi = self.hand.dof_limits.T
        at = (q <= lo) | (q >= hi)
        return [self.hand.dof_names[j] for j in np.flatnonzero(at)]


class _Streams:
    """Per-stream state: last good world pose, its solver-frame twin, whether a good frame was seen,
    and the last accepted tracked joints with their time (the glitch check)."""

    def __init__(self, n: int, n_dofs: int) -> None:
        self.q = np.zeros((n, n_dofs))  # the rest pose until a first good frame
        self.q_local = np.zeros((n, n_dofs))
        self.good = np.zeros(n, dtype=bool)
        self.joints = np.full((n, 21, 3), np.nan)  # the last accepted tracked joints (metres)
        self.joints_time = np.zeros(n)  # s, when they were tracked
        self.time = np.zeros(n)  # s, the stream's clock: the latest timestamp, or frames x frame_dt

    def glitches(self, joints: np.ndarray, valid: np.ndarray, stamps: list, max_speed: float, frame_dt: float) -> np.ndarray:
        """Advance the clocks; True where a valid frame's joints moved faster than ``max_speed``
        (m/s) since the last accepted frame."""
        stamped = np.array([t is not None for t in stamps])
        self.time = np.where(stamped, [t if t is not None else 0.0 for t in stamps], self.time + frame_dt)
        elapsed = np.maximum(self.time - self.joints_time, 1e-3)  # repeated timestamps: one millisecond
        seen = np.isfinite(self.joints[:, 0, 0])
        moved = np.zeros(len(valid))
        moved[seen & valid] = np.linalg.norm(joints[seen & valid] - self.joints[seen & valid], axis=2).max(axis=1)
        return valid & seen & (moved > max_speed * elapsed)

    def accept(self, joints: np.ndarray, valid: np.ndarray) -> None:
        self.joints[valid] = joints[valid]
        self.joints_time[valid] = self.time[valid]


class _FitSolver:
    """Device arrays and the recorded launch of the fitting kernel, for a number of hands."""

    def __init__(self, hand: Hand, tip_weights, pose_prior, shape_prior, temporal, spatial, root_translation, root_rotation,
                 limit_weight, limit_margin, pinch_weight, reach_tolerance, wrist_margin, palm_margin,
                 max_iterations: int, tolerance: float, device) -> None:  # fmt: skip
        sk = hand.skeleton
        self.device = device
        n_dofs = sk.n_dofs
        tip_of_bone = np.full(N_BONES, -1)
        bone_from, bone_to = np.zeros(N_BONES, dtype=np.int32), np.zeros(N_BONES, dtype=np.int32)
        for k, digit in enumerate(TIP_ORDER):
            b = FINGER_BONE_START[digit]
            tip_of_bone[b : b + 3] = k
            bone_from[b : b + 3], bone_to[b : b + 3] = DIGIT_JOINTS[digit][:3], DIGIT_JOINTS[digit][1:]
        directions = hand.bone_ends - sk.joint_positions
        directions[0] = (0.0, 0.0, -1.0)  # the palm has no tracked bone; any unit vector
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        smooth = _smoothing_pairs(hand.dof_names)
        shape = np.array([name.endswith(SHAPE_DOFS) for name in hand.dof_names[N_ROOT_DOFS:]])
        pose_weight = np.r_[[root_translation] * 3, [root_rotation] * 3, np.where(shape, shape_prior, pose_prior)]
        temporal_weight = np.r_[np.zeros(N_ROOT_DOFS), np.full(n_dofs - N_ROOT_DOFS, temporal)]
        arr = lambda a, dtype: wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)  # noqa: E731
        self.model = [
            *kinematics.device_skeletons([sk], device),  # parents, bone offsets (1, bones), DOF starts, axes
            arr(sk.dof_bones, int),
            arr(tip_of_bone[sk.dof_bones], int),
            arr(sk.dof_limits[:, 0], wp.float64),
            arr(sk.dof_limits[:, 1], wp.float64),
            arr(sk.tip_bones, int),
            arr(sk.tip_local, wp.vec3d),
            arr(directions, wp.vec3d),
            arr(bone_from, int),
            arr(bone_to, int),
            arr(TIP_ROWS, int),
        ]
        obj = rk.Objective()
        obj.tip_weight, obj.pose_weight = arr(tip_weights, wp.float64), arr(pose_weight, wp.float64)
        obj.temporal_weight = arr(temporal_weight, wp.float64)
        obj.smooth_a, obj.smooth_b = arr(smooth[:, 0], int), arr(smooth[:, 1], int)
        obj.smooth_weight = arr(np.full(len(smooth), spatial), wp.float64)
        obj.limit_weight, obj.limit_margin, obj.pinch_weight = limit_weight, limit_margin, pinch_weight
        obj.reach, obj.wrist_margin, obj.palm_margin = reach_tolerance, wrist_margin, palm_margin
        obj.damping = 1e-12  # keeps the normal matrix definite at singular poses (straight fingers)
        obj.max_iterations, obj.tip_tolerance = max_iterations, tolerance
        rest_frame = TrackedHand.from_pose(hand, hand.zero_pose()).palm_frame()[0]
        self.objective = [obj, 1.0 if hand.side == "right" else -1.0, wp.mat33d(rest_frame.T)]
        self.n_dofs = n_dofs
        self._n = 0

    def _allocate(self, n: int) -> None:
        d, nd = self.device, self.n_dofs
        z = lambda shape, dtype=wp.float64: wp.zeros(shape, dtype=dtype, device=d)  # noqa: E731
        self.joints, self.scale = z((n, 21), wp.vec3d), z(n)
        self.previous, self.mode = z((n, nd)), z(n, int)
        scratch = [
            z(n, wp.mat33d), z(n, wp.vec3d), z((n, 21), wp.vec3d), z((n, 5), wp.vec3d), z((n, nd)), z((n, nd)),
            z((n, 5)), z((n, N_BONES), wp.mat33d), z((n, N_BONES), wp.vec3d), z((n, nd - N_ROOT_DOFS), wp.vec3d),
            z((n, 5), wp.vec3d), z((n, 15, nd)), z((n, nd, nd)), z((n, nd)), z((n, nd, nd)), z((n, nd + 1, nd)),
            z((n, nd, nd)), z((n, 1, nd)), z((n, nd), int), z((n, nd), int), z((n, nd)),
        ]  # fmt: skip
        self.q_local, self.q_world, self.tracked = z((n, nd)), z((n, nd)), z((n, nd))
        self.iterations, self.error = z(n, int), z((n, 5))
        self._inputs = [self.joints, self.scale, self.previous, self.mode]
        self._outputs = [self.q_world, self.q_local, self.tracked, self.iterations, self.error]
        self._input_views = [a.numpy() for a in self._inputs] if d.is_cpu else []
        self._output_views = [a.numpy() for a in self._outputs] if d.is_cpu else []
        # One launch captured as a graph: replaying it skips packing the kernel's 70 arguments
        # (measured ~0.1 ms of a 0.3 ms frame on the CPU). Inputs are refilled in place.
        with wp.ScopedCapture(device=d) as capture:
            wp.launch(
                rk.fingertip_fit,
                dim=n,
                inputs=[*self.model, *self.objective, *self._inputs, *scratch],
                outputs=[self.q_local, self.q_world, self.tracked, self.iterations, self.error],
                device=d,
            )
        self.graph = capture.graph
        self._n = n

    def solve(self, joints, scale, previous, mode) -> tuple[np.ndarray, ...]:
        """World poses, solver-frame poses, tracked poses (world), iterations and per-tip errors.

        ``joints`` (n, 21, 3) tracked joints (world, of the simulated hand's side), each hand's scaled
        by its ``scale`` (n,) about the wrist; ``previous`` (n, n_dofs) the last solution in the solver frame;
        ``mode`` (n,) 0 skip, 1 cold, 2 warm (see the kernel).
        """
        n = len(joints)
        if n != self._n:
            self._allocate(n)
        inputs = (joints, scale, previous, mode.astype(np.int32))
        if self.device.is_cpu:
            for view, src in zip(self._input_views, inputs):
                view[...] = src  # CPU arrays share memory with their numpy views: no copy through Warp
        else:
            for dst, src in zip(self._inputs, inputs):
                dst.assign(src)
        wp.capture_launch(self.graph)
        outputs = self._output_views or [a.numpy() for a in self._outputs]
        return tuple(a.copy() for a in outputs)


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


def naive_pose(hand: Hand, tracked: TrackedHand) -> np.ndarray:
    """The paper's naive retargeting of ``tracked`` (same side as ``hand``, already scaled).

    The palm is the rigid fit of the simulated finger MCPs onto the tracked ones (their centroids
    coincide; the wrist joins the rotation fit, since four knuckles on a nearly straight line leave
    the turn about that line undetermined), so the thumb base sits where the simulated hand's own
    dimensions put it; then the joint angles are :func:`tracked_joint_angles` under that palm.
    """
    sk = hand.skeleton
    sim_bases = sk.joint_positions[[FINGER_BONE_START[f] for f in TIP_ORDER[1:]]]
    rot = _rotation_fit(np.vstack([sim_bases, sk.joint_positions[0]]), np.vstack([tracked.finger_bases, tracked.wrist]))
    q = tracked_joint_angles(hand, tracked, rot)
    q[:3] = tracked.finger_bases.mean(axis=0) - rot @ sim_bases.mean(axis=0)
    q[3:6] = kinematics.log_so3(rot)
    return q


def tracked_joint_angles(hand: Hand, tracked: TrackedHand, palm_rotation: np.ndarray) -> np.ndarray:
    """A pose (n_dofs,) of ``hand`` whose joint angles copy ``tracked``'s bones (root entries zero).

    With the simulated palm turned by ``palm_rotation`` (world from hand), parent before child, each
    tracked bone's direction is expressed in the simulated parent bone's frame and turned into that
    joint's angles (two-DOF joints: the first angle about the first axis, the rest about the
    second), each clamped to its limits. The numpy reference of the fit's prior
    (``kernels.retarget_kernels.tracked_angles``).
    """
    sk = hand.skeleton
    q = hand.zero_pose()
    lo, hi = sk.dof_limits[N_ROOT_DOFS:].T
    rest_dirs = hand.bone_ends - sk.joint_positions
    bone_rot = {0: np.asarray(palm_rotation, dtype=np.float64)}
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

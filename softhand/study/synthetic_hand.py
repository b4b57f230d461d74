"""Synthetic tracked hands of another morphology than the simulated hand, for tests and benchmarks.

A :class:`SyntheticHand` has its own proportions (any :class:`~softhand.hand.anthropometry.HandProportions`),
mobile metacarpals (the long fingers' carpometacarpal joints cup the palm, which the simulated hand's
rigid palm cannot) and flexion axes tilted away from the simulated hand's, and its own serial forward
kinematics. Its joints come out as OpenXR's 26 joint positions, so they go through
:meth:`softhand.TrackedHand.from_openxr` like a real headset's.

A pose is a flat vector of ``SYNTHETIC_DOF_NAMES`` (radians; root translation in metres).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from softhand.hand.anthropometry import DEFAULT_PROPORTIONS, FINGER_BONE_START, TIP_ORDER, HandProportions, rest_geometry
from softhand.hand.kinematics import axis_angle_matrix, exp_so3
from softhand.tracking.tracked_hand import TrackedHand

LONG_FINGERS = TIP_ORDER[1:]
_FINGER_DOFS = ("cmc_flexion", "mcp_abduction", "mcp_flexion", "pip_flexion", "dip_flexion")
_THUMB_DOFS = ("cmc_abduction", "cmc_flexion", "mcp_flexion", "ip_flexion")
SYNTHETIC_DOF_NAMES: tuple[str, ...] = (
    ("root_tx", "root_ty", "root_tz", "root_rx", "root_ry", "root_rz")
    + tuple(f"thumb_{d}" for d in _THUMB_DOFS)
    + tuple(f"{f}_{d}" for f in LONG_FINGERS for d in _FINGER_DOFS)
)
_RANGES_DEG = {
    # Random-pose ranges, degrees; metacarpal cupping grows toward the little finger.
    "thumb": ((-10, 50), (-10, 40), (0, 50), (-10, 70)),
    "index": ((0, 2), (-15, 15), (-10, 80), (0, 95), (0, 75)),
    "middle": ((0, 3), (-12, 12), (-10, 80), (0, 95), (0, 75)),
    "ring": ((0, 8), (-12, 12), (-10, 80), (0, 95), (0, 75)),
    "pinky": ((0, 15), (-15, 15), (-10, 80), (0, 95), (0, 75)),
}
CARPAL_FRACTION = 0.12
"""Where the long fingers' metacarpals start, as a fraction of the way from the wrist to their MCP."""


class SyntheticHand:
    """A right or left hand with its own skeleton, posed by its own kinematics (metres, radians).

    Args:
        length: hand length, metres.
        proportions: its proportions (default: the simulated hand's own).
        side: ``"right"`` or ``"left"`` (the mirror image x -> -x of the right hand).
        axis_tilt_deg: tilt of every flexion axis about the bone, degrees (real flexion axes are
            oblique; the simulated hand's are perpendicular to the bone and the back of the hand).
    """

    def __init__(
        self,
        length: float,
        proportions: HandProportions = DEFAULT_PROPORTIONS,
        side: str = "right",
        axis_tilt_deg: float = 8.0,
    ) -> None:
        g = rest_geometry(length, proportions)
        self.length = float(length)
        self.side = side
        self._chains: dict[str, tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]] = {}
        tilt = np.radians(axis_tilt_deg)
        for digit in TIP_ORDER:
            b = FINGER_BONE_START[digit]
            points = [g.joint_positions[b], g.joint_positions[b + 1], g.joint_positions[b + 2]]
            points.append(g.tips[TIP_ORDER.index(digit)])
            if digit != "thumb":
                points.insert(0, CARPAL_FRACTION * g.joint_positions[b])  # the metacarpal base
            dorsal = ([g.dorsal[b]] if digit != "thumb" else []) + [g.dorsal[b + k] for k in range(3)]
            directions = [g.directions[b]] * (len(points) - 4) + [g.directions[b + k] for k in range(3)]
            flexion = [axis_angle_matrix(d, tilt) @ np.cross(n, d) for n, d in zip(dorsal, directions)]
            self._chains[digit] = (np.array(points), [n / np.linalg.norm(n) for n in dorsal], flexion)

    @property
    def n_dofs(self) -> int:
        return len(SYNTHETIC_DOF_NAMES)

    def positions(self, pose: np.ndarray) -> np.ndarray:
        """(26, 3) OpenXR joint positions (PALM, WRIST, thumb x4, 5 per long finger) at ``pose``."""
        pose = np.asarray(pose, dtype=np.float64)
        root_rot, root_pos = exp_so3(pose[3:6]), pose[:3]
        out = {}
        k = 6
        for digit in TIP_ORDER:
            points, dorsal, flexion = self._chains[digit]
            n = len(_THUMB_DOFS if digit == "thumb" else _FINGER_DOFS)
            angles = pose[k : k + n]
            k += n
            # Rotations per joint in rest-frame axes: thumb CMC (abd, flex), MCP, IP; finger CMC
            # (flex), MCP (abd, flex), PIP, DIP.
            if digit == "thumb":
                joints = [[(dorsal[0], angles[0]), (flexion[0], angles[1])], [(flexion[1], angles[2])],
                          [(flexion[2], angles[3])]]  # fmt: skip
            else:
                joints = [[(flexion[0], angles[0])], [(dorsal[1], angles[1]), (flexion[1], angles[2])],
                          [(flexion[2], angles[3])], [(flexion[3], angles[4])]]  # fmt: skip
            R = np.eye(3)
            world = [points[0]]
            for j, rotations in enumerate(joints):
                for axis, angle in rotations:
                    R = R @ axis_angle_matrix(axis, angle)  # axes are rest-frame, carried by the parent
                world.append(world[-1] + R @ (points[j + 1] - points[j]))
            out[digit] = np.array(world)
        palm = 0.5 * (out["middle"][0] + out["middle"][1])
        joints26 = np.vstack([palm, np.zeros(3), out["thumb"], *(out[f] for f in LONG_FINGERS)])
        joints26 = joints26 @ root_rot.T + root_pos
        return joints26 * np.array([-1.0, 1.0, 1.0]) if self.side == "left" else joints26

    def tracked(self, pose: np.ndarray) -> TrackedHand:
        """The hand at ``pose`` as a tracked hand (through the OpenXR reader)."""
        return TrackedHand.from_openxr(self.positions(pose), side=self.side)

    def open_pose(self) -> np.ndarray:
        """The flat open hand at the origin."""
        return np.zeros(self.n_dofs)

    def random_pose(self, rng: np.random.Generator) -> np.ndarray:
        """A random pose inside the synthetic hand's ranges, its root near the origin."""
        lo, hi = self.joint_ranges()
        return np.concatenate([rng.normal(scale=0.05, size=3), rng.normal(scale=0.5, size=3), rng.uniform(lo, hi)])

    def pinch_pose(self, separation: float, rng: np.random.Generator, iterations: int = 60) -> np.ndarray:
        """A random pose whose thumb and index tips are ``separation`` metres apart (a pinch).

        Damped Gauss–Newton on the thumb and index angles from a random half-curled pose, with
        numerical derivatives of :meth:`positions`, kept inside the ranges.
        """
        lo, hi = self.joint_ranges()
        pose = self.random_pose(rng)
        joints = pose[6:]
        mid = 0.5 * (lo + hi)
        joints[:] = mid + 0.3 * (joints - mid)
        names = [f"thumb_{d}" for d in _THUMB_DOFS] + ["index_mcp_flexion", "index_pip_flexion", "index_dip_flexion"]
        free = np.array([SYNTHETIC_DOF_NAMES.index(n) - 6 for n in names])

        def gap(p: np.ndarray) -> float:
            x = self.positions(p)
            return float(np.linalg.norm(x[5] - x[10]))  # thumb tip, index tip

        for _ in range(iterations):
            r = gap(pose) - separation
            if abs(r) < 1e-5:
                break
            grad = np.array([(gap(pose + 1e-6 * np.eye(self.n_dofs)[6 + f]) - gap(pose)) / 1e-6 for f in free])
            step = -r * grad / (grad @ grad + 1e-6)
            joints[free] = np.clip(joints[free] + step, lo[free], hi[free])
        return pose

    def joint_ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of every joint DOF (the pose's entries after the root), radians."""
        r = np.radians(np.vstack([_RANGES_DEG[d] for d in TIP_ORDER]))
        return r[:, 0], r[:, 1]


def varied_proportions(rng: np.random.Generator, amount: float = 0.12) -> HandProportions:
    """The default proportions with every bone length, knuckle position and thumb direction varied.

    Lengths scale by up to ``amount`` (relative), knuckles move by up to ``amount / 4`` of hand length,
    splay and thumb directions turn by up to 30 ``amount`` degrees.
    """
    u = lambda size=None: rng.uniform(-1.0, 1.0, size)  # noqa: E731
    fingers = {}
    for name, f in DEFAULT_PROPORTIONS.fingers.items():
        mcp = tuple(np.add(f.mcp, amount / 4 * np.array([u(), 0.0, u()])))
        phalanges = tuple(np.multiply(f.phalanges, 1.0 + amount * u(3)))
        fingers[name] = replace(f, mcp=mcp, splay_deg=f.splay_deg + 30 * amount * u(), phalanges=phalanges)
    t = DEFAULT_PROPORTIONS.thumb
    thumb = replace(
        t,
        cmc=tuple(np.add(t.cmc, amount / 4 * u(3))),
        segments=tuple(np.multiply(t.segments, 1.0 + amount * u(3))),
        directions=tuple(tuple(np.add(d, 30 * amount * u(2))) for d in t.directions),
    )
    return replace(DEFAULT_PROPORTIONS, fingers=fingers, thumb=thumb)

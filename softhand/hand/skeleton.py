"""The hand's skeleton: 16 bones in MANO order, their joints, degrees of freedom and joint limits.

Every bone's frame has its origin at the bone's proximal joint centre and, in the rest pose, the world's
orientation (so bone-local coordinates of a rest point are ``x_rest - joint_position``). A joint rotates
its bone relative to the parent by one-DOF rotations applied in sequence, ``R = R(a1, q1) R(a2, q2)``,
the axes given in the parent frame at rest (the second axis turns with the first rotation).

Joint limits (degrees) follow clinical norms (the design card's "Anatomical joint limits"):
finger MCP flexion -15..90 (American Academy of Orthopaedic Surgeons, "Joint Motion: Method of Measuring
and Recording", 1965) with abduction ±20 for index and little finger and ±15 for middle and ring; PIP
0..100 and DIP 0..85 (same source); thumb CMC flexion -15..45 and abduction -15..60 (manotorch's anatomy
constraints, abduction after the clinical 0..70), thumb MCP flexion -10..55 and abduction ±10, thumb IP
-15..80 (clinical norms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softhand.hand.anthropometry import FINGER_BONE_START, FINGERS, TIP_ORDER, RestGeometry

BONE_NAMES: tuple[str, ...] = (
    "wrist",
    "index1", "index2", "index3",
    "middle1", "middle2", "middle3",
    "pinky1", "pinky2", "pinky3",
    "ring1", "ring2", "ring3",
    "thumb1", "thumb2", "thumb3",
)  # fmt: skip
PARENTS = np.array([-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14], dtype=np.int32)
ROOT_DOF_NAMES = ("root_tx", "root_ty", "root_tz", "root_rx", "root_ry", "root_rz")
N_ROOT_DOFS = len(ROOT_DOF_NAMES)

FINGER_LIMITS_DEG = {
    # (abduction limit, MCP flexion range, PIP range, DIP range)
    "index": (20.0, (-15.0, 90.0), (0.0, 100.0), (0.0, 85.0)),
    "middle": (15.0, (-15.0, 90.0), (0.0, 100.0), (0.0, 85.0)),
    "ring": (15.0, (-15.0, 90.0), (0.0, 100.0), (0.0, 85.0)),
    "pinky": (20.0, (-15.0, 90.0), (0.0, 100.0), (0.0, 85.0)),
}
THUMB_LIMITS_DEG = {
    "cmc_abduction": (-15.0, 60.0),
    "cmc_flexion": (-15.0, 45.0),
    "mcp_abduction": (-10.0, 10.0),
    "mcp_flexion": (-10.0, 55.0),
    "ip_flexion": (-15.0, 80.0),
}


@dataclass(frozen=True)
class Skeleton:
    """Bones, joint DOFs and fingertips of one hand (metres, radians).

    Attributes:
        joint_positions: (16, 3) rest world position of each bone's origin (its proximal joint).
        dof_names: names of all DOFs of a pose vector ``q`` (root first).
        dof_limits: (n_dofs, 2) lower and upper limit per DOF (root rows are ±inf).
        dof_bones: (n_joint_dofs,) bone each joint DOF rotates (joint DOFs are ``q[6:]``).
        dof_axes: (n_joint_dofs, 3) unit rotation axis of each joint DOF, parent frame at rest.
        tip_bones: (5,) distal bone of each fingertip, thumb..pinky.
        tip_local: (5, 3) each fingertip in its distal bone's frame.
    """

    joint_positions: np.ndarray
    dof_names: tuple[str, ...]
    dof_limits: np.ndarray
    dof_bones: np.ndarray
    dof_axes: np.ndarray
    tip_bones: np.ndarray
    tip_local: np.ndarray

    @property
    def n_dofs(self) -> int:
        return len(self.dof_names)

    def mirrored(self) -> "Skeleton":
        """The mirror image x -> -x with the same meaning of every DOF angle (left from right)."""
        m = np.array([-1.0, 1.0, 1.0])
        # A rotation axis is a pseudovector: the mirrored rotation by the same angle turns about -M a.
        return Skeleton(
            self.joint_positions * m,
            self.dof_names,
            self.dof_limits.copy(),
            self.dof_bones.copy(),
            -(self.dof_axes * m),
            self.tip_bones.copy(),
            self.tip_local * m,
        )


def build_skeleton(geometry: RestGeometry, tips: np.ndarray | None = None) -> Skeleton:
    """The right-hand skeleton of ``geometry``; ``tips`` (5, 3) overrides the design fingertips."""
    names = list(ROOT_DOF_NAMES)
    limits = [(-np.inf, np.inf)] * N_ROOT_DOFS
    bones: list[int] = []
    axes: list[np.ndarray] = []

    def add(name: str, bone: int, axis: np.ndarray, lim_deg: tuple[float, float]) -> None:
        names.append(name)
        limits.append(tuple(np.radians(lim_deg)))
        bones.append(bone)
        axes.append(axis / np.linalg.norm(axis))

    def flexion_axis(bone: int) -> np.ndarray:
        # Positive flexion turns the bone toward the palmar side: (n x d) x d = -n.
        return np.cross(geometry.dorsal[bone], geometry.directions[bone])

    for finger in FINGERS:
        b = FINGER_BONE_START[finger]
        abd, mcp, pip, dip = FINGER_LIMITS_DEG[finger]
        # Positive abduction turns the finger toward the thumb (radially).
        add(f"{finger}_mcp_abduction", b, geometry.dorsal[b], (-abd, abd))
        add(f"{finger}_mcp_flexion", b, flexion_axis(b), mcp)
        add(f"{finger}_pip_flexion", b + 1, flexion_axis(b + 1), pip)
        add(f"{finger}_dip_flexion", b + 2, flexion_axis(b + 2), dip)
    b = FINGER_BONE_START["thumb"]
    lim = THUMB_LIMITS_DEG
    add("thumb_cmc_abduction", b, geometry.dorsal[b], lim["cmc_abduction"])
    add("thumb_cmc_flexion", b, flexion_axis(b), lim["cmc_flexion"])
    add("thumb_mcp_abduction", b + 1, geometry.dorsal[b + 1], lim["mcp_abduction"])
    add("thumb_mcp_flexion", b + 1, flexion_axis(b + 1), lim["mcp_flexion"])
    add("thumb_ip_flexion", b + 2, flexion_axis(b + 2), lim["ip_flexion"])

    tip_bones = np.array([FINGER_BONE_START[f] + 2 for f in TIP_ORDER], dtype=np.int32)
    tip_world = geometry.tips if tips is None else np.asarray(tips, dtype=np.float64)
    return Skeleton(
        joint_positions=geometry.joint_positions.copy(),
        dof_names=tuple(names),
        dof_limits=np.array(limits, dtype=np.float64),
        dof_bones=np.array(bones, dtype=np.int32),
        dof_axes=np.array(axes, dtype=np.float64),
        tip_bones=tip_bones,
        tip_local=tip_world - geometry.joint_positions[tip_bones],
    )

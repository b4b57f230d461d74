"""Forward kinematics of the skeleton and the analytic fingertip Jacobian (paper §3.1, eq. 3).

A pose ``q`` is root translation (3, metres), root rotation vector (3, radians), then the joint angles
(radians) in ``Skeleton.dof_names`` order. The Jacobian uses the tangent-space derivative of a rotation:
turning by ``dphi`` about a world axis ``k`` changes ``R`` to ``(I + dphi skew(k)) R``, so a point ``p``
carried by that joint moves by ``k x (p - pivot) dphi``. For the root rotation vector ``r`` the world
axis of ``d r_j`` is the j-th column of the left Jacobian of SO(3) at ``r``, which keeps the Jacobian exact
(not only at ``r = 0``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import warp as wp

from softhand.checks import float_array
from softhand.hand.anthropometry import N_BONES
from softhand.hand.skeleton import N_ROOT_DOFS, PARENTS, Skeleton


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix of a 3-vector: ``skew(a) @ b == cross(a, b)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` radians about the unit ``axis`` (Rodrigues' formula)."""
    k = skew(axis)
    # 2 sin^2(angle/2) is 1 - cos(angle) without its cancellation at small angles.
    return np.eye(3) + np.sin(angle) * k + 2.0 * np.sin(0.5 * angle) ** 2 * (k @ k)


def exp_so3(r: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``r`` (radians)."""
    theta = float(np.linalg.norm(r))
    if theta < 1e-12:
        return np.eye(3) + skew(r)
    return axis_angle_matrix(r / theta, theta)


def left_jacobian_so3(r: np.ndarray) -> np.ndarray:
    """Left Jacobian of SO(3): ``exp(r + dr) = exp(J_l(r) dr) exp(r)`` to first order."""
    theta = float(np.linalg.norm(r))
    k = skew(r)
    if theta < 1e-3:
        # Series of both coefficients: their closed forms lose digits to cancellation at small angles.
        return np.eye(3) + (0.5 - theta**2 / 24.0) * k + (1.0 / 6.0 - theta**2 / 120.0) * (k @ k)
    return (
        np.eye(3)
        + 2.0 * np.sin(0.5 * theta) ** 2 / theta**2 * k
        + (theta - np.sin(theta)) / theta**3 * (k @ k)
    )


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector (radians) of the rotation matrix ``R``; the inverse of :func:`exp_so3`."""
    cos_theta = np.clip((np.trace(R) - 1.0) * 0.5, -1.0, 1.0)
    theta = float(np.arccos(cos_theta))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-6:
        return 0.5 * w
    if np.pi - theta < 1e-4:
        # Near a half turn the antisymmetric part vanishes: take the axis from the symmetric part.
        S = 0.5 * (R + np.eye(3))
        axis = S[np.argmax(np.diag(S))]
        axis = axis / np.linalg.norm(axis)
        return theta * axis * (1.0 if axis.dot(w) >= 0.0 else -1.0)
    return theta / (2.0 * np.sin(theta)) * w


MAX_ROOT_DISTANCE = 1e3
"""m: a pose whose root is farther than this from the origin is refused (a glitch, not a hand)."""
MAX_ANGLE = 1e3
"""rad: a pose with a larger rotation-vector or joint-angle entry is refused."""


def check_pose(skeleton: Skeleton, q: np.ndarray, name: str = "q") -> np.ndarray:
    """``q`` as a float64 vector of the skeleton's DOF count, finite, real (no booleans), its root
    within :data:`MAX_ROOT_DISTANCE` and its angles within :data:`MAX_ANGLE`; ValueError naming
    ``name`` otherwise."""
    q = float_array(name, q, (skeleton.n_dofs,))
    if np.linalg.norm(q[:3]) > MAX_ROOT_DISTANCE:
        raise ValueError(f"{name}: the root is {np.linalg.norm(q[:3]):.3g} m from the origin (at most {MAX_ROOT_DISTANCE:g})")
    if np.abs(q[3:]).max() > MAX_ANGLE:
        raise ValueError(f"{name}: an angle of {np.abs(q[3:]).max():.3g} rad (at most {MAX_ANGLE:g})")
    return q


def forward_kinematics(skeleton: Skeleton, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World rotations (16, 3, 3), bone origins (16, 3) and world joint-DOF axes (n_joint_dofs, 3)."""
    q = check_pose(skeleton, q)
    rot = np.empty((N_BONES, 3, 3))
    pos = np.empty((N_BONES, 3))
    axes_world = np.empty_like(skeleton.dof_axes)
    rot[0] = exp_so3(q[3:6])
    pos[0] = q[0:3]
    joint_q = q[N_ROOT_DOFS:]
    dof = 0
    n_joint = len(skeleton.dof_bones)
    rest = skeleton.joint_positions
    for b in range(1, N_BONES):
        p = PARENTS[b]
        R = rot[p].copy()
        while dof < n_joint and skeleton.dof_bones[dof] == b:
            axes_world[dof] = R @ skeleton.dof_axes[dof]
            R = R @ axis_angle_matrix(skeleton.dof_axes[dof], joint_q[dof])
            dof += 1
        rot[b] = R
        pos[b] = pos[p] + rot[p] @ (rest[b] - rest[p])
    return rot, pos, axes_world


def check_poses(skeleton: Skeleton, q: np.ndarray, count: int, name: str = "q") -> np.ndarray:
    """``q`` as ``count`` poses (count, n_dofs): one pose (n_dofs,) for all or one per row, each as
    :func:`check_pose` wants it; ValueError naming ``name`` (and the row) otherwise."""
    q = np.asarray(q)
    if q.ndim == 1:
        return np.tile(check_pose(skeleton, q, name), (count, 1))
    q = float_array(name, q, (count, skeleton.n_dofs))
    bad = (np.linalg.norm(q[:, :3], axis=1) > MAX_ROOT_DISTANCE) | (np.abs(q[:, 3:]).max(axis=1) > MAX_ANGLE)
    if bad.any():  # the first bad row's own message
        k = int(np.argmax(bad))
        check_pose(skeleton, q[k], f"{name}[{k}]")
    return q


def bone_transforms(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    """(16, 4, 4) world transforms of the bone frames at pose ``q``."""
    rot, pos, _ = forward_kinematics(skeleton, q)
    out = np.zeros((N_BONES, 4, 4))
    out[:, :3, :3] = rot
    out[:, :3, 3] = pos
    out[:, 3, 3] = 1.0
    return out


def fingertips(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    """(5, 3) world fingertip positions (skin tips), thumb..pinky, metres."""
    rot, pos, _ = forward_kinematics(skeleton, q)
    return tips_of_bones(skeleton, rot, pos)


def tips_of_bones(skeleton: Skeleton, rotations: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(5, 3) fingertips (m) carried by bones of world ``rotations`` (16, 3, 3) and joint
    ``positions`` (16, 3), m: the kinematic pose's or the simulated bones'."""
    b = skeleton.tip_bones
    return positions[b] + np.einsum("kij,kj->ki", rotations[b], skeleton.tip_local)


def tips_of_transforms(skeleton: Skeleton, bone_transforms: np.ndarray) -> np.ndarray:
    """(5, 3) the fingertips (m) carried by bone transforms (16, 4, 4): a pose's
    (``Hand.bone_transforms``) or the simulated bones' (``Simulator.bone_transforms``)."""
    return tips_of_bones(skeleton, bone_transforms[:, :3, :3], bone_transforms[:, :3, 3])


def _ancestors(bone: int) -> set[int]:
    out = set()
    while bone >= 0:
        out.add(bone)
        bone = int(PARENTS[bone])
    return out


def fingertip_jacobian(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    """(15, n_dofs) Jacobian of the fingertips: rows 3i..3i+2 are d fingertip_i / d q."""
    q = check_pose(skeleton, q)
    rot, pos, axes_world = forward_kinematics(skeleton, q)
    tips = tips_of_bones(skeleton, rot, pos)
    jac = np.zeros((15, skeleton.n_dofs))
    root_axes = left_jacobian_so3(q[3:6])
    for i, tip in enumerate(tips):
        rows = slice(3 * i, 3 * i + 3)
        jac[rows, 0:3] = np.eye(3)
        jac[rows, 3:6] = np.cross(root_axes.T, tip - pos[0]).T
        chain = _ancestors(int(skeleton.tip_bones[i]))
        for d, bone in enumerate(skeleton.dof_bones):
            if bone in chain:
                jac[rows, N_ROOT_DOFS + d] = np.cross(axes_world[d], tip - pos[bone])
    return jac


def joint_angles(skeleton: Skeleton, transforms: np.ndarray) -> np.ndarray:
    """The pose ``q`` whose :func:`bone_transforms` are ``transforms`` (16, 4, 4), for the joint DOFs
    exactly where each joint's rotation lies on its axes (as in every kinematic pose); for a simulated
    hand, whose joints are soft, the nearest angles. The root is the wrist's translation and rotation."""
    T = np.asarray(transforms, dtype=np.float64)
    if T.shape != (N_BONES, 4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"transforms must be finite with shape (16, 4, 4), got {T.shape}")
    q = np.zeros(skeleton.n_dofs)
    q[0:3] = T[0, :3, 3]
    q[3:6] = log_so3(T[0, :3, :3])
    for bone in range(1, N_BONES):
        dofs = np.flatnonzero(skeleton.dof_bones == bone)
        R = T[PARENTS[bone], :3, :3].T @ T[bone, :3, :3]
        axes = skeleton.dof_axes[dofs]
        if len(dofs) == 1:
            n = axes[0]
            w = log_so3(R)
            q[N_ROOT_DOFS + dofs[0]] = float(w @ n)
        else:
            a1, a2 = axes[0], axes[1]
            c = np.cross(a1, a2)
            w = R @ a2  # the child's a2 in the parent frame: cos(q1) a2 + sin(q1) (a1 x a2)
            u = R.T @ a1  # the parent's a1 in the child frame: cos(q2) a1 + sin(q2) (a1 x a2)
            q[N_ROOT_DOFS + dofs[0]] = np.arctan2(w @ c, w @ a2)
            q[N_ROOT_DOFS + dofs[1]] = np.arctan2(u @ c, u @ a1)
    return q


def device_skeletons(skeletons: Sequence[Skeleton], device) -> list[wp.array]:
    """The skeleton arrays of the device kinematics (``kernels.retarget_kernels.bone_frames``) on
    ``device``: each bone's parent (the root its own), every skeleton's bone origins from their
    parents' at rest (len(skeletons), N_BONES; m), each bone's first joint DOF (N_BONES + 1) and the
    DOF axes. The skeletons share the first one's layout (joint axes and DOFs); lengths may differ."""
    parents = np.maximum(PARENTS, 0)
    rest = np.stack([sk.joint_positions for sk in skeletons])
    first = skeletons[0]
    return [
        wp.array(parents, dtype=int, device=device),
        wp.array(rest - rest[:, parents], dtype=wp.vec3d, device=device),
        wp.array(np.searchsorted(first.dof_bones, np.arange(N_BONES + 1)).astype(np.int32), dtype=int, device=device),
        wp.array(first.dof_axes, dtype=wp.vec3d, device=device),
    ]

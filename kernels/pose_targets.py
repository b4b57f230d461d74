"""The tracking springs' targets from poses: each world's forward kinematics on the device.

One thread per world: the bone frames of its pose (:func:`~kernels.retarget_kernels.bone_frames`, the
retargeter's own kinematics), then each bone's target centre of mass and axes, the arrays of
``softhand.sim.control.Control``. A pose row is root translation (3, m), root rotation vector (3, rad),
then the joint angles (rad).
"""

import warp as wp

from . import MODULE_OPTIONS
from .retarget_kernels import bone_frames

wp.set_module_options(MODULE_OPTIONS)


@wp.kernel
def bone_targets(
    q: wp.array2d(dtype=wp.float64),
    parent: wp.array(dtype=int),
    rest_offset: wp.array2d(dtype=wp.vec3d),
    bone_dof_start: wp.array(dtype=int),
    dof_axis: wp.array(dtype=wp.vec3d),
    joint_minus_com: wp.array2d(dtype=wp.vec3d),
    rot: wp.array2d(dtype=wp.mat33d),
    pos: wp.array2d(dtype=wp.vec3d),
    axis_world: wp.array2d(dtype=wp.vec3d),
    com_out: wp.array(dtype=wp.vec3d),
    axes_out: wp.array(dtype=wp.vec3d),
):
    """World ``w``'s bones at pose ``q[w]`` (its skeleton: row ``w`` of ``rest_offset`` and of
    ``joint_minus_com``, each bone's joint minus its rest centre of mass): centre of mass
    ``com_out[w * bones + b]`` and the columns of its rotation, ``axes_out[3 (w * bones + b) + k]``."""
    w = wp.tid()
    bone_frames(w, q, parent, rest_offset, w, bone_dof_start, dof_axis, rot, pos, axis_world)
    bones = rest_offset.shape[1]
    for b in range(bones):
        R = rot[w, b]
        i = w * bones + b
        com_out[i] = pos[w, b] - R @ joint_minus_com[w, b]
        for k in range(3):
            axes_out[3 * i + k] = wp.vec3d(R[0, k], R[1, k], R[2, k])

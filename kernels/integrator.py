"""Implicit Euler bookkeeping: inertial targets at the start of a frame, trial states, velocities.

Inertia, damping and gravity are one spring per unknown to a predicted target (kernels/springs.py):
``m (1+ch)/(2h^2) |x - t|^2`` with ``t = x_n + (h v_n + h^2 g) / (1 + c h)`` for a node or a body's
centre of mass (h the step, c the damping rate, g gravity), and for each principal axis ``e`` of a body
``t = (exp(h w_n) R_n e + c h R_n e) / (1 + c h)``; each body has its own damping rate (the hand's
flesh and bones are damped, rigid objects are not). State arrays are float64, SI units.
"""

import warp as wp

from . import MODULE_OPTIONS
from .object_contact import HAND_CONTACTS

wp.set_module_options(MODULE_OPTIONS)


@wp.func
def rotation_exp(v: wp.vec3d):
    """Rotation matrix of the rotation vector ``v`` (rad)."""
    angle = wp.length(v)
    if angle < wp.float64(1e-12):
        return wp.identity(3, dtype=wp.float64) + wp.skew(v)
    return wp.quat_to_matrix(wp.quat_from_axis_angle(v / angle, angle))


@wp.func
def rotation_log(R: wp.mat33d):
    """Rotation vector (rad) of the rotation matrix ``R``."""
    q = wp.quat_from_matrix(R)
    axis = wp.vec3d()
    angle = wp.float64(0.0)
    wp.quat_to_axis_angle(q, axis, angle)
    return axis * angle


@wp.kernel
def node_inertia_targets(
    x_prev: wp.array(dtype=wp.vec3d),
    v_prev: wp.array(dtype=wp.vec3d),
    dt: wp.float64,
    damping: wp.float64,
    gravity: wp.vec3d,
    offset: int,
    target_out: wp.array(dtype=wp.vec3d),
):
    """Inertial targets of the nodes."""
    i = wp.tid()
    s = wp.float64(1.0) / (wp.float64(1.0) + damping * dt)
    target_out[offset + i] = x_prev[i] + s * (dt * v_prev[i] + dt * dt * gravity)


@wp.kernel
def body_inertia_targets(
    com_prev: wp.array(dtype=wp.vec3d),
    vel_prev: wp.array(dtype=wp.vec3d),
    rot_prev: wp.array(dtype=wp.mat33d),
    omega_prev: wp.array(dtype=wp.vec3d),
    principal_axes: wp.array(dtype=wp.vec3d),
    dt: wp.float64,
    damping: wp.array(dtype=wp.float64),
    gravity: wp.vec3d,
    translation_offset: int,
    rotation_offset: int,
    target_out: wp.array(dtype=wp.vec3d),
):
    """Inertial targets of the bodies."""
    b = wp.tid()
    ch = damping[b] * dt
    s = wp.float64(1.0) / (wp.float64(1.0) + ch)
    target_out[translation_offset + b] = com_prev[b] + s * (dt * vel_prev[b] + dt * dt * gravity)
    R = rot_prev[b]
    R_pred = rotation_exp(dt * omega_prev[b]) * R
    for k in range(3):
        e = principal_axes[3 * b + k]
        target_out[rotation_offset + 3 * b + k] = s * (R_pred * e + ch * (R * e))


@wp.kernel
def carried_step(
    v: wp.array(dtype=wp.vec3d),
    vel: wp.array(dtype=wp.vec3d),
    omega: wp.array(dtype=wp.vec3d),
    v_last: wp.array(dtype=wp.vec3d),
    vel_last: wp.array(dtype=wp.vec3d),
    omega_last: wp.array(dtype=wp.vec3d),
    dt: wp.float64,
    extrapolation: wp.float64,
    contact_stats: wp.array(dtype=wp.float64),
    n_nodes: int,
    step_out: wp.array(dtype=wp.vec3d),
):
    """The step from the last state to where the velocities carry it in ``dt`` (the Newton start, once
    :func:`apply_step` applies it): ``h (v + c (v - v_last))`` per node and, with v and w, per body,
    where ``c`` is ``extrapolation`` (1 keeps the last frame's acceleration) unless the last frame had
    contacts of the skin (``contact_stats[HAND_CONTACTS]``), and 0 (the velocity only) if it had."""
    i = wp.tid()
    c = wp.where(contact_stats[HAND_CONTACTS] == wp.float64(0.0), extrapolation, wp.float64(0.0))
    if i < n_nodes:
        step_out[i] = dt * (v[i] + c * (v[i] - v_last[i]))
    else:
        b = i - n_nodes
        step_out[n_nodes + 2 * b] = dt * (vel[b] + c * (vel[b] - vel_last[b]))
        step_out[n_nodes + 2 * b + 1] = dt * (omega[b] + c * (omega[b] - omega_last[b]))


@wp.func
def step_state(
    i: int,
    x: wp.array(dtype=wp.vec3d),
    com: wp.array(dtype=wp.vec3d),
    rot: wp.array(dtype=wp.mat33d),
    step: wp.array(dtype=wp.vec3d),
    alpha: wp.float64,
    n_nodes: int,
    x_out: wp.array(dtype=wp.vec3d),
    com_out: wp.array(dtype=wp.vec3d),
    rot_out: wp.array(dtype=wp.mat33d),
):
    """Node ``i`` (or body ``i - n_nodes``) of the state ``y + alpha step``: nodes and centres of mass
    add, rotations turn by exp(alpha d)."""
    if i < n_nodes:
        x_out[i] = x[i] + alpha * step[i]
    else:
        b = i - n_nodes
        com_out[b] = com[b] + alpha * step[n_nodes + 2 * b]
        rot_out[b] = rotation_exp(alpha * step[n_nodes + 2 * b + 1]) * rot[b]


@wp.kernel
def apply_step(
    x: wp.array(dtype=wp.vec3d),
    com: wp.array(dtype=wp.vec3d),
    rot: wp.array(dtype=wp.mat33d),
    step: wp.array(dtype=wp.vec3d),
    alpha: wp.array(dtype=wp.float64),
    n_nodes: int,
    x_out: wp.array(dtype=wp.vec3d),
    com_out: wp.array(dtype=wp.vec3d),
    rot_out: wp.array(dtype=wp.mat33d),
):
    """The state ``y + alpha[0] step`` (:func:`step_state`), a thread per node and per body."""
    step_state(wp.tid(), x, com, rot, step, alpha[0], n_nodes, x_out, com_out, rot_out)


@wp.kernel
def finish_nodes(
    x: wp.array(dtype=wp.vec3d), x_prev: wp.array(dtype=wp.vec3d), dt: wp.float64, v: wp.array(dtype=wp.vec3d), v_last_out: wp.array(dtype=wp.vec3d)
):
    """The last frame's v into ``v_last_out``, v = (x - x_n)/h, then x_n = x."""
    i = wp.tid()
    v_last_out[i] = v[i]
    v[i] = (x[i] - x_prev[i]) / dt
    x_prev[i] = x[i]


@wp.kernel
def finish_bodies(
    com: wp.array(dtype=wp.vec3d),
    rot: wp.array(dtype=wp.mat33d),
    com_prev: wp.array(dtype=wp.vec3d),
    rot_prev: wp.array(dtype=wp.mat33d),
    dt: wp.float64,
    vel: wp.array(dtype=wp.vec3d),
    omega: wp.array(dtype=wp.vec3d),
    vel_last_out: wp.array(dtype=wp.vec3d),
    omega_last_out: wp.array(dtype=wp.vec3d),
):
    """The last frame's velocities into the ``_last_out`` arrays, v = (c - c_n)/h, w = log(R R_n^T)/h,
    then the current state becomes the previous one."""
    b = wp.tid()
    vel_last_out[b] = vel[b]
    omega_last_out[b] = omega[b]
    vel[b] = (com[b] - com_prev[b]) / dt
    omega[b] = rotation_log(rot[b] * wp.transpose(rot_prev[b])) / dt
    com_prev[b] = com[b]
    rot_prev[b] = rot[b]

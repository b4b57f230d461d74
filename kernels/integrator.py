"""Implicit Euler bookkeeping: inertial targets at the start of a frame, trial states, velocities.

Inertia, damping and gravity are one spring per unknown to a predicted target (kernels/springs.py):
``m (1+ch)/(2h^2) |x - t|^2`` with ``t = x_n + (h v_n + h^2 g) / (1 + c h)`` for a node or a body's
centre of mass (h the step, c the damping rate, g gravity), and for each principal axis ``e`` of a body
``t = (exp(h w_n) R_n e + c h R_n e) / (1 + c h)``; each body has its own damping rate (the hand's
flesh and bones are damped, rigid objects are not). State arrays are float64, SI units.
"""

import warp as wp

from . import MODULE_OPTIONS
from .object_contact import skin_touched
from .worlds import WorldLayout, thread_world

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
    # Model:
    dt: wp.float64,
    damping: wp.float64,
    gravity: wp.vec3d,
    offset: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    v_in: wp.array(dtype=wp.vec3d),
    # Out:
    target_out: wp.array(dtype=wp.vec3d),
):
    """Inertial targets of the nodes."""
    i = wp.tid()
    s = wp.float64(1.0) / (wp.float64(1.0) + damping * dt)
    target_out[offset + i] = x_in[i] + s * (dt * v_in[i] + dt * dt * gravity)


@wp.kernel
def body_inertia_targets(
    # Model:
    principal_axes: wp.array(dtype=wp.vec3d),
    dt: wp.float64,
    damping: wp.array(dtype=wp.float64),
    gravity: wp.vec3d,
    translation_offset: int,
    rotation_offset: int,
    # Data in:
    com_in: wp.array(dtype=wp.vec3d),
    vel_in: wp.array(dtype=wp.vec3d),
    rot_in: wp.array(dtype=wp.mat33d),
    omega_in: wp.array(dtype=wp.vec3d),
    # Out:
    target_out: wp.array(dtype=wp.vec3d),
):
    """Inertial targets of the bodies."""
    b = wp.tid()
    ch = damping[b] * dt
    s = wp.float64(1.0) / (wp.float64(1.0) + ch)
    target_out[translation_offset + b] = com_in[b] + s * (dt * vel_in[b] + dt * dt * gravity)
    R = rot_in[b]
    R_pred = rotation_exp(dt * omega_in[b]) * R
    for k in range(3):
        e = principal_axes[3 * b + k]
        target_out[rotation_offset + 3 * b + k] = s * (R_pred * e + ch * (R * e))


@wp.kernel
def carried_step(
    # Model:
    dt: wp.float64,
    extrapolation: wp.float64,
    layout: WorldLayout,
    # Data in:
    v_in: wp.array(dtype=wp.vec3d),
    vel_in: wp.array(dtype=wp.vec3d),
    omega_in: wp.array(dtype=wp.vec3d),
    v_last_in: wp.array(dtype=wp.vec3d),
    vel_last_in: wp.array(dtype=wp.vec3d),
    omega_last_in: wp.array(dtype=wp.vec3d),
    contact_stats_in: wp.array2d(dtype=wp.float64),
    # Out:
    step_out: wp.array(dtype=wp.vec3d),
):
    """The step from the last state to where the velocities carry it in ``dt`` (the Newton start, once
    :func:`apply_step` applies it): ``h (v_in + c (v_in - v_last_in))`` per node and, with the bodies' velocities, per body,
    where ``c`` is ``extrapolation`` (1 keeps the last frame's acceleration) unless the last frame had
    contacts of the skin (its world's ``contact_stats_in[world, HAND_CONTACTS]``), and 0 (the velocity
    only) if it had."""
    i = wp.tid()
    n_nodes = layout.n_nodes
    w = thread_world(layout, i)
    c = wp.where(skin_touched(contact_stats_in, w), wp.float64(0.0), extrapolation)
    if i < n_nodes:
        step_out[i] = dt * (v_in[i] + c * (v_in[i] - v_last_in[i]))
    else:
        b = i - n_nodes
        step_out[n_nodes + 2 * b] = dt * (vel_in[b] + c * (vel_in[b] - vel_last_in[b]))
        step_out[n_nodes + 2 * b + 1] = dt * (omega_in[b] + c * (omega_in[b] - omega_last_in[b]))


@wp.func
def step_state(
    i: int,
    x_in: wp.array(dtype=wp.vec3d),
    com_in: wp.array(dtype=wp.vec3d),
    rot_in: wp.array(dtype=wp.mat33d),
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
        x_out[i] = x_in[i] + alpha * step[i]
    else:
        b = i - n_nodes
        com_out[b] = com_in[b] + alpha * step[n_nodes + 2 * b]
        rot_out[b] = rotation_exp(alpha * step[n_nodes + 2 * b + 1]) * rot_in[b]


@wp.kernel
def apply_step(
    # Model:
    layout: WorldLayout,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    com_in: wp.array(dtype=wp.vec3d),
    rot_in: wp.array(dtype=wp.mat33d),
    # In:
    step: wp.array(dtype=wp.vec3d),
    alpha: wp.array(dtype=wp.float64),
    # Data out:
    x_out: wp.array(dtype=wp.vec3d),
    com_out: wp.array(dtype=wp.vec3d),
    rot_out: wp.array(dtype=wp.mat33d),
):
    """The state ``y + alpha[world] step`` (:func:`step_state`), a thread per node and per body."""
    i = wp.tid()
    step_state(i, x_in, com_in, rot_in, step, alpha[thread_world(layout, i)], layout.n_nodes, x_out, com_out, rot_out)


@wp.kernel
def finish_nodes(
    # Model:
    dt: wp.float64,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    v_in: wp.array(dtype=wp.vec3d),
    # Data out:
    x_out: wp.array(dtype=wp.vec3d),
    v_out: wp.array(dtype=wp.vec3d),
    v_last_out: wp.array(dtype=wp.vec3d),
):
    """The frame's node velocities ``v_out = (x_out - x_in) / h``; the frame before's, ``v_in``, into ``v_last_out``."""
    i = wp.tid()
    v_last_out[i] = v_in[i]
    v_out[i] = (x_out[i] - x_in[i]) / dt


@wp.kernel
def finish_bodies(
    # Model:
    dt: wp.float64,
    # Data in:
    com_in: wp.array(dtype=wp.vec3d),
    rot_in: wp.array(dtype=wp.mat33d),
    vel_in: wp.array(dtype=wp.vec3d),
    omega_in: wp.array(dtype=wp.vec3d),
    # Data out:
    com_out: wp.array(dtype=wp.vec3d),
    rot_out: wp.array(dtype=wp.mat33d),
    vel_out: wp.array(dtype=wp.vec3d),
    omega_out: wp.array(dtype=wp.vec3d),
    vel_last_out: wp.array(dtype=wp.vec3d),
    omega_last_out: wp.array(dtype=wp.vec3d),
):
    """The frame's body velocities ``v = (c_out - c_in) / h``, ``w = log(R_out R_in^T) / h``; the frame
    before's (``_in``) into the ``_last_out`` arrays."""
    b = wp.tid()
    vel_last_out[b] = vel_in[b]
    omega_last_out[b] = omega_in[b]
    vel_out[b] = (com_out[b] - com_in[b]) / dt
    omega_out[b] = rotation_log(rot_out[b] * wp.transpose(rot_in[b])) / dt

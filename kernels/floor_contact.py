"""Contact of rigid-body surface samples with the floor plane y = floor: penalty and lagged friction.

For a sample ``p = c_b + R_b r`` (r from the body's centre of mass, body frame):

- normal: ``k/2 max(floor - p_y, 0)^2`` (penalty stiffness k, N/m per sample);
- friction (kernels/friction.py): ``mu lam f0(|u|)`` with ``u`` the tangential (x, z) offset of the
  sample from its anchor on the floor, ``lam`` the sample's normal force at the start of the frame.

Unknown layout and the body-point chain rule follow kernels/springs.py (translation block
``n_nodes + 2b``, rotation block ``n_nodes + 2b + 1``; ``project_spd`` drops the lever's second-order term;
the point-space Hessians here are already positive semi-definite).
"""

import warp as wp

from . import MODULE_OPTIONS
from .friction import f0 as friction_f0
from .friction import friction_terms, slide_anchor
from .springs import lever_curvature
from .worlds import body_world

wp.set_module_options(MODULE_OPTIONS)

FLOOR_HESSIAN_BLOCKS = 4
"""Blocks per sample: (translation, translation), (translation, rotation), (rotation, translation), (rotation, rotation)."""

ZERO_Y = wp.constant(wp.vec3d(1.0, 0.0, 1.0))


@wp.func
def _tangential(v: wp.vec3d):
    return wp.vec3d(v[0], wp.float64(0.0), v[2])


@wp.kernel
def floor_lag(
    # Model:
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    floor: wp.float64,
    eps: wp.float64,
    # Data in:
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    normal_force_in: wp.array(dtype=wp.float64),
    anchor_in: wp.array(dtype=wp.vec3d),
    # Data out:
    normal_force_out: wp.array(dtype=wp.float64),
    anchor_out: wp.array(dtype=wp.vec3d),
):
    """At the start of a frame (the state is the last frame's end): each sample's normal force, and its
    friction anchor, kept (or dragged behind, :func:`kernels.friction.slide_anchor`) if the sample was
    in contact at the last frame's start too (``_in``), else set where the sample is."""
    i = wp.tid()
    b = sample_body[i]
    p = body_com_in[b] + body_rot_in[b] * sample_local[i]
    lam = stiffness[i] * wp.max(floor - p[1], wp.float64(0.0))
    if lam > wp.float64(0.0) and normal_force_in[i] > wp.float64(0.0):
        anchor_out[i] = anchor_in[i] + slide_anchor(_tangential(p - anchor_in[i]), eps)
    else:
        anchor_out[i] = p
    normal_force_out[i] = lam


@wp.func
def floor_energy_at(
    i: int,
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    friction: wp.array(dtype=wp.float64),
    normal_force_in: wp.array(dtype=wp.float64),
    anchor_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    floor: wp.float64,
    eps: wp.float64,
) -> wp.float64:
    """Sample ``i``'s contact and friction energy (J)."""
    b = sample_body[i]
    p = body_com_in[b] + body_rot_in[b] * sample_local[i]
    depth = wp.max(floor - p[1], wp.float64(0.0))
    e = wp.float64(0.5) * stiffness[i] * depth * depth
    lam = normal_force_in[i]
    if lam > wp.float64(0.0):
        e += friction[i] * lam * friction_f0(wp.length(_tangential(p - anchor_in[i])), eps)
    return e


@wp.kernel
def floor_energy(
    # Model:
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    friction: wp.array(dtype=wp.float64),
    floor: wp.float64,
    eps: wp.float64,
    world_bodies: int,
    # Data in:
    normal_force_in: wp.array(dtype=wp.float64),
    anchor_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    active_in: wp.array(dtype=int),
    # Data out:
    energy_out: wp.array(dtype=wp.float64),
):
    """Add every sample's energy (J) to its world's ``energy_out[world]``, in the worlds ``active_in``."""
    i = wp.tid()
    w = body_world(sample_body[i], world_bodies)
    if active_in[w] != 0:
        e = floor_energy_at(i, sample_body, sample_local, stiffness, friction, normal_force_in, anchor_in, body_com_in, body_rot_in, floor, eps)
        wp.atomic_add(energy_out, w, e)


@wp.kernel
def floor_gradient_hessian(
    # Model:
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    friction: wp.array(dtype=wp.float64),
    floor: wp.float64,
    eps: wp.float64,
    n_nodes: int,
    world_bodies: int,
    # Data in:
    normal_force_in: wp.array(dtype=wp.float64),
    anchor_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    project_spd: int,
    active_in: wp.array(dtype=int),
    # Data out:
    grad_out: wp.array(dtype=wp.vec3d),
    hess_out: wp.array(dtype=wp.mat33d),
):
    """Each sample's gradient into its body's blocks and its 4 Hessian blocks, in the worlds ``active_in``."""
    i = wp.tid()
    b = sample_body[i]
    if active_in[body_world(b, world_bodies)] == 0:
        return
    a = body_rot_in[b] * sample_local[i]
    p = body_com_in[b] + a
    f = wp.vec3d()
    K = wp.mat33d()
    depth = floor - p[1]
    if depth > wp.float64(0.0):
        f[1] = -stiffness[i] * depth
        K[1, 1] = stiffness[i]
    lam = normal_force_in[i]
    if lam > wp.float64(0.0):
        ef, ff, Kf = friction_terms(_tangential(p - anchor_in[i]), wp.diag(ZERO_Y), friction[i] * lam, eps)
        f = f + ff
        K = K + Kf
    t_dof = n_nodes + 2 * b
    wp.atomic_add(grad_out, t_dof, f)
    wp.atomic_add(grad_out, t_dof + 1, wp.cross(a, f))
    Jr = -wp.skew(a)  # dp / d(rotation increment)
    h_rr = wp.transpose(Jr) * K * Jr
    if project_spd == 0:
        h_rr = h_rr + lever_curvature(f, a)
    hess_out[4 * i + 0] = K
    hess_out[4 * i + 1] = K * Jr
    hess_out[4 * i + 2] = wp.transpose(Jr) * K
    hess_out[4 * i + 3] = h_rr


@wp.kernel
def floor_penetration(
    # Model:
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    floor: wp.float64,
    world_bodies: int,
    # Data in:
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # Data out:
    stats_out: wp.array2d(dtype=wp.float64),
):
    """Per world w: stats_out[w, 0] = deepest penetration (m), stats_out[w, 1] += samples in contact,
    stats_out[w, 2] += their normal force (N)."""
    i = wp.tid()
    b = sample_body[i]
    depth = floor - (body_com_in[b] + body_rot_in[b] * sample_local[i])[1]
    if depth > wp.float64(0.0):
        w = body_world(b, world_bodies)
        wp.atomic_max(stats_out, w, 0, depth)
        wp.atomic_add(stats_out, w, 1, wp.float64(1.0))
        wp.atomic_add(stats_out, w, 2, stiffness[i] * depth)

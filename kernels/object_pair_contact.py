"""Contact between rigid objects: each object's surface samples against every other object's signed
distance, with the same penalty and friction as the skin's (kernels/object_contact.py).

A pair is (sample ``s`` of body A, object ``o`` of body B != A). The sample is ``p = c_A + R_A r_s``;
its position in B's centre-of-mass frame ``R_B^T (p - c_B)`` gives the depth ``-sdf_o``, the penalty
``k_s/2 max(-sdf, 0)^2`` and the outward normal ``n``. Friction (kernels/friction.py) is
``mu lam f0(|u|)`` with ``u = T (p - c_B - R_B r)``: ``r`` the pair's anchor, a material point of B,
``lam`` and ``T`` the normal force and tangent projector at the frame's start; ``mu`` is the pair's
(``friction[k]``: the mean of the two objects' coefficients). ``stiffness`` is per sample.

The relative motion ``w = dp - (point of B)`` has the Jacobian ``I`` (A's translation), ``-[a]x``
(A's rotation, ``a = R_A r_s``), ``-I`` (B's translation) and ``[l]x`` (B's rotation, lever ``l`` =
``p - c_B`` for the penalty, ``R_B r`` for friction): the gradient is exact and the Hessian is
Gauss–Newton, ``J^T K J``, positive semi-definite. Each pair writes 16 Hessian blocks over (A
translation, A rotation, B translation, B rotation), row-major. Unknown blocks follow
kernels/springs.py (body ``b``: translation ``n_nodes + 2b``, rotation ``n_nodes + 2b + 1``).
"""

import warp as wp

from . import MODULE_OPTIONS
from .friction import friction_terms, slide_body_anchor
from .object_contact import shape_normal, shape_sdf
from .worlds import body_world

wp.set_module_options(MODULE_OPTIONS)

OBJECT_PAIR_HESSIAN_BLOCKS = 16


@wp.func
def _pair_geometry(
    k: int,
    pair_sample: wp.array(dtype=int),
    pair_object: wp.array(dtype=int),
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
):
    """(depth (m, positive inside), world normal of B's surface, a = R_A r_s, d = p - c_B, B's rotation)."""
    s = pair_sample[k]
    o = pair_object[k]
    a = body_rot_in[sample_body[s]] * sample_local[s]
    b = object_body[o]
    R = body_rot_in[b]
    d = body_com_in[sample_body[s]] + a - body_com_in[b]
    local = wp.transpose(R) * d - shape_offset[o]
    depth = -shape_sdf(shape_kind[o], shape_size[o], shape_mesh[o], local)
    n = R * shape_normal(shape_kind[o], shape_size[o], shape_mesh[o], local)
    return depth, n, a, d, R


@wp.kernel
def object_pair_lag(
    # Model:
    pair_sample: wp.array(dtype=int),
    pair_object: wp.array(dtype=int),
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    eps: wp.float64,
    # Data in:
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    normal_force_in: wp.array(dtype=wp.float64),
    anchor_in: wp.array(dtype=wp.vec3d),
    # Data out:
    normal_force_out: wp.array(dtype=wp.float64),
    normal_out: wp.array(dtype=wp.vec3d),
    anchor_out: wp.array(dtype=wp.vec3d),
):
    """At the start of a frame, per pair: normal force, normal and friction anchor (kept, or dragged
    behind by :func:`kernels.friction.slide_anchor`, if the pair was in contact at the last frame's
    start too (``_in``); else B's material point under the sample)."""
    k = wp.tid()
    depth, n, a, d, R = _pair_geometry(
        k, pair_sample, pair_object, sample_body, sample_local, object_body, shape_kind, shape_size, shape_mesh,
        shape_offset, body_com_in, body_rot_in,
    )  # fmt: skip
    lam = stiffness[pair_sample[k]] * wp.max(depth, wp.float64(0.0))
    if lam > wp.float64(0.0) and normal_force_in[k] > wp.float64(0.0):
        anchor_out[k] = slide_body_anchor(anchor_in[k], d, R, n, eps)
    else:
        anchor_out[k] = wp.transpose(R) * d
    normal_force_out[k] = lam
    normal_out[k] = n


@wp.func
def _pair_terms(
    k: int,
    pair_sample: wp.array(dtype=int),
    pair_object: wp.array(dtype=int),
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    friction: wp.array(dtype=wp.float64),
    eps: wp.float64,
    normal_force_in: wp.array(dtype=wp.float64),
    normal_in: wp.array(dtype=wp.vec3d),
    anchor_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
):
    """Energy (J), the world gradient and Gauss–Newton Hessian of the penalty (``fn``, ``Kn``) and of
    friction (``ff``, ``Kf``), the sample's lever ``a``, and B's levers for each (``d``, ``l``)."""
    depth, n, a, d, R = _pair_geometry(
        k, pair_sample, pair_object, sample_body, sample_local, object_body, shape_kind, shape_size, shape_mesh,
        shape_offset, body_com_in, body_rot_in,
    )  # fmt: skip
    s = pair_sample[k]
    e = wp.float64(0.0)
    fn = wp.vec3d()
    Kn = wp.mat33d()
    if depth > wp.float64(0.0):
        e = wp.float64(0.5) * stiffness[s] * depth * depth
        fn = -stiffness[s] * depth * n
        Kn = stiffness[s] * wp.outer(n, n)
    l = R * anchor_in[k]
    ff = wp.vec3d()
    Kf = wp.mat33d()
    lam = normal_force_in[k]
    if lam > wp.float64(0.0):
        nl = normal_in[k]
        T = wp.identity(3, dtype=wp.float64) - wp.outer(nl, nl)
        ef, ff, Kf = friction_terms(T * (d - l), T, friction[k] * lam, eps)
        e += ef
    return e, fn, Kn, ff, Kf, a, d, l


@wp.func
def _jacobian(slot: int, a: wp.vec3d, lever: wp.vec3d):
    """d(relative motion)/d(unknown block): A translation, A rotation, B translation, B rotation."""
    if slot == 0:
        return wp.identity(3, dtype=wp.float64)
    if slot == 1:
        return -wp.skew(a)
    if slot == 2:
        return -wp.identity(3, dtype=wp.float64)
    return wp.skew(lever)


@wp.kernel
def object_pair_energy(
    # Model:
    pair_sample: wp.array(dtype=int),
    pair_object: wp.array(dtype=int),
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    friction: wp.array(dtype=wp.float64),
    eps: wp.float64,
    world_bodies: int,
    # Data in:
    normal_force_in: wp.array(dtype=wp.float64),
    normal_in: wp.array(dtype=wp.vec3d),
    anchor_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    active_in: wp.array(dtype=int),
    # Data out:
    energy_out: wp.array(dtype=wp.float64),
):
    """Add every pair's energy (J) to its world's ``energy_out[world]``, in the worlds ``active_in``."""
    k = wp.tid()
    world = body_world(sample_body[pair_sample[k]], world_bodies)
    if active_in[world] == 0:
        return
    e, fn, Kn, ff, Kf, a, d, l = _pair_terms(
        k, pair_sample, pair_object, sample_body, sample_local, object_body, shape_kind, shape_size, shape_mesh,
        shape_offset, stiffness, friction, eps, normal_force_in, normal_in, anchor_in, body_com_in, body_rot_in,
    )  # fmt: skip
    wp.atomic_add(energy_out, world, e)


@wp.kernel
def object_pair_gradient_hessian(
    # Model:
    pair_sample: wp.array(dtype=int),
    pair_object: wp.array(dtype=int),
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    friction: wp.array(dtype=wp.float64),
    eps: wp.float64,
    n_nodes: int,
    world_bodies: int,
    # Data in:
    normal_force_in: wp.array(dtype=wp.float64),
    normal_in: wp.array(dtype=wp.vec3d),
    anchor_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    active_in: wp.array(dtype=int),
    # Data out:
    grad_out: wp.array(dtype=wp.vec3d),
    hess_out: wp.array(dtype=wp.mat33d),
):
    """Gradient into both bodies' blocks; 16 Gauss–Newton Hessian blocks per pair; in the worlds ``active_in``."""
    k = wp.tid()
    if active_in[body_world(sample_body[pair_sample[k]], world_bodies)] == 0:
        return
    e, fn, Kn, ff, Kf, a, d, l = _pair_terms(
        k, pair_sample, pair_object, sample_body, sample_local, object_body, shape_kind, shape_size, shape_mesh,
        shape_offset, stiffness, friction, eps, normal_force_in, normal_in, anchor_in, body_com_in, body_rot_in,
    )  # fmt: skip
    ta = n_nodes + 2 * sample_body[pair_sample[k]]
    tb = n_nodes + 2 * object_body[pair_object[k]]
    f = fn + ff
    wp.atomic_add(grad_out, ta, f)
    wp.atomic_add(grad_out, ta + 1, wp.cross(a, f))
    wp.atomic_add(grad_out, tb, -f)
    wp.atomic_add(grad_out, tb + 1, wp.cross(fn, d) + wp.cross(ff, l))
    for i in range(4):
        JnK = wp.transpose(_jacobian(i, a, d)) * Kn
        JfK = wp.transpose(_jacobian(i, a, l)) * Kf
        for j in range(4):
            hess_out[k * 16 + 4 * i + j] = JnK * _jacobian(j, a, d) + JfK * _jacobian(j, a, l)


@wp.kernel
def object_pair_penetration(
    # Model:
    pair_sample: wp.array(dtype=int),
    pair_object: wp.array(dtype=int),
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    world_bodies: int,
    # Data in:
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # Data out:
    stats_out: wp.array2d(dtype=wp.float64),
):
    """Per world w: stats_out[w, 0] = deepest sample inside another object (m), stats_out[w, 1] +=
    pairs in contact, stats_out[w, 2] += their normal force (N)."""
    k = wp.tid()
    depth, n, a, d, R = _pair_geometry(
        k, pair_sample, pair_object, sample_body, sample_local, object_body, shape_kind, shape_size, shape_mesh,
        shape_offset, body_com_in, body_rot_in,
    )  # fmt: skip
    if depth > wp.float64(0.0):
        w = body_world(sample_body[pair_sample[k]], world_bodies)
        wp.atomic_max(stats_out, w, 0, depth)
        wp.atomic_add(stats_out, w, 1, wp.float64(1.0))
        wp.atomic_add(stats_out, w, 2, stiffness[pair_sample[k]] * depth)

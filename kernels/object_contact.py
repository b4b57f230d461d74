"""Contact of skin surface nodes with rigid objects: penalty on the object's signed distance, lagged
Coulomb friction.

For node ``x`` and object (centre of mass ``c``, rotation ``R``, shape ``s``) the node's position in
the object's centre-of-mass frame is ``p = R^T (x - c)`` and its signed distance ``sdf_s(p)`` (negative
inside). The penalty is ``k/2 max(-sdf, 0)^2``. Friction (kernels/friction.py) is ``mu lam f0(|u|)``
with ``u = T (x - c - R r)``: ``r`` the node's friction anchor, a material point of the object (in its
centre-of-mass frame), ``lam`` the normal force at the frame's start and ``T`` the projector onto that
contact's tangent plane then. With ``w = dx - dc + d x dtheta`` (``d = x - c``) the variation of the node relative to the
object, the gradient is exact and the Hessian is the Gauss–Newton ``J^T K J`` (positive semi-definite).

Shapes (``shape_kind``, ``shape_size``, ``shape_mesh``, ``shape_offset`` = the shape frame's origin in
the centre-of-mass frame): BOX (half extents), SPHERE (radius in x), CAPSULE (radius in x, half height
in y, axis along y), MESH (a closed ``wp.Mesh``, its id in ``shape_mesh``; the distance is to its
closest point, signed by ``wp.mesh_query_point_sign_normal``, in float32 as the mesh is).
Unknown blocks follow kernels/springs.py. Each (node, object) pair writes 9 Hessian blocks over (node,
object translation, object rotation).
"""

import warp as wp

from . import MODULE_OPTIONS
from .friction import friction_terms, slide_body_anchor
from .worlds import node_world

wp.set_module_options(MODULE_OPTIONS)

BOX = wp.constant(0)
SPHERE = wp.constant(1)
CAPSULE = wp.constant(2)
MESH = wp.constant(3)
MESH_QUERY_DISTANCE = wp.constant(wp.float32(1.0))
"""m: nodes farther than this from a mesh object count as far outside."""

PAIR_HESSIAN_BLOCKS = 9

HAND_CONTACTS = 3
N_CONTACT_STATS = 4
"""The contact figures of a state (the ``*_penetration`` kernels): the deepest contact (m), the
contacts, their normal force (N), and at ``HAND_CONTACTS`` the contacts of the hand's skin alone."""


@wp.func
def skin_touched(contact_stats: wp.array2d(dtype=wp.float64), w: int) -> bool:
    """Whether world ``w``'s skin touched an object in the state ``contact_stats`` measured."""
    return contact_stats[w, HAND_CONTACTS] != wp.float64(0.0)


@wp.func
def _mesh_offset(mesh: wp.uint64, p: wp.vec3d):
    """(p minus its closest point on the mesh, -1 inside / +1 outside, face); face -1 when far."""
    q = wp.mesh_query_point_sign_normal(mesh, wp.vec3f(p), MESH_QUERY_DISTANCE)
    if not q.result:
        return wp.vec3d(), wp.float64(1.0), int(-1)
    return p - wp.vec3d(wp.mesh_eval_position(mesh, q.face, q.u, q.v)), wp.float64(q.sign), q.face


@wp.func
def shape_sdf(kind: int, size: wp.vec3d, mesh: wp.uint64, p: wp.vec3d):
    """Signed distance (m) of p (shape frame) to the shape's surface; negative inside."""
    if kind == MESH:
        offset, sign, face = _mesh_offset(mesh, p)
        if face < 0:
            return wp.float64(MESH_QUERY_DISTANCE)
        return sign * wp.length(offset)
    if kind == SPHERE:
        return wp.length(p) - size[0]
    if kind == CAPSULE:
        y = wp.clamp(p[1], -size[1], size[1])
        return wp.length(p - wp.vec3d(wp.float64(0.0), y, wp.float64(0.0))) - size[0]
    q = wp.vec3d(wp.abs(p[0]) - size[0], wp.abs(p[1]) - size[1], wp.abs(p[2]) - size[2])
    outside = wp.vec3d(wp.max(q[0], wp.float64(0.0)), wp.max(q[1], wp.float64(0.0)), wp.max(q[2], wp.float64(0.0)))
    return wp.length(outside) + wp.min(wp.max(q[0], wp.max(q[1], q[2])), wp.float64(0.0))


@wp.func
def shape_normal(kind: int, size: wp.vec3d, mesh: wp.uint64, p: wp.vec3d):
    """Outward unit gradient of :func:`shape_sdf` at p (for the analytic shapes, central differences
    of the exact distance)."""
    if kind == MESH:
        offset, sign, face = _mesh_offset(mesh, p)
        length = wp.length(offset)
        if face >= 0 and length > wp.float64(1e-9):
            return sign * offset / length
        if face >= 0:
            return wp.vec3d(wp.mesh_eval_face_normal(mesh, face))
        return wp.vec3d(wp.float64(0.0), wp.float64(1.0), wp.float64(0.0))
    h = wp.float64(1e-7)
    n = wp.vec3d(
        shape_sdf(kind, size, mesh, p + wp.vec3d(h, wp.float64(0.0), wp.float64(0.0))) - shape_sdf(kind, size, mesh, p - wp.vec3d(h, wp.float64(0.0), wp.float64(0.0))),
        shape_sdf(kind, size, mesh, p + wp.vec3d(wp.float64(0.0), h, wp.float64(0.0))) - shape_sdf(kind, size, mesh, p - wp.vec3d(wp.float64(0.0), h, wp.float64(0.0))),
        shape_sdf(kind, size, mesh, p + wp.vec3d(wp.float64(0.0), wp.float64(0.0), h)) - shape_sdf(kind, size, mesh, p - wp.vec3d(wp.float64(0.0), wp.float64(0.0), h)),
    )
    length = wp.length(n)
    if length > wp.float64(0.0):
        return n / length
    return wp.vec3d(wp.float64(0.0), wp.float64(1.0), wp.float64(0.0))


@wp.func
def pair_object(skin_node: int, o: int, world_nodes: int, world_objects: int) -> int:
    """The index among all worlds' objects of object ``o`` of the skin node's world."""
    return node_world(skin_node, world_nodes) * world_objects + o


@wp.kernel
def contact_lag(
    # Model:
    skin_nodes: wp.array(dtype=int),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    stiffness: wp.float64,
    eps: wp.float64,
    world_nodes: int,
    world_objects: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    normal_force_in: wp.array2d(dtype=wp.float64),
    material_point_in: wp.array2d(dtype=wp.vec3d),
    # Data out:
    normal_force_out: wp.array2d(dtype=wp.float64),
    normal_out: wp.array2d(dtype=wp.vec3d),
    material_point_out: wp.array2d(dtype=wp.vec3d),
):
    """At the start of a frame, per (node, object): normal force, world normal, and the friction
    anchor: kept (or dragged behind, :func:`kernels.friction.slide_anchor`) if the pair was in contact
    at the last frame's start too (``_in``), else the object's material point under the node. Pair
    ``(i, o)`` is skin node ``i`` and object ``o`` of its world (``world_objects`` a world)."""
    i, o = wp.tid()
    og = pair_object(skin_nodes[i], o, world_nodes, world_objects)
    b = object_body[og]
    R = body_rot_in[b]
    d = x_in[skin_nodes[i]] - body_com_in[b]
    p = wp.transpose(R) * d
    depth = -shape_sdf(shape_kind[og], shape_size[og], shape_mesh[og], p - shape_offset[og])
    n = R * shape_normal(shape_kind[og], shape_size[og], shape_mesh[og], p - shape_offset[og])
    lam = stiffness * wp.max(depth, wp.float64(0.0))
    if lam > wp.float64(0.0) and normal_force_in[i, o] > wp.float64(0.0):
        material_point_out[i, o] = slide_body_anchor(material_point_in[i, o], d, R, n, eps)
    else:
        material_point_out[i, o] = p
    normal_force_out[i, o] = lam
    normal_out[i, o] = n


@wp.func
def _pair_terms(
    i: int,
    o: int,
    og: int,
    skin_nodes: wp.array(dtype=int),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    friction: wp.array(dtype=wp.float64),
    stiffness: wp.float64,
    eps: wp.float64,
    normal_force_in: wp.array2d(dtype=wp.float64),
    normal_in: wp.array2d(dtype=wp.vec3d),
    material_point_in: wp.array2d(dtype=wp.vec3d),
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
):
    """Energy of a pair, and the world-space gradient and Gauss–Newton Hessian of its normal part
    (``fn``, ``Kn``; lever ``d = x_in - c``) and of its friction part (``ff``, ``Kf``; lever ``a = R r``).
    ``o`` is the object among its world's (the lagged arrays' column), ``og`` among all worlds'."""
    b = object_body[og]
    R = body_rot_in[b]
    d = x_in[skin_nodes[i]] - body_com_in[b]
    p = wp.transpose(R) * d
    depth = -shape_sdf(shape_kind[og], shape_size[og], shape_mesh[og], p - shape_offset[og])
    e = wp.float64(0.0)
    fn = wp.vec3d()
    Kn = wp.mat33d()
    if depth > wp.float64(0.0):
        n = R * shape_normal(shape_kind[og], shape_size[og], shape_mesh[og], p - shape_offset[og])
        e = wp.float64(0.5) * stiffness * depth * depth
        fn = -stiffness * depth * n
        Kn = stiffness * wp.outer(n, n)
    a = R * material_point_in[i, o]
    ff = wp.vec3d()
    Kf = wp.mat33d()
    lam = normal_force_in[i, o]
    if lam > wp.float64(0.0):
        nl = normal_in[i, o]
        T = wp.identity(3, dtype=wp.float64) - wp.outer(nl, nl)
        ef, ff, Kf = friction_terms(T * (d - a), T, friction[og] * lam, eps)
        e += ef
    return e, fn, Kn, ff, Kf, d, a


@wp.kernel
def contact_energy(
    # Model:
    skin_nodes: wp.array(dtype=int),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    friction: wp.array(dtype=wp.float64),
    stiffness: wp.float64,
    eps: wp.float64,
    world_nodes: int,
    world_objects: int,
    # Data in:
    normal_force_in: wp.array2d(dtype=wp.float64),
    normal_in: wp.array2d(dtype=wp.vec3d),
    material_point_in: wp.array2d(dtype=wp.vec3d),
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    active_in: wp.array(dtype=int),
    # Data out:
    energy_out: wp.array(dtype=wp.float64),
):
    """Add every pair's energy (J) to its world's ``energy_out[world]``, in the worlds ``active_in``."""
    i, o = wp.tid()
    world = node_world(skin_nodes[i], world_nodes)
    if active_in[world] == 0:
        return
    e, fn, Kn, ff, Kf, d, a = _pair_terms(
        i, o, world * world_objects + o, skin_nodes, object_body, shape_kind, shape_size, shape_mesh, shape_offset, friction, stiffness, eps,
        normal_force_in, normal_in, material_point_in, x_in, body_com_in, body_rot_in,
    )  # fmt: skip
    wp.atomic_add(energy_out, world, e)


@wp.kernel
def contact_gradient_hessian(
    # Model:
    skin_nodes: wp.array(dtype=int),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    friction: wp.array(dtype=wp.float64),
    stiffness: wp.float64,
    eps: wp.float64,
    n_nodes: int,
    world_nodes: int,
    world_objects: int,
    # Data in:
    normal_force_in: wp.array2d(dtype=wp.float64),
    normal_in: wp.array2d(dtype=wp.vec3d),
    material_point_in: wp.array2d(dtype=wp.vec3d),
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    active_in: wp.array(dtype=int),
    # Data out:
    grad_out: wp.array(dtype=wp.vec3d),
    hess_out: wp.array(dtype=wp.mat33d),
):
    """Gradient into the node and the object's blocks; 9 Gauss–Newton Hessian blocks per pair; in the
    worlds ``active_in``."""
    i, o = wp.tid()
    world = node_world(skin_nodes[i], world_nodes)
    if active_in[world] == 0:
        return
    og = world * world_objects + o
    e, fn, Kn, ff, Kf, d, a = _pair_terms(
        i, o, og, skin_nodes, object_body, shape_kind, shape_size, shape_mesh, shape_offset, friction, stiffness, eps,
        normal_force_in, normal_in, material_point_in, x_in, body_com_in, body_rot_in,
    )  # fmt: skip
    b = object_body[og]
    node = skin_nodes[i]
    t_dof = n_nodes + 2 * b
    f = fn + ff
    K = Kn + Kf
    wp.atomic_add(grad_out, node, f)
    wp.atomic_add(grad_out, t_dof, -f)
    wp.atomic_add(grad_out, t_dof + 1, wp.cross(fn, d) + wp.cross(ff, a))
    # J = [I, -I, [lever]x] over (node, object translation, object rotation), per part.
    Jn = wp.skew(d)
    Jf = wp.skew(a)
    KJ = Kn * Jn + Kf * Jf
    base = (i * world_objects + o) * 9
    hess_out[base + 0] = K
    hess_out[base + 1] = -K
    hess_out[base + 2] = KJ
    hess_out[base + 3] = -K
    hess_out[base + 4] = K
    hess_out[base + 5] = -KJ
    hess_out[base + 6] = wp.transpose(KJ)
    hess_out[base + 7] = -wp.transpose(KJ)
    hess_out[base + 8] = wp.transpose(Jn) * Kn * Jn + wp.transpose(Jf) * Kf * Jf


@wp.kernel
def contact_step_bound(
    # Model:
    skin_nodes: wp.array(dtype=int),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    allowance: wp.array(dtype=wp.float64),
    n_nodes: int,
    world_nodes: int,
    world_objects: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    step: wp.array(dtype=wp.vec3d),
    active_in: wp.array(dtype=int),
    # Data out:
    alpha_out: wp.array(dtype=wp.float64),
):
    """In the worlds ``active_in``, lower the world's ``alpha_out[world]`` so that no skin node goes into an object along ``alpha step`` by more than
    ``allowance`` past its surface, or past where the node is if it is already inside (continuous
    collision: a fast hand cannot pass through a small object in one step).

    The analytic shapes are convex, so their signed distance lies above its tangent plane:
    ``sdf(p + w) >= sdf(p) + n . w``, with ``w = dx - dc - dtheta x (x - c)`` the node's motion
    relative to the object (first order in the rotation); for a mesh only ``sdf(p + w) >= sdf(p) - |w|``
    holds. Every node has at least ``allowance`` of room: bounding a node inside by its depth would
    let a node that a squeeze has pressed to that depth hold every step at ~0, the whole hand frozen
    with its tracking energy rising (a pinched mesh cube, 2.5 mm deep, froze 0.4 s that way)."""
    i, o = wp.tid()
    node = skin_nodes[i]
    world = node_world(node, world_nodes)
    if active_in[world] == 0:
        return
    og = world * world_objects + o
    b = object_body[og]
    R = body_rot_in[b]
    d = x_in[node] - body_com_in[b]
    p = wp.transpose(R) * d - shape_offset[og]
    phi = shape_sdf(shape_kind[og], shape_size[og], shape_mesh[og], p)
    room = wp.max(phi, wp.float64(0.0)) + allowance[og]
    t_dof = n_nodes + 2 * b
    w = step[node] - step[t_dof] - wp.cross(step[t_dof + 1], d)
    approach = wp.length(w)  # a mesh may be concave: only the distance's 1-Lipschitz bound holds
    if shape_kind[og] != MESH:
        approach = -wp.dot(R * shape_normal(shape_kind[og], shape_size[og], shape_mesh[og], p), w)
    if approach > room:
        wp.atomic_min(alpha_out, world, room / approach)


@wp.kernel
def contact_penetration(
    # Model:
    skin_nodes: wp.array(dtype=int),
    object_body: wp.array(dtype=int),
    shape_kind: wp.array(dtype=int),
    shape_size: wp.array(dtype=wp.vec3d),
    shape_mesh: wp.array(dtype=wp.uint64),
    shape_offset: wp.array(dtype=wp.vec3d),
    stiffness: wp.float64,
    world_nodes: int,
    world_objects: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # Data out:
    stats_out: wp.array2d(dtype=wp.float64),
):
    """Per world w: stats_out[w, 0] = deepest penetration (m), stats_out[w, 1] and stats_out[w, 3] +=
    pairs in contact, stats_out[w, 2] += their normal force (N)."""
    i, o = wp.tid()
    node = skin_nodes[i]
    world = node_world(node, world_nodes)
    og = world * world_objects + o
    b = object_body[og]
    p = wp.transpose(body_rot_in[b]) * (x_in[node] - body_com_in[b])
    depth = -shape_sdf(shape_kind[og], shape_size[og], shape_mesh[og], p - shape_offset[og])
    if depth > wp.float64(0.0):
        wp.atomic_max(stats_out, world, 0, depth)
        wp.atomic_add(stats_out, world, 1, wp.float64(1.0))
        wp.atomic_add(stats_out, world, 2, stiffness * depth)
        wp.atomic_add(stats_out, world, HAND_CONTACTS, wp.float64(1.0))

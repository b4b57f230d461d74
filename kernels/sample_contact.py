"""Object surface samples against the skin's surface triangles, so that small objects cannot slip
between skin nodes.

At the start of a frame each sample picks the skin triangle nearest to it (among the faces around its
nearest skin node) if it lies within ``margin``, and keeps that triangle's outward normal ``n`` and the
barycentric weights ``b`` of its closest point (lagged, like the friction basis). The energy is then
``k/2 min(g, 0)^2`` with ``g = n . (p - sum_m b_m x_m)``, ``p = c + R r`` the sample, plus
smoothed Coulomb friction ``mu lam f0(|u|)`` (kernels/friction.py) on the sample's tangential offset
``u`` from its anchor, a material point of the skin kept from frame to frame as the sample's offset
from its triangle point at the frame's start. Both are functions of the offset ``p - sum_m b_m x_m``,
linear in the unknowns apart from the rotation's lever, so the gradient is exact and the Gauss–Newton
Hessian over the sample's body and the triangle's three nodes is positive semi-definite.

The triangle changes from frame to frame, so the Hessian blocks are added into the BSR matrix by
looking each (row, column) block up in the fixed pattern, which holds every (skin node, object) and
(node, node)-of-a-tet block already.
"""

import warp as wp

from . import MODULE_OPTIONS
from .friction import f0 as friction_f0
from .friction import friction_terms, slide_anchor
from .object_contact import HAND_CONTACTS
from .worlds import body_world, object_index

wp.set_module_options(MODULE_OPTIONS)

vec5i = wp.types.vector(length=5, dtype=int)


@wp.func
def closest_on_triangle(p: wp.vec3d, a: wp.vec3d, b: wp.vec3d, c: wp.vec3d):
    """Barycentric weights of the point of triangle (a, b, c) closest to p (Ericson, Real-Time
    Collision Detection, 5.1.5)."""
    one = wp.float64(1.0)
    zero = wp.float64(0.0)
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= zero and d2 <= zero:
        return wp.vec3d(one, zero, zero)
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= zero and d4 <= d3:
        return wp.vec3d(zero, one, zero)
    vc = d1 * d4 - d3 * d2
    if vc <= zero and d1 >= zero and d3 <= zero:
        v = d1 / (d1 - d3)
        return wp.vec3d(one - v, v, zero)
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= zero and d5 <= d6:
        return wp.vec3d(zero, zero, one)
    vb = d5 * d2 - d1 * d6
    if vb <= zero and d2 >= zero and d6 <= zero:
        w = d2 / (d2 - d6)
        return wp.vec3d(one - w, zero, w)
    va = d3 * d6 - d5 * d4
    if va <= zero and (d4 - d3) >= zero and (d5 - d6) >= zero:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return wp.vec3d(zero, one - w, w)
    denom = one / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return wp.vec3d(one - v - w, v, w)


@wp.kernel
def sample_lag(
    # Model:
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    skin_nodes: wp.array(dtype=int),
    node_face_offsets: wp.array(dtype=int),
    node_faces: wp.array(dtype=int),
    faces: wp.array(dtype=wp.vec3i),
    margin: wp.float64,
    stiffness: wp.float64,
    eps: wp.float64,
    world_bodies: int,
    world_skin: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    face_in: wp.array(dtype=int),
    weights_in: wp.array(dtype=wp.vec3d),
    normal_force_in: wp.array(dtype=wp.float64),
    anchor_offset_in: wp.array(dtype=wp.vec3d),
    # Data out:
    face_out: wp.array(dtype=int),
    normal_out: wp.array(dtype=wp.vec3d),
    weights_out: wp.array(dtype=wp.vec3d),
    normal_force_out: wp.array(dtype=wp.float64),
    anchor_offset_out: wp.array(dtype=wp.vec3d),
):
    """Per sample: the nearest skin triangle within ``margin`` (or -1), its normal, the weights of the
    sample's closest point on it, the normal force, and the friction anchor as an offset from that
    point: where the anchor of the last frame's start (``_in``) is now on the skin (kept, or dragged
    behind by :func:`kernels.friction.slide_anchor`) if the sample was in contact then too, else the
    sample's own offset (no pull). A sample with no triangle gets zeros. The triangles are its world's
    (``world_skin`` skin nodes a world)."""
    s = wp.tid()
    b = sample_body[s]
    first_skin = body_world(b, world_bodies) * world_skin
    p = body_com_in[b] + body_rot_in[b] * sample_local[s]
    anchored = face_in[s] >= 0 and normal_force_in[s] > wp.float64(0.0)
    anchor = p
    if anchored:
        f = faces[face_in[s]]
        w = weights_in[s]
        anchor = w[0] * x_in[f[0]] + w[1] * x_in[f[1]] + w[2] * x_in[f[2]] + anchor_offset_in[s]
    best = int(-1)
    best_d2 = margin * margin
    for k in range(first_skin, first_skin + world_skin):
        d = x_in[skin_nodes[k]] - p
        d2 = wp.dot(d, d)
        if d2 < best_d2:
            best_d2 = d2
            best = k
    face_out[s] = -1
    normal_force_out[s] = wp.float64(0.0)
    normal_out[s] = wp.vec3d()
    weights_out[s] = wp.vec3d()
    anchor_offset_out[s] = wp.vec3d()
    if best < 0:
        return
    best_face = int(-1)
    best_d2 = margin * margin
    q_best = wp.vec3d()
    for j in range(node_face_offsets[best], node_face_offsets[best + 1]):
        f = faces[node_faces[j]]
        xa = x_in[f[0]]
        xb = x_in[f[1]]
        xc = x_in[f[2]]
        w = closest_on_triangle(p, xa, xb, xc)
        q = w[0] * xa + w[1] * xb + w[2] * xc
        d2 = wp.dot(p - q, p - q)
        if d2 <= best_d2:
            best_d2 = d2
            best_face = node_faces[j]
            weights_out[s] = w
            normal_out[s] = wp.normalize(wp.cross(xb - xa, xc - xa))
            q_best = q
    face_out[s] = best_face
    if best_face < 0:
        return
    n = normal_out[s]
    lam = stiffness * wp.max(-wp.dot(n, p - q_best), wp.float64(0.0))
    normal_force_out[s] = lam
    if lam > wp.float64(0.0) and anchored:
        u = (wp.identity(3, dtype=wp.float64) - wp.outer(n, n)) * (p - anchor)
        anchor = anchor + slide_anchor(u, eps)
    else:
        anchor = p
    anchor_offset_out[s] = anchor - q_best


@wp.func
def _gap(
    s: int,
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    faces: wp.array(dtype=wp.vec3i),
    face_in: wp.array(dtype=int),
    normal_in: wp.array(dtype=wp.vec3d),
    weights_in: wp.array(dtype=wp.vec3d),
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
):
    b = sample_body[s]
    f = faces[face_in[s]]
    w = weights_in[s]
    q = w[0] * x_in[f[0]] + w[1] * x_in[f[1]] + w[2] * x_in[f[2]]
    a = body_rot_in[b] * sample_local[s]
    offset = body_com_in[b] + a - q
    return wp.dot(normal_in[s], offset), a, offset


@wp.kernel
def sample_energy(
    # Model:
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    faces: wp.array(dtype=wp.vec3i),
    friction: wp.array(dtype=wp.float64),
    stiffness: wp.float64,
    eps: wp.float64,
    world_bodies: int,
    # Data in:
    face_in: wp.array(dtype=int),
    normal_in: wp.array(dtype=wp.vec3d),
    weights_in: wp.array(dtype=wp.vec3d),
    normal_force_in: wp.array(dtype=wp.float64),
    anchor_offset_in: wp.array(dtype=wp.vec3d),
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    active_in: wp.array(dtype=int),
    # Data out:
    energy_out: wp.array(dtype=wp.float64),
):
    """Add every sample's contact and friction energy (J) to its world's ``energy_out[world]``, in the
    worlds ``active_in``."""
    s = wp.tid()
    world = body_world(sample_body[s], world_bodies)
    if face_in[s] < 0 or active_in[world] == 0:
        return
    g, a, offset = _gap(s, sample_body, sample_local, faces, face_in, normal_in, weights_in, x_in, body_com_in, body_rot_in)
    e = wp.float64(0.0)
    if g < wp.float64(0.0):
        e = wp.float64(0.5) * stiffness * g * g
    lam = normal_force_in[s]
    if lam > wp.float64(0.0):
        u = _slip(normal_in[s], offset, anchor_offset_in[s])
        e += friction[s] * lam * friction_f0(wp.length(u), eps)
    wp.atomic_add(energy_out, world, e)


@wp.func
def _slip(n: wp.vec3d, offset: wp.vec3d, anchor_offset: wp.vec3d):
    """Tangential offset of the sample from its friction anchor."""
    return (wp.identity(3, dtype=wp.float64) - wp.outer(n, n)) * (offset - anchor_offset)


@wp.func
def _offset_jacobian(slot: int, a: wp.vec3d, w: wp.vec3d):
    """d(offset)/d(unknown block): body translation, body rotation, then the triangle's three nodes."""
    if slot == 0:
        return wp.identity(3, dtype=wp.float64)
    if slot == 1:
        return -wp.skew(a)
    return -w[slot - 2] * wp.identity(3, dtype=wp.float64)


@wp.func
def _add_block(values: wp.array(dtype=wp.mat33d), offsets: wp.array(dtype=int), columns: wp.array(dtype=int), row: int, col: int, H: wp.mat33d):
    """Add H to block (row, col) of a BSR matrix whose rows hold sorted columns (binary search)."""
    lo = offsets[row]
    hi = offsets[row + 1] - 1
    while lo <= hi:
        mid = (lo + hi) // 2
        c = columns[mid]
        if c == col:
            wp.atomic_add(values, mid, H)
            return
        if c < col:
            lo = mid + 1
        else:
            hi = mid - 1


@wp.kernel
def sample_gradient_hessian(
    # Model:
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    faces: wp.array(dtype=wp.vec3i),
    friction: wp.array(dtype=wp.float64),
    stiffness: wp.float64,
    eps: wp.float64,
    n_nodes: int,
    world_bodies: int,
    # Data in:
    face_in: wp.array(dtype=int),
    normal_in: wp.array(dtype=wp.vec3d),
    weights_in: wp.array(dtype=wp.vec3d),
    normal_force_in: wp.array(dtype=wp.float64),
    anchor_offset_in: wp.array(dtype=wp.vec3d),
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    active_in: wp.array(dtype=int),
    add_blocks_in: wp.array(dtype=int),
    bsr_offsets: wp.array(dtype=int),
    bsr_columns: wp.array(dtype=int),
    # Data out:
    grad_out: wp.array(dtype=wp.vec3d),
    bsr_values_out: wp.array(dtype=wp.mat33d),
):
    """In the worlds ``active_in``: gradient into the body's and the triangle's blocks; Gauss–Newton
    blocks added into the matrix where the world's ``add_blocks_in`` (not when the solver reuses an
    earlier iteration's matrix).

    Both parts act on the sample's offset from its triangle point ``o = p - sum b_m x_m``, whose
    Jacobian per unknown block is ``I`` (body translation), ``-[a]x`` (rotation), ``-b_m I`` (node m)."""
    s = wp.tid()
    world = body_world(sample_body[s], world_bodies)
    if face_in[s] < 0 or active_in[world] == 0:
        return
    add_blocks = add_blocks_in[world]
    g, a, offset = _gap(s, sample_body, sample_local, faces, face_in, normal_in, weights_in, x_in, body_com_in, body_rot_in)
    n = normal_in[s]
    f = wp.vec3d()  # gradient w.r.t. the offset
    K = wp.mat33d()
    if g < wp.float64(0.0):
        f = stiffness * g * n
        K = stiffness * wp.outer(n, n)
    lam = normal_force_in[s]
    if lam > wp.float64(0.0):
        T = wp.identity(3, dtype=wp.float64) - wp.outer(n, n)
        ef, ff, Kf = friction_terms(_slip(n, offset, anchor_offset_in[s]), T, friction[s] * lam, eps)
        f = f + ff
        K = K + Kf
    if wp.length(f) == wp.float64(0.0) and K[0, 0] == wp.float64(0.0) and K[1, 1] == wp.float64(0.0) and K[2, 2] == wp.float64(0.0):
        return
    tri = faces[face_in[s]]
    w3 = weights_in[s]
    t_dof = n_nodes + 2 * sample_body[s]
    dofs = vec5i(t_dof, t_dof + 1, tri[0], tri[1], tri[2])
    for i in range(5):
        Ji = _offset_jacobian(i, a, w3)
        wp.atomic_add(grad_out, dofs[i], wp.transpose(Ji) * f)
        if add_blocks == 0:
            continue
        for j in range(5):
            _add_block(bsr_values_out, bsr_offsets, bsr_columns, dofs[i], dofs[j], wp.transpose(Ji) * K * _offset_jacobian(j, a, w3))


@wp.kernel
def sample_step_bound(
    # Model:
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    faces: wp.array(dtype=wp.vec3i),
    world_bodies: int,
    allowance: wp.array(dtype=wp.float64),
    n_nodes: int,
    # Data in:
    face_in: wp.array(dtype=int),
    normal_in: wp.array(dtype=wp.vec3d),
    weights_in: wp.array(dtype=wp.vec3d),
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    step: wp.array(dtype=wp.vec3d),
    active_in: wp.array(dtype=int),
    # Data out:
    alpha_out: wp.array(dtype=wp.float64),
):
    """In the worlds ``active_in``, lower the world's ``alpha_out[world]`` so that no sample outside the skin moves, relative to its triangle point,
    farther than its distance from it plus the object's ``allowance``: an object's corner cannot pass
    between skin nodes into the hand in one step (the node bound, kernels/object_contact.py, only
    keeps nodes out of objects). The motion is first order in the rotation; a sample already inside
    is left to the penalty."""
    s = wp.tid()
    world = body_world(sample_body[s], world_bodies)
    if face_in[s] < 0 or active_in[world] == 0:
        return
    _lagged_gap, a, offset = _gap(s, sample_body, sample_local, faces, face_in, normal_in, weights_in, x_in, body_com_in, body_rot_in)
    b = sample_body[s]
    f = faces[face_in[s]]
    w = weights_in[s]
    # Inside or outside by the triangle's current normal (the lagged one steers the penalty).
    if wp.dot(wp.cross(x_in[f[1]] - x_in[f[0]], x_in[f[2]] - x_in[f[0]]), offset) < wp.float64(0.0):
        return
    room = wp.length(offset) + allowance[object_index(b, world_bodies)]
    t_dof = n_nodes + 2 * b
    relative = step[t_dof] + wp.cross(step[t_dof + 1], a) - (w[0] * step[f[0]] + w[1] * step[f[1]] + w[2] * step[f[2]])
    motion = wp.length(relative)
    if motion > room:
        wp.atomic_min(alpha_out, world, room / motion)


@wp.kernel
def sample_penetration(
    # Model:
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    faces: wp.array(dtype=wp.vec3i),
    stiffness: wp.float64,
    world_bodies: int,
    # Data in:
    face_in: wp.array(dtype=int),
    normal_in: wp.array(dtype=wp.vec3d),
    weights_in: wp.array(dtype=wp.vec3d),
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # Data out:
    stats_out: wp.array2d(dtype=wp.float64),
):
    """Per world w: stats_out[w, 0] = deepest sample below its skin triangle (m), stats_out[w, 1] and
    stats_out[w, 3] += samples in contact, stats_out[w, 2] += their normal force (N)."""
    s = wp.tid()
    if face_in[s] < 0:
        return
    g, a, offset = _gap(s, sample_body, sample_local, faces, face_in, normal_in, weights_in, x_in, body_com_in, body_rot_in)
    if g < wp.float64(0.0):
        w = body_world(sample_body[s], world_bodies)
        wp.atomic_max(stats_out, w, 0, -g)
        wp.atomic_add(stats_out, w, 1, wp.float64(1.0))
        wp.atomic_add(stats_out, w, 2, -stiffness * g)
        wp.atomic_add(stats_out, w, HAND_CONTACTS, wp.float64(1.0))

"""Object surface samples against the skin's surface triangles, so that small objects cannot slip
between skin nodes.

At the start of a frame each sample picks the skin triangle nearest to it (among the faces around its
nearest skin node) if it lies within ``margin``, and keeps that triangle's outward normal ``n`` and the
barycentric weights ``b`` of its closest point (lagged, like the friction basis). The energy is then
``k/2 min(g, 0)^2`` with ``g = n . (p - sum_m b_m x_m)``, ``p = c + R r`` the sample: linear in the
unknowns apart from the rotation's lever, so its gradient is exact and its Gauss–Newton Hessian
(``k n n^T`` over the sample's body and the triangle's three nodes) is positive semi-definite.

The triangle changes from frame to frame, so the Hessian blocks are added into the BSR matrix by
looking each (row, column) block up in the fixed pattern, which holds every (skin node, object) and
(node, node)-of-a-tet block already.
"""

import warp as wp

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
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    skin_nodes: wp.array(dtype=int),
    node_face_offsets: wp.array(dtype=int),
    node_faces: wp.array(dtype=int),
    faces: wp.array(dtype=wp.vec3i),
    margin: wp.float64,
    x: wp.array(dtype=wp.vec3d),
    body_com: wp.array(dtype=wp.vec3d),
    body_rot: wp.array(dtype=wp.mat33d),
    face_out: wp.array(dtype=int),
    normal_out: wp.array(dtype=wp.vec3d),
    weights_out: wp.array(dtype=wp.vec3d),
):
    """Per sample: the nearest skin triangle within ``margin`` (or -1), its normal, the weights."""
    s = wp.tid()
    b = sample_body[s]
    p = body_com[b] + body_rot[b] * sample_local[s]
    best = int(-1)
    best_d2 = margin * margin
    for k in range(skin_nodes.shape[0]):
        d = x[skin_nodes[k]] - p
        d2 = wp.dot(d, d)
        if d2 < best_d2:
            best_d2 = d2
            best = k
    face_out[s] = -1
    if best < 0:
        return
    best_face = int(-1)
    best_d2 = margin * margin
    for j in range(node_face_offsets[best], node_face_offsets[best + 1]):
        f = faces[node_faces[j]]
        xa = x[f[0]]
        xb = x[f[1]]
        xc = x[f[2]]
        w = closest_on_triangle(p, xa, xb, xc)
        q = w[0] * xa + w[1] * xb + w[2] * xc
        d2 = wp.dot(p - q, p - q)
        if d2 <= best_d2:
            best_d2 = d2
            best_face = node_faces[j]
            weights_out[s] = w
            normal_out[s] = wp.normalize(wp.cross(xb - xa, xc - xa))
    face_out[s] = best_face


@wp.func
def _gap(s: int, sample_body: wp.array(dtype=int), sample_local: wp.array(dtype=wp.vec3d), faces: wp.array(dtype=wp.vec3i),
         face: wp.array(dtype=int), normal: wp.array(dtype=wp.vec3d), weights: wp.array(dtype=wp.vec3d),
         x: wp.array(dtype=wp.vec3d), body_com: wp.array(dtype=wp.vec3d), body_rot: wp.array(dtype=wp.mat33d)):  # fmt: skip
    b = sample_body[s]
    f = faces[face[s]]
    w = weights[s]
    q = w[0] * x[f[0]] + w[1] * x[f[1]] + w[2] * x[f[2]]
    a = body_rot[b] * sample_local[s]
    return wp.dot(normal[s], body_com[b] + a - q), a


@wp.kernel
def sample_energy(
    sample_body: wp.array(dtype=int), sample_local: wp.array(dtype=wp.vec3d), faces: wp.array(dtype=wp.vec3i),
    face: wp.array(dtype=int), normal: wp.array(dtype=wp.vec3d), weights: wp.array(dtype=wp.vec3d),
    stiffness: wp.float64, x: wp.array(dtype=wp.vec3d), body_com: wp.array(dtype=wp.vec3d),
    body_rot: wp.array(dtype=wp.mat33d), energy_out: wp.array(dtype=wp.float64),
):  # fmt: skip
    s = wp.tid()
    if face[s] < 0:
        return
    g, a = _gap(s, sample_body, sample_local, faces, face, normal, weights, x, body_com, body_rot)
    if g < wp.float64(0.0):
        wp.atomic_add(energy_out, 0, wp.float64(0.5) * stiffness * g * g)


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
    sample_body: wp.array(dtype=int), sample_local: wp.array(dtype=wp.vec3d), faces: wp.array(dtype=wp.vec3i),
    face: wp.array(dtype=int), normal: wp.array(dtype=wp.vec3d), weights: wp.array(dtype=wp.vec3d),
    stiffness: wp.float64, x: wp.array(dtype=wp.vec3d), body_com: wp.array(dtype=wp.vec3d),
    body_rot: wp.array(dtype=wp.mat33d), n_nodes: int, grad_out: wp.array(dtype=wp.vec3d),
    bsr_offsets: wp.array(dtype=int), bsr_columns: wp.array(dtype=int), bsr_values: wp.array(dtype=wp.mat33d),
):  # fmt: skip
    """Gradient into the body's and the triangle's blocks; Gauss–Newton blocks added into the matrix."""
    s = wp.tid()
    if face[s] < 0:
        return
    g, a = _gap(s, sample_body, sample_local, faces, face, normal, weights, x, body_com, body_rot)
    if g >= wp.float64(0.0):
        return
    k = stiffness
    n = normal[s]
    f = faces[face[s]]
    w = weights[s]
    t_dof = n_nodes + 2 * sample_body[s]
    # dg = n . (dc + d x a - sum b_m dx_m): coefficient vectors per unknown block.
    dofs = vec5i(t_dof, t_dof + 1, f[0], f[1], f[2])
    vr = wp.cross(a, n)
    for i in range(5):
        vi = n
        if i == 1:
            vi = vr
        if i >= 2:
            vi = -w[i - 2] * n
        wp.atomic_add(grad_out, dofs[i], k * g * vi)
        for j in range(5):
            vj = n
            if j == 1:
                vj = vr
            if j >= 2:
                vj = -w[j - 2] * n
            _add_block(bsr_values, bsr_offsets, bsr_columns, dofs[i], dofs[j], k * wp.outer(vi, vj))


@wp.kernel
def sample_penetration(
    sample_body: wp.array(dtype=int), sample_local: wp.array(dtype=wp.vec3d), faces: wp.array(dtype=wp.vec3i),
    face: wp.array(dtype=int), normal: wp.array(dtype=wp.vec3d), weights: wp.array(dtype=wp.vec3d),
    x: wp.array(dtype=wp.vec3d), body_com: wp.array(dtype=wp.vec3d), body_rot: wp.array(dtype=wp.mat33d),
    stats_out: wp.array(dtype=wp.float64),
):  # fmt: skip
    """stats_out[0] = deepest sample below its skin triangle (m), stats_out[1] += samples in contact."""
    s = wp.tid()
    if face[s] < 0:
        return
    g, a = _gap(s, sample_body, sample_local, faces, face, normal, weights, x, body_com, body_rot)
    if g < wp.float64(0.0):
        wp.atomic_max(stats_out, 0, -g)
        wp.atomic_add(stats_out, 1, wp.float64(1.0))

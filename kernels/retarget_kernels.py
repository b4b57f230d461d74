"""Constrained Gauss–Newton fingertip fit (paper §3.1, eq. 1–3): one thread solves one hand.

Each thread runs the whole per-frame solve of its hand: the tracked palm frame and the tracked hand's
own joint angles (the prior, :func:`tracked_angles`), forward kinematics and the analytic fingertip
Jacobian (tangent-space rotation derivatives, as ``softhand.kinematics``), the normal matrix
``J^T W J + d2R`` and its Cholesky factor, then joint limits as active constraints whose Lagrange
multipliers come from the Schur complement ``C H^-1 C^T`` (paper eq. 2). A step that does not lower
the objective is retried with Marquardt damping (Levenberg–Marquardt): plain Gauss–Newton overshoots
when targets are out of reach. The energy's terms are in :func:`objective`; their weights in
:class:`Objective`. Skeleton arrays are shared by all threads; per-hand arrays have the hand as their
first index. Lengths in metres, angles in radians, float64 throughout.

A pose row holds root translation (3), root rotation vector (3), then the joint DOFs; ``dof_*`` arrays
are indexed by joint DOF (pose index minus 6), bones in MANO order with ``parent[b] < b``.
"""

import warp as wp

from . import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)

N_ROOT = 6
N_TIPS = 5
MAX_TRIALS = 10
WRIST_STIFFNESS, PALM_STIFFNESS = 1.0e2, 1.0
"""Weights of the squared distance of the root beyond its margins: translation (m^2/m^2) and
rotation (m^2/rad^2); a tip out of reach moves it a fraction of a millimetre or degree further."""
PINCH_RANGE = 0.03
"""m: thumb–index gaps up to which the pinch term has its full weight (zero beyond twice this)."""
MU_START, MU_MIN, MU_UP, MU_DOWN = 1.0e-3, 1.0e-7, 8.0, 0.2
"""Marquardt damping ``H_jj (1 + mu)``: its value on a frame's first iteration, floor, growth after a
rejected step and shrink after an accepted one."""


@wp.struct
class Objective:
    """The fit's weights and settings, shared by every hand (``softhand.retarget.Retargeter``'s
    arguments): per-tip weights, per-DOF prior and temporal weights, the smoothness pairs, and the
    scalars of the limit margins, the pinch term, the robust tip loss, the root margins and the
    iteration."""

    tip_weight: wp.array(dtype=wp.float64)
    pose_weight: wp.array(dtype=wp.float64)
    temporal_weight: wp.array(dtype=wp.float64)
    smooth_a: wp.array(dtype=int)
    smooth_b: wp.array(dtype=int)
    smooth_weight: wp.array(dtype=wp.float64)
    limit_weight: wp.float64
    limit_margin: wp.float64
    pinch_weight: wp.float64
    reach: wp.float64
    wrist_margin: wp.float64
    palm_margin: wp.float64
    damping: wp.float64
    max_iterations: int
    tip_tolerance: wp.float64


@wp.func
def rodrigues(axis: wp.vec3d, angle: wp.float64) -> wp.mat33d:
    """Rotation by ``angle`` about the unit ``axis``."""
    k = wp.skew(axis)
    return wp.identity(n=3, dtype=wp.float64) + wp.sin(angle) * k + (wp.float64(1.0) - wp.cos(angle)) * (k @ k)


@wp.func
def exp_so3(r: wp.vec3d) -> wp.mat33d:
    theta = wp.length(r)
    if theta < wp.float64(1.0e-12):
        return wp.identity(n=3, dtype=wp.float64) + wp.skew(r)
    return rodrigues(r / theta, theta)


@wp.func
def left_jacobian_so3(r: wp.vec3d) -> wp.mat33d:
    """``exp(r + dr) = exp(J dr) exp(r)`` to first order; its columns are the root's world axes."""
    theta = wp.length(r)
    k = wp.skew(r)
    eye = wp.identity(n=3, dtype=wp.float64)
    if theta < wp.float64(1.0e-6):
        return eye + wp.float64(0.5) * k + (k @ k) / wp.float64(6.0)
    t2 = theta * theta
    return eye + (wp.float64(1.0) - wp.cos(theta)) / t2 * k + (theta - wp.sin(theta)) / (t2 * theta) * (k @ k)


@wp.func
def log_so3(R: wp.mat33d) -> wp.vec3d:
    """Rotation vector of ``R`` (the inverse of :func:`exp_so3`), as ``softhand.kinematics.log_so3``."""
    one = wp.float64(1.0)
    theta = wp.acos(wp.clamp((wp.trace(R) - one) * wp.float64(0.5), -one, one))
    w = wp.vec3d(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    if theta < wp.float64(1.0e-6):
        return wp.float64(0.5) * w
    if wp.float64(wp.pi) - theta < wp.float64(1.0e-4):
        # Near a half turn the antisymmetric part vanishes: take the axis from the symmetric part.
        i = int(0)
        if R[1, 1] > R[i, i]:
            i = 1
        if R[2, 2] > R[i, i]:
            i = 2
        axis = wp.float64(0.5) * (R[i] + wp.transpose(R)[i])
        axis[i] = wp.float64(0.5) * (R[i, i] + one)
        axis = wp.normalize(axis)
        if wp.dot(axis, w) < wp.float64(0.0):
            axis = -axis
        return theta * axis
    return theta / (wp.float64(2.0) * wp.sin(theta)) * w


@wp.func
def bone_frames(
    tid: int,
    q: wp.array2d(dtype=wp.float64),
    parent: wp.array(dtype=int),
    rest_offset: wp.array2d(dtype=wp.vec3d),
    skeleton: int,
    bone_dof_start: wp.array(dtype=int),
    dof_axis: wp.array(dtype=wp.vec3d),
    rot: wp.array2d(dtype=wp.mat33d),
    pos: wp.array2d(dtype=wp.vec3d),
    axis_world: wp.array2d(dtype=wp.vec3d),
):
    """Bone rotations and origins and world joint axes of pose row ``tid`` of ``q``, for the bone
    offsets (each bone's origin from its parent's at rest) of row ``skeleton`` of ``rest_offset``."""
    rot[tid, 0] = exp_so3(wp.vec3d(q[tid, 3], q[tid, 4], q[tid, 5]))
    pos[tid, 0] = wp.vec3d(q[tid, 0], q[tid, 1], q[tid, 2])
    for b in range(1, rest_offset.shape[1]):
        p = parent[b]
        R = rot[tid, p]
        for d in range(bone_dof_start[b], bone_dof_start[b + 1]):
            a = dof_axis[d]
            axis_world[tid, d] = R @ a
            R = R @ rodrigues(a, q[tid, N_ROOT + d])
        rot[tid, b] = R
        pos[tid, b] = pos[tid, p] + rot[tid, p] @ rest_offset[skeleton, b]


@wp.func
def forward(
    tid: int,
    q: wp.array2d(dtype=wp.float64),
    parent: wp.array(dtype=int),
    rest_offset: wp.array2d(dtype=wp.vec3d),
    bone_dof_start: wp.array(dtype=int),
    dof_axis: wp.array(dtype=wp.vec3d),
    tip_bone: wp.array(dtype=int),
    tip_local: wp.array(dtype=wp.vec3d),
    rot: wp.array2d(dtype=wp.mat33d),
    pos: wp.array2d(dtype=wp.vec3d),
    axis_world: wp.array2d(dtype=wp.vec3d),
    tips: wp.array2d(dtype=wp.vec3d),
):
    """:func:`bone_frames` of pose row ``tid`` (one skeleton, ``rest_offset`` (1, bones)) and its fingertips."""
    bone_frames(tid, q, parent, rest_offset, 0, bone_dof_start, dof_axis, rot, pos, axis_world)
    for i in range(N_TIPS):
        b = tip_bone[i]
        tips[tid, i] = pos[tid, b] + rot[tid, b] @ tip_local[i]


@wp.func
def jacobian(
    tid: int,
    q: wp.array2d(dtype=wp.float64),
    dof_bone: wp.array(dtype=int),
    dof_tip: wp.array(dtype=int),
    pos: wp.array2d(dtype=wp.vec3d),
    axis_world: wp.array2d(dtype=wp.vec3d),
    tips: wp.array2d(dtype=wp.vec3d),
    jac: wp.array3d(dtype=wp.float64),
):
    """Eq. 3 differentiated, after :func:`forward`: a joint turning by ``dphi`` about the world axis
    ``k`` moves a tip by ``k x (tip - pivot) dphi``; the root's world axes are the columns of the left
    Jacobian of SO(3). Each joint DOF moves exactly one tip (``dof_tip``)."""
    for r in range(3 * N_TIPS):
        for j in range(q.shape[1]):
            jac[tid, r, j] = wp.float64(0.0)
    jl = left_jacobian_so3(wp.vec3d(q[tid, 3], q[tid, 4], q[tid, 5]))
    for i in range(N_TIPS):
        rel = tips[tid, i] - pos[tid, 0]
        for c in range(3):
            jac[tid, 3 * i + c, c] = wp.float64(1.0)
            v = wp.cross(wp.vec3d(jl[0, c], jl[1, c], jl[2, c]), rel)
            for k in range(3):
                jac[tid, 3 * i + k, 3 + c] = v[k]
    for d in range(q.shape[1] - N_ROOT):
        i = dof_tip[d]
        v = wp.cross(axis_world[tid, d], tips[tid, i] - pos[tid, dof_bone[d]])
        for k in range(3):
            jac[tid, 3 * i + k, N_ROOT + d] = v[k]


@wp.func
def limit_margin_excess(
    q: wp.float64, lower: wp.float64, upper: wp.float64, tracked: wp.float64, margin: wp.float64
) -> wp.float64:
    """How far ``q`` is inside the margin of a limit that the tracked angle is not in (signed, rad).

    The margin ends ``margin`` inside each limit, or at the tracked angle if that is nearer the
    limit: a joint is kept off a limit its tracked twin is not near (one of two otherwise equal fits
    of a digit longer than the user's sits there), yet follows the user all the way to it.
    """
    low = wp.min(lower + margin, tracked)
    high = wp.max(upper - margin, tracked)
    if q < low:
        return q - low
    if q > high:
        return q - high
    return wp.float64(0.0)


@wp.func
def huber(r2: wp.float64, delta: wp.float64) -> wp.float64:
    """Huber's loss of a residual of squared length ``r2``: r^2/2 within ``delta``, then linear (m^2)."""
    if r2 <= delta * delta:
        return wp.float64(0.5) * r2
    return delta * (wp.sqrt(r2) - wp.float64(0.5) * delta)


@wp.func
def huber_weight(r2: wp.float64, delta: wp.float64) -> wp.float64:
    """Its Gauss–Newton (IRLS) weight: 1 within ``delta``, delta / |r| beyond."""
    if r2 <= delta * delta:
        return wp.float64(1.0)
    return delta / wp.sqrt(r2)


@wp.func
def beyond_margin(v: wp.vec3d, margin: wp.float64) -> wp.float64:
    """How far ``v`` reaches beyond a ball of radius ``margin`` (0 inside)."""
    return wp.max(wp.length(v) - margin, wp.float64(0.0))


@wp.func
def add_margin_terms(
    tid: int, start: int, v: wp.vec3d, margin: wp.float64, weight: wp.float64,
    normal: wp.array3d(dtype=wp.float64), gradient: wp.array2d(dtype=wp.float64),
):  # fmt: skip
    """Gradient and Hessian of weight/2 (|v| - margin)^2 beyond the margin, v = q[start:start+3]:
    weight (1 - margin/|v|) v and weight (u u^T + (1 - margin/|v|)(I - u u^T)), u = v/|v| (PSD)."""
    length = wp.length(v)
    if length <= margin:
        return
    u = v / length
    f = wp.float64(1.0) - margin / length
    for a in range(3):
        gradient[tid, start + a] += weight * f * v[a]
        for b in range(a + 1):
            h = (wp.float64(1.0) - f) * u[a] * u[b]
            if a == b:
                h += f
            normal[tid, start + a, start + b] += weight * h


@wp.func
def pinch_residual(tid: int, tips: wp.array2d(dtype=wp.vec3d), target: wp.array2d(dtype=wp.vec3d)) -> wp.vec3d:
    """The thumb tip's offset from the index tip minus the target's (m): a pinch's gap and direction."""
    return (tips[tid, 0] - tips[tid, 1]) - (target[tid, 0] - target[tid, 1])


@wp.func
def pinch_column(tid: int, jac: wp.array3d(dtype=wp.float64), j: int) -> wp.vec3d:
    """Column ``j`` of the pinch residual's Jacobian: the thumb tip's rows minus the index tip's."""
    return wp.vec3d(jac[tid, 0, j] - jac[tid, 3, j], jac[tid, 1, j] - jac[tid, 4, j], jac[tid, 2, j] - jac[tid, 5, j])


@wp.func
def pinch_strength(tid: int, target: wp.array2d(dtype=wp.vec3d), pinch_weight: wp.float64) -> wp.float64:
    """The pinch term's weight: ``pinch_weight`` while the targets' thumb–index gap is below
    ``PINCH_RANGE``, fading linearly to zero at twice that (an open hand is no pinch to keep)."""
    gap = wp.length(target[tid, 0] - target[tid, 1])
    fade = wp.clamp(wp.float64(2.0) - gap / wp.float64(PINCH_RANGE), wp.float64(0.0), wp.float64(1.0))
    return pinch_weight * fade


@wp.func
def objective(
    tid: int,
    q: wp.array2d(dtype=wp.float64),
    tips: wp.array2d(dtype=wp.vec3d),
    target: wp.array2d(dtype=wp.vec3d),
    obj: Objective,
    prior_weight: wp.array2d(dtype=wp.float64),
    prior: wp.array2d(dtype=wp.float64),
    tracked: wp.array2d(dtype=wp.float64),
    lower: wp.array(dtype=wp.float64),
    upper: wp.array(dtype=wp.float64),
) -> wp.float64:
    """Eq. 1: weighted fingertip misfit, the thumb–index offset's misfit, and the regulariser R
    (prior, smoothness, joint-limit and root margins). The misfits are Huber losses, quadratic up to
    ``obj.reach`` (m) and linear beyond: a tip out of reach pulls with a bounded force."""
    half = wp.float64(0.5)
    e = wp.float64(0.0)
    for i in range(N_TIPS):
        r = tips[tid, i] - target[tid, i]
        e += obj.tip_weight[i] * huber(wp.dot(r, r), obj.reach)
    rp = pinch_residual(tid, tips, target)
    e += pinch_strength(tid, target, obj.pinch_weight) * huber(wp.dot(rp, rp), obj.reach)
    for j in range(q.shape[1]):
        d = q[tid, j] - prior[tid, j]
        e += half * prior_weight[tid, j] * d * d
    for k in range(obj.smooth_a.shape[0]):
        d = q[tid, obj.smooth_a[k]] - q[tid, obj.smooth_b[k]]
        e += half * obj.smooth_weight[k] * d * d
    for j in range(N_ROOT, q.shape[1]):
        d = limit_margin_excess(q[tid, j], lower[j], upper[j], tracked[tid, j], obj.limit_margin)
        e += half * obj.limit_weight * d * d
    d = beyond_margin(wp.vec3d(q[tid, 0], q[tid, 1], q[tid, 2]), obj.wrist_margin)
    e += half * wp.float64(WRIST_STIFFNESS) * d * d
    d = beyond_margin(wp.vec3d(q[tid, 3], q[tid, 4], q[tid, 5]), obj.palm_margin)
    e += half * wp.float64(PALM_STIFFNESS) * d * d
    return e


@wp.func
def cholesky(tid: int, A: wp.array3d(dtype=wp.float64), n: int):
    """In place: the lower triangle of ``A[tid, :n, :n]`` becomes L with L L^T = A (A SPD)."""
    for j in range(n):
        s = A[tid, j, j]
        for k in range(j):
            s -= A[tid, j, k] * A[tid, j, k]
        s = wp.sqrt(wp.max(s, wp.float64(1.0e-300)))
        A[tid, j, j] = s
        for i in range(j + 1, n):
            t = A[tid, i, j]
            for k in range(j):
                t -= A[tid, i, k] * A[tid, j, k]
            A[tid, i, j] = t / s


@wp.func
def cholesky_solve(tid: int, L: wp.array3d(dtype=wp.float64), n: int, x: wp.array3d(dtype=wp.float64), row: int):
    """In place: ``x[tid, row, :n]`` becomes (L L^T)^-1 of itself."""
    for i in range(n):
        t = x[tid, row, i]
        for k in range(i):
            t -= L[tid, i, k] * x[tid, row, k]
        x[tid, row, i] = t / L[tid, i, i]
    for ii in range(n):
        i = n - 1 - ii
        t = x[tid, row, i]
        for k in range(i + 1, n):
            t -= L[tid, k, i] * x[tid, row, k]
        x[tid, row, i] = t / L[tid, i, i]


@wp.func
def normal_equations(
    tid: int,
    q: wp.array2d(dtype=wp.float64),
    tips: wp.array2d(dtype=wp.vec3d),
    target: wp.array2d(dtype=wp.vec3d),
    jac: wp.array3d(dtype=wp.float64),
    dof_tip: wp.array(dtype=int),
    obj: Objective,
    prior_weight: wp.array2d(dtype=wp.float64),
    prior: wp.array2d(dtype=wp.float64),
    tracked: wp.array2d(dtype=wp.float64),
    lower: wp.array(dtype=wp.float64),
    upper: wp.array(dtype=wp.float64),
    tip_scale: wp.array2d(dtype=wp.float64),
    normal: wp.array3d(dtype=wp.float64),
    gradient: wp.array2d(dtype=wp.float64),
):
    """Lower triangle of H = J^T W J + d2R and the gradient g = J^T W (f - f_t) + dR of eq. 1, with
    the Huber losses' weights folded into W (``tip_scale``, iteratively reweighted least squares)."""
    n = q.shape[1]
    for i in range(N_TIPS):
        miss = tips[tid, i] - target[tid, i]
        tip_scale[tid, i] = obj.tip_weight[i] * huber_weight(wp.dot(miss, miss), obj.reach)
    # A joint DOF moves one tip: only that tip's three rows of J enter its entries.
    for j in range(n):
        tj = int(-1)
        if j >= N_ROOT:
            tj = dof_tip[j - N_ROOT]
        r0 = int(0)
        r1 = 3 * N_TIPS
        if tj >= 0:
            r0 = 3 * tj
            r1 = r0 + 3
        g = wp.float64(0.0)
        for r in range(r0, r1):
            res = tips[tid, r // 3][r % 3] - target[tid, r // 3][r % 3]
            g += tip_scale[tid, r // 3] * jac[tid, r, j] * res
        gradient[tid, j] = g + prior_weight[tid, j] * (q[tid, j] - prior[tid, j])
        for k in range(j + 1):
            h = wp.float64(0.0)
            tk = int(-1)
            if k >= N_ROOT:
                tk = dof_tip[k - N_ROOT]
            if tj < 0 or tk < 0 or tj == tk:
                s0 = r0
                s1 = r1
                if tk >= 0:
                    s0 = 3 * tk
                    s1 = s0 + 3
                for r in range(s0, s1):
                    h += tip_scale[tid, r // 3] * jac[tid, r, j] * jac[tid, r, k]
            normal[tid, j, k] = h
        normal[tid, j, j] += prior_weight[tid, j]
    for k in range(obj.smooth_a.shape[0]):
        a = obj.smooth_a[k]
        b = obj.smooth_b[k]
        w = obj.smooth_weight[k]
        diff = w * (q[tid, a] - q[tid, b])
        gradient[tid, a] += diff
        gradient[tid, b] -= diff
        normal[tid, a, a] += w
        normal[tid, b, b] += w
        normal[tid, wp.max(a, b), wp.min(a, b)] -= w
    for j in range(N_ROOT, n):
        d = limit_margin_excess(q[tid, j], lower[j], upper[j], tracked[tid, j], obj.limit_margin)
        if d != wp.float64(0.0):
            gradient[tid, j] += obj.limit_weight * d
            normal[tid, j, j] += obj.limit_weight
    add_margin_terms(tid, 0, wp.vec3d(q[tid, 0], q[tid, 1], q[tid, 2]), obj.wrist_margin, wp.float64(WRIST_STIFFNESS),
                     normal, gradient)  # fmt: skip
    add_margin_terms(tid, 3, wp.vec3d(q[tid, 3], q[tid, 4], q[tid, 5]), obj.palm_margin, wp.float64(PALM_STIFFNESS),
                     normal, gradient)  # fmt: skip
    # The thumb–index offset: its Jacobian is the thumb's rows minus the index's (the root's
    # rotation columns, the thumb's and the index's DOFs; zero elsewhere).
    rp = pinch_residual(tid, tips, target)
    pinch = pinch_strength(tid, target, obj.pinch_weight) * huber_weight(wp.dot(rp, rp), obj.reach)
    if pinch == wp.float64(0.0):
        return
    for j in range(n):
        dj = pinch_column(tid, jac, j)
        if wp.length_sq(dj) > wp.float64(0.0):
            gradient[tid, j] += pinch * wp.dot(dj, rp)
            for k in range(j + 1):
                normal[tid, j, k] += pinch * wp.dot(dj, pinch_column(tid, jac, k))


@wp.func
def constrained_step(
    tid: int,
    q: wp.array2d(dtype=wp.float64),
    chol: wp.array3d(dtype=wp.float64),
    solves: wp.array3d(dtype=wp.float64),
    schur: wp.array3d(dtype=wp.float64),
    multipliers: wp.array3d(dtype=wp.float64),
    active_dofs: wp.array2d(dtype=int),
    active: wp.array2d(dtype=int),
    lower: wp.array(dtype=wp.float64),
    upper: wp.array(dtype=wp.float64),
    step: wp.array2d(dtype=wp.float64),
):
    """Eq. 2 with the joint limits: the step with the active limits held, into ``step[tid]``.

    ``chol`` holds the Cholesky factor of H, ``solves[tid, n]`` the unconstrained step -H^-1 g. For
    the active set C (rows +-e_j), the multipliers solve the Schur complement system
    ``C H^-1 C^T lambda = -c - C u``; a limit whose multiplier pulls is released, every limit the
    step would cross is taken in, until neither happens.
    """
    n = q.shape[1]
    one = wp.float64(1.0)
    for inner in range(2 * (n - N_ROOT) + 1):
        m = int(0)
        for j in range(N_ROOT, n):
            if active[tid, j] != 0:
                active_dofs[tid, m] = j
                m += 1
        for k in range(m):
            for j in range(n):
                solves[tid, k, j] = wp.float64(0.0)
            solves[tid, k, active_dofs[tid, k]] = one
            cholesky_solve(tid, chol, n, solves, k)
        for k in range(m):
            ak = active_dofs[tid, k]
            sk = wp.float64(active[tid, ak])
            bound = lower[ak]
            if active[tid, ak] < 0:
                bound = upper[ak]
            # C (u + H^-1 C^T lambda) = -c  with  c_k = s_k (q_k - bound_k).
            multipliers[tid, 0, k] = -sk * (q[tid, ak] - bound) - sk * solves[tid, n, ak]
            for l in range(k + 1):
                al = active_dofs[tid, l]
                schur[tid, k, l] = sk * wp.float64(active[tid, al]) * solves[tid, k, al]
        cholesky(tid, schur, m)
        cholesky_solve(tid, schur, m, multipliers, 0)
        worst = int(-1)
        worst_value = wp.float64(-1.0e-15)
        for k in range(m):
            if multipliers[tid, 0, k] < worst_value:
                worst_value = multipliers[tid, 0, k]
                worst = k
        for j in range(n):
            dq = solves[tid, n, j]
            for k in range(m):
                dq += multipliers[tid, 0, k] * wp.float64(active[tid, active_dofs[tid, k]]) * solves[tid, k, j]
            step[tid, j] = dq
        if worst >= 0:
            active[tid, active_dofs[tid, worst]] = 0
            continue
        added = int(0)
        for j in range(N_ROOT, n):
            if active[tid, j] == 0:
                qn = q[tid, j] + step[tid, j]
                if qn < lower[j]:
                    active[tid, j] = 1
                    added += 1
                elif qn > upper[j]:
                    active[tid, j] = -1
                    added += 1
        if added == 0:
            break


@wp.func
def palm_frame(
    wrist: wp.vec3d, index: wp.vec3d, middle: wp.vec3d, ring: wp.vec3d, pinky: wp.vec3d, side_sign: wp.float64
) -> wp.mat33d:
    """The palm frame of ``softhand.tracking.palm_frame`` (axes as columns): +Z from the finger MCPs'
    centre to the wrist, +X across the knuckles (index to pinky times ``side_sign``, +1 for a right
    hand), +Y = Z x X."""
    z = wp.normalize(wrist - wp.float64(0.25) * (index + middle + ring + pinky))
    across = side_sign * (pinky - index)
    x = wp.normalize(across - wp.dot(across, z) * z)
    return wp.matrix_from_cols(x, wp.cross(z, x), z)


@wp.func
def tracked_angles(
    tid: int,
    joints: wp.array2d(dtype=wp.vec3d),
    parent: wp.array(dtype=int),
    bone_dof_start: wp.array(dtype=int),
    dof_axis: wp.array(dtype=wp.vec3d),
    bone_direction: wp.array(dtype=wp.vec3d),
    bone_from: wp.array(dtype=int),
    bone_to: wp.array(dtype=int),
    lower: wp.array(dtype=wp.float64),
    upper: wp.array(dtype=wp.float64),
    rot: wp.array2d(dtype=wp.mat33d),
    angles: wp.array2d(dtype=wp.float64),
):
    """The tracked hand's own joint angles in the simulated hand's DOFs, root at the identity.

    ``joints`` are the 21 tracked joints in the solver frame (the root prior's frame). Parent before
    child, each tracked bone (joint rows ``bone_from`` -> ``bone_to``) is seen from the simulated
    parent bone and turned into that joint's angles about its axes (the first about the first axis,
    the rest about the next), each clamped to its limits; as ``softhand.retarget.tracked_joint_angles``.
    """
    rot[tid, 0] = wp.identity(n=3, dtype=wp.float64)
    for j in range(N_ROOT):
        angles[tid, j] = wp.float64(0.0)
    for b in range(1, bone_direction.shape[0]):
        R = rot[tid, parent[b]]
        v = wp.transpose(R) @ (joints[tid, bone_to[b]] - joints[tid, bone_from[b]])
        d0 = bone_direction[b]
        for d in range(bone_dof_start[b], bone_dof_start[b + 1]):
            a = dof_axis[d]
            angle = wp.clamp(wp.atan2(wp.dot(v, wp.cross(a, d0)), wp.dot(v, d0)), lower[N_ROOT + d], upper[N_ROOT + d])
            angles[tid, N_ROOT + d] = angle
            turn = rodrigues(a, angle)
            v = wp.transpose(turn) @ v
            R = R @ turn
        rot[tid, b] = R


@wp.kernel
def fingertip_fit(
    # skeleton (shared)
    parent: wp.array(dtype=int),
    rest_offset: wp.array2d(dtype=wp.vec3d),
    bone_dof_start: wp.array(dtype=int),
    dof_axis: wp.array(dtype=wp.vec3d),
    dof_bone: wp.array(dtype=int),
    dof_tip: wp.array(dtype=int),
    lower: wp.array(dtype=wp.float64),
    upper: wp.array(dtype=wp.float64),
    tip_bone: wp.array(dtype=int),
    tip_local: wp.array(dtype=wp.vec3d),
    bone_direction: wp.array(dtype=wp.vec3d),
    bone_from: wp.array(dtype=int),
    bone_to: wp.array(dtype=int),
    tip_row: wp.array(dtype=int),
    # objective (shared)
    obj: Objective,
    side_sign: wp.float64,
    rest_frame_t: wp.mat33d,
    # per hand, in
    joints_in: wp.array2d(dtype=wp.vec3d),
    scale_in: wp.array(dtype=wp.float64),
    previous_in: wp.array2d(dtype=wp.float64),
    solve_in: wp.array(dtype=int),
    # per hand, scratch
    frame_rot: wp.array(dtype=wp.mat33d),
    frame_pos: wp.array(dtype=wp.vec3d),
    joints: wp.array2d(dtype=wp.vec3d),
    target: wp.array2d(dtype=wp.vec3d),
    prior: wp.array2d(dtype=wp.float64),
    prior_weight: wp.array2d(dtype=wp.float64),
    tip_scale: wp.array2d(dtype=wp.float64),
    rot: wp.array2d(dtype=wp.mat33d),
    pos: wp.array2d(dtype=wp.vec3d),
    axis_world: wp.array2d(dtype=wp.vec3d),
    tips: wp.array2d(dtype=wp.vec3d),
    jac: wp.array3d(dtype=wp.float64),
    normal: wp.array3d(dtype=wp.float64),
    gradient: wp.array2d(dtype=wp.float64),
    hess: wp.array3d(dtype=wp.float64),
    solves: wp.array3d(dtype=wp.float64),
    schur: wp.array3d(dtype=wp.float64),
    multipliers: wp.array3d(dtype=wp.float64),
    active: wp.array2d(dtype=int),
    active_dofs: wp.array2d(dtype=int),
    q_trial: wp.array2d(dtype=wp.float64),
    # per hand, out
    q_out: wp.array2d(dtype=wp.float64),
    q_world_out: wp.array2d(dtype=wp.float64),
    tracked_out: wp.array2d(dtype=wp.float64),
    iterations_out: wp.array(dtype=int),
    error_out: wp.array2d(dtype=wp.float64),
):
    """Fit pose row ``tid`` to its tracked hand; ``solve_in[tid]``: 0 leaves it alone, 1 starts cold,
    2 warm (from ``previous_in``, which the temporal term then pulls toward).

    ``joints_in`` are the 21 tracked joints in the world (of the simulated hand's side), scaled by
    ``scale_in`` about the wrist; the fit runs in the hand's frame ``F`` (``frame_rot``, ``frame_pos``:
    world from solver coordinates, the tracked palm frame turned by the simulated hand's rest palm
    frame ``rest_frame_t`` transposed, its origin the wrist), where
    the root prior is the identity. The prior on the joints is the tracked hand's own angles
    (:func:`tracked_angles`, written to ``tracked_out``, also the cold start), blended with the previous
    pose on warm frames. ``previous_in`` and ``q_out`` are in ``F``, ``q_world_out`` is ``q_out`` with
    the root carried to the world. ``active`` holds +1 (held at the lower limit), -1 (upper) or 0 per
    pose DOF; ``solves`` rows 0..n-1 hold H^-1 C^T columns and row n the unconstrained step.
    """
    tid = wp.tid()
    if solve_in[tid] == 0:
        return
    n = q_out.shape[1]
    one = wp.float64(1.0)
    tiny = wp.float64(1.0e-9)
    wrist = joints_in[tid, 0]
    # Rows 5, 9, 13, 17: the index..pinky MCPs of the 21-joint layout (softhand.tracking.BASE_ROWS).
    frame_rot[tid] = palm_frame(wrist, joints_in[tid, 5], joints_in[tid, 9], joints_in[tid, 13], joints_in[tid, 17],
                                side_sign) @ rest_frame_t  # fmt: skip
    frame_pos[tid] = wrist
    frame_t = wp.transpose(frame_rot[tid])
    for r in range(joints_in.shape[1]):
        joints[tid, r] = scale_in[tid] * (frame_t @ (joints_in[tid, r] - wrist))
    for i in range(N_TIPS):
        target[tid, i] = joints[tid, tip_row[i]]
    tracked_angles(tid, joints, parent, bone_dof_start, dof_axis, bone_direction, bone_from, bone_to, lower, upper,
                   rot, tracked_out)  # fmt: skip
    warm = solve_in[tid] == 2
    for j in range(n):
        w_pose = obj.pose_weight[j]
        w_time = wp.float64(0.0)
        q_out[tid, j] = tracked_out[tid, j]
        if warm:
            w_time = obj.temporal_weight[j]
            q_out[tid, j] = previous_in[tid, j]
        prior_weight[tid, j] = w_pose + w_time
        prior[tid, j] = tracked_out[tid, j]
        if w_pose + w_time > wp.float64(0.0):
            prior[tid, j] = (w_pose * tracked_out[tid, j] + w_time * previous_in[tid, j]) / (w_pose + w_time)
        active[tid, j] = 0
        if j >= N_ROOT:
            if q_out[tid, j] <= lower[j] + tiny:
                active[tid, j] = 1
            elif q_out[tid, j] >= upper[j] - tiny:
                active[tid, j] = -1
    forward(tid, q_out, parent, rest_offset, bone_dof_start, dof_axis, tip_bone, tip_local, rot, pos, axis_world, tips)
    energy = objective(tid, q_out, tips, target, obj, prior_weight, prior, tracked_out, lower, upper)
    it = int(0)
    mu = wp.float64(MU_START)
    while it < obj.max_iterations:
        it += 1
        jacobian(tid, q_out, dof_bone, dof_tip, pos, axis_world, tips, jac)
        normal_equations(tid, q_out, tips, target, jac, dof_tip, obj, prior_weight, prior, tracked_out, lower, upper,
                         tip_scale, normal, gradient)  # fmt: skip
        # Levenberg–Marquardt: a step that raises the objective is retried with more damping
        # (Gauss–Newton alone overshoots where targets are out of reach and residuals are large).
        accepted = int(0)
        predicted = wp.float64(0.0)
        for trial in range(MAX_TRIALS):
            for j in range(n):
                for k in range(j + 1):
                    hess[tid, j, k] = normal[tid, j, k]
                hess[tid, j, j] = normal[tid, j, j] * (one + mu) + obj.damping
                solves[tid, n, j] = -gradient[tid, j]
            cholesky(tid, hess, n)
            cholesky_solve(tid, hess, n, solves, n)
            constrained_step(tid, q_out, hess, solves, schur, multipliers, active_dofs, active, lower, upper, q_trial)
            # Converged when the full step would move no fingertip by more than the tolerance: what
            # is left of it only trades regulariser terms along directions the fingertips do not see.
            predicted = wp.float64(0.0)
            for i in range(N_TIPS):
                moved = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
                for j in range(n):
                    column = wp.vec3d(jac[tid, 3 * i, j], jac[tid, 3 * i + 1, j], jac[tid, 3 * i + 2, j])
                    moved += q_trial[tid, j] * column
                predicted = wp.max(predicted, wp.length(moved) * (one + mu))
            for j in range(n):
                qj = q_out[tid, j] + q_trial[tid, j]
                # The step is feasible and puts active DOFs on their limit: this only trims rounding.
                if active[tid, j] > 0:
                    qj = lower[j]
                elif active[tid, j] < 0:
                    qj = upper[j]
                elif j >= N_ROOT:
                    qj = wp.clamp(qj, lower[j], upper[j])
                q_trial[tid, j] = qj
            forward(
                tid, q_trial, parent, rest_offset, bone_dof_start, dof_axis, tip_bone, tip_local, rot, pos, axis_world, tips
            )
            e = objective(tid, q_trial, tips, target, obj, prior_weight, prior, tracked_out, lower, upper)
            if e <= energy:
                energy = e
                accepted = 1
                mu = wp.max(mu * wp.float64(MU_DOWN), wp.float64(MU_MIN))
                break
            mu = mu * wp.float64(MU_UP)
        if accepted == 0:
            forward(
                tid, q_out, parent, rest_offset, bone_dof_start, dof_axis, tip_bone, tip_local, rot, pos, axis_world, tips
            )
            break
        for j in range(n):
            q_out[tid, j] = q_trial[tid, j]
        if predicted < obj.tip_tolerance:
            break
    iterations_out[tid] = it
    for j in range(N_ROOT, n):
        q_world_out[tid, j] = q_out[tid, j]
    p = frame_rot[tid] @ wp.vec3d(q_out[tid, 0], q_out[tid, 1], q_out[tid, 2]) + frame_pos[tid]
    rv = log_so3(frame_rot[tid] @ rot[tid, 0])
    frame_rv = log_so3(frame_rot[tid])
    for c in range(3):
        q_world_out[tid, c] = p[c]
        q_world_out[tid, 3 + c] = rv[c]
        tracked_out[tid, c] = frame_pos[tid][c]
        tracked_out[tid, 3 + c] = frame_rv[c]
    for i in range(N_TIPS):
        error_out[tid, i] = wp.length(tips[tid, i] - target[tid, i])


@wp.kernel
def fingertips_and_jacobian(
    parent: wp.array(dtype=int),
    rest_offset: wp.array2d(dtype=wp.vec3d),
    bone_dof_start: wp.array(dtype=int),
    dof_axis: wp.array(dtype=wp.vec3d),
    dof_bone: wp.array(dtype=int),
    dof_tip: wp.array(dtype=int),
    tip_bone: wp.array(dtype=int),
    tip_local: wp.array(dtype=wp.vec3d),
    q_in: wp.array2d(dtype=wp.float64),
    rot: wp.array2d(dtype=wp.mat33d),
    pos: wp.array2d(dtype=wp.vec3d),
    axis_world: wp.array2d(dtype=wp.vec3d),
    tips_out: wp.array2d(dtype=wp.vec3d),
    jac_out: wp.array3d(dtype=wp.float64),
):
    """Fingertips and their Jacobian at each pose row (the solver's own kinematics, for checking)."""
    tid = wp.tid()
    forward(
        tid, q_in, parent, rest_offset, bone_dof_start, dof_axis, tip_bone, tip_local, rot, pos, axis_world, tips_out
    )
    jacobian(tid, q_in, dof_bone, dof_tip, pos, axis_world, tips_out, jac_out)

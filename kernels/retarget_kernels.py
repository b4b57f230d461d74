"""Constrained Gauss–Newton fingertip fit (paper §3.1, eq. 1–3): one thread solves one hand.

Each thread runs the whole per-frame solve of its hand: forward kinematics and the analytic fingertip
Jacobian (tangent-space rotation derivatives, as ``softhand.kinematics``), the normal matrix
``J^T W J + d2R`` and its Cholesky factor, then joint limits as active constraints whose Lagrange
multipliers come from the Schur complement ``C H^-1 C^T`` (paper eq. 2). A step that does not lower
the objective is retried with Marquardt damping (Levenberg–Marquardt): plain Gauss–Newton overshoots
when targets are out of reach. Skeleton arrays are shared by all threads; per-hand arrays have the hand as
their first index. Lengths in metres, angles in radians, float64 throughout.

A pose row holds root translation (3), root rotation vector (3), then the joint DOFs; ``dof_*`` arrays
are indexed by joint DOF (pose index minus 6), bones in MANO order with ``parent[b] < b``.
"""

import warp as wp

from . import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)

N_ROOT = 6
N_TIPS = 5
MAX_TRIALS = 10
MU_START, MU_MIN, MU_UP, MU_DOWN = 1.0e-3, 1.0e-7, 8.0, 0.2
"""Marquardt damping ``H_jj (1 + mu)``: its value on a frame's first iteration, floor, growth after a
rejected step and shrink after an accepted one."""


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
def forward(
    tid: int,
    q: wp.array2d(dtype=wp.float64),
    parent: wp.array(dtype=int),
    rest_offset: wp.array(dtype=wp.vec3d),
    bone_dof_start: wp.array(dtype=int),
    dof_axis: wp.array(dtype=wp.vec3d),
    tip_bone: wp.array(dtype=int),
    tip_local: wp.array(dtype=wp.vec3d),
    rot: wp.array2d(dtype=wp.mat33d),
    pos: wp.array2d(dtype=wp.vec3d),
    axis_world: wp.array2d(dtype=wp.vec3d),
    tips: wp.array2d(dtype=wp.vec3d),
):
    """Bone rotations and origins, world joint axes and fingertips of pose row ``tid`` of ``q``."""
    rot[tid, 0] = exp_so3(wp.vec3d(q[tid, 3], q[tid, 4], q[tid, 5]))
    pos[tid, 0] = wp.vec3d(q[tid, 0], q[tid, 1], q[tid, 2])
    for b in range(1, rest_offset.shape[0]):
        p = parent[b]
        R = rot[tid, p]
        for d in range(bone_dof_start[b], bone_dof_start[b + 1]):
            a = dof_axis[d]
            axis_world[tid, d] = R @ a
            R = R @ rodrigues(a, q[tid, N_ROOT + d])
        rot[tid, b] = R
        pos[tid, b] = pos[tid, p] + rot[tid, p] @ rest_offset[b]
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
def objective(
    tid: int,
    q: wp.array2d(dtype=wp.float64),
    tips: wp.array2d(dtype=wp.vec3d),
    target: wp.array2d(dtype=wp.vec3d),
    tip_weight: wp.array(dtype=wp.float64),
    prior_weight: wp.array2d(dtype=wp.float64),
    prior: wp.array2d(dtype=wp.float64),
    smooth_a: wp.array(dtype=int),
    smooth_b: wp.array(dtype=int),
    smooth_weight: wp.array(dtype=wp.float64),
) -> wp.float64:
    """Eq. 1: weighted fingertip misfit plus the quadratic regulariser R (prior and smoothness)."""
    half = wp.float64(0.5)
    e = wp.float64(0.0)
    for i in range(N_TIPS):
        r = tips[tid, i] - target[tid, i]
        e += half * tip_weight[i] * wp.dot(r, r)
    for j in range(q.shape[1]):
        d = q[tid, j] - prior[tid, j]
        e += half * prior_weight[tid, j] * d * d
    for k in range(smooth_a.shape[0]):
        d = q[tid, smooth_a[k]] - q[tid, smooth_b[k]]
        e += half * smooth_weight[k] * d * d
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
    tip_weight: wp.array(dtype=wp.float64),
    prior_weight: wp.array2d(dtype=wp.float64),
    prior: wp.array2d(dtype=wp.float64),
    smooth_a: wp.array(dtype=int),
    smooth_b: wp.array(dtype=int),
    smooth_weight: wp.array(dtype=wp.float64),
    normal: wp.array3d(dtype=wp.float64),
    gradient: wp.array2d(dtype=wp.float64),
):
    """Lower triangle of H = J^T W J + d2R and the gradient g = J^T W (f - f_t) + dR of eq. 1."""
    n = q.shape[1]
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
            g += tip_weight[r // 3] * jac[tid, r, j] * res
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
                    h += tip_weight[r // 3] * jac[tid, r, j] * jac[tid, r, k]
            normal[tid, j, k] = h
        normal[tid, j, j] += prior_weight[tid, j]
    for k in range(smooth_a.shape[0]):
        a = smooth_a[k]
        b = smooth_b[k]
        w = smooth_weight[k]
        diff = w * (q[tid, a] - q[tid, b])
        gradient[tid, a] += diff
        gradient[tid, b] -= diff
        normal[tid, a, a] += w
        normal[tid, b, b] += w
        normal[tid, wp.max(a, b), wp.min(a, b)] -= w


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


@wp.kernel
def fingertip_fit(
    # skeleton (shared)
    parent: wp.array(dtype=int),
    rest_offset: wp.array(dtype=wp.vec3d),
    bone_dof_start: wp.array(dtype=int),
    dof_axis: wp.array(dtype=wp.vec3d),
    dof_bone: wp.array(dtype=int),
    dof_tip: wp.array(dtype=int),
    lower: wp.array(dtype=wp.float64),
    upper: wp.array(dtype=wp.float64),
    tip_bone: wp.array(dtype=int),
    tip_local: wp.array(dtype=wp.vec3d),
    # objective (shared)
    tip_weight: wp.array(dtype=wp.float64),
    smooth_a: wp.array(dtype=int),
    smooth_b: wp.array(dtype=int),
    smooth_weight: wp.array(dtype=wp.float64),
    damping: wp.float64,
    max_iterations: int,
    tip_tolerance: wp.float64,
    # per hand, in
    target_in: wp.array2d(dtype=wp.vec3d),
    frame_rot_in: wp.array(dtype=wp.mat33d),
    frame_pos_in: wp.array(dtype=wp.vec3d),
    prior_in: wp.array2d(dtype=wp.float64),
    prior_weight_in: wp.array2d(dtype=wp.float64),
    start_in: wp.array2d(dtype=wp.float64),
    solve_in: wp.array(dtype=int),
    # per hand, scratch
    target: wp.array2d(dtype=wp.vec3d),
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
    iterations_out: wp.array(dtype=int),
    error_out: wp.array2d(dtype=wp.float64),
):
    """Fit pose row ``tid`` to its world fingertip targets; ``solve_in[tid] == 0`` leaves it alone.

    The fit runs in the hand's frame ``F`` (``frame_rot_in``, ``frame_pos_in``: world from solver
    coordinates), where the root prior is the identity; ``start_in``, ``prior_in`` and ``q_out`` are
    in that frame, ``q_world_out`` is ``q_out`` with the root carried to the world. ``active`` holds
    +1 (held at the lower limit), -1 (upper) or 0 per pose DOF; ``solves`` rows 0..n-1 hold H^-1 C^T
    columns and row n the unconstrained step.
    """
    tid = wp.tid()
    if solve_in[tid] == 0:
        return
    n = q_out.shape[1]
    one = wp.float64(1.0)
    tiny = wp.float64(1.0e-9)
    frame_t = wp.transpose(frame_rot_in[tid])
    for i in range(N_TIPS):
        target[tid, i] = frame_t @ (target_in[tid, i] - frame_pos_in[tid])
    for j in range(n):
        q_out[tid, j] = start_in[tid, j]
        active[tid, j] = 0
        if j >= N_ROOT:
            if q_out[tid, j] <= lower[j] + tiny:
                active[tid, j] = 1
            elif q_out[tid, j] >= upper[j] - tiny:
                active[tid, j] = -1
    forward(tid, q_out, parent, rest_offset, bone_dof_start, dof_axis, tip_bone, tip_local, rot, pos, axis_world, tips)
    energy = objective(
        tid, q_out, tips, target, tip_weight, prior_weight_in, prior_in, smooth_a, smooth_b, smooth_weight
    )
    it = int(0)
    mu = wp.float64(MU_START)
    while it < max_iterations:
        it += 1
        jacobian(tid, q_out, dof_bone, dof_tip, pos, axis_world, tips, jac)
        normal_equations(tid, q_out, tips, target, jac, dof_tip, tip_weight, prior_weight_in, prior_in,
                         smooth_a, smooth_b, smooth_weight, normal, gradient)  # fmt: skip
        # Levenberg–Marquardt: a step that raises the objective is retried with more damping
        # (Gauss–Newton alone overshoots where targets are out of reach and residuals are large).
        accepted = int(0)
        predicted = wp.float64(0.0)
        for trial in range(MAX_TRIALS):
            for j in range(n):
                for k in range(j + 1):
                    hess[tid, j, k] = normal[tid, j, k]
                hess[tid, j, j] = normal[tid, j, j] * (one + mu) + damping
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
            e = objective(
                tid, q_trial, tips, target, tip_weight, prior_weight_in, prior_in, smooth_a, smooth_b, smooth_weight
            )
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
        if predicted < tip_tolerance:
            break
    iterations_out[tid] = it
    for j in range(N_ROOT, n):
        q_world_out[tid, j] = q_out[tid, j]
    p = frame_rot_in[tid] @ wp.vec3d(q_out[tid, 0], q_out[tid, 1], q_out[tid, 2]) + frame_pos_in[tid]
    rv = log_so3(frame_rot_in[tid] @ rot[tid, 0])
    for c in range(3):
        q_world_out[tid, c] = p[c]
        q_world_out[tid, 3 + c] = rv[c]
    for i in range(N_TIPS):
        error_out[tid, i] = wp.length(tips[tid, i] - target[tid, i])


@wp.kernel
def fingertips_and_jacobian(
    parent: wp.array(dtype=int),
    rest_offset: wp.array(dtype=wp.vec3d),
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

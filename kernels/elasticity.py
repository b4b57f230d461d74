"""Stable Neo-Hookean elasticity of linear tetrahedra: energy, gradient and (SPD-projected) Hessian.

Energy density (Smith, de Goes & Kim, "Stable Neo-Hookean Flesh Simulation", ACM TOG 2018, in the form
of Kim & Eberle's "Dynamic Deformables" course notes, 2022):

    Psi(F) = mu/2 (|F|^2 - 3) - mu (J - 1) + Phi(J),      J = det F,
    Phi(J) = lam/2 (J - 1)^2 + k b(J),     b(J) = -(J - J_hat)^2 ln(J / J_hat) for J < J_hat, else 0,

which is zero with zero stress at rest, defined for inverted elements (J <= 0) and linearises to Lamé
parameters (mu, lam - mu): pass ``lam = lambda_lame + mu`` (see :func:`snh_lame`). SNH alone resists a
tet's collapse with a pressure of about lam, which the bones overcome where a tet's nodes ride on two
bones across a flexed joint (the DIP and MCP creases of a fist at its limits inverted). ``b`` is IPC's
barrier (Li et al., "Incremental Potential Contact", ACM TOG 2020) applied to the volume ratio: it is
zero, flat and of zero curvature at ``J_hat`` (so tets above it feel only SNH) and its pressure grows
without bound toward J = 0. Below ``J_floor`` it continues as its second-order Taylor expansion there,
so that an inverted state (a reset into a crease, a violent contact) keeps a finite energy and a
gradient back out. ``k = BARRIER_STIFFNESS lam``.

The Hessian is built from its analytic eigensystem. With the rotation-variant SVD ``F = U S V^T`` (U, V
rotations, the last singular value carrying det's sign) the nine eigenmatrices are three twists and three
flips ``U (e_i e_j^T -+ e_j e_i^T) V^T / sqrt 2`` with eigenvalues ``mu +- c s_k`` (``c = lam (J-1) - mu``,
k the third index), and three scalings ``U diag(v) V^T`` with ``v`` the eigenvectors of the 3x3 matrix
``mu I + lam a a^T + c d2J/dS2``, ``a = dJ/dS`` (closed form, kernels/eigen3.py). Clamping negative eigenvalues to zero gives the nearest
SPD Hessian. Per element the Hessian block of nodes (a, b) is ``V sum_i l_i (Q_i b_a)(Q_i b_b)^T``, where
``b_a`` are the rows of ``Dm^-1`` (``b_0 = -(b_1 + b_2 + b_3)``) and ``V`` the rest volume.

All quantities float64, SI units (Pa, m, J).
"""

import warp as wp

from . import MODULE_OPTIONS
from .eigen3 import symmetric_eigen3
from .worlds import node_world

wp.set_module_options(MODULE_OPTIONS)

BARRIER_VOLUME = 0.2
"""J_hat: the volume ratio below which the barrier acts (the 90-frame fist cycle's tets stay above 0.07,
a tight fist's went to -0.17 without it)."""
BARRIER_FLOOR = 0.002
"""J_floor: below it the barrier continues as its Taylor expansion (its pressure there is 21 lam)."""
BARRIER_STIFFNESS = 1.0
"""k / lam: at 1 a fist pressed 0.8 rad past every flexion limit keeps every tet above J = 0.045 with
the default skin (50 kPa, nu 0.45), for the same Newton and CG iterations as without it."""

TET_HESSIAN_BLOCKS = 16
"""3x3 Hessian blocks written per tet, (a, b) at ``tet * 16 + 4 a + b``."""


@wp.func
def cofactor(F: wp.mat33d):
    """dJ/dF: the cofactor matrix, columns f1 x f2, f2 x f0, f0 x f1 of F's columns."""
    f0 = wp.vec3d(F[0, 0], F[1, 0], F[2, 0])
    f1 = wp.vec3d(F[0, 1], F[1, 1], F[2, 1])
    f2 = wp.vec3d(F[0, 2], F[1, 2], F[2, 2])
    c0 = wp.cross(f1, f2)
    c1 = wp.cross(f2, f0)
    c2 = wp.cross(f0, f1)
    return wp.mat33d(c0[0], c1[0], c2[0], c0[1], c1[1], c2[1], c0[2], c1[2], c2[2])


@wp.func
def _barrier(J: wp.float64):
    """b(J) = -(J - J_hat)^2 ln(J / J_hat) below J_hat and its two derivatives; below J_floor its
    second-order Taylor expansion there (finite, so that an inverted state still has an energy)."""
    zero = wp.float64(0.0)
    j_hat = wp.float64(BARRIER_VOLUME)
    if J >= j_hat:
        return wp.vec3d(zero, zero, zero)
    j = wp.max(J, wp.float64(BARRIER_FLOOR))
    d = j - j_hat
    log_ratio = wp.log(j / j_hat)
    b = -d * d * log_ratio
    db = -wp.float64(2.0) * d * log_ratio - d * d / j
    d2b = -wp.float64(2.0) * log_ratio - wp.float64(4.0) * d / j + d * d / (j * j)
    s = J - j  # < 0 below the floor
    return wp.vec3d(b + s * (db + wp.float64(0.5) * s * d2b), db + s * d2b, d2b)


@wp.func
def volume_terms(J: wp.float64, lam: wp.float64):
    """Phi(J) = lam/2 (J - 1)^2 + BARRIER_STIFFNESS lam b(J), the volume part of the energy density,
    and its first two derivatives (Pa)."""
    b = _barrier(J)
    k = wp.float64(BARRIER_STIFFNESS) * lam
    d = J - wp.float64(1.0)
    return wp.vec3d(wp.float64(0.5) * lam * d * d + k * b[0], lam * d + k * b[1], lam + k * b[2])


@wp.func
def snh_energy_density(F: wp.mat33d, mu: wp.float64, lam: wp.float64):
    J = wp.determinant(F)
    return wp.float64(0.5) * mu * (wp.ddot(F, F) - wp.float64(3.0)) - mu * (J - wp.float64(1.0)) + volume_terms(J, lam)[0]


@wp.func
def snh_stress(F: wp.mat33d, mu: wp.float64, lam: wp.float64):
    """First Piola–Kirchhoff stress dPsi/dF (Pa)."""
    return mu * F + (volume_terms(wp.determinant(F), lam)[1] - mu) * cofactor(F)


@wp.func
def deformation_gradient(x: wp.array(dtype=wp.vec3d), idx: wp.vec4i, dm_inv: wp.mat33d):
    """F = Ds Dm^-1 of one tet."""
    x0 = x[idx[0]]
    return wp.matrix_from_cols(x[idx[1]] - x0, x[idx[2]] - x0, x[idx[3]] - x0) * dm_inv


@wp.func
def tet_energy_at(
    t: int,
    x_in: wp.array(dtype=wp.vec3d),
    tets: wp.array(dtype=wp.vec4i),
    dm_inv: wp.array(dtype=wp.mat33d),
    rest_volume: wp.array(dtype=wp.float64),
    mu: wp.float64,
    lam: wp.float64,
) -> wp.float64:
    """Tet ``t``'s elastic energy (J)."""
    return rest_volume[t] * snh_energy_density(deformation_gradient(x_in, tets[t], dm_inv[t]), mu, lam)


@wp.kernel
def tet_energy(
    # Model:
    tets: wp.array(dtype=wp.vec4i),
    dm_inv: wp.array(dtype=wp.mat33d),
    rest_volume: wp.array(dtype=wp.float64),
    mu: wp.float64,
    lam: wp.float64,
    world_nodes: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    # In:
    active_in: wp.array(dtype=int),
    # Data out:
    energy_out: wp.array(dtype=wp.float64),
):
    """Add every tet's elastic energy (J) to its world's ``energy_out[world]``, in the worlds ``active_in``."""
    t = wp.tid()
    w = node_world(tets[t][0], world_nodes)
    if active_in[w] != 0:
        wp.atomic_add(energy_out, w, tet_energy_at(t, x_in, tets, dm_inv, rest_volume, mu, lam))


@wp.kernel
def count_inverted(
    # Model:
    tets: wp.array(dtype=wp.vec4i),
    world_nodes: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    # Data out:
    count_out: wp.array(dtype=int),
):
    """Count each world's tets with non-positive volume into ``count_out[world]``."""
    t = wp.tid()
    idx = tets[t]
    x0 = x_in[idx[0]]
    if wp.determinant(wp.matrix_from_cols(x_in[idx[1]] - x0, x_in[idx[2]] - x0, x_in[idx[3]] - x0)) <= wp.float64(0.0):
        wp.atomic_add(count_out, node_world(idx[0], world_nodes), 1)


@wp.func
def _rotation_variant_svd(F: wp.mat33d, single_precision: int):
    """F = U diag(S) V^T with U, V rotations (S[2] takes det F's sign); in float32 when asked.

    The projected Hessian only steers Newton's step, so it may use a float32 SVD (Warp's iterative
    svd3 costs twice as much in float64 on the CPU); the exact path stays float64.
    """
    U = wp.mat33d()
    S = wp.vec3d()
    V = wp.mat33d()
    if single_precision != 0:
        Uf = wp.mat33()
        Sf = wp.vec3()
        Vf = wp.mat33()
        wp.svd3(wp.mat33(F), Uf, Sf, Vf)
        U = wp.mat33d(Uf)
        S = wp.vec3d(Sf)
        V = wp.mat33d(Vf)
    else:
        wp.svd3(F, U, S, V)
    flip = wp.diag(wp.vec3d(wp.float64(1.0), wp.float64(1.0), wp.float64(-1.0)))
    if wp.determinant(U) < wp.float64(0.0):
        U = U * flip
        S[2] = -S[2]
    if wp.determinant(V) < wp.float64(0.0):
        V = V * flip
        S[2] = -S[2]
    return U, S, V


@wp.func
def _add_tet_gradient(
    x_in: wp.array(dtype=wp.vec3d),
    idx: wp.vec4i,
    B: wp.mat33d,
    vol: wp.float64,
    mu: wp.float64,
    lam: wp.float64,
    grad_out: wp.array(dtype=wp.vec3d),
):
    """Add one tet's gradient vol P b_a to its nodes (b_0 = -(b_1 + b_2 + b_3)); return F."""
    F = deformation_gradient(x_in, idx, B)
    P = snh_stress(F, mu, lam)
    g1 = vol * (P * wp.vec3d(B[0, 0], B[0, 1], B[0, 2]))
    g2 = vol * (P * wp.vec3d(B[1, 0], B[1, 1], B[1, 2]))
    g3 = vol * (P * wp.vec3d(B[2, 0], B[2, 1], B[2, 2]))
    wp.atomic_add(grad_out, idx[0], -(g1 + g2 + g3))
    wp.atomic_add(grad_out, idx[1], g1)
    wp.atomic_add(grad_out, idx[2], g2)
    wp.atomic_add(grad_out, idx[3], g3)
    return F


@wp.kernel
def tet_gradient(
    # Model:
    tets: wp.array(dtype=wp.vec4i),
    dm_inv: wp.array(dtype=wp.mat33d),
    rest_volume: wp.array(dtype=wp.float64),
    mu: wp.float64,
    lam: wp.float64,
    world_nodes: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    # In:
    active_in: wp.array(dtype=int),
    # Data out:
    grad_out: wp.array(dtype=wp.vec3d),
):
    """Per tet of the worlds ``active_in``: add its gradient to ``grad_out`` (the gradient part of
    :func:`tet_gradient_hessian`)."""
    t = wp.tid()
    if active_in[node_world(tets[t][0], world_nodes)] == 0:
        return
    _add_tet_gradient(x_in, tets[t], dm_inv[t], rest_volume[t], mu, lam, grad_out)


@wp.func
def _pair_matrix(U: wp.mat33d, V: wp.mat33d, i: int, j: int, sign: wp.float64):
    M = wp.mat33d()
    s = wp.float64(0.70710678118654752440)
    M[i, j] = s
    M[j, i] = sign * s
    return U * M * wp.transpose(V)


@wp.kernel
def tet_gradient_hessian(
    # Model:
    tets: wp.array(dtype=wp.vec4i),
    dm_inv: wp.array(dtype=wp.mat33d),
    rest_volume: wp.array(dtype=wp.float64),
    mu: wp.float64,
    lam: wp.float64,
    world_nodes: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    # In:
    project_spd: int,
    active_in: wp.array(dtype=int),
    hessian_due_in: wp.array(dtype=int),
    # Data out:
    grad_out: wp.array(dtype=wp.vec3d),
    hess_out: wp.array(dtype=wp.mat33d),
):
    """Per tet of the worlds ``active_in``: add its gradient to ``grad_out`` and, where its world's
    ``hessian_due_in``, write its 16 Hessian blocks."""
    t = wp.tid()
    idx = tets[t]
    w = node_world(idx[0], world_nodes)
    if active_in[w] == 0:
        return
    B = dm_inv[t]
    vol = rest_volume[t]
    F = _add_tet_gradient(x_in, idx, B, vol, mu, lam, grad_out)
    if hessian_due_in[w] == 0:
        return

    # Analytic eigensystem of d2Psi/dF2 (module docstring).
    U, S, V = _rotation_variant_svd(F, project_spd)
    J = S[0] * S[1] * S[2]
    phi = volume_terms(J, lam)
    c = phi[1] - mu
    zero = wp.float64(0.0)

    dJ = wp.vec3d(S[1] * S[2], S[0] * S[2], S[0] * S[1])
    A = mu * wp.identity(3, dtype=wp.float64) + phi[2] * wp.outer(dJ, dJ)
    A = A + c * wp.mat33d(zero, S[2], S[1], S[2], zero, S[0], S[1], S[0], zero)
    Qs, ls = symmetric_eigen3(A)

    # Blocks of nodes 1..3 (six distinct), summed over the nine eigenmodes: vol l (Q b_a)(Q b_b)^T.
    h11 = wp.mat33d()
    h12 = wp.mat33d()
    h13 = wp.mat33d()
    h22 = wp.mat33d()
    h23 = wp.mat33d()
    h33 = wp.mat33d()
    Bt = wp.transpose(B)
    for mode in range(9):
        Q = wp.mat33d()
        l = wp.float64(0.0)
        if mode < 6:
            k = mode // 2
            sign = wp.float64(1.0)
            if mode % 2 == 0:
                sign = wp.float64(-1.0)  # twist
            Q = _pair_matrix(U, V, (k + 1) % 3, (k + 2) % 3, sign)
            l = mu - sign * c * S[k]
        else:
            m = mode - 6
            Q = U * wp.diag(wp.vec3d(Qs[0, m], Qs[1, m], Qs[2, m])) * wp.transpose(V)
            l = ls[m]
        if project_spd != 0:
            l = wp.max(l, zero)
        W = Q * Bt  # column a-1 is Q b_a
        w1 = wp.vec3d(W[0, 0], W[1, 0], W[2, 0])
        w2 = wp.vec3d(W[0, 1], W[1, 1], W[2, 1])
        w3 = wp.vec3d(W[0, 2], W[1, 2], W[2, 2])
        v1 = (vol * l) * w1
        v2 = (vol * l) * w2
        h11 += wp.outer(v1, w1)
        h12 += wp.outer(v1, w2)
        h13 += wp.outer(v1, w3)
        h22 += wp.outer(v2, w2)
        h23 += wp.outer(v2, w3)
        h33 += (vol * l) * wp.outer(w3, w3)

    # Node 0 moves F by -(b1 + b2 + b3): its blocks are minus the sums of the others'.
    h21 = wp.transpose(h12)
    h31 = wp.transpose(h13)
    h32 = wp.transpose(h23)
    h10 = -(h11 + h12 + h13)
    h20 = -(h21 + h22 + h23)
    h30 = -(h31 + h32 + h33)
    base = t * 16
    hess_out[base + 0] = -(h10 + h20 + h30)
    hess_out[base + 1] = wp.transpose(h10)
    hess_out[base + 2] = wp.transpose(h20)
    hess_out[base + 3] = wp.transpose(h30)
    hess_out[base + 4] = h10
    hess_out[base + 5] = h11
    hess_out[base + 6] = h12
    hess_out[base + 7] = h13
    hess_out[base + 8] = h20
    hess_out[base + 9] = h21
    hess_out[base + 10] = h22
    hess_out[base + 11] = h23
    hess_out[base + 12] = h30
    hess_out[base + 13] = h31
    hess_out[base + 14] = h32
    hess_out[base + 15] = h33

def snh_lame(youngs_modulus: float, poisson_ratio: float) -> tuple[float, float]:
    """``(mu, lam)`` of :func:`snh_energy_density` that match linear elasticity of (E Pa, nu) at rest."""
    mu = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    lame_lambda = youngs_modulus * poisson_ratio / ((1.0 + poisson_ratio) * (1.0 - 2.0 * poisson_ratio))
    return mu, lame_lambda + mu

"""Closed-form eigen-decomposition of symmetric 3x3 matrices (float64), robust to repeated eigenvalues.

The eigenvalues first come from the trigonometric solution of the characteristic cubic (O. K. Smith,
"Eigenvalues of a symmetric 3x3 matrix", CACM 4(4), 1961). The eigenvector of the most isolated one is
the largest cross product of two rows of ``A - e I``; the other two come from a Jacobi rotation of A
restricted to the plane orthogonal to it, which is exact for any multiplicity. Eigenvalues are returned
as Rayleigh quotients of the final vectors. Several times cheaper than Warp's iterative ``eig3``.
"""

import warp as wp

from . import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)


@wp.func
def _row(A: wp.mat33d, i: int):
    return wp.vec3d(A[i, 0], A[i, 1], A[i, 2])


@wp.func
def symmetric_eigen3(A: wp.mat33d):
    """Eigenvectors (columns of Q, orthonormal) and eigenvalues d of the symmetric matrix A."""
    zero = wp.float64(0.0)
    q = (A[0, 0] + A[1, 1] + A[2, 2]) / wp.float64(3.0)
    off = A[0, 1] * A[0, 1] + A[0, 2] * A[0, 2] + A[1, 2] * A[1, 2]
    p2 = (A[0, 0] - q) * (A[0, 0] - q) + (A[1, 1] - q) * (A[1, 1] - q) + (A[2, 2] - q) * (A[2, 2] - q) + wp.float64(2.0) * off
    if p2 <= wp.float64(1e-30) * (q * q) or p2 == zero:
        return wp.identity(3, dtype=wp.float64), wp.vec3d(A[0, 0], A[1, 1], A[2, 2])
    p = wp.sqrt(p2 / wp.float64(6.0))
    B = (A - q * wp.identity(3, dtype=wp.float64)) / p
    r = wp.clamp(wp.determinant(B) * wp.float64(0.5), wp.float64(-1.0), wp.float64(1.0))
    phi = wp.acos(r) / wp.float64(3.0)
    e_hi = q + wp.float64(2.0) * p * wp.cos(phi)
    e_lo = q + wp.float64(2.0) * p * wp.cos(phi + wp.float64(2.0943951023931954923))
    e_mid = wp.float64(3.0) * q - e_hi - e_lo
    iso = e_lo
    if e_hi - e_mid >= e_mid - e_lo:
        iso = e_hi

    M = A - iso * wp.identity(3, dtype=wp.float64)
    r0 = _row(M, 0)
    r1 = _row(M, 1)
    r2 = _row(M, 2)
    v = wp.cross(r0, r1)
    c = wp.cross(r0, r2)
    if wp.dot(c, c) > wp.dot(v, v):
        v = c
    c = wp.cross(r1, r2)
    if wp.dot(c, c) > wp.dot(v, v):
        v = c
    v = wp.normalize(v)

    u = wp.vec3d(-v[2], zero, v[0])
    if wp.abs(v[0]) <= wp.abs(v[1]):
        u = wp.vec3d(zero, v[2], -v[1])
    u = wp.normalize(u)
    w = wp.cross(v, u)
    m00 = wp.dot(u, A * u)
    m01 = wp.dot(u, A * w)
    m11 = wp.dot(w, A * w)
    theta = wp.float64(0.5) * wp.atan2(wp.float64(2.0) * m01, m00 - m11)
    ct = wp.cos(theta)
    st = wp.sin(theta)
    v1 = ct * u + st * w
    v2 = ct * w - st * u
    Q = wp.matrix_from_cols(v, v1, v2)
    d = wp.vec3d(wp.dot(v, A * v), wp.dot(v1, A * v1), wp.dot(v2, A * v2))
    return Q, d

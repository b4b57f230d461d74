"""Smoothed Coulomb friction with persistent sliding anchors.

Each contact keeps an *anchor*: the point of the other surface it is stuck to. Its friction energy
within a frame is ``mu lam f0(|u|)`` with ``u`` the tangential offset of the contact from its anchor,
``lam`` the contact's normal force at the frame's start (lagged, as in IPC, Li et al. 2020) and ``f0``
IPC's C1 stand-in for ``|u|``: quadratic below ``eps`` (friction as a spring of stiffness
``2 mu lam / eps`` at rest) and exact above it, where the force is the full ``mu lam``.

Between frames (:func:`slide_anchor`) an anchor that the contact has pulled farther than ``eps`` is
dragged along behind it to ``eps`` away; one that stays within ``eps`` stays put. So a sticking contact
holds its place however long it sticks (no creep: the anchor does not move), and a sliding one feels
``mu lam``, as Coulomb's law says. This is the sliding-anchor friction of CLAP (Verschoor, Lobo and
Otaduy, IEEE VR 2018) with IPC's smoothing: ``eps`` can be a tenth of a millimetre, soft enough for
Newton to converge in a few iterations, because it is a length of elastic give rather than, as with
IPC's lagged friction alone, a slip speed times the time step (1 um at 1e-4 m/s and 90 Hz).
"""

import warp as wp

from . import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)


@wp.func
def f0(y: wp.float64, eps: wp.float64):
    if y < eps:
        return -y * y * y / (wp.float64(3.0) * eps * eps) + y * y / eps + eps / wp.float64(3.0)
    return y


@wp.func
def f1_over_y(y: wp.float64, eps: wp.float64):
    if y < eps:
        return -y / (eps * eps) + wp.float64(2.0) / eps
    return wp.float64(1.0) / y


@wp.func
def df1(y: wp.float64, eps: wp.float64):
    if y < eps:
        return -wp.float64(2.0) * y / (eps * eps) + wp.float64(2.0) / eps
    return wp.float64(0.0)


@wp.func
def slide_anchor(u: wp.vec3d, eps: wp.float64):
    """How far an anchor moves (m, along ``u``) when its contact sits at tangential offset ``u`` from
    it: none within ``eps``, else to ``eps`` behind the contact."""
    y = wp.length(u)
    if y <= eps:
        return wp.vec3d()
    return (wp.float64(1.0) - eps / y) * u


@wp.func
def slide_body_anchor(r: wp.vec3d, d: wp.vec3d, R: wp.mat33d, n: wp.vec3d, eps: wp.float64):
    """A contact's anchor ``r``, a material point of a rigid body (its centre-of-mass frame, rotation
    ``R``), after :func:`slide_anchor`: the contact is at ``d`` from the body's centre (world), the
    tangent plane is normal to ``n``."""
    u = (wp.identity(3, dtype=wp.float64) - wp.outer(n, n)) * (d - R * r)
    return r + wp.transpose(R) * slide_anchor(u, eps)


@wp.func
def friction_terms(u: wp.vec3d, tangent: wp.mat33d, weight: wp.float64, eps: wp.float64):
    """A contact's friction energy ``weight f0(|u|)`` (``weight`` = mu lam, N), its gradient with
    respect to ``u`` (the tangential offset from the anchor, in the plane ``tangent`` projects onto)
    and its Hessian, positive semi-definite: ``f1/y`` across the slip and ``f1'`` along it."""
    y = wp.length(u)
    g_over_y = weight * f1_over_y(y, eps)
    K = g_over_y * tangent
    if y > wp.float64(0.0):
        K = K + (weight * df1(y, eps) - g_over_y) * wp.outer(u, u) / (y * y)
    return weight * f0(y, eps), g_over_y * u, K

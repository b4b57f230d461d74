"""Smoothed Coulomb friction (IPC, Li et al., "Incremental Potential Contact", 2020): ``f0`` is a C1 stand-in for ``|u|`` that is
quadratic below ``eps`` (static friction as a stiff spring) and exact above it; ``f1 = f0'``.
Friction energy of a contact: ``mu lam f0(|u|)`` with ``u`` the tangential slip over the frame.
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

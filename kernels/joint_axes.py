"""Joint-axis constraints and joint limits as energies of one dot product between two bodies' axes.

Every rotational joint condition of the hand is ``c = u . w`` with ``u = R_A a`` an axis of the parent
body A and ``w = R_B b`` an axis of the child body B (body-frame unit vectors ``a``, ``b``):

- a hinge keeps the child's two axes perpendicular to the hinge axis at zero: ``c = 0`` twice;
- a two-DOF joint ``R(a1, q1) R(a2, q2)`` keeps the child's ``a2`` perpendicular to the parent's ``a1``;
- a limit ``q >= lo`` of a rotation about axis ``n`` is ``sin(q - lo) >= 0``, which is the dot product
  of a child axis and a parent axis turned by ``lo`` about ``n`` (see softhand's joint setup).

Equalities cost ``k/2 (c - c0)^2``; limits (``one_sided``) cost ``k/2 min(c - c0, 0)^2``. With rotation
increments ``R <- exp(d) R`` (kernels/springs.py's unknown layout: body b's rotation is block
``n_nodes + 2b + 1``), ``dc = d_A . (u x w) + d_B . (w x u)``; the exact Hessian adds ``phi'(c)`` times
c's second derivative, and ``project_spd`` keeps only the Gauss–Newton part ``phi'' n n^T`` (PSD).
"""

import warp as wp

from . import MODULE_OPTIONS
from .worlds import body_world

wp.set_module_options(MODULE_OPTIONS)

AXIS_HESSIAN_BLOCKS = 4
"""3x3 blocks per term: (A, A), (A, B), (B, A), (B, B) on the two rotation unknowns."""


@wp.func
def _excess(c: wp.float64, c0: wp.float64, one_sided: int):
    """How far c is from its target: all of it for an equality, only below c0 for a limit."""
    e = c - c0
    if one_sided != 0 and e > wp.float64(0.0):
        return wp.float64(0.0)
    return e


@wp.func
def _penalty_slope(c: wp.float64, c0: wp.float64, k: wp.float64, one_sided: int):
    return k * _excess(c, c0, one_sided)


@wp.func
def _penalty_curvature(c: wp.float64, c0: wp.float64, k: wp.float64, one_sided: int):
    if one_sided != 0 and c - c0 > wp.float64(0.0):
        return wp.float64(0.0)
    return k


@wp.func
def axis_energy_at(
    t: int,
    body_a: wp.array(dtype=int),
    axis_a: wp.array(dtype=wp.vec3d),
    body_b: wp.array(dtype=int),
    axis_b: wp.array(dtype=wp.vec3d),
    target: wp.array(dtype=wp.float64),
    stiffness: wp.array(dtype=wp.float64),
    one_sided: wp.array(dtype=int),
    body_rot_in: wp.array(dtype=wp.mat33d),
) -> wp.float64:
    """Term ``t``'s energy (J)."""
    c = wp.dot(body_rot_in[body_a[t]] * axis_a[t], body_rot_in[body_b[t]] * axis_b[t])
    e = _excess(c, target[t], one_sided[t])
    return wp.float64(0.5) * stiffness[t] * e * e


@wp.kernel
def axis_energy(
    # Model:
    body_a: wp.array(dtype=int),
    axis_a: wp.array(dtype=wp.vec3d),
    body_b: wp.array(dtype=int),
    axis_b: wp.array(dtype=wp.vec3d),
    target: wp.array(dtype=wp.float64),
    stiffness: wp.array(dtype=wp.float64),
    one_sided: wp.array(dtype=int),
    world_bodies: int,
    # Data in:
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    active_in: wp.array(dtype=int),
    # Data out:
    energy_out: wp.array(dtype=wp.float64),
):
    """Add every term's energy (J) to its world's ``energy_out[world]``, in the worlds ``active_in``."""
    t = wp.tid()
    w = body_world(body_a[t], world_bodies)
    if active_in[w] != 0:
        wp.atomic_add(energy_out, w, axis_energy_at(t, body_a, axis_a, body_b, axis_b, target, stiffness, one_sided, body_rot_in))


@wp.kernel
def axis_gradient_hessian(
    # Model:
    body_a: wp.array(dtype=int),
    axis_a: wp.array(dtype=wp.vec3d),
    body_b: wp.array(dtype=int),
    axis_b: wp.array(dtype=wp.vec3d),
    target: wp.array(dtype=wp.float64),
    stiffness: wp.array(dtype=wp.float64),
    one_sided: wp.array(dtype=int),
    n_nodes: int,
    world_bodies: int,
    # Data in:
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    project_spd: int,
    active_in: wp.array(dtype=int),
    # Data out:
    grad_out: wp.array(dtype=wp.vec3d),
    hess_out: wp.array(dtype=wp.mat33d),
):
    """Add each term's gradient to the two rotation blocks of ``grad_out``; write its 4 Hessian
    blocks; in the worlds ``active_in``."""
    t = wp.tid()
    if active_in[body_world(body_a[t], world_bodies)] == 0:
        return
    u = body_rot_in[body_a[t]] * axis_a[t]
    w = body_rot_in[body_b[t]] * axis_b[t]
    c = wp.dot(u, w)
    slope = _penalty_slope(c, target[t], stiffness[t], one_sided[t])
    curvature = _penalty_curvature(c, target[t], stiffness[t], one_sided[t])
    n = wp.cross(u, w)
    wp.atomic_add(grad_out, n_nodes + 2 * body_a[t] + 1, slope * n)
    wp.atomic_add(grad_out, n_nodes + 2 * body_b[t] + 1, -slope * n)
    gn = curvature * wp.outer(n, n)
    haa = gn
    hab = -gn
    hbb = gn
    if project_spd == 0:
        eye = wp.identity(3, dtype=wp.float64)
        sym = wp.float64(0.5) * (wp.outer(w, u) + wp.outer(u, w)) - c * eye
        haa = haa + slope * sym
        hbb = hbb + slope * sym
        hab = hab + slope * (c * eye - wp.outer(w, u))
    hess_out[4 * t + 0] = haa
    hess_out[4 * t + 1] = hab
    hess_out[4 * t + 2] = wp.transpose(hab)
    hess_out[4 * t + 3] = hbb

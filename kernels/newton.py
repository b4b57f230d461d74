"""Newton-loop control on the device: backtracking line search on the energy and convergence tests.

Scalars (``ls`` array, float64): ``E0`` energy of the current state, ``E_TRIAL`` energy of the trial
state, ``SLOPE`` = grad . step, ``ALPHA`` step length, ``RESIDUAL`` the accepted step's infinity norm
(m; rotation blocks count ``ROTATION_SCALE`` metres per radian), ``TOL`` its convergence threshold.
Counters (``nt`` array): ``N_ITER``, ``N_CONTINUE``, ``N_MAX``, ``LS_TRIES``, ``LS_CONTINUE``,
``LS_MAX``, ``ACCEPTED``, ``CONVERGED``, ``HESSIAN_DUE`` (1 when this iteration rebuilds the matrix),
``MATRIX_BUILDS`` (in this frame).
"""

import warp as wp

from . import MODULE_OPTIONS
from .integrator import step_state
from .object_contact import HAND_CONTACTS

wp.set_module_options(MODULE_OPTIONS)

E0, E_TRIAL, SLOPE, ALPHA, RESIDUAL, TOL = 0, 1, 2, 3, 4, 5
N_ITER, N_CONTINUE, N_MAX, LS_TRIES, LS_CONTINUE, LS_MAX, ACCEPTED, CONVERGED = 0, 1, 2, 3, 4, 5, 6, 7
HESSIAN_DUE, MATRIX_BUILDS = 8, 9
N_LS_SCALARS, N_NEWTON_INTS = 8, 10

ARMIJO = 1e-4
ROTATION_SCALE = 0.01
"""Metres per radian when a rotation increment is measured against the residual tolerance."""
N_BONES = 16
OBJECT_SCALE = 10.0
"""Rigid objects' steps count ten times: their stiff contacts need them converged to a tenth of the
tolerance (measured: at 0.1 mm a resting 5 g box kept 28 um of penetration error, enough to make the
next frame's lagged friction force 30x its weight)."""


@wp.func
def reset_line_search(ls: wp.array(dtype=wp.float64), nt: wp.array(dtype=int)):
    ls[ALPHA] = wp.float64(1.0)
    ls[E_TRIAL] = wp.float64(0.0)
    ls[SLOPE] = wp.float64(0.0)
    ls[RESIDUAL] = wp.float64(0.0)
    nt[LS_TRIES] = 0
    nt[LS_CONTINUE] = 1
    nt[ACCEPTED] = 0


@wp.kernel
def line_search_begin(ls: wp.array(dtype=wp.float64), nt: wp.array(dtype=int)):
    reset_line_search(ls, nt)


@wp.kernel
def newton_begin(ls: wp.array(dtype=wp.float64), nt: wp.array(dtype=int), history: wp.array(dtype=wp.float64)):
    """Start a frame's Newton loop from the lower of the two start energies in E0 and E_TRIAL (see
    :func:`keep_better_start`); ``history[k]`` will hold the energy after k iterations. The first
    iteration builds the matrix."""
    ls[E0] = wp.min(ls[E0], ls[E_TRIAL])
    history[0] = ls[E0]
    nt[N_ITER] = 0
    go = nt[N_MAX] > 0
    nt[N_CONTINUE] = wp.where(go, 1, 0)
    nt[HESSIAN_DUE] = 1
    nt[MATRIX_BUILDS] = wp.where(go, 1, 0)
    nt[CONVERGED] = 0
    reset_line_search(ls, nt)


LAGGED_HESSIAN_RESIDUAL = 10.0
"""A Newton iteration reuses the last matrix only after a full step (no backtracking) whose residual
was within this many tolerances: near convergence, where a lagged Hessian costs no iterations."""


@wp.func
def hessian_due(ls: wp.array(dtype=wp.float64), contact_stats: wp.array(dtype=wp.float64), period: int, it: int) -> int:
    """1 if iteration ``it`` rebuilds the matrix: every ``period``-th iteration, after an iteration far
    from convergence (``ls`` still holds its step length and residual) and whenever the last frame had
    contacts of the skin (``contact_stats[HAND_CONTACTS]``): contacts switching on and off change the
    Hessian too much to reuse it (measured: more frames at the iteration budget in the pinch and grasp).
    Objects resting on the floor or on each other do not count."""
    near = ls[ALPHA] == wp.float64(1.0) and ls[RESIDUAL] < wp.float64(LAGGED_HESSIAN_RESIDUAL) * ls[TOL]
    near = near and contact_stats[HAND_CONTACTS] == wp.float64(0.0)
    return wp.where(it % period == 0 or not near, 1, 0)


@wp.kernel
def line_search_decide(ls: wp.array(dtype=wp.float64), nt: wp.array(dtype=int)):
    """Accept the trial on sufficient decrease (Armijo), or when it matches E0 to round-off; else halve."""
    e0 = ls[E0]
    et = ls[E_TRIAL]
    alpha = ls[ALPHA]
    slope = wp.min(ls[SLOPE], wp.float64(0.0))
    ok = et <= e0 + wp.float64(ARMIJO) * alpha * slope or et - e0 <= wp.float64(1e-13) * wp.abs(e0)
    if ok:
        nt[ACCEPTED] = 1
        nt[LS_CONTINUE] = 0
    else:
        tries = nt[LS_TRIES] + 1
        nt[LS_TRIES] = tries
        ls[ALPHA] = wp.float64(0.5) * alpha
        ls[E_TRIAL] = wp.float64(0.0)
        nt[LS_CONTINUE] = wp.where(tries < nt[LS_MAX], 1, 0)


@wp.kernel
def trial_state(
    ls: wp.array(dtype=wp.float64),
    nt: wp.array(dtype=int),
    grad: wp.array(dtype=wp.vec3d),
    x: wp.array(dtype=wp.vec3d),
    com: wp.array(dtype=wp.vec3d),
    rot: wp.array(dtype=wp.mat33d),
    step: wp.array(dtype=wp.vec3d),
    n_nodes: int,
    x_out: wp.array(dtype=wp.vec3d),
    com_out: wp.array(dtype=wp.vec3d),
    rot_out: wp.array(dtype=wp.mat33d),
):
    """The line search's trial state at ``ls[ALPHA]`` (``integrator.step_state``), a thread per node and
    per body; on its first trial also the slope grad . step into ``ls[SLOPE]``."""
    i = wp.tid()
    step_state(i, x, com, rot, step, ls[ALPHA], n_nodes, x_out, com_out, rot_out)
    if nt[LS_TRIES] == 0:
        if i < n_nodes:
            wp.atomic_add(ls, SLOPE, wp.dot(grad[i], step[i]))
        else:
            k = n_nodes + 2 * (i - n_nodes)
            wp.atomic_add(ls, SLOPE, wp.dot(grad[k], step[k]))
            wp.atomic_add(ls, SLOPE, wp.dot(grad[k + 1], step[k + 1]))


@wp.func
def scaled_length(step: wp.array(dtype=wp.vec3d), k: int, n_nodes: int) -> wp.float64:
    """|step[k]| in residual units (m): rotation blocks count ROTATION_SCALE m/rad, objects' OBJECT_SCALE times."""
    scale = wp.float64(1.0)
    if k >= n_nodes and (k - n_nodes) % 2 == 1:
        scale = wp.float64(ROTATION_SCALE)
    if k >= n_nodes + 2 * N_BONES:
        scale = scale * wp.float64(OBJECT_SCALE)
    return scale * wp.length(step[k])


@wp.kernel
def accept_trial(
    ls: wp.array(dtype=wp.float64),
    nt: wp.array(dtype=int),
    step: wp.array(dtype=wp.vec3d),
    n_nodes: int,
    x_trial: wp.array(dtype=wp.vec3d),
    com_trial: wp.array(dtype=wp.vec3d),
    rot_trial: wp.array(dtype=wp.mat33d),
    x: wp.array(dtype=wp.vec3d),
    com: wp.array(dtype=wp.vec3d),
    rot: wp.array(dtype=wp.mat33d),
):
    """After a line search, a thread per node and per body: the residual, the largest |alpha step| of
    a block, into ``ls[RESIDUAL]``; the trial state becomes the current one if it was accepted."""
    i = wp.tid()
    alpha = ls[ALPHA]
    if i < n_nodes:
        wp.atomic_max(ls, RESIDUAL, alpha * scaled_length(step, i, n_nodes))
    else:
        k = n_nodes + 2 * (i - n_nodes)
        wp.atomic_max(ls, RESIDUAL, alpha * wp.max(scaled_length(step, k, n_nodes), scaled_length(step, k + 1, n_nodes)))
    if nt[ACCEPTED] == 0:
        return
    if i < n_nodes:
        x[i] = x_trial[i]
    else:
        b = i - n_nodes
        com[b] = com_trial[b]
        rot[b] = rot_trial[b]


@wp.kernel
def newton_decide(
    ls: wp.array(dtype=wp.float64),
    nt: wp.array(dtype=int),
    history: wp.array(dtype=wp.float64),
    contact_stats: wp.array(dtype=wp.float64),
    hessian_period: int,
):
    """After a line search: commit its energy; stop when converged (the whole step below the
    tolerance), stuck or out of iterations; else
    decide whether the next iteration rebuilds the matrix (:func:`hessian_due`) and reset the line search."""
    it = nt[N_ITER] + 1
    nt[N_ITER] = it
    accepted = nt[ACCEPTED] != 0
    if accepted:
        ls[E0] = ls[E_TRIAL]
    history[it] = ls[E0]
    # Converged when the whole Newton step is below the tolerance (RESIDUAL is alpha x its length):
    # a step the line search cut short can be tiny while the state is millimetres off. A whole step
    # that small converges the frame even where no trial lowered the energy: near the minimum the
    # energy's round-off (float32 mesh distances) can exceed its decrease.
    converged = ls[RESIDUAL] < ls[TOL] * ls[ALPHA]
    nt[CONVERGED] = wp.where(converged, 1, 0)
    go = accepted and not converged and it < nt[N_MAX]
    nt[N_CONTINUE] = wp.where(go, 1, 0)
    if go:
        due = hessian_due(ls, contact_stats, hessian_period, it)
        nt[HESSIAN_DUE] = due
        nt[MATRIX_BUILDS] = nt[MATRIX_BUILDS] + due
        reset_line_search(ls, nt)


@wp.kernel
def keep_better_start(
    ls: wp.array(dtype=wp.float64),
    n_nodes: int,
    x_prev: wp.array(dtype=wp.vec3d),
    com_prev: wp.array(dtype=wp.vec3d),
    rot_prev: wp.array(dtype=wp.mat33d),
    x: wp.array(dtype=wp.vec3d),
    com: wp.array(dtype=wp.vec3d),
    rot: wp.array(dtype=wp.mat33d),
):
    """Start Newton at the last frame's state instead of the velocity-carried one when its energy
    (in E_TRIAL) is lower than the carried one's (in E0): after a violent frame the carried state can
    overshoot far."""
    i = wp.tid()
    if ls[E_TRIAL] >= ls[E0]:
        return
    if i < n_nodes:
        x[i] = x_prev[i]
    else:
        b = i - n_nodes
        com[b] = com_prev[b]
        rot[b] = rot_prev[b]

"""Newton-loop control on the device: backtracking line search on the energy and convergence tests,
per world of a batch (kernels/worlds.py).

Scalars (``ls``, float64, a row per scalar and a column per world): ``E0`` energy of the current
state, ``E_TRIAL`` energy of the trial state, ``SLOPE`` = grad . step, ``ALPHA`` step length,
``RESIDUAL`` the accepted step's infinity norm (m; rotation blocks count ``ROTATION_SCALE`` metres per
radian), ``TOL`` its convergence threshold. Counters (``nt``, int, rows likewise): ``N_ITER``,
``N_CONTINUE``, ``N_MAX``, ``LS_TRIES``, ``LS_CONTINUE``, ``LS_MAX``, ``ACCEPTED``, ``CONVERGED``,
``HESSIAN_DUE`` (1 when this iteration rebuilds the world's matrix blocks), ``MATRIX_BUILDS`` (in this
frame), ``ALWAYS`` (1: every world, the mask of the frame's start), ``ELASTIC_DUE`` (1 when the
rebuild also recomputes the skin's elastic blocks, see :func:`elastic_due`), ``ELASTIC_AGE`` (Newton
iterations since they were computed, carried from frame to frame in the state's ``elastic_age``). ``loop`` counts the worlds still
in the Newton loop (``LOOP_NEWTON``), still line-searching (``LOOP_LINE_SEARCH``) and rebuilding their
matrix this iteration (``LOOP_MATRIX``): the device-side loops go on while a count is not zero, and a
world that is done takes no more work.
"""

import warp as wp

from . import MODULE_OPTIONS
from .integrator import step_state
from .linalg import CG_MAX, CG_TOTAL
from .object_contact import N_CONTACT_STATS, skin_touched
from .worlds import N_BONES, WorldLayout, thread_world

wp.set_module_options(MODULE_OPTIONS)

E0, E_TRIAL, SLOPE, ALPHA, RESIDUAL, TOL = 0, 1, 2, 3, 4, 5
N_ITER, N_CONTINUE, N_MAX, LS_TRIES, LS_CONTINUE, LS_MAX, ACCEPTED, CONVERGED = 0, 1, 2, 3, 4, 5, 6, 7
HESSIAN_DUE, MATRIX_BUILDS, ALWAYS, ELASTIC_DUE, ELASTIC_AGE = 8, 9, 10, 11, 12
N_LS_SCALARS, N_NEWTON_INTS = 8, 13
LOOP_NEWTON, LOOP_LINE_SEARCH, LOOP_MATRIX = 0, 1, 2
N_LOOP_COUNTS = 3
STAT_ITERATIONS, STAT_BUILDS, STAT_CONVERGED, STAT_RESIDUAL, STAT_ENERGY, STAT_CG, STAT_INVERTED, STAT_CONTACTS = 0, 1, 2, 3, 4, 5, 6, 7
"""Rows of :func:`frame_stats`' table; the contact figures start at ``STAT_CONTACTS``, the energy
history after them (``STAT_CONTACTS + N_CONTACT_STATS``)."""

ARMIJO = 1e-4
ROTATION_SCALE = 0.01
"""Metres per radian when a rotation increment is measured against the residual tolerance."""
ELASTIC_STALE = 1 << 30
"""An ``ELASTIC_AGE`` that makes the next rebuild recompute the elastic blocks (a state whose skin was
placed, or that no solver has stepped yet)."""
OBJECT_SCALE = 10.0
"""Rigid objects' steps count ten times: their stiff contacts need them converged to a tenth of the
tolerance (measured: at 0.1 mm a resting 5 g box kept 28 um of penetration error, enough to make the
next frame's lagged friction force 30x its weight)."""


@wp.func
def reset_line_search(ls: wp.array2d(dtype=wp.float64), nt: wp.array2d(dtype=int), w: int):
    ls[ALPHA, w] = wp.float64(1.0)
    ls[E_TRIAL, w] = wp.float64(0.0)
    ls[SLOPE, w] = wp.float64(0.0)
    ls[RESIDUAL, w] = wp.float64(0.0)
    nt[LS_TRIES, w] = 0
    nt[LS_CONTINUE, w] = 1
    nt[ACCEPTED, w] = 0


@wp.kernel
def line_search_begin(ls: wp.array2d(dtype=wp.float64), nt: wp.array2d(dtype=int)):
    """A thread per world: step length 1 and the other line-search scalars reset."""
    reset_line_search(ls, nt, wp.tid())


@wp.kernel
def newton_begin(
    ls: wp.array2d(dtype=wp.float64),
    nt: wp.array2d(dtype=int),
    history: wp.array2d(dtype=wp.float64),
    contact_stats: wp.array2d(dtype=wp.float64),
    elastic_age_in: wp.array(dtype=int),
    period: int,
    max_cg: int,
    max_cg_contact: int,
    cg_counters: wp.array2d(dtype=int),
    loop: wp.array(dtype=int),
):
    """A thread per world: start a frame's Newton loop from the lower of the two start energies in E0
    and E_TRIAL (see :func:`keep_better_start`); ``history[k, world]`` will hold the energy after k
    iterations. The first iteration builds the matrix, and the elastic blocks too unless the state's
    are young enough (:func:`elastic_due`, from the last frame's ``contact_stats`` and
    ``elastic_age_in``). Each CG solve of the frame gets ``max_cg`` iterations, ``max_cg_contact``
    where the skin touched an object in the last frame (``cg_counters[CG_MAX]``). ``loop`` (zeroed by
    :func:`keep_better_start`) counts the worlds that start."""
    w = wp.tid()
    cg_counters[CG_MAX, w] = wp.where(skin_touched(contact_stats, w), max_cg_contact, max_cg)
    ls[E0, w] = wp.min(ls[E0, w], ls[E_TRIAL, w])
    history[0, w] = ls[E0, w]
    nt[N_ITER, w] = 0
    go = wp.where(nt[N_MAX, w] > 0, 1, 0)
    nt[N_CONTINUE, w] = go
    nt[HESSIAN_DUE, w] = go
    nt[ELASTIC_AGE, w] = elastic_age_in[w]
    set_elastic_due(nt, go * elastic_due(contact_stats, period, FREE_ELASTIC_AGE, nt[ELASTIC_AGE, w], w), w)
    nt[MATRIX_BUILDS, w] = go
    nt[CONVERGED, w] = 0
    reset_line_search(ls, nt, w)
    nt[LS_CONTINUE, w] = go
    if go != 0:
        wp.atomic_add(loop, LOOP_NEWTON, 1)
        wp.atomic_add(loop, LOOP_LINE_SEARCH, 1)
        wp.atomic_add(loop, LOOP_MATRIX, 1)


@wp.kernel
def record_elastic_point(nt: wp.array2d(dtype=int), layout: WorldLayout, x: wp.array(dtype=wp.vec3d), x_elastic_out: wp.array(dtype=wp.vec3d)):
    """A thread per skin node: in the worlds whose elastic blocks this iteration recomputes
    (``ELASTIC_DUE``), the nodes where it does so, into the state's ``x_elastic``."""
    i = wp.tid()
    if nt[ELASTIC_DUE, thread_world(layout, i)] != 0:
        x_elastic_out[i] = x[i]


LAGGED_HESSIAN_RESIDUAL = 10.0
"""A Newton iteration reuses the last matrix only after a full step (no backtracking) whose residual
was within this many tolerances: near convergence, where a lagged Hessian costs no iterations."""


@wp.func
def hessian_due(ls: wp.array2d(dtype=wp.float64), contact_stats: wp.array2d(dtype=wp.float64), period: int, it: int, w: int) -> int:
    """1 if iteration ``it`` rebuilds world ``w``'s matrix: every ``period``-th iteration, after an
    iteration far from convergence (``ls`` still holds its step length and residual) and whenever the
    last frame had contacts of the skin (``contact_stats[w, HAND_CONTACTS]``): contacts switching on and
    off change the Hessian too much to reuse it (measured: more frames at the iteration budget in the
    pinch and grasp). Objects resting on the floor or on each other do not count."""
    near = ls[ALPHA, w] == wp.float64(1.0) and ls[RESIDUAL, w] < wp.float64(LAGGED_HESSIAN_RESIDUAL) * ls[TOL, w]
    near = near and not skin_touched(contact_stats, w)
    return wp.where(it % period == 0 or not near, 1, 0)


FREE_ELASTIC_AGE = 2
"""Newton iterations after which a frame's first iteration recomputes the skin's elastic blocks where
the skin touches nothing (:func:`elastic_due`): after a frame of one iteration, a smooth one, it keeps
them. Measured on the default hand's fist cycle (CPU, docs/performance.md): the same 1.6 Newton
iterations per frame as recomputing them at every rebuild, mean 9.4-10.1 -> 8.9-9.8 ms. The rebuilds
later in a free frame, which come of steps far from converged, recompute them: kept there too (while
under 2 iterations old), a hand starting half a fist cycle from its target took 16 Newton iterations
instead of 3, and 1,024 fist worlds on an H100 ran 15,500 hand-frames/s instead of 18,700."""


@wp.func
def elastic_due(contact_stats: wp.array2d(dtype=wp.float64), period: int, free_age: int, age: int, w: int) -> int:
    """1 if a rebuild of world ``w``'s matrix also recomputes the skin's elastic blocks, which were
    computed ``age`` Newton iterations ago (counted across frames): once they are ``free_age``
    iterations old, or ``period`` where the last frame had skin contacts (every iteration rebuilds
    there, :func:`hessian_due`). The skin's elastic Hessian changes little from one iteration, or one
    smooth frame, to the next, the contacts' much; it is the costliest part of a rebuild (CPU: 5.7 ms
    for the default hand's 3621 tets, against 0.15 ms for their gradient)."""
    return wp.where(age >= wp.where(skin_touched(contact_stats, w), period, free_age), 1, 0)


@wp.func
def set_elastic_due(nt: wp.array2d(dtype=int), due: int, w: int):
    """Whether world ``w``'s next iteration recomputes the elastic blocks; if so their age restarts."""
    nt[ELASTIC_DUE, w] = due
    if due != 0:
        nt[ELASTIC_AGE, w] = 0


@wp.kernel
def line_search_decide(ls: wp.array2d(dtype=wp.float64), nt: wp.array2d(dtype=int), loop: wp.array(dtype=int)):
    """A thread per world still line-searching: accept the trial on sufficient decrease (Armijo), or
    when it matches E0 to round-off; else halve. A world that stops leaves ``loop[LOOP_LINE_SEARCH]``."""
    w = wp.tid()
    if nt[LS_CONTINUE, w] == 0:
        return
    e0 = ls[E0, w]
    et = ls[E_TRIAL, w]
    alpha = ls[ALPHA, w]
    slope = wp.min(ls[SLOPE, w], wp.float64(0.0))
    ok = et <= e0 + wp.float64(ARMIJO) * alpha * slope or et - e0 <= wp.float64(1e-13) * wp.abs(e0)
    go = 0
    if ok:
        nt[ACCEPTED, w] = 1
    else:
        tries = nt[LS_TRIES, w] + 1
        nt[LS_TRIES, w] = tries
        ls[ALPHA, w] = wp.float64(0.5) * alpha
        ls[E_TRIAL, w] = wp.float64(0.0)
        go = wp.where(tries < nt[LS_MAX, w], 1, 0)
    nt[LS_CONTINUE, w] = go
    if go == 0:
        wp.atomic_sub(loop, LOOP_LINE_SEARCH, 1)


@wp.kernel
def trial_state(
    ls: wp.array2d(dtype=wp.float64),
    nt: wp.array2d(dtype=int),
    grad: wp.array(dtype=wp.vec3d),
    x: wp.array(dtype=wp.vec3d),
    com: wp.array(dtype=wp.vec3d),
    rot: wp.array(dtype=wp.mat33d),
    step: wp.array(dtype=wp.vec3d),
    layout: WorldLayout,
    x_out: wp.array(dtype=wp.vec3d),
    com_out: wp.array(dtype=wp.vec3d),
    rot_out: wp.array(dtype=wp.mat33d),
):
    """The line search's trial state at the world's ``ls[ALPHA]`` (``integrator.step_state``), a thread
    per node and per body of the worlds still line-searching; on a world's first trial also the slope
    grad . step into its ``ls[SLOPE]``."""
    i = wp.tid()
    n_nodes = layout.n_nodes
    w = thread_world(layout, i)
    if nt[LS_CONTINUE, w] == 0:
        return
    step_state(i, x, com, rot, step, ls[ALPHA, w], n_nodes, x_out, com_out, rot_out)
    if nt[LS_TRIES, w] == 0:
        if i < n_nodes:
            wp.atomic_add(ls, SLOPE, w, wp.dot(grad[i], step[i]))
        else:
            k = n_nodes + 2 * (i - n_nodes)
            wp.atomic_add(ls, SLOPE, w, wp.dot(grad[k], step[k]))
            wp.atomic_add(ls, SLOPE, w, wp.dot(grad[k + 1], step[k + 1]))


@wp.func
def scaled_length(step: wp.array(dtype=wp.vec3d), k: int, layout: WorldLayout) -> wp.float64:
    """|step[k]| in residual units (m): rotation blocks count ROTATION_SCALE m/rad, objects' OBJECT_SCALE times."""
    scale = wp.float64(1.0)
    b = k - layout.n_nodes
    if b >= 0:
        if b % 2 == 1:
            scale = wp.float64(ROTATION_SCALE)
        if (b // 2) % layout.world_bodies >= N_BONES:
            scale = scale * wp.float64(OBJECT_SCALE)
    return scale * wp.length(step[k])


@wp.kernel
def accept_trial(
    ls: wp.array2d(dtype=wp.float64),
    nt: wp.array2d(dtype=int),
    step: wp.array(dtype=wp.vec3d),
    layout: WorldLayout,
    x_trial: wp.array(dtype=wp.vec3d),
    com_trial: wp.array(dtype=wp.vec3d),
    rot_trial: wp.array(dtype=wp.mat33d),
    x: wp.array(dtype=wp.vec3d),
    com: wp.array(dtype=wp.vec3d),
    rot: wp.array(dtype=wp.mat33d),
    loop: wp.array(dtype=int),
):
    """After a line search, a thread per node and per body of the worlds in the Newton loop: the
    residual, the largest |alpha step| of a block, into the world's ``ls[RESIDUAL]``; the trial state
    becomes the current one if it was accepted. Thread 0 zeroes ``loop[LOOP_MATRIX]`` for
    :func:`newton_decide`."""
    i = wp.tid()
    n_nodes = layout.n_nodes
    if i == 0:
        loop[LOOP_MATRIX] = 0
    w = thread_world(layout, i)
    if nt[N_CONTINUE, w] == 0:
        return
    alpha = ls[ALPHA, w]
    if i < n_nodes:
        wp.atomic_max(ls, RESIDUAL, w, alpha * scaled_length(step, i, layout))
    else:
        k = n_nodes + 2 * (i - n_nodes)
        wp.atomic_max(ls, RESIDUAL, w, alpha * wp.max(scaled_length(step, k, layout), scaled_length(step, k + 1, layout)))
    if nt[ACCEPTED, w] == 0:
        return
    if i < n_nodes:
        x[i] = x_trial[i]
    else:
        b = i - n_nodes
        com[b] = com_trial[b]
        rot[b] = rot_trial[b]


@wp.kernel
def newton_decide(
    ls: wp.array2d(dtype=wp.float64),
    nt: wp.array2d(dtype=int),
    history: wp.array2d(dtype=wp.float64),
    contact_stats: wp.array2d(dtype=wp.float64),
    hessian_period: int,
    max_cg: int,
    cg_counters: wp.array2d(dtype=int),
    loop: wp.array(dtype=int),
):
    """A thread per world in the Newton loop, after its line search: commit its energy; stop when
    converged (the whole step below the tolerance), stuck or out of iterations (and leave
    ``loop[LOOP_NEWTON]``); else decide whether the next iteration rebuilds the matrix
    (:func:`hessian_due`, counted in ``loop[LOOP_MATRIX]``) and reset the line search. A line search
    that failed on a step of a smaller CG budget than ``max_cg`` (``cg_counters[CG_MAX]``, see
    :func:`newton_begin`) is not stuck: the iteration is taken again from the same state with
    ``max_cg`` CG iterations, for the rest of the frame."""
    w = wp.tid()
    if nt[N_CONTINUE, w] == 0:
        return
    it = nt[N_ITER, w] + 1
    nt[N_ITER, w] = it
    nt[ELASTIC_AGE, w] = nt[ELASTIC_AGE, w] + 1
    accepted = nt[ACCEPTED, w] != 0
    retry = not accepted and cg_counters[CG_MAX, w] < max_cg
    if retry:
        cg_counters[CG_MAX, w] = max_cg
    if accepted:
        ls[E0, w] = ls[E_TRIAL, w]
    history[it, w] = ls[E0, w]
    # Converged when the whole Newton step is below the tolerance (RESIDUAL is alpha x its length):
    # a step the line search cut short can be tiny while the state is millimetres off. A whole step
    # that small converges the frame even where no trial lowered the energy: near the minimum the
    # energy's round-off (float32 mesh distances) can exceed its decrease.
    converged = ls[RESIDUAL, w] < ls[TOL, w] * ls[ALPHA, w]
    nt[CONVERGED, w] = wp.where(converged, 1, 0)
    go = (accepted or retry) and not converged and it < nt[N_MAX, w]
    nt[N_CONTINUE, w] = wp.where(go, 1, 0)
    if go:
        due = hessian_due(ls, contact_stats, hessian_period, it, w)
        nt[HESSIAN_DUE, w] = due
        set_elastic_due(nt, due * elastic_due(contact_stats, hessian_period, 0, nt[ELASTIC_AGE, w], w), w)
        nt[MATRIX_BUILDS, w] = nt[MATRIX_BUILDS, w] + due
        reset_line_search(ls, nt, w)
        wp.atomic_add(loop, LOOP_LINE_SEARCH, 1)
        if due != 0:
            wp.atomic_add(loop, LOOP_MATRIX, 1)
    else:
        nt[HESSIAN_DUE, w] = 0
        nt[ELASTIC_DUE, w] = 0
        wp.atomic_sub(loop, LOOP_NEWTON, 1)


@wp.kernel
def keep_better_start(
    ls: wp.array2d(dtype=wp.float64),
    layout: WorldLayout,
    x_prev: wp.array(dtype=wp.vec3d),
    com_prev: wp.array(dtype=wp.vec3d),
    rot_prev: wp.array(dtype=wp.mat33d),
    x: wp.array(dtype=wp.vec3d),
    com: wp.array(dtype=wp.vec3d),
    rot: wp.array(dtype=wp.mat33d),
    loop: wp.array(dtype=int),
):
    """Start Newton at the last frame's state instead of the velocity-carried one in each world where
    its energy (in E_TRIAL) is lower than the carried one's (in E0): after a violent frame the carried
    state can overshoot far. Thread 0 zeroes the ``loop`` counts for :func:`newton_begin`."""
    i = wp.tid()
    n_nodes = layout.n_nodes
    if i == 0:
        for k in range(N_LOOP_COUNTS):
            loop[k] = 0
    w = thread_world(layout, i)
    if ls[E_TRIAL, w] >= ls[E0, w]:
        return
    if i < n_nodes:
        x[i] = x_prev[i]
    else:
        b = i - n_nodes
        com[b] = com_prev[b]
        rot[b] = rot_prev[b]


@wp.kernel
def frame_stats(
    nt: wp.array2d(dtype=int),
    ls: wp.array2d(dtype=wp.float64),
    cg_counters: wp.array2d(dtype=int),
    inverted: wp.array(dtype=int),
    contact_stats: wp.array2d(dtype=wp.float64),
    history: wp.array2d(dtype=wp.float64),
    stats_out: wp.array2d(dtype=wp.float64),
    elastic_age_out: wp.array(dtype=int),
):
    """A thread per world at the frame's end: the frame's figures into one table (rows ``STAT_*``, a
    column per world), so that the host reads them with one copy instead of one per array; and the
    elastic blocks' age into the state stepped to (``elastic_age_out``)."""
    w = wp.tid()
    elastic_age_out[w] = nt[ELASTIC_AGE, w]
    stats_out[STAT_ITERATIONS, w] = wp.float64(nt[N_ITER, w])
    stats_out[STAT_BUILDS, w] = wp.float64(nt[MATRIX_BUILDS, w])
    stats_out[STAT_CONVERGED, w] = wp.float64(nt[CONVERGED, w])
    stats_out[STAT_RESIDUAL, w] = ls[RESIDUAL, w]
    stats_out[STAT_ENERGY, w] = ls[E0, w]
    stats_out[STAT_CG, w] = wp.float64(cg_counters[CG_TOTAL, w])
    stats_out[STAT_INVERTED, w] = wp.float64(inverted[w])
    for k in range(N_CONTACT_STATS):
        stats_out[STAT_CONTACTS + k, w] = contact_stats[w, k]
    for k in range(history.shape[0]):
        stats_out[STAT_CONTACTS + N_CONTACT_STATS + k, w] = history[k, w]

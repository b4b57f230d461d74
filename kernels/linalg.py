"""Block-Jacobi preconditioned conjugate gradients on 3-vector blocks, two launches per iteration.

The iteration is Chronopoulos and Gear's form of PCG (J. Comput. Appl. Math. 25, 1989; Ghysels and
Vanroose, Parallel Computing 40, 2014, Alg. 2): the same iterates as textbook PCG in exact arithmetic,
but both of an iteration's inner products come from one pass, so an iteration is two kernels:
:func:`cg_update` (direction, step, residual, preconditioned residual u = M^-1 r, and r.u and r.r) and
the mat-vec w = A u with u.w. With the block scalars on the device they replay in a CUDA graph, looped
by ``wp.capture_while`` on ``CG_CONTINUE``; on an H100 each launch in the loop costs a few microseconds
whatever it does, so the count of launches, not the arithmetic, sets the solve's time.

Scalars (``scalars`` array, float64): the sums (GAMMA = r.u, DELTA = u.w, RR = r.r) gathered for
iteration ``it`` are at ``slot(it)``, two sets used in turn, so that an iteration reads one set while
it gathers the next; ``ALPHA`` (two, in turn), ``GAMMA_PREV``, ``RR_START`` = r0.r0 and ``TOL2`` (the
relative tolerance squared). Counters (``counters`` array): ``CG_ITER`` (read by the update),
``CG_ITER_MATVEC`` (its copy, read by the mat-vec, so that neither kernel's bookkeeping thread writes a
counter that its own kernel reads), ``CG_CONTINUE`` (loop flag, set by the mat-vec), ``CG_MAX``,
``CG_TOTAL`` (iterations summed over a frame), ``CG_BREAKDOWN`` (p.Ap <= 0 was met), ``CG_ACTIVE``
(the update's copy of ``CG_CONTINUE`` for the mat-vec that follows it).

A loop body holds ``unroll`` iterations: once CG has stopped, the rest of the body's launches return at
once. On CUDA each pass of a ``wp.capture_while`` loop costs a kernel of its own (it sets the graph's
condition) besides the body's.
"""

import functools
from typing import Any

import numpy as np
import warp as wp

from . import MODULE_OPTIONS
from .launch import LONG_ROW, MATVEC_BLOCK, MATVEC_FEWEST_LANES, SATURATING_THREADS, UPDATE_ROWS, batch_lanes, is_cuda, lanes_for
from .worlds import WorldLayout, block_world, first_block, world_layout

wp.set_module_options(MODULE_OPTIONS)

GAMMA, DELTA, RR = 0, 1, 2
ALPHA, GAMMA_PREV, RR_START, TOL2 = 6, 8, 9, 10
CG_ITER, CG_ITER_MATVEC, CG_CONTINUE, CG_MAX, CG_TOTAL, CG_BREAKDOWN, CG_ACTIVE = 0, 1, 2, 3, 4, 5, 6
N_CG_SCALARS, N_CG_INTS = 11, 7


@wp.func
def slot(it: int) -> int:
    """First of the three sums (GAMMA, DELTA, RR) gathered for iteration ``it`` (>= -1)."""
    return (it & 1) * 3


@wp.func
def sum_of_sources(dest_offsets: wp.array(dtype=int), source_order: wp.array(dtype=int), source_values: wp.array(dtype=wp.mat33d), k: int, first: int, stride: int):
    """Sources ``first, first + stride, ...`` of block ``k``, summed."""
    acc = wp.mat33d()
    for j in range(dest_offsets[k] + first, dest_offsets[k + 1], stride):
        acc += source_values[source_order[j]]
    return acc


@wp.kernel
def gather_blocks(
    dest_offsets: wp.array(dtype=int),
    source_order: wp.array(dtype=int),
    source_values: wp.array(dtype=wp.mat33d),
    columns: wp.array(dtype=int),
    layout: WorldLayout,
    due_in: wp.array(dtype=int),
    values_out: wp.array(dtype=wp.mat33d),
):
    """Refill a BSR matrix of fixed pattern: block k is the sum of the sources listed for it, in the
    worlds ``due_in`` (a block's world is its column's, kernels/worlds.py)."""
    k = wp.tid()
    if due_in[block_world(layout, columns[k])] != 0:
        values_out[k] = sum_of_sources(dest_offsets, source_order, source_values, k, 0, 1)


@wp.kernel
def gather_blocks_lanes(
    dest_offsets: wp.array(dtype=int),
    source_order: wp.array(dtype=int),
    source_values: wp.array(dtype=wp.mat33d),
    columns: wp.array(dtype=int),
    layout: WorldLayout,
    due_in: wp.array(dtype=int),
    values_out: wp.array(dtype=wp.mat33d),
):
    """:func:`gather_blocks` with a block of threads per matrix block (``wp.launch_tiled``)."""
    k, lane = wp.tid()
    if due_in[block_world(layout, columns[k])] == 0:
        return  # the whole thread block: it is one matrix block's
    total = wp.tile_sum(wp.tile(sum_of_sources(dest_offsets, source_order, source_values, k, lane, wp.block_dim()), preserve_type=True))[0]
    if lane == 0:
        values_out[k] = total


def launch_rows(kernel, kernel_lanes, rows: int, inputs: list, lanes: int, device) -> None:
    """Launch ``kernel`` with a thread per row on the CPU or where ``lanes`` is 1, else
    ``kernel_lanes`` with ``lanes`` threads per row (on the CPU a tiled launch has one thread per
    block, which is slower)."""
    if is_cuda(device) and lanes > 1:
        wp.launch_tiled(kernel_lanes, dim=[rows], inputs=inputs, block_dim=lanes, device=device)
    else:
        wp.launch(kernel, rows, inputs, device=device)


@wp.func
def row_times(offsets: wp.array(dtype=int), columns: wp.array(dtype=int), values: wp.array(dtype=Any), p: wp.array(dtype=wp.vec3d), i: int, first: int, stride: int):
    """Blocks ``first, first + stride, ...`` of row ``i`` of a BSR matrix (float64 blocks, or their
    float32 copy) times ``p``, summed in float64."""
    acc = wp.vec3d()
    for k in range(offsets[i] + first, offsets[i + 1], stride):
        acc += wp.mat33d(values[k]) * p[columns[k]]
    return acc


@wp.kernel
def float32_copy(
    values: wp.array(dtype=wp.mat33d),
    columns: wp.array(dtype=int),
    layout: WorldLayout,
    due_in: wp.array(dtype=int),
    values_out: wp.array(dtype=wp.mat33f),
):
    """The float32 copy of a BSR matrix's blocks that CUDA's mat-vecs read (half the bytes), in the
    worlds ``due_in`` (a block's world is its column's)."""
    k = wp.tid()
    if due_in[block_world(layout, columns[k])] != 0:
        values_out[k] = wp.mat33f(values[k])


@wp.func
def uniform_world(layout: WorldLayout, first: int, count: int, n: int) -> int:
    """The world of rows ``first .. first + count - 1`` (those below ``n``) if they are all one
    world's, else -1: a thread block of one world sums its rows before one atomic add. World order
    rises within the node rows and within the body rows but starts again where the body rows begin,
    so a block across that boundary is never taken as one world's (its ends may share a world)."""
    last = wp.min(first + count, n) - 1
    w = block_world(layout, first)
    if last < first or block_world(layout, last) != w or (first < layout.n_nodes and last >= layout.n_nodes):
        return -1
    return w


@wp.func
def close_iteration(scalars: wp.array2d(dtype=wp.float64), counters: wp.array2d(dtype=int), w: int, loop: wp.array(dtype=int)):
    """The mat-vec's bookkeeping of world ``w`` (one thread): count the iteration, retire the sums it
    read, and decide whether CG goes on (||r|| > tol ||r0||, no breakdown, under the budget); a world
    that stops leaves ``loop[0]``."""
    it = counters[CG_ITER_MATVEC, w]
    done = it + 1
    counters[CG_ITER, w] = done
    if done == 0:
        scalars[RR_START, w] = scalars[slot(0) + RR, w]
    else:
        counters[CG_TOTAL, w] = counters[CG_TOTAL, w] + 1
    old = slot(it)
    scalars[GAMMA_PREV, w] = scalars[old + GAMMA, w]
    for k in range(3):
        scalars[old + k, w] = wp.float64(0.0)
    keep = counters[CG_BREAKDOWN, w] == 0 and scalars[slot(done) + RR, w] > scalars[TOL2, w] * scalars[RR_START, w] and done < counters[CG_MAX, w]
    counters[CG_CONTINUE, w] = wp.where(keep, 1, 0)
    if not keep:
        wp.atomic_sub(loop, 0, 1)


@wp.kernel
def cg_matvec(
    offsets: wp.array(dtype=int),
    columns: wp.array(dtype=int),
    values: wp.array(dtype=wp.mat33d),
    u: wp.array(dtype=wp.vec3d),
    layout: WorldLayout,
    scalars: wp.array2d(dtype=wp.float64),
    counters: wp.array2d(dtype=int),
    loop: wp.array(dtype=int),
    w_out: wp.array(dtype=wp.vec3d),
):
    """w = A u for a BSR matrix, one row of blocks per thread, and each world's u.w; its first row then
    closes the world's iteration (:func:`close_iteration`); nothing in a world whose CG has stopped
    (``CG_ACTIVE``)."""
    i = wp.tid()
    w = block_world(layout, i)
    if counters[CG_ACTIVE, w] == 0:
        return
    row = row_times(offsets, columns, values, u, i, 0, 1)
    w_out[i] = row
    wp.atomic_add(scalars, slot(counters[CG_ITER_MATVEC, w] + 1) + DELTA, w, wp.dot(u[i], row))
    if first_block(layout, i):
        close_iteration(scalars, counters, w, loop)


@functools.cache
def matvec_rows_kernel(rows: int, lanes: int, value_type=wp.mat33d):
    """:func:`cg_matvec` with ``lanes`` threads per row and ``rows`` rows per block
    (``wp.launch_tiled`` with ``block_dim = rows * lanes`` over ``ceil(n / rows)`` blocks): each row's
    threads sum their part of the row in a tile, and a block of one world adds its rows' u.w in one
    atomic add (a block across two worlds, a row at a time). Rows of more than ``short_limit`` blocks
    are left to :func:`matvec_long_rows_kernel`. ``value_type``: the blocks' type (``wp.mat33f`` for
    the float32 copy). On the CPU (a thread per block) only ``rows = lanes = 1`` compiles."""

    @wp.kernel(module="unique", module_options=MODULE_OPTIONS)
    def cg_matvec_rows(
        n: int,
        short_limit: int,
        offsets: wp.array(dtype=int),
        columns: wp.array(dtype=int),
        values: wp.array(dtype=value_type),
        u: wp.array(dtype=wp.vec3d),
        layout: WorldLayout,
        scalars: wp.array2d(dtype=wp.float64),
        counters: wp.array2d(dtype=int),
        loop: wp.array(dtype=int),
        w_out: wp.array(dtype=wp.vec3d),
    ):
        block, thread = wp.tid()
        uniform = uniform_world(layout, block * rows, rows, n)
        if uniform >= 0:
            if counters[CG_ACTIVE, uniform] == 0:
                return  # the whole thread block: one world's, stopped
        r = thread // lanes
        lane = thread - r * lanes
        i = block * rows + r
        w = int(-1)
        go = False
        if i < n:
            w = block_world(layout, i)
            go = counters[CG_ACTIVE, w] != 0 and offsets[i + 1] - offsets[i] <= short_limit
        part = wp.vec3d()
        if go:
            part = row_times(offsets, columns, values, u, i, lane, lanes)
        row = wp.tile_extract(wp.tile_sum(wp.tile_reshape(wp.tile(part, preserve_type=True), shape=(rows, lanes)), axis=1), r)
        uw = wp.float64(0.0)
        if lane == 0 and go:
            w_out[i] = row
            uw = wp.dot(u[i], row)
        total = wp.tile_sum(wp.tile(uw, preserve_type=True))[0]
        if uniform >= 0:
            if thread == 0:
                wp.atomic_add(scalars, slot(counters[CG_ITER_MATVEC, uniform] + 1) + DELTA, uniform, total)
        elif lane == 0 and go:
            wp.atomic_add(scalars, slot(counters[CG_ITER_MATVEC, w] + 1) + DELTA, w, uw)
        if lane == 0 and go:
            if first_block(layout, i):
                close_iteration(scalars, counters, w, loop)

    return cg_matvec_rows


@functools.cache
def matvec_long_rows_kernel(lanes: int, value_type=wp.mat33d):
    """The rows :func:`matvec_rows_kernel` leaves (an object's, coupled to every skin node): a block of
    ``lanes`` threads per listed row (``wp.launch_tiled`` over the list), its u.w added to its world's
    sum. A world's first row is never a long one, so its iteration is closed by the other launch."""

    @wp.kernel(module="unique", module_options=MODULE_OPTIONS)
    def cg_matvec_long_rows(
        long_rows: wp.array(dtype=int),
        offsets: wp.array(dtype=int),
        columns: wp.array(dtype=int),
        values: wp.array(dtype=value_type),
        u: wp.array(dtype=wp.vec3d),
        layout: WorldLayout,
        scalars: wp.array2d(dtype=wp.float64),
        counters: wp.array2d(dtype=int),
        w_out: wp.array(dtype=wp.vec3d),
    ):
        block, lane = wp.tid()
        i = long_rows[block]
        w = block_world(layout, i)
        if counters[CG_ACTIVE, w] == 0:
            return  # the whole thread block: its row's world has stopped
        row = wp.tile_sum(wp.tile(row_times(offsets, columns, values, u, i, lane, lanes), preserve_type=True))[0]
        if lane == 0:
            w_out[i] = row
            wp.atomic_add(scalars, slot(counters[CG_ITER_MATVEC, w] + 1) + DELTA, w, wp.dot(u[i], row))

    return cg_matvec_long_rows


def long_rows(row_offsets: np.ndarray) -> np.ndarray:
    """The rows of a BSR pattern (``row_offsets``, n + 1) longer than :data:`LONG_ROW` blocks, which
    the CUDA mat-vec takes in a launch of their own (the other launch skips exactly these)."""
    return np.flatnonzero(np.diff(row_offsets) > LONG_ROW).astype(np.int32)


def matvec_lanes(row_offsets: np.ndarray) -> tuple[int, int]:
    """Threads per row of the CUDA mat-vec of a BSR pattern (``row_offsets``, n + 1): per short row
    (enough for the longest, fewer where the rows alone fill the GPU, :func:`batch_lanes`) and per
    long row (:func:`long_rows`)."""
    lengths = np.diff(row_offsets)
    short = np.ones(len(lengths), dtype=bool)
    short[long_rows(row_offsets)] = False
    short_lanes = batch_lanes(lanes_for(int(lengths[short].max(initial=1)), 6, 32, 256), int(short.sum()), MATVEC_FEWEST_LANES)
    return short_lanes, lanes_for(int(lengths.max(initial=1)), 6, 32, 256)


@wp.kernel
def invert_blocks(
    values: wp.array(dtype=wp.mat33d),
    diag_index: wp.array(dtype=int),
    layout: WorldLayout,
    due_in: wp.array(dtype=int),
    inv_out: wp.array(dtype=wp.mat33d),
):
    """Block-Jacobi preconditioner: the inverse of each 3x3 diagonal block (identity if singular), in
    the worlds ``due_in``."""
    i = wp.tid()
    if due_in[block_world(layout, i)] == 0:
        return
    D = values[diag_index[i]]
    if wp.abs(wp.determinant(D)) > wp.float64(1e-300):
        inv_out[i] = wp.inverse(D)
    else:
        inv_out[i] = wp.identity(3, dtype=wp.float64)


@wp.func
def add_row_sums(layout: WorldLayout, uniform: int, lane: int, go: bool, w: int, sums: wp.vec2d, scalars: wp.array2d(dtype=wp.float64), first: int):
    """Add a tiled launch's (r.u, r.r) into the sums at row ``first`` (GAMMA then RR): the block's
    total once (its thread 0, ``uniform`` >= 0 its one world) or, in a block across worlds, each row's own."""
    total = wp.tile_sum(wp.tile(sums, preserve_type=True))[0]
    if uniform >= 0:
        if lane == 0:
            wp.atomic_add(scalars, first + GAMMA, uniform, total[0])
            wp.atomic_add(scalars, first + RR, uniform, total[1])
    elif go:
        wp.atomic_add(scalars, first + GAMMA, w, sums[0])
        wp.atomic_add(scalars, first + RR, w, sums[1])


@wp.kernel
def cg_begin(
    n: int,
    grad: wp.array(dtype=wp.vec3d),
    precond: wp.array(dtype=wp.mat33d),
    layout: WorldLayout,
    active_in: wp.array(dtype=int),
    scalars: wp.array2d(dtype=wp.float64),
    counters: wp.array2d(dtype=int),
    loop: wp.array(dtype=int),
    x_out: wp.array(dtype=wp.vec3d),
    r_out: wp.array(dtype=wp.vec3d),
    u_out: wp.array(dtype=wp.vec3d),
    p_out: wp.array(dtype=wp.vec3d),
    s_out: wp.array(dtype=wp.vec3d),
):
    """Start solving H x = -grad from x = 0 in the worlds ``active_in`` (``wp.launch_tiled``, rows
    ``block * block_dim + lane`` < n): r = -grad, u = M^-1 r, p = s = 0; r.u and r.r into the sums of
    iteration 0 (which the caller zeroed). A world's first row starts its counters and, if it is
    active, counts it in ``loop[0]`` (zero before). The mat-vec that follows gives w = A u and u.w."""
    block, lane = wp.tid()
    i = block * wp.block_dim() + lane
    uniform = uniform_world(layout, block * wp.block_dim(), wp.block_dim(), n)
    sums = wp.vec2d()
    w = int(-1)
    go = False
    if i < n:
        w = block_world(layout, i)
        go = active_in[w] != 0
    if go:
        r = -grad[i]
        u = precond[i] * r
        x_out[i] = wp.vec3d()
        r_out[i] = r
        u_out[i] = u
        p_out[i] = wp.vec3d()
        s_out[i] = wp.vec3d()
        sums = wp.vec2d(wp.dot(r, u), wp.dot(r, r))
    add_row_sums(layout, uniform, lane, go, w, sums, scalars, slot(0))
    if i < n:
        if first_block(layout, i):
            counters[CG_ITER_MATVEC, w] = -1
            counters[CG_BREAKDOWN, w] = 0
            counters[CG_ACTIVE, w] = wp.where(go, 1, 0)
            counters[CG_CONTINUE, w] = wp.where(go, 1, 0)
            if go:
                wp.atomic_add(loop, 0, 1)


@wp.func
def update_active(layout: WorldLayout, i: int, w: int, counters: wp.array2d(dtype=int)) -> bool:
    """Whether world ``w``'s CG goes on (``CG_CONTINUE``, which its last mat-vec set); its first row
    passes it on to the mat-vec that follows in ``CG_ACTIVE``."""
    go = counters[CG_CONTINUE, w] != 0
    if first_block(layout, i):
        counters[CG_ACTIVE, w] = wp.where(go, 1, 0)
    return go


@wp.func
def step_coefficients(it: int, gamma: wp.float64, delta: wp.float64, gamma_prev: wp.float64, alpha_prev: wp.float64) -> wp.vec3d:
    """(alpha, beta, p.Ap) of iteration ``it`` from r.u (gamma), u.w (delta) and the last iteration's
    r.u and alpha: beta = gamma / gamma_prev, p.Ap = delta - beta gamma / alpha_prev, alpha = gamma / p.Ap
    (0 if p.Ap <= 0)."""
    pap = delta
    beta = wp.float64(0.0)
    if it > 0 and gamma_prev > wp.float64(0.0) and alpha_prev > wp.float64(0.0):
        beta = gamma / gamma_prev
        pap = pap - beta * gamma / alpha_prev
    alpha = wp.float64(0.0)
    if pap > wp.float64(0.0):
        alpha = gamma / pap
    return wp.vec3d(alpha, beta, pap)


@wp.func
def update_row(
    i: int,
    w: int,
    first: bool,
    precond: wp.array(dtype=wp.mat33d),
    scalars: wp.array2d(dtype=wp.float64),
    counters: wp.array2d(dtype=int),
    w_vec: wp.array(dtype=wp.vec3d),
    x: wp.array(dtype=wp.vec3d),
    r: wp.array(dtype=wp.vec3d),
    u: wp.array(dtype=wp.vec3d),
    p: wp.array(dtype=wp.vec3d),
    s: wp.array(dtype=wp.vec3d),
):
    """Row ``i`` (of world ``w``; ``first`` its first row) of one CG step (:func:`step_coefficients`):
    p = u + beta p, s = A p = w + beta s, x += alpha p, r -= alpha s, u = M^-1 r. Returns the row's
    (r.u, r.r) for the next iteration's sums."""
    it = counters[CG_ITER, w]
    sums = slot(it)
    coefficients = step_coefficients(it, scalars[sums + GAMMA, w], scalars[sums + DELTA, w], scalars[GAMMA_PREV, w], scalars[ALPHA + ((it + 1) & 1), w])
    alpha = coefficients[0]
    beta = coefficients[1]
    pap = coefficients[2]
    pi = u[i] + beta * p[i]
    si = w_vec[i] + beta * s[i]
    p[i] = pi
    s[i] = si
    x[i] = x[i] + alpha * pi
    ri = r[i] - alpha * si
    ui = precond[i] * ri
    r[i] = ri
    u[i] = ui
    if first:
        scalars[ALPHA + (it & 1), w] = alpha
        counters[CG_ITER_MATVEC, w] = it
        if pap <= wp.float64(0.0):
            counters[CG_BREAKDOWN, w] = 1
    return wp.vec2d(wp.dot(ri, ui), wp.dot(ri, ri))


@wp.kernel
def cg_update(
    precond: wp.array(dtype=wp.mat33d),
    layout: WorldLayout,
    scalars: wp.array2d(dtype=wp.float64),
    counters: wp.array2d(dtype=int),
    w_vec: wp.array(dtype=wp.vec3d),
    x: wp.array(dtype=wp.vec3d),
    r: wp.array(dtype=wp.vec3d),
    u: wp.array(dtype=wp.vec3d),
    p: wp.array(dtype=wp.vec3d),
    s: wp.array(dtype=wp.vec3d),
):
    """One CG step (:func:`update_row`), a thread per row of the worlds whose CG goes on; the new r.u
    and r.r into the world's next iteration's sums."""
    i = wp.tid()
    w = block_world(layout, i)
    if not update_active(layout, i, w, counters):
        return
    sums = update_row(i, w, first_block(layout, i), precond, scalars, counters, w_vec, x, r, u, p, s)
    nxt = slot(counters[CG_ITER, w] + 1)
    wp.atomic_add(scalars, nxt + GAMMA, w, sums[0])
    wp.atomic_add(scalars, nxt + RR, w, sums[1])


@wp.kernel
def cg_update_lanes(
    n: int,
    precond: wp.array(dtype=wp.mat33d),
    layout: WorldLayout,
    scalars: wp.array2d(dtype=wp.float64),
    counters: wp.array2d(dtype=int),
    w_vec: wp.array(dtype=wp.vec3d),
    x: wp.array(dtype=wp.vec3d),
    r: wp.array(dtype=wp.vec3d),
    u: wp.array(dtype=wp.vec3d),
    p: wp.array(dtype=wp.vec3d),
    s: wp.array(dtype=wp.vec3d),
):
    """:func:`cg_update` for rows ``block * block_dim + lane`` < n, the sums added once per block of
    one world (``wp.launch_tiled``)."""
    block, lane = wp.tid()
    i = block * wp.block_dim() + lane
    uniform = uniform_world(layout, block * wp.block_dim(), wp.block_dim(), n)
    if uniform >= 0:
        if counters[CG_CONTINUE, uniform] == 0:
            if i < n and first_block(layout, i):
                counters[CG_ACTIVE, uniform] = 0
            return  # the whole thread block: one world's, stopped
    w = int(-1)
    go = False
    if i < n:
        w = block_world(layout, i)
        go = update_active(layout, i, w, counters)
    sums = wp.vec2d()
    if go:
        sums = update_row(i, w, first_block(layout, i), precond, scalars, counters, w_vec, x, r, u, p, s)
    first = 0
    if uniform >= 0:
        first = slot(counters[CG_ITER, uniform] + 1)
    elif go:
        first = slot(counters[CG_ITER, w] + 1)
    add_row_sums(layout, uniform, lane, go, w, sums, scalars, first)


class BlockCG:
    """The device buffers and launch sequence of one preconditioned CG solve, ``A x = -grad``, per
    world of a batch (a row per scalar, a column per world; ``layout`` splits the rows into worlds,
    one world by default).

    ``counters[CG_TOTAL]`` sums the iterations over solves until the caller zeroes it. All decisions
    are made on the device, so :meth:`launch` can be captured in a graph. ``matvec_lanes`` is the CUDA
    mat-vec's threads per row (:func:`lanes_for`), ``unroll`` the iterations per loop pass. Given the
    matrix pattern's ``row_offsets``, its :func:`long_rows` (none of them a world's first) are
    multiplied on CUDA by a launch of their own with ``long_lanes`` threads each, the other launch
    skipping them (:func:`matvec_lanes` gives both thread counts).
    """

    def __init__(
        self, n_blocks: int, max_iterations: int, tolerance: float, device, matvec_lanes: int = 32, unroll: int = 1,
        layout: "WorldLayout | None" = None, count: int = 1, row_offsets: np.ndarray | None = None, long_lanes: int = 256,
    ) -> None:  # fmt: skip
        self.device = device
        self.matvec_lanes = matvec_lanes
        self.unroll = unroll
        self.layout = world_layout(n_blocks, n_blocks, 1) if layout is None else layout
        self.long_rows = None
        rows = long_rows(row_offsets) if row_offsets is not None else np.zeros(0, dtype=np.int32)
        if len(rows):
            if np.any((rows < self.layout.n_nodes) & (rows % self.layout.world_nodes == 0)):
                raise ValueError("row_offsets: a world's first row closes its iteration and must be a short one")
            self.long_rows = wp.array(rows, dtype=int, device=device)
        self.long_lanes = long_lanes
        self.r, self.u, self.w, self.p, self.s = (wp.zeros(n_blocks, dtype=wp.vec3d, device=device) for _ in range(5))
        scalars = np.zeros((N_CG_SCALARS, count))
        scalars[TOL2] = tolerance**2
        self.scalars = wp.array(scalars, dtype=wp.float64, device=device)
        counters = np.zeros((N_CG_INTS, count), dtype=np.int32)
        counters[CG_MAX] = max_iterations
        self.counters = wp.array(counters, dtype=int, device=device)
        self.loop = wp.zeros(1, dtype=int, device=device)
        """The worlds whose CG goes on: the device-side loop's condition."""
        self.all_worlds = wp.ones(count, dtype=int, device=device)

    def _matvec(self, A, values: wp.array) -> None:
        inputs = [A.offsets, A.columns, values, self.u, self.layout, self.scalars, self.counters, self.loop, self.w]
        if is_cuda(self.device):
            lanes = self.matvec_lanes
            rows = max(1, MATVEC_BLOCK // lanes)
            kernel = matvec_rows_kernel(rows, lanes, values.dtype)
            short_limit = LONG_ROW if self.long_rows is not None else A.ncol
            dim = [(A.nrow + rows - 1) // rows]
            wp.launch_tiled(kernel, dim=dim, inputs=[A.nrow, short_limit, *inputs], block_dim=rows * lanes, device=self.device)
            if self.long_rows is not None:
                long_inputs = [self.long_rows, A.offsets, A.columns, values, self.u, self.layout, self.scalars, self.counters, self.w]
                kernel = matvec_long_rows_kernel(self.long_lanes, values.dtype)
                wp.launch_tiled(kernel, dim=[len(self.long_rows)], inputs=long_inputs, block_dim=self.long_lanes, device=self.device)
        else:
            wp.launch(cg_matvec, A.nrow, inputs, device=self.device)

    def _iteration(self, A, values: wp.array, precond: wp.array, x: wp.array) -> None:
        n = A.nrow
        vectors = [precond, self.layout, self.scalars, self.counters, self.w, x, self.r, self.u, self.p, self.s]
        # The CPU keeps the plain kernel: the tiled one runs a thread per block there, which is slower.
        if is_cuda(self.device):
            wp.launch_tiled(cg_update_lanes, dim=[(n + UPDATE_ROWS - 1) // UPDATE_ROWS], inputs=[n, *vectors], block_dim=UPDATE_ROWS, device=self.device)
        else:
            wp.launch(cg_update, n, vectors, device=self.device)
        self._matvec(A, values)

    def _loop_body(self, A, values: wp.array, precond: wp.array, x: wp.array) -> None:
        for _ in range(self.unroll):
            self._iteration(A, values, precond, x)

    def launch(
        self, A, precond: wp.array, grad: wp.array, x: wp.array, active: wp.array | None = None, values: wp.array | None = None
    ) -> None:  # fmt: skip
        """Launch the solve for ``x`` with block-Jacobi preconditioner ``precond`` (inverse diagonal
        blocks) in the worlds ``active`` (all if None); ``x`` keeps its values in the others. The
        mat-vecs read ``values`` (A's blocks, or a copy of them such as :func:`float32_copy`'s) if given,
        else ``A.values``."""
        values = A.values if values is None else values
        self.scalars[0:TOL2].zero_()
        n = A.nrow
        rows = UPDATE_ROWS if is_cuda(self.device) else 1
        active = self.all_worlds if active is None else active
        inputs = [n, grad, precond, self.layout, active, self.scalars, self.counters, self.loop, x, self.r, self.u, self.p, self.s]
        wp.launch_tiled(cg_begin, dim=[(n + rows - 1) // rows], inputs=inputs, block_dim=rows, device=self.device)
        self._matvec(A, values)
        wp.capture_while(self.loop, lambda: self._loop_body(A, values, precond, x))


def refill_plan(rows: np.ndarray, cols: np.ndarray, bsr_offsets: np.ndarray, bsr_columns: np.ndarray):
    """For :func:`gather_blocks`: the sources of each BSR block, given every source block's (row, col).

    Returns ``(dest_offsets, source_order, diag_index)``: the sources of block k are
    ``source_order[dest_offsets[k]:dest_offsets[k+1]]``; ``diag_index[i]`` is block (i, i)'s index.
    """
    n_rows = len(bsr_offsets) - 1
    row_of_block = np.repeat(np.arange(n_rows), np.diff(bsr_offsets))
    key_blocks = row_of_block.astype(np.int64) * n_rows + bsr_columns
    key_sources = rows.astype(np.int64) * n_rows + cols
    order = np.argsort(key_blocks, kind="stable")
    dest = order[np.searchsorted(key_blocks[order], key_sources)]
    if not np.array_equal(key_blocks[dest], key_sources):
        raise ValueError("a source block lies outside the matrix pattern")
    source_order = np.argsort(dest, kind="stable").astype(np.int32)
    counts = np.bincount(dest, minlength=len(bsr_columns))
    dest_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    diag_keys = np.arange(n_rows, dtype=np.int64) * n_rows + np.arange(n_rows)
    diag_index = order[np.searchsorted(key_blocks[order], diag_keys)].astype(np.int32)
    return dest_offsets, source_order, diag_index


class Refill:
    """One :func:`gather_blocks` plan on the device: which blocks of ``source_values`` (``sources``, their
    indices there, at ``rows``, ``cols`` of the BSR pattern ``bsr_offsets``, ``bsr_columns``) sum into
    each matrix block; :meth:`launch` writes every block of the worlds due. On CUDA each matrix block
    gets threads enough for the block with the most sources (:func:`lanes_for`), fewer in a batch
    whose blocks alone fill the GPU, and a plain thread where even 8 would."""

    def __init__(self, sources: np.ndarray, rows: np.ndarray, cols: np.ndarray, bsr_offsets: np.ndarray, bsr_columns: np.ndarray, device) -> None:
        dest_offsets, order, self.diag_index = refill_plan(rows, cols, bsr_offsets, bsr_columns)
        self.device, self.nnz = device, len(bsr_columns)
        self.dest_offsets = wp.array(dest_offsets, dtype=int, device=device)
        self.source_order = wp.array(np.asarray(sources, dtype=np.int32)[order], dtype=int, device=device)
        longest = int(np.diff(dest_offsets).max()) if len(order) else 0
        lanes = batch_lanes(lanes_for(longest, 12, 8, 128), self.nnz, 8)
        self.lanes = lanes if self.nnz * lanes <= SATURATING_THREADS else 1

    def launch(self, source_values: wp.array, columns: wp.array, layout: WorldLayout, due: wp.array, values_out: wp.array) -> None:
        """Refill ``values_out`` (the pattern's blocks) from ``source_values`` in the worlds ``due``."""
        inputs = [self.dest_offsets, self.source_order, source_values, columns, layout, due, values_out]
        launch_rows(gather_blocks, gather_blocks_lanes, self.nnz, inputs, self.lanes, self.device)

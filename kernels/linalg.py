"""Block-Jacobi preconditioned conjugate gradients on 3-vector blocks, with device-side scalars.

Every scalar of the iteration lives in a small device array, so an iteration is a fixed sequence of
launches (the kernels below) that can be replayed in a CUDA graph and looped with
``wp.capture_while`` on the ``CG_CONTINUE`` flag. Scalars (``cg`` array, float64): ``RZ`` = r.z,
``PAP`` = p.Ap, ``RZ_NEW``, ``RR`` = r.r, ``RR0`` = r0.r0, ``TOL2`` = relative tolerance squared.
Counters (``cg_int`` array): ``CG_ITER`` (this solve), ``CG_CONTINUE`` (loop flag), ``CG_MAX``,
``CG_TOTAL`` (iterations summed over a frame).
"""

import numpy as np
import warp as wp

RZ, PAP, RZ_NEW, RR, RR0, TOL2 = 0, 1, 2, 3, 4, 5
CG_ITER, CG_CONTINUE, CG_MAX, CG_TOTAL = 0, 1, 2, 3
N_CG_SCALARS, N_CG_INTS = 8, 4


@wp.kernel
def gather_blocks(
    dest_offsets: wp.array(dtype=int),
    source_order: wp.array(dtype=int),
    source_values: wp.array(dtype=wp.mat33d),
    values_out: wp.array(dtype=wp.mat33d),
):
    """Refill a BSR matrix of fixed pattern: block k is the sum of the sources listed for it."""
    k = wp.tid()
    acc = wp.mat33d()
    for j in range(dest_offsets[k], dest_offsets[k + 1]):
        acc += source_values[source_order[j]]
    values_out[k] = acc


MATVEC_LANES = 32
"""Threads per block row of :func:`bsr_matvec_dot_lanes` on CUDA: a row's blocks are shared among them,
so that the rows of the bones (up to ~70 blocks) do not keep the launch waiting on one thread's chain
of loads (H100, default hand: 2.9 -> 1.7 ms per frame)."""


@wp.func
def row_times(offsets: wp.array(dtype=int), columns: wp.array(dtype=int), values: wp.array(dtype=wp.mat33d), p: wp.array(dtype=wp.vec3d), i: int, first: int, stride: int):
    """Blocks ``first, first + stride, ...`` of row ``i`` of a BSR matrix times ``p``, summed."""
    acc = wp.vec3d()
    for k in range(offsets[i] + first, offsets[i + 1], stride):
        acc += values[k] * p[columns[k]]
    return acc


@wp.kernel
def bsr_matvec_dot(
    offsets: wp.array(dtype=int),
    columns: wp.array(dtype=int),
    values: wp.array(dtype=wp.mat33d),
    p: wp.array(dtype=wp.vec3d),
    Ap_out: wp.array(dtype=wp.vec3d),
    cg: wp.array(dtype=wp.float64),
):
    """Ap = A p for a BSR matrix (one row of blocks per thread), and p.Ap accumulated into cg[PAP]."""
    i = wp.tid()
    row = row_times(offsets, columns, values, p, i, 0, 1)
    Ap_out[i] = row
    wp.atomic_add(cg, PAP, wp.dot(p[i], row))


@wp.kernel
def bsr_matvec_dot_lanes(
    offsets: wp.array(dtype=int),
    columns: wp.array(dtype=int),
    values: wp.array(dtype=wp.mat33d),
    p: wp.array(dtype=wp.vec3d),
    Ap_out: wp.array(dtype=wp.vec3d),
    cg: wp.array(dtype=wp.float64),
):
    """:func:`bsr_matvec_dot` with a block of threads per row (``wp.launch_tiled``, one block per row)."""
    i, lane = wp.tid()
    row = wp.tile_sum(wp.tile(row_times(offsets, columns, values, p, i, lane, wp.block_dim()), preserve_type=True))[0]
    if lane == 0:
        Ap_out[i] = row
        wp.atomic_add(cg, PAP, wp.dot(p[i], row))


def launch_matvec_dot(A, p: wp.array, Ap_out: wp.array, cg: wp.array, device) -> None:
    """Ap = A p and p.Ap into cg[PAP] (accumulated): one thread per row on the CPU, where a tiled launch
    measured slower (6.5 -> 7.1 ms per frame), :data:`MATVEC_LANES` per row on CUDA."""
    inputs = [A.offsets, A.columns, A.values, p, Ap_out, cg]
    if wp.get_device(device).is_cuda:
        wp.launch_tiled(bsr_matvec_dot_lanes, dim=[A.nrow], inputs=inputs, block_dim=MATVEC_LANES, device=device)
    else:
        wp.launch(bsr_matvec_dot, A.nrow, inputs, device=device)


@wp.kernel
def invert_blocks(values: wp.array(dtype=wp.mat33d), diag_index: wp.array(dtype=int), inv_out: wp.array(dtype=wp.mat33d)):
    """Block-Jacobi preconditioner: the inverse of each 3x3 diagonal block (identity if singular)."""
    i = wp.tid()
    D = values[diag_index[i]]
    if wp.abs(wp.determinant(D)) > wp.float64(1e-300):
        inv_out[i] = wp.inverse(D)
    else:
        inv_out[i] = wp.identity(3, dtype=wp.float64)


@wp.kernel
def cg_begin(
    grad: wp.array(dtype=wp.vec3d),
    precond: wp.array(dtype=wp.mat33d),
    cg: wp.array(dtype=wp.float64),
    x_out: wp.array(dtype=wp.vec3d),
    r_out: wp.array(dtype=wp.vec3d),
    z_out: wp.array(dtype=wp.vec3d),
    p_out: wp.array(dtype=wp.vec3d),
):
    """Solve H x = -grad from x = 0: r = -grad, z = M^-1 r, p = z; accumulate r.z and r.r."""
    i = wp.tid()
    r = -grad[i]
    z = precond[i] * r
    x_out[i] = wp.vec3d()
    r_out[i] = r
    z_out[i] = z
    p_out[i] = z
    wp.atomic_add(cg, RZ, wp.dot(r, z))
    wp.atomic_add(cg, RR, wp.dot(r, r))


@wp.kernel
def cg_start(cg: wp.array(dtype=wp.float64), cg_int: wp.array(dtype=int)):
    cg[RR0] = cg[RR]
    cg[PAP] = wp.float64(0.0)
    cg[RZ_NEW] = wp.float64(0.0)
    cg[RR] = wp.float64(0.0)
    cg_int[CG_ITER] = 0
    cg_int[CG_CONTINUE] = wp.where(cg[RR0] > wp.float64(0.0) and cg_int[CG_MAX] > 0, 1, 0)


@wp.kernel
def dot_into(a: wp.array(dtype=wp.vec3d), b: wp.array(dtype=wp.vec3d), out: wp.array(dtype=wp.float64), slot: int):
    i = wp.tid()
    wp.atomic_add(out, slot, wp.dot(a[i], b[i]))


@wp.kernel
def cg_update(
    p: wp.array(dtype=wp.vec3d),
    Ap: wp.array(dtype=wp.vec3d),
    precond: wp.array(dtype=wp.mat33d),
    cg: wp.array(dtype=wp.float64),
    x: wp.array(dtype=wp.vec3d),
    r: wp.array(dtype=wp.vec3d),
    z: wp.array(dtype=wp.vec3d),
):
    """x += alpha p, r -= alpha Ap, z = M^-1 r; accumulate the new r.z and r.r."""
    i = wp.tid()
    pap = cg[PAP]
    alpha = wp.float64(0.0)
    if pap > wp.float64(0.0):
        alpha = cg[RZ] / pap
    x[i] = x[i] + alpha * p[i]
    ri = r[i] - alpha * Ap[i]
    zi = precond[i] * ri
    r[i] = ri
    z[i] = zi
    wp.atomic_add(cg, RZ_NEW, wp.dot(ri, zi))
    wp.atomic_add(cg, RR, wp.dot(ri, ri))


@wp.kernel
def cg_direction(z: wp.array(dtype=wp.vec3d), cg: wp.array(dtype=wp.float64), p: wp.array(dtype=wp.vec3d)):
    """p = z + beta p with beta = r.z (new) / r.z (old)."""
    i = wp.tid()
    beta = wp.float64(0.0)
    if cg[RZ] > wp.float64(0.0):
        beta = cg[RZ_NEW] / cg[RZ]
    p[i] = z[i] + beta * p[i]


@wp.kernel
def cg_finish_iteration(cg: wp.array(dtype=wp.float64), cg_int: wp.array(dtype=int)):
    """Advance the scalars; continue while ||r||^2 > tol^2 ||r0||^2, p.Ap > 0 and under the budget."""
    it = cg_int[CG_ITER] + 1
    cg_int[CG_ITER] = it
    cg_int[CG_TOTAL] = cg_int[CG_TOTAL] + 1
    keep = cg[RR] > cg[TOL2] * cg[RR0] and cg[PAP] > wp.float64(0.0) and it < cg_int[CG_MAX]
    cg_int[CG_CONTINUE] = wp.where(keep, 1, 0)
    cg[RZ] = cg[RZ_NEW]
    cg[PAP] = wp.float64(0.0)
    cg[RZ_NEW] = wp.float64(0.0)
    cg[RR] = wp.float64(0.0)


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

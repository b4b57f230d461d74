"""Per-device launch choices, in one place: the block sizes and threads-per-row of the CUDA launches
(the CPU runs one thread per element or row). What each choice measured is in docs/performance.md,
"Where the settings come from"."""

import warp as wp

ELEMENT_BLOCK = 32
"""Threads per CUDA block of the per-element kernels (tets, springs, axes, contacts): they are few
(thousands) and long, so small blocks spread them over more of the GPU than Warp's default of 256."""
SATURATING_THREADS = 1 << 21
"""Threads that keep an H100 or H200 busy, several times the ~270,000 it holds at once: a launch of
this many rows needs no more threads per row (:func:`batch_lanes`)."""
CPU_BLOCK = 256
"""Warp's default block size, for the CPU (where it means nothing)."""
ENERGY_BLOCK = 64
"""Threads per block of the one-launch hand energy on CUDA (hand_energy.py)."""
UPDATE_ROWS = 32
"""Rows per thread block of linalg's :func:`cg_update_lanes` and :func:`cg_begin` on CUDA, whose r.u and
r.r are summed in the block before one atomic add instead of one per row."""
MATVEC_BLOCK = 128
"""Threads per CUDA block of linalg's mat-vec (:func:`matvec_rows_kernel`): 4 rows of 32 threads for the
hand alone, the rows' u.w summed in the block."""
MATVEC_FEWEST_LANES = 4
"""Threads per row the mat-vec of a large batch keeps (:func:`batch_lanes`): a hand's rows average 11
blocks, and neighbouring threads read neighbouring blocks."""
LONG_ROW = 192
"""Blocks: a mat-vec row longer than this (an object's, coupled to every skin node) gets a launch of
its own with a thread block per row, so that the short rows (the hand's, 68 blocks at most) keep
their few threads each (:meth:`kernels.linalg.BlockCG`)."""


def is_cuda(device) -> bool:
    """True where ``device`` is a CUDA device: the tiled, block-summed launches run there."""
    return wp.get_device(device).is_cuda


def element_block(device) -> int:
    """Threads per block of the per-element kernels on ``device``."""
    return ELEMENT_BLOCK if is_cuda(device) else CPU_BLOCK


def lanes_for(longest: int, per_lane: int, fewest: int, most: int) -> int:
    """Threads per row of a tiled row kernel on CUDA: the power of two that leaves each thread about
    ``per_lane`` of the longest row's entries, within ``[fewest, most]``: short rows (the hand alone)
    get few threads, the long rows of an object coupled to every skin node many."""
    lanes = fewest
    while lanes < most and lanes * per_lane < longest:
        lanes *= 2
    return lanes


def batch_lanes(lanes: int, rows: int, fewest: int) -> int:
    """``lanes`` threads per row, halved while ``rows`` rows of them pass :data:`SATURATING_THREADS`
    (a batch of many worlds fills the GPU with its rows alone), but not below ``fewest``."""
    while lanes > fewest and rows * lanes > SATURATING_THREADS:
        lanes //= 2
    return lanes

"""The hand's energy terms in one launch: elastic tets, springs, joint axes and limits, floor samples.

A line search evaluates the total energy once per trial; the terms' own kernels (``tet_energy``,
``spring_energy``, ``axis_energy``, ``floor_energy``) would be four launches, and on CUDA a launch costs
a few microseconds whatever it computes. Thread ``i`` takes tet ``i``, then spring, axis term and floor
sample in that order, so that with one thread per block the sum is added in the same order as by the
four kernels one after another. On CUDA each block sums its threads' terms before one atomic add
(thousands of atomic adds on one address are serialised). The CPU, where launches cost little and a
tiled launch runs a thread per block, launches the four kernels instead (default hand, in a captured
graph: 0.048 against 0.109 ms per evaluation), which sum in the same order.
"""

from collections.abc import Sequence

import warp as wp

from . import MODULE_OPTIONS
from .elasticity import tet_energy, tet_energy_at
from .floor_contact import floor_energy, floor_energy_at
from .joint_axes import axis_energy, axis_energy_at
from .launch import ENERGY_BLOCK, is_cuda
from .springs import spring_energy, spring_energy_at

wp.set_module_options(MODULE_OPTIONS)



@wp.kernel
def hand_energy(
    n_tets: int,
    n_springs: int,
    n_axes: int,
    n_floor: int,
    x: wp.array(dtype=wp.vec3d),
    body_com: wp.array(dtype=wp.vec3d),
    body_rot: wp.array(dtype=wp.mat33d),
    tets: wp.array(dtype=wp.vec4i),
    dm_inv: wp.array(dtype=wp.mat33d),
    rest_volume: wp.array(dtype=wp.float64),
    mu: wp.float64,
    lam: wp.float64,
    kind_a: wp.array(dtype=int),
    index_a: wp.array(dtype=int),
    local_a: wp.array(dtype=wp.vec3d),
    kind_b: wp.array(dtype=int),
    index_b: wp.array(dtype=int),
    local_b: wp.array(dtype=wp.vec3d),
    spring_stiffness: wp.array(dtype=wp.float64),
    axis_body_a: wp.array(dtype=int),
    axis_a: wp.array(dtype=wp.vec3d),
    axis_body_b: wp.array(dtype=int),
    axis_b: wp.array(dtype=wp.vec3d),
    axis_target: wp.array(dtype=wp.float64),
    axis_stiffness: wp.array(dtype=wp.float64),
    one_sided: wp.array(dtype=int),
    sample_body: wp.array(dtype=int),
    sample_local: wp.array(dtype=wp.vec3d),
    floor_stiffness: wp.array(dtype=wp.float64),
    floor_friction: wp.array(dtype=wp.float64),
    normal_force: wp.array(dtype=wp.float64),
    anchor: wp.array(dtype=wp.vec3d),
    floor: wp.float64,
    eps: wp.float64,
    energy_out: wp.array(dtype=wp.float64),
):
    """Add the energy (J) of every tet, spring, axis term and floor sample to ``energy_out[0]``
    (``wp.launch_tiled``, see :func:`launch_hand_energy`)."""
    block, lane = wp.tid()
    i = block * wp.block_dim() + lane
    e = wp.float64(0.0)
    if i < n_tets:
        e = tet_energy_at(i, x, tets, dm_inv, rest_volume, mu, lam)
    else:
        i -= n_tets
        if i < n_springs:
            e = spring_energy_at(i, kind_a, index_a, local_a, kind_b, index_b, local_b, spring_stiffness, x, body_com, body_rot)
        else:
            i -= n_springs
            if i < n_axes:
                e = axis_energy_at(i, axis_body_a, axis_a, axis_body_b, axis_b, axis_target, axis_stiffness, one_sided, body_rot)
            else:
                i -= n_axes
                if i < n_floor:
                    e = floor_energy_at(
                        i, sample_body, sample_local, floor_stiffness, floor_friction, normal_force, anchor, body_com, body_rot, floor, eps
                    )
    total = wp.tile_sum(wp.tile(e, preserve_type=True))[0]
    if lane == 0:
        wp.atomic_add(energy_out, 0, total)


def launch_hand_energy(
    counts: tuple[int, int, int, int],
    state: Sequence,
    tets: Sequence,
    springs: Sequence,
    axes: Sequence,
    samples: Sequence,
    floor_height: float,
    eps: float,
    energy_out: wp.array,
    device,
) -> None:
    """Add the hand's energy to ``energy_out`` for ``counts`` = (tets, springs, axis terms, floor
    samples): ``state`` = (x, com, rot), and each term's arrays as its own energy kernel takes them
    (``samples`` with the floor's height and the friction's ``eps``). On CUDA one launch of
    :func:`hand_energy`, on the CPU the four terms' kernels (module docstring)."""
    if is_cuda(device):
        blocks = (sum(counts) + ENERGY_BLOCK - 1) // ENERGY_BLOCK
        inputs = [*counts, *state, *tets, *springs, *axes, *samples, floor_height, eps, energy_out]
        wp.launch_tiled(hand_energy, dim=[blocks], inputs=inputs, block_dim=ENERGY_BLOCK, device=device)
        return
    x, com, rot = state
    for kernel, n, args in (
        (tet_energy, counts[0], [x, *tets]),
        (spring_energy, counts[1], [*springs, x, com, rot]),
        (axis_energy, counts[2], [*axes, rot]),
        (floor_energy, counts[3], [*samples, com, rot, floor_height, eps]),
    ):
        if n:
            wp.launch(kernel, n, [*args, energy_out], device=device)

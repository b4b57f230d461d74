"""The hand's energy terms in one launch: elastic tets, springs, joint axes and limits, floor samples.

A line search evaluates the total energy once per trial; the terms' own kernels (``tet_energy``,
``spring_energy``, ``axis_energy``, ``floor_energy``) would be four launches, and on CUDA a launch costs
a few microseconds whatever it computes. Thread ``i`` takes tet ``i``, then spring, axis term and floor
sample in that order, so that with one thread per block the sum is added in the same order as by the
four kernels one after another. Each block sums its threads' terms before one atomic add (thousands of
atomic adds on one address are serialised). The solver uses it on CUDA only
(``softhand.sim.terms.fused_energy``).
"""

import warp as wp

from . import MODULE_OPTIONS
from .elasticity import tet_energy_at
from .floor_contact import floor_energy_at
from .joint_axes import axis_energy_at
from .springs import spring_energy_at

wp.set_module_options(MODULE_OPTIONS)


@wp.kernel
def hand_energy(
    # Model:
    n_tets: int,
    n_springs: int,
    n_axes: int,
    n_floor: int,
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
    floor: wp.float64,
    eps: wp.float64,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    normal_force_in: wp.array(dtype=wp.float64),
    anchor_in: wp.array(dtype=wp.vec3d),
    # Data out:
    energy_out: wp.array(dtype=wp.float64),
):
    """Add the energy (J) of every tet, spring, axis term and floor sample to ``energy_out[0]``
    (``wp.launch_tiled`` with a 1-D grid of blocks)."""
    block, lane = wp.tid()
    i = block * wp.block_dim() + lane
    e = wp.float64(0.0)
    if i < n_tets:
        e = tet_energy_at(i, x_in, tets, dm_inv, rest_volume, mu, lam)
    else:
        i -= n_tets
        if i < n_springs:
            e = spring_energy_at(i, kind_a, index_a, local_a, kind_b, index_b, local_b, spring_stiffness, x_in, body_com_in, body_rot_in)
        else:
            i -= n_springs
            if i < n_axes:
                e = axis_energy_at(i, axis_body_a, axis_a, axis_body_b, axis_b, axis_target, axis_stiffness, one_sided, body_rot_in)
            else:
                i -= n_axes
                if i < n_floor:
                    e = floor_energy_at(
                        i, sample_body, sample_local, floor_stiffness, floor_friction, normal_force_in, anchor_in, body_com_in, body_rot_in, floor, eps
                    )
    total = wp.tile_sum(wp.tile(e, preserve_type=True))[0]
    if lane == 0:
        wp.atomic_add(energy_out, 0, total)

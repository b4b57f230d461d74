"""The hand's total energy (kernels/hand_energy.py), in one launch and as the CPU launches it, against the terms' own kernels."""

import numpy as np
import pytest
import warp as wp

import softhand as sh
from softhand.kernels import elasticity, floor_contact, hand_energy, joint_axes, springs

DEV = "cpu"


def test_one_launch_sums_every_term_of_the_hand_and_the_floor(hand):
    box = sh.Box(half_extents=(0.02, 0.02, 0.02), mass=0.05, position=(0.0, 0.019, -0.12))  # 1 mm into the floor
    solver = sh.Simulator(hand, objects=[box], device=DEV)._solver
    rng = np.random.default_rng(0)
    solver.x.assign(solver.x.numpy() + rng.normal(scale=1e-3, size=(solver.n_nodes, 3)))
    solver.com.assign(solver.com.numpy() + rng.normal(scale=1e-3, size=(solver.n_bodies, 3)))
    solver.samples.floor_force.assign(np.full(solver.n_samples, 0.5))  # lagged normal forces (N), so friction counts
    solver.samples.floor_anchor.assign(solver.samples.floor_anchor.numpy() + [2e-4, 0.0, 0.0])
    x, com, rot = solver.x, solver.com, solver.rot
    m, sp = solver.model, solver.springs
    spring_arrays = [sp[k] for k in ("kind_a", "index_a", "local_a", "kind_b", "index_b", "local_b", "stiffness")]
    tet_arrays = [solver.tets, solver.dm_inv, solver.rest_volume, m.mu, m.lam]
    terms = []
    for kernel, n, inputs in [
        (elasticity.tet_energy, len(m.tets), [x, *tet_arrays]),
        (springs.spring_energy, solver.n_springs, [*spring_arrays, x, com, rot]),
        (joint_axes.axis_energy, solver.n_axes, [*solver.axes, rot]),
        (floor_contact.floor_energy, solver.n_samples, [*solver.samples, com, rot, solver.floor_height, solver.friction_eps]),
    ]:
        out = wp.zeros(1, dtype=wp.float64, device=DEV)
        wp.launch(kernel, n, [*inputs, out], device=DEV)
        terms.append(out.numpy()[0])
    assert all(t > 0.0 for t in terms), terms
    counts = (len(m.tets), solver.n_springs, solver.n_axes, solver.n_samples)
    inputs = [x, com, rot, *tet_arrays, *spring_arrays, *solver.axes, *solver.samples, solver.floor_height, solver.friction_eps]

    def one_launch(counts):  # CUDA's path, a thread per block here
        total = wp.zeros(1, dtype=wp.float64, device=DEV)
        wp.launch_tiled(hand_energy.hand_energy, dim=[sum(counts)], inputs=[*counts, *inputs, total], block_dim=1, device=DEV)
        return total.numpy()[0]

    def launched(counts):  # the CPU's path
        total = wp.zeros(1, dtype=wp.float64, device=DEV)
        hand_energy.launch_hand_energy(counts, (x, com, rot), tet_arrays, spring_arrays, solver.axes, solver.samples,
                                       solver.floor_height, solver.friction_eps, total, DEV)  # fmt: skip
        return total.numpy()[0]

    assert one_launch(counts) == pytest.approx(sum(terms), rel=1e-13)
    assert launched(counts) == pytest.approx(sum(terms), rel=1e-13)
    floorless = (*counts[:3], 0)
    assert one_launch(floorless) == pytest.approx(sum(terms[:3]), rel=1e-13)
    assert launched(floorless) == pytest.approx(sum(terms[:3]), rel=1e-13)

"""The hand's total energy in one launch (kernels/hand_energy.py, CUDA's path) against the four terms'
own kernels (the CPU's path), through the solver's terms."""

import numpy as np
import pytest
import warp as wp

import softhand as sh
from softhand.sim.terms import fused_energy
from softhand.sim.terms.fused_energy import FUSED, FusedHandEnergy

DEV = "cpu"


def test_one_launch_sums_every_term_of_the_hand_and_the_floor(hand, monkeypatch):
    box = sh.Box(half_extents=(0.02, 0.02, 0.02), mass=0.05, position=(0.0, 0.019, -0.12))  # 1 mm into the floor
    sim = sh.Simulator(hand, objects=[box], device=DEV)
    solver, s = sim._solver, sim._state
    rng = np.random.default_rng(0)
    s.x.assign(s.x.numpy() + rng.normal(scale=1e-3, size=(solver.n_nodes, 3)))
    s.com.assign(s.com.numpy() + rng.normal(scale=1e-3, size=(solver.n_bodies, 3)))
    floor = solver.term("floor")
    lag = s.lagged["floor"]
    lag.force.assign(np.full(floor.count, 0.5))  # lagged normal forces (N), so friction counts
    lag.anchor.assign(lag.anchor.numpy() + [2e-4, 0.0, 0.0])
    state = (s.x, s.com, s.rot, s.lagged, wp.ones(1, dtype=int, device=DEV))  # one world, active
    fused = solver.terms[: len(FUSED)]
    assert tuple(type(t) for t in fused) == FUSED
    terms = []
    for t in fused:
        out = wp.zeros(1, dtype=wp.float64, device=DEV)
        t.add_energy(*state, out)
        terms.append(out.numpy()[0])
    assert all(e > 0.0 for e in terms), terms
    counts = [t.count for t in fused]
    monkeypatch.setattr(fused_energy, "ENERGY_BLOCK", 1)  # the CPU runs each block of a tiled launch as one thread
    one = FusedHandEnergy(fused)

    def one_launch(counts):  # CUDA's path (FusedHandEnergy.add_energy), a block per element here
        one.counts = counts
        total = wp.zeros(1, dtype=wp.float64, device=DEV)
        one.add_energy(*state, total)
        return total.numpy()[0]

    assert one_launch(counts) == pytest.approx(sum(terms), rel=1e-13)
    assert one_launch([*counts[:3], 0]) == pytest.approx(sum(terms[:3]), rel=1e-13)

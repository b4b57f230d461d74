"""The hand's four per-element terms (tets, springs, joint axes, floor) summed in one launch on CUDA.

A line search evaluates the total energy once per trial; on CUDA a launch costs a few microseconds
whatever it computes, so the four terms' energies there are one launch of ``kernels.hand_energy``
(each block sums its threads' terms before one atomic add, so the order of the sum varies with the
blocks' timing). The CPU, where launches cost little, runs each term's own kernel in list order.
"""

from __future__ import annotations

import warp as wp

from softhand.kernels import hand_energy
from softhand.kernels.launch import ENERGY_BLOCK, is_cuda
from softhand.sim.terms.base import EnergyTerm
from softhand.sim.terms.elastic import ElasticTets
from softhand.sim.terms.floor import FloorContact
from softhand.sim.terms.joint_axes import JointAxisTerms
from softhand.sim.terms.springs import Springs

FUSED = (ElasticTets, Springs, JointAxisTerms, FloorContact)
"""The terms the one launch sums, in its order."""


class FusedHandEnergy(EnergyTerm):
    """The energy of the :data:`FUSED` terms in one launch (its other hooks are the terms' own)."""

    name = "hand_energy"

    def __init__(self, terms: list[EnergyTerm]) -> None:
        self.terms = terms
        self.counts = [t.count for t in terms]
        self.device = terms[0].ctx.device

    def energy_inputs(self) -> list:
        """The four terms' model arrays and constants in the kernel's order."""
        return [a for t in self.terms for a in t.energy_inputs()]

    def add_energy(self, x, com, rot, lagged, active, energy_out) -> None:
        blocks = (sum(self.counts) + ENERGY_BLOCK - 1) // ENERGY_BLOCK
        inputs = [*self.counts, *self.energy_inputs(), x, com, rot, *lagged[self.terms[3].name], energy_out]
        wp.launch_tiled(hand_energy.hand_energy, dim=[blocks], inputs=inputs, block_dim=ENERGY_BLOCK, device=self.device)


def energy_terms(terms: list[EnergyTerm], device, worlds: int) -> list[EnergyTerm]:
    """What adds the total energy on ``device``: on CUDA, for one world, the :data:`FUSED` terms (the
    first four of ``terms``) as one :class:`FusedHandEnergy`, then the rest; on the CPU, and for a
    batch of worlds (whose launches are long enough for a launch's cost not to count), ``terms``
    themselves."""
    if not is_cuda(device) or worlds > 1:
        return terms
    n = len(FUSED)
    if tuple(type(t) for t in terms[:n]) != FUSED:
        raise ValueError(f"terms: the first {n} must be {', '.join(c.__name__ for c in FUSED)}")
    return [FusedHandEnergy(terms[:n]), *terms[n:]]

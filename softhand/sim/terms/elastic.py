"""The skin's hyperelastic tetrahedra (kernels/elasticity.py): stable Neo-Hookean energy of every tet."""

from __future__ import annotations

import numpy as np
import warp as wp

from softhand.kernels import elasticity
from softhand.sim.terms.base import EnergyTerm, TermContext, dense_blocks


class ElasticTets(EnergyTerm):
    """Every tet's elastic energy; its 4x4 Hessian blocks (the costliest of all) only when asked."""

    name = "tets"

    def __init__(self, ctx: TermContext) -> None:
        m = ctx.model
        self.ctx = ctx
        self.tets = wp.array(m.tets, dtype=wp.vec4i, device=ctx.device)
        self.dm_inv = wp.array(m.dm_inv, dtype=wp.mat33d, device=ctx.device)
        self.rest_volume = wp.array(m.rest_volume, dtype=wp.float64, device=ctx.device)
        self.count = len(m.tets)

    def energy_inputs(self) -> list:
        """The model's arrays as ``kernels.elasticity.tet_energy`` takes them."""
        return [self.tets, self.dm_inv, self.rest_volume, self.ctx.model.mu, self.ctx.model.lam]

    def hessian_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        return dense_blocks(self.ctx.model.tets)

    def add_energy(self, x, com, rot, lagged, energy_out) -> None:
        wp.launch(elasticity.tet_energy, self.count, [*self.energy_inputs(), x, energy_out], device=self.ctx.device)

    def add_gradient(self, x, com, rot, lagged, grad_out, with_hessian) -> None:
        if with_hessian:
            self.ctx.launch(elasticity.tet_gradient_hessian, self.count, [*self.energy_inputs(), x, 1, grad_out, self.hessian])
        else:
            self.ctx.launch(elasticity.tet_gradient, self.count, [*self.energy_inputs(), x, grad_out])

    def count_inverted(self, x, count_out: wp.array) -> None:
        """Add the tets of ``x`` with a non-positive volume to ``count_out[0]``."""
        wp.launch(elasticity.count_inverted, self.count, [self.tets, x, count_out], device=self.ctx.device)

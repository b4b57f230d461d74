"""The skin's hyperelastic tetrahedra (kernels/elasticity.py): stable Neo-Hookean energy of every tet."""

from __future__ import annotations

import numpy as np
import warp as wp

from softhand.kernels import elasticity
from softhand.sim.terms.base import EnergyTerm, TermContext, dense_blocks


class ElasticTets(EnergyTerm):
    """Every tet's elastic energy; its 4x4 Hessian blocks (the costliest of all) only when asked."""

    name = "tets"
    elastic = True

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

    def _model(self) -> list:
        return [*self.energy_inputs(), self.ctx.model.world_nodes]

    def hessian_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        return dense_blocks(self.ctx.model.tets)

    def add_energy(self, x, com, rot, lagged, active, energy_out) -> None:
        wp.launch(elasticity.tet_energy, self.count, [*self._model(), x, active, energy_out], device=self.ctx.device)

    def add_gradient(self, x, com, rot, lagged, active, hessian_due, grad_out) -> None:
        if hessian_due is not None:
            self.ctx.launch(elasticity.tet_gradient_hessian, self.count, [*self._model(), x, 1, active, hessian_due, grad_out, self.hessian])
        else:
            self.ctx.launch(elasticity.tet_gradient, self.count, [*self._model(), x, active, grad_out])

    def count_inverted(self, x, count_out: wp.array) -> None:
        """Add each world's tets of ``x`` with a non-positive volume to ``count_out[world]``."""
        wp.launch(elasticity.count_inverted, self.count, [self.tets, self.ctx.model.world_nodes, x, count_out], device=self.ctx.device)

"""The objects' surface samples on the floor plane (kernels/floor_contact.py): penalty and lagged friction."""

from __future__ import annotations

import numpy as np
import warp as wp

from softhand.kernels import floor_contact
from softhand.sim.arrays import FloorLag, ObjectSamples
from softhand.sim.terms.base import EnergyTerm, TermContext, dense_blocks


class FloorContact(EnergyTerm):
    """Every object sample against the floor ``y = ctx.floor_height``."""

    name = "floor"

    def __init__(self, ctx: TermContext, samples: ObjectSamples) -> None:
        self.ctx, self.samples = ctx, samples
        self.count = len(samples.body)

    def new_lag(self) -> FloorLag:
        d = self.ctx.device
        return FloorLag(wp.zeros(self.count, dtype=wp.float64, device=d), wp.zeros(self.count, dtype=wp.vec3d, device=d))

    def energy_inputs(self) -> list:
        """The model's arrays and constants as ``kernels.floor_contact.floor_energy`` takes them."""
        return [*self.samples, self.ctx.floor_height, self.ctx.friction_eps]

    def hessian_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        m = self.ctx.model
        t = m.n_nodes + 2 * m.sample_body
        return dense_blocks(np.stack([t, t + 1], axis=1))

    def add_energy(self, x, com, rot, lagged, active, energy_out) -> None:
        if self.count:
            inputs = [*self.energy_inputs(), self.ctx.model.world_bodies, *lagged[self.name], com, rot, active, energy_out]
            wp.launch(floor_contact.floor_energy, self.count, inputs, device=self.ctx.device)

    def add_gradient(self, x, com, rot, lagged, active, hessian_due, grad_out) -> None:
        if self.count:
            inputs = [*self.energy_inputs(), self.ctx.n_nodes, self.ctx.model.world_bodies, *lagged[self.name], com, rot, 1, active, grad_out, self.hessian]
            self.ctx.launch(floor_contact.floor_gradient_hessian, self.count, inputs)

    def update_lag(self, x, com, rot, lagged_in, lagged_out) -> None:
        if self.count:
            c, s = self.ctx, self.samples
            inputs = [*s.points, s.stiffness, c.floor_height, c.friction_eps, com, rot, *lagged_in[self.name], *lagged_out[self.name]]
            c.launch(floor_contact.floor_lag, self.count, inputs)

    def measure(self, x, com, rot, lagged, stats_out, lagged_valid) -> None:
        if self.count:
            c, s = self.ctx, self.samples
            inputs = [*s.points, s.stiffness, c.floor_height, c.model.world_bodies, com, rot, stats_out]
            wp.launch(floor_contact.floor_penetration, self.count, inputs, device=c.device)

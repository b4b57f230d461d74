"""Objects against each other (kernels/object_pair_contact.py): each object's surface samples against
every other object's shape, with penalty and lagged friction."""

from __future__ import annotations

import numpy as np
import warp as wp

from softhand.kernels import object_pair_contact
from softhand.sim.arrays import ContactLag, ObjectSamples
from softhand.sim.terms.base import EnergyTerm, TermContext, dense_blocks
from softhand.sim.terms.skin_contact import SkinObjectContact


class ObjectPairContact(EnergyTerm):
    """Every (sample of object A, object B) pair of the model (``HandModel.pair_sample/pair_object``)."""

    name = "object_pairs"

    def __init__(self, ctx: TermContext, samples: ObjectSamples, skin: SkinObjectContact) -> None:
        m, d = ctx.model, ctx.device
        self.ctx, self.samples = ctx, samples
        self.count = len(m.pair_sample)
        self.pairs = [
            wp.array(m.pair_sample, dtype=int, device=d), wp.array(m.pair_object, dtype=int, device=d),
            *samples.points, *skin.pairs.shapes[1:],
        ]  # fmt: skip
        self.friction = wp.array(m.pair_friction, dtype=wp.float64, device=d)

    def new_lag(self) -> ContactLag:
        return ContactLag.zeros(self.count, self.ctx.device)

    def _model(self) -> list:
        return [*self.pairs, self.samples.stiffness, self.friction, self.ctx.friction_eps]

    def hessian_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        # (A translation, A rotation, B translation, B rotation) squared, row-major.
        m = self.ctx.model
        ta = m.n_nodes + 2 * m.sample_body[m.pair_sample]
        tb = m.n_nodes + 2 * m.object_body[m.pair_object]
        return dense_blocks(np.stack([ta, ta + 1, tb, tb + 1], axis=1))

    def add_energy(self, x, com, rot, lagged, active, energy_out) -> None:
        inputs = [*self._model(), self.ctx.model.world_bodies, *lagged[self.name], com, rot, active, energy_out]
        self.ctx.launch(object_pair_contact.object_pair_energy, self.count, inputs)

    def add_gradient(self, x, com, rot, lagged, active, hessian_due, grad_out) -> None:
        inputs = [*self._model(), self.ctx.n_nodes, self.ctx.model.world_bodies, *lagged[self.name], com, rot, active, grad_out, self.hessian]
        self.ctx.launch(object_pair_contact.object_pair_gradient_hessian, self.count, inputs)

    def update_lag(self, x, com, rot, lagged_in, lagged_out) -> None:
        c, lag_in = self.ctx, lagged_in[self.name]
        inputs = [*self.pairs, self.samples.stiffness, c.friction_eps, com, rot, lag_in.force, lag_in.anchor, *lagged_out[self.name]]
        c.launch(object_pair_contact.object_pair_lag, self.count, inputs)

    def measure(self, x, com, rot, lagged, stats_out, lagged_valid) -> None:
        inputs = [*self.pairs, self.samples.stiffness, self.ctx.model.world_bodies, com, rot, stats_out]
        wp.launch(object_pair_contact.object_pair_penetration, self.count, inputs, device=self.ctx.device)

"""Skin nodes against the objects' shapes (kernels/object_contact.py): penalty and lagged friction."""

from __future__ import annotations

import numpy as np
import warp as wp

from softhand.kernels import object_contact
from softhand.sim.arrays import ContactLag, SkinObjectPairs
from softhand.sim.terms.base import EnergyTerm, TermContext, dense_blocks

ALLOWANCE_FRACTION = 0.5
"""How deep into an object (as a fraction of its half thickness) a skin node may go in one Newton step
or in the frame's first move (kernels.object_contact.contact_step_bound)."""


class SkinObjectContact(EnergyTerm):
    """Every skin surface node against every object: one (node, object) pair per thread."""

    name = "skin_objects"

    def __init__(self, ctx: TermContext) -> None:
        m, d = ctx.model, ctx.device
        self.ctx = ctx
        self.shape = (len(m.skin_nodes), m.world_objects)
        # Mesh objects' surfaces for the distance queries (kept alive with the term).
        self.meshes = [
            None if mesh is None
            else wp.Mesh(points=wp.array(mesh[0], dtype=wp.vec3, device=d), indices=wp.array(mesh[1].ravel(), dtype=int, device=d))
            for mesh in m.object_meshes
        ]  # fmt: skip
        self.pairs = SkinObjectPairs(
            wp.array(m.skin_nodes, dtype=int, device=d),
            wp.array(m.object_body, dtype=int, device=d),
            wp.array(m.object_shape_kind, dtype=int, device=d),
            ctx.vec3(m.object_shape_size),
            wp.array([0 if mesh is None else mesh.id for mesh in self.meshes], dtype=wp.uint64, device=d),
            ctx.vec3(-m.object_com_local),
            wp.array(m.object_friction, dtype=wp.float64, device=d),
        )
        self.allowance = wp.array(ALLOWANCE_FRACTION * m.object_thickness, dtype=wp.float64, device=d)

    def new_lag(self) -> ContactLag:
        return ContactLag.zeros(self.shape, self.ctx.device)

    def _model(self) -> list:
        return [*self.pairs, self.ctx.contact_stiffness, self.ctx.friction_eps]

    @property
    def _worlds(self) -> list[int]:
        """How a pair's kernel tells its world and its object's index (kernels.object_contact.pair_object)."""
        return [self.ctx.model.world_nodes, self.shape[1]]

    def hessian_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        # (node, object translation, object rotation) squared, row-major.
        m = self.ctx.model
        n_obj = self.shape[1]
        nodes = np.repeat(m.skin_nodes, n_obj)
        world = np.repeat(np.arange(len(m.skin_nodes)) // m.world_skin_nodes, n_obj)
        bodies = m.object_body[world * n_obj + np.tile(np.arange(n_obj), len(m.skin_nodes))]
        return dense_blocks(np.stack([nodes, m.n_nodes + 2 * bodies, m.n_nodes + 2 * bodies + 1], axis=1))

    def add_energy(self, x, com, rot, lagged, active, energy_out) -> None:
        self.ctx.launch(object_contact.contact_energy, self.shape, [*self._model(), *self._worlds, *lagged[self.name], x, com, rot, active, energy_out])

    def add_gradient(self, x, com, rot, lagged, active, hessian_due, grad_out) -> None:
        inputs = [*self._model(), self.ctx.n_nodes, *self._worlds, *lagged[self.name], x, com, rot, active, grad_out, self.hessian]
        self.ctx.launch(object_contact.contact_gradient_hessian, self.shape, inputs)

    def update_lag(self, x, com, rot, lagged_in, lagged_out) -> None:
        c, lag_in, lag_out = self.ctx, lagged_in[self.name], lagged_out[self.name]
        inputs = [*self.pairs.shapes, c.contact_stiffness, c.friction_eps, *self._worlds, x, com, rot, lag_in.force, lag_in.anchor, *lag_out]
        c.launch(object_contact.contact_lag, self.shape, inputs)

    def bound_step(self, x, com, rot, lagged, active, step, alpha_out) -> None:
        inputs = [*self.pairs.shapes, self.allowance, self.ctx.n_nodes, *self._worlds, x, com, rot, step, active, alpha_out]
        self.ctx.launch(object_contact.contact_step_bound, self.shape, inputs)

    def measure(self, x, com, rot, lagged, stats_out, lagged_valid) -> None:
        c = self.ctx
        inputs = [*self.pairs.shapes, c.contact_stiffness, *self._worlds, x, com, rot, stats_out]
        wp.launch(object_contact.contact_penetration, self.shape, inputs, device=c.device)

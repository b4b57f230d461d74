"""The objects' surface samples against the skin's triangles (kernels/sample_contact.py): what keeps an
object's edges and corners out of the skin, which the skin nodes' contact alone does not see."""

from __future__ import annotations

import numpy as np
import warp as wp

from softhand.kernels import sample_contact
from softhand.sim.arrays import ObjectSamples, SampleLag
from softhand.sim.terms.base import EnergyTerm, TermContext
from softhand.sim.terms.skin_contact import SkinObjectContact

SAMPLE_MARGIN = 0.03
"""m: an object sample looks for a skin triangle this close at the start of a frame (its contact and
friction act only once it is below the triangle; the step bound acts from this far: 2.7 m/s of
relative speed per 1/90 s frame)."""


class SampleContact(EnergyTerm):
    """Every object sample against the skin triangle nearest it at the frame's start. The triangle
    changes from frame to frame, so its blocks go straight into the matrix (:meth:`add_to_matrix`),
    whose pattern holds every object's rows and the skin nodes' already (``SkinObjectContact``)."""

    name = "object_samples"

    def __init__(self, ctx: TermContext, samples: ObjectSamples, skin: SkinObjectContact) -> None:
        m, d = ctx.model, ctx.device
        self.ctx, self.samples, self.skin = ctx, samples, skin
        self.count = len(samples.body)
        # The faces around each skin node, for the search of the nearest triangle.
        faces = m.surface_faces
        owner = np.searchsorted(m.skin_nodes, faces).ravel()
        order = np.argsort(owner, kind="stable")
        counts = np.bincount(owner, minlength=len(m.skin_nodes))
        self.node_face_offsets = wp.array(np.concatenate([[0], np.cumsum(counts)]), dtype=int, device=d)
        self.node_faces = wp.array((order // 3).astype(np.int32), dtype=int, device=d)
        self.faces = wp.array(faces, dtype=wp.vec3i, device=d)
        # A per-world flag that is 0 in every world (no blocks rebuilt), made here: CUDA refuses an
        # allocation inside the captured frame's conditional bodies, where add_to_matrix runs.
        self.no_world = wp.zeros(m.worlds, dtype=int, device=d)

    def new_lag(self) -> SampleLag:
        d, n = self.ctx.device, self.count
        return SampleLag(
            wp.zeros(n, dtype=int, device=d), wp.zeros(n, dtype=wp.vec3d, device=d), wp.zeros(n, dtype=wp.vec3d, device=d),
            wp.zeros(n, dtype=wp.float64, device=d), wp.zeros(n, dtype=wp.vec3d, device=d),
        )  # fmt: skip

    def _model(self) -> list:
        c = self.ctx
        return [*self.samples.points, self.faces, self.samples.friction, c.contact_stiffness, c.friction_eps]

    def add_energy(self, x, com, rot, lagged, active, energy_out) -> None:
        inputs = [*self._model(), self.ctx.model.world_bodies, *lagged[self.name], x, com, rot, active, energy_out]
        self.ctx.launch(sample_contact.sample_energy, self.count, inputs)

    def add_to_matrix(self, x, com, rot, lagged, active, hessian_due, grad_out, matrix) -> None:
        due = self.no_world if hessian_due is None else hessian_due
        inputs = [
            *self._model(), self.ctx.n_nodes, self.ctx.model.world_bodies, *lagged[self.name], x, com, rot, active, due,
            matrix.offsets, matrix.columns, grad_out, matrix.values,
        ]  # fmt: skip
        self.ctx.launch(sample_contact.sample_gradient_hessian, self.count, inputs)

    def update_lag(self, x, com, rot, lagged_in, lagged_out) -> None:
        c, lag_in = self.ctx, lagged_in[self.name]
        inputs = [
            *self.samples.points, self.skin.pairs.nodes, self.node_face_offsets, self.node_faces, self.faces,
            SAMPLE_MARGIN, c.contact_stiffness, c.friction_eps, c.model.world_bodies, c.model.world_skin_nodes, x, com, rot,
            lag_in.face, lag_in.weights, lag_in.force, lag_in.anchor, *lagged_out[self.name],
        ]  # fmt: skip
        c.launch(sample_contact.sample_lag, self.count, inputs)

    def bound_step(self, x, com, rot, lagged, active, step, alpha_out) -> None:
        inputs = [
            *self.samples.points, self.faces, self.ctx.model.world_bodies, self.skin.allowance, self.ctx.n_nodes,
            *lagged[self.name].triangle, x, com, rot, step, active, alpha_out,
        ]  # fmt: skip
        self.ctx.launch(sample_contact.sample_step_bound, self.count, inputs)

    def measure(self, x, com, rot, lagged, stats_out, lagged_valid) -> None:
        if lagged_valid:
            c = self.ctx
            inputs = [*self.samples.points, self.faces, c.contact_stiffness, c.model.world_bodies, *lagged[self.name].triangle, x, com, rot, stats_out]
            wp.launch(sample_contact.sample_penetration, self.count, inputs, device=c.device)

"""The joints' hinge axes and limits (kernels/joint_axes.py): penalties on dot products of body axes."""

from __future__ import annotations

import numpy as np
import warp as wp

from softhand.kernels import joint_axes
from softhand.sim.arrays import JointAxes
from softhand.sim.terms.base import EnergyTerm, TermContext, dense_blocks


class JointAxisTerms(EnergyTerm):
    """Every axis term: two-sided ones keep a hinge's axis, one-sided ones are its limits."""

    name = "axes"

    def __init__(self, ctx: TermContext) -> None:
        a, d = ctx.model.axes, ctx.device
        self.ctx = ctx
        self.axes = JointAxes(
            wp.array(a.body_a, dtype=int, device=d),
            ctx.vec3(a.axis_a),
            wp.array(a.body_b, dtype=int, device=d),
            ctx.vec3(a.axis_b),
            wp.array(a.target, dtype=wp.float64, device=d),
            wp.array(a.stiffness, dtype=wp.float64, device=d),
            wp.array(a.one_sided, dtype=int, device=d),
        )
        self.count = len(a.stiffness)

    def energy_inputs(self) -> list:
        """The model's arrays as ``kernels.joint_axes.axis_energy`` takes them."""
        return list(self.axes)

    def hessian_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        m = self.ctx.model
        ra = m.n_nodes + 2 * m.axes.body_a + 1
        rb = m.n_nodes + 2 * m.axes.body_b + 1
        return dense_blocks(np.stack([ra, rb], axis=1))

    def add_energy(self, x, com, rot, lagged, active, energy_out) -> None:
        wp.launch(joint_axes.axis_energy, self.count, [*self.axes, self.ctx.model.world_bodies, rot, active, energy_out], device=self.ctx.device)

    def add_gradient(self, x, com, rot, lagged, active, hessian_due, grad_out) -> None:
        inputs = [*self.axes, self.ctx.n_nodes, self.ctx.model.world_bodies, rot, 1, active, grad_out, self.hessian]
        self.ctx.launch(joint_axes.axis_gradient_hessian, self.count, inputs)

"""Zero-length springs (kernels/springs.py): skin-bone coupling, the bones' inertia and the tracking of
the target pose, all one kind of term between nodes, body points, body axes and fixed targets."""

from __future__ import annotations

import numpy as np
import warp as wp

from softhand.kernels import springs
from softhand.sim.terms.base import EnergyTerm, TermContext

ARRAYS = ("kind_a", "index_a", "local_a", "kind_b", "index_b", "local_b", "stiffness")
"""The spring arrays in the order the kernels take them."""


class Springs(EnergyTerm):
    """Every spring of the model. The fixed ends of the inertia and tracking springs (:attr:`targets`)
    are the frame's own data, not the model's: each frame's start writes them from the state it starts
    from (inertial targets) and from the control (bone targets)."""

    name = "springs"

    def __init__(self, ctx: TermContext) -> None:
        s, d = ctx.model.springs, ctx.device
        self.ctx = ctx
        self.arrays = {
            k: ctx.vec3(s[k]) if k.startswith("local") else wp.array(s[k], dtype=wp.float64 if k == "stiffness" else int, device=d)
            for k in ARRAYS
        }
        offsets, self.n_blocks = springs.hessian_offsets(s["kind_a"], s["kind_b"])
        self.hess_offset = wp.array(offsets, dtype=int, device=d)
        self.count = len(s["stiffness"])

    @property
    def targets(self) -> wp.array:
        """The springs' second ends (m, or unit axes for BODY_VECTOR springs): rows of fixed targets."""
        return self.arrays["local_b"]

    def energy_inputs(self) -> list:
        """The model's arrays as ``kernels.springs.spring_energy`` takes them."""
        return [self.arrays[k] for k in ARRAYS]

    def hessian_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        a, d = self.arrays, self.ctx.device
        rows = wp.zeros(self.n_blocks, dtype=int, device=d)
        cols = wp.zeros(self.n_blocks, dtype=int, device=d)
        wp.launch(
            springs.spring_pattern,
            self.count,
            [a["kind_a"], a["index_a"], a["kind_b"], a["index_b"], self.hess_offset, self.ctx.n_nodes, rows, cols],
            device=d,
        )
        return rows.numpy(), cols.numpy()

    def add_energy(self, x, com, rot, lagged, active, energy_out) -> None:
        wp.launch(springs.spring_energy, self.count, [*self.energy_inputs(), *self.ctx.world_sizes, x, com, rot, active, energy_out], device=self.ctx.device)

    def add_gradient(self, x, com, rot, lagged, active, hessian_due, grad_out) -> None:
        inputs = [*self.energy_inputs(), self.hess_offset, self.ctx.n_nodes, *self.ctx.world_sizes, x, com, rot, 1, active, grad_out, self.hessian]
        self.ctx.launch(springs.spring_gradient_hessian, self.count, inputs)

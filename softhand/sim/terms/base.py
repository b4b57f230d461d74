"""What an energy term of the implicit step is to the solver: the interface every term implements.

A term owns its device arrays, the sparsity pattern of the Hessian blocks its kernel writes, and its
launches. The solver holds a list of terms and calls each hook on all of them in list order (the order
fixes how floating-point sums accumulate, so it is part of the result); a term leaves out the hooks it
has no use for. Adding a term is its kernels file, its class here, and one line in :func:`build_terms`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import warp as wp

from softhand.sim.arrays import ArrayGroup
from softhand.sim.model import HandModel


@dataclass(frozen=True)
class TermContext:
    """What every term is built with.

    Attributes:
        model: the hand and scene (host arrays, never written while stepping).
        device: where the arrays live and the kernels run.
        block: threads per block of the per-element kernels (``kernels.launch.element_block``).
        floor_height: m, the floor plane's height (y).
        friction_eps: m, the slip below which friction sticks (kernels/friction.py).
        contact_stiffness: N/m, the skin-object penalty stiffness.
    """

    model: HandModel
    device: wp.context.Device
    block: int
    floor_height: float
    friction_eps: float
    contact_stiffness: float

    @property
    def n_nodes(self) -> int:
        """Skin nodes (of every world): the first block rows of the unknowns; body b's rows are
        ``n_nodes + 2 b`` (+1)."""
        return self.model.n_nodes

    @property
    def world_sizes(self) -> list[int]:
        """``[world_nodes, world_bodies]``: how the kernels tell an element's world (kernels/worlds.py)."""
        return [self.model.world_nodes, self.model.world_bodies]

    def vec3(self, values) -> wp.array:
        """``values`` (..., 3) as a ``wp.vec3d`` array on the device."""
        return wp.array(np.asarray(values, dtype=np.float64).reshape(-1, 3), dtype=wp.vec3d, device=self.device)

    def launch(self, kernel, dim, inputs: list) -> None:
        """A per-element launch with the context's block size."""
        wp.launch(kernel, dim, inputs, device=self.device, block_dim=self.block)


NO_BLOCKS = (np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int32))


def dense_blocks(slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Block rows and columns of each element's dense k x k Hessian, row-major, for ``slots`` (n, k):
    the unknown blocks each element couples."""
    k = slots.shape[1]
    return np.repeat(slots, k, axis=1).ravel(), np.tile(slots, (1, k)).ravel()


class EnergyTerm:
    """One term of the step's energy. Every hook is a no-op here; a term overrides the ones it needs.

    ``x``, ``com``, ``rot`` are the positions a hook reads: skin nodes (m, ``wp.vec3d``), body centres
    of mass (m) and rotations (``wp.mat33d``). ``lagged`` is the state's lagged arrays by term name
    (:attr:`softhand.sim.step_state.StepState.lagged`); a term reads its own, ``lagged[self.name]``.
    The model may hold a batch of worlds (:func:`softhand.sim.batch.stack_models`): per-world outputs
    (energies, step lengths, contact figures) have an entry per world, and ``active`` (an int per
    world) says which worlds a hook works in; the others take no work.
    """

    name = "term"
    hessian: wp.array | None = None
    """The term's slice of the solver's Hessian blocks, in the order of :meth:`hessian_pattern`."""
    elastic = False
    """True for the skin's elasticity, whose blocks a rebuild forced by contacts may keep from an
    earlier iteration or frame (``kernels.newton.ELASTIC_DUE``): its ``add_gradient`` gets that row as
    ``hessian_due``."""

    def new_lag(self) -> ArrayGroup | None:
        """Zeroed arrays for what the term carries from one frame to the next (a state holds them), or None."""
        return None

    def hessian_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """Block rows and columns of the Hessian blocks its kernel writes into :attr:`hessian`."""
        return NO_BLOCKS

    def add_energy(self, x, com, rot, lagged: Mapping[str, ArrayGroup], active: wp.array, energy_out: wp.array) -> None:
        """Add the term's energy (J) in each world to ``energy_out[world]``."""

    def add_gradient(self, x, com, rot, lagged: Mapping[str, ArrayGroup], active: wp.array, hessian_due: wp.array | None, grad_out: wp.array) -> None:
        """Add its gradient to ``grad_out`` and write its blocks into :attr:`hessian`; a term whose
        blocks are costly writes them only in the worlds ``hessian_due`` (an int per world; None: in none)."""

    def add_to_matrix(
        self, x, com, rot, lagged: Mapping[str, ArrayGroup], active: wp.array, hessian_due: wp.array | None, grad_out: wp.array, matrix
    ) -> None:
        """For a term whose pattern changes from frame to frame: add its gradient to ``grad_out`` and,
        in the worlds ``hessian_due`` (None: in none), its blocks straight into ``matrix`` (whose
        pattern holds them already)."""

    def update_lag(self, x, com, rot, lagged_in: Mapping[str, ArrayGroup], lagged_out: Mapping[str, ArrayGroup]) -> None:
        """At a frame's start, from the state it starts from (positions and ``lagged_in``): what the
        term keeps fixed over the frame, such as contact normal forces and friction anchors, into
        ``lagged_out``."""

    def bound_step(self, x, com, rot, lagged: Mapping[str, ArrayGroup], active: wp.array, step: wp.array, alpha_out: wp.array) -> None:
        """Lower each world's ``alpha_out[world]`` so that ``x + alpha step`` keeps the term's contacts
        from passing through."""

    def measure(self, x, com, rot, lagged: Mapping[str, ArrayGroup], stats_out: wp.array, lagged_valid: bool) -> None:
        """Add its contact figures (``kernels.object_contact.N_CONTACT_STATS``) to each world's row of
        ``stats_out`` (worlds, N_CONTACT_STATS); a term that needs its lagged data does so only where
        ``lagged_valid``."""

    def forget(self, lagged: Mapping[str, ArrayGroup]) -> None:
        """Drop what it lagged (after a reset or a re-placement of the hand): with no lagged normal
        force, the next frame anchors each contact afresh where it is."""
        if self.name in lagged:
            lagged[self.name].force.zero_()

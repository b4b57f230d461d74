"""``Control``: what drives a simulation from outside, the bone targets of the tracking springs."""

from __future__ import annotations

import numpy as np
import warp as wp

from softhand.hand.anthropometry import N_BONES


class Control:
    """The target pose as the tracking springs use it: each bone's target centre of mass and its target
    axes (the columns of its target rotation), on the device. A step reads it at its start
    (:meth:`NewtonSolver.step <softhand.sim.solver.NewtonSolver.step>`); :meth:`set` writes it.

    Args:
        device: where the arrays live.
        worlds: the worlds of a batch (each world's bones after the last world's).
    """

    def __init__(self, device, worlds: int = 1) -> None:
        self.bone_com = wp.zeros(worlds * N_BONES, dtype=wp.vec3d, device=device)
        """(worlds N_BONES,) m, the bones' target centres of mass."""
        self.bone_axes = wp.zeros(3 * worlds * N_BONES, dtype=wp.vec3d, device=device)
        """(3 worlds N_BONES,) their target axes, bone by bone."""

    def set(self, com: np.ndarray, rotations: np.ndarray) -> None:
        """Targets from each bone's centre of mass ``com`` (worlds N_BONES, 3), m, and rotation
        ``rotations`` (worlds N_BONES, 3, 3)."""
        axes = np.transpose(rotations, (0, 2, 1)).reshape(-1, 3)  # R e_k for k = 0, 1, 2 (columns of R)
        self.bone_com.assign(np.ascontiguousarray(com, dtype=np.float64))
        self.bone_axes.assign(np.ascontiguousarray(axes, dtype=np.float64))

    def arrays(self) -> dict[str, wp.array]:
        """Its arrays by the names a :class:`~softhand.sim.state.State` keeps them under."""
        return {"control_bone_com": self.bone_com, "control_bone_axes": self.bone_axes}

"""``Control``: what drives a simulation from outside, the bone targets of the tracking springs, and
``PoseTargets``, which writes them from poses on the device."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import warp as wp

from softhand.hand.anthropometry import N_BONES
from softhand.hand.kinematics import device_skeletons
from softhand.hand.model import Hand
from softhand.kernels.pose_targets import bone_targets


class Control:
    """The target pose as the tracking springs use it: each bone's target centre of mass and its target
    axes (the columns of its target rotation), on the device. A step reads it at its start
    (:meth:`NewtonSolver.step <softhand.sim.solver.NewtonSolver.step>`); :class:`PoseTargets` writes it from poses.

    Args:
        device: where the arrays live.
        worlds: the worlds of a batch (each world's bones after the last world's).
    """

    def __init__(self, device, worlds: int = 1) -> None:
        self.bone_com = wp.zeros(worlds * N_BONES, dtype=wp.vec3d, device=device)
        """(worlds N_BONES,) m, the bones' target centres of mass."""
        self.bone_axes = wp.zeros(3 * worlds * N_BONES, dtype=wp.vec3d, device=device)
        """(3 worlds N_BONES,) their target axes, bone by bone."""

    def arrays(self) -> dict[str, wp.array]:
        """Its arrays by the names a :class:`~softhand.sim.state.State` keeps them under."""
        return {"control_bone_com": self.bone_com, "control_bone_axes": self.bone_axes}


class PoseTargets:
    """Each world's forward kinematics on the device (``kernels.pose_targets.bone_targets``): poses in,
    a :class:`Control`'s targets out, in one launch for every world.

    Args:
        hands: the hand of each world (one skeleton layout: the same joint axes and DOFs; bone lengths
            may differ, as for :meth:`Hand.scaled <softhand.hand.model.Hand.scaled>`).
        joint_minus_com: (worlds, N_BONES, 3) m, each bone's joint minus its rest centre of mass.
        device: where the arrays live.
    """

    def __init__(self, hands: Sequence[Hand], joint_minus_com: np.ndarray, device) -> None:
        sk = hands[0].skeleton
        for k, h in enumerate(hands[1:], start=1):
            if not (np.array_equal(h.skeleton.dof_axes, sk.dof_axes) and np.array_equal(h.skeleton.dof_bones, sk.dof_bones)):
                raise ValueError(f"hand: world {k}'s skeleton has other joint axes or DOFs than world 0's; a batch's hands share one layout")
        W = len(hands)
        self._inputs = [
            *device_skeletons([h.skeleton for h in hands], device),
            wp.array(np.ascontiguousarray(joint_minus_com), dtype=wp.vec3d, device=device),
            wp.zeros((W, N_BONES), dtype=wp.mat33d, device=device),
            wp.zeros((W, N_BONES), dtype=wp.vec3d, device=device),
            wp.zeros((W, len(sk.dof_bones)), dtype=wp.vec3d, device=device),
        ]
        self._poses = wp.zeros((W, sk.n_dofs), dtype=wp.float64, device=device)
        self.device = device

    def write(self, q: np.ndarray, control: Control) -> None:
        """Set ``control``'s targets to the poses ``q`` (worlds, n_dofs), checked by the caller."""
        self._poses.assign(np.ascontiguousarray(q, dtype=np.float64))
        wp.launch(bone_targets, len(q), [self._poses, *self._inputs], [control.bone_com, control.bone_axes], device=self.device)

"""``Control``: what drives a simulation from outside, the bone targets of the tracking springs."""

from __future__ import annotations

import numpy as np
import warp as wp

from softhand.hand.anthropometry import N_BONES


class Control:
    """The target pose as the tracking springs use it, written only by :meth:`set`: each bone's target
    centre of mass and its target axes (the columns of its target rotation).

    The arrays are the tracking springs' anchor rows of the solver's spring targets (views, so a new
    target costs no launch inside the frame); the rest of that array is the frame's own inertial targets.

    Args:
        bone_com: (N_BONES,) ``wp.vec3d`` rows the bones' target centres go to.
        bone_axes: (3 N_BONES,) ``wp.vec3d`` rows their target axes go to.
    """

    def __init__(self, bone_com: wp.array, bone_axes: wp.array) -> None:
        if len(bone_com) != N_BONES or len(bone_axes) != 3 * N_BONES:
            raise ValueError(f"a control has {N_BONES} bone targets and {3 * N_BONES} axes, got {len(bone_com)} and {len(bone_axes)}")
        self.bone_com = bone_com
        self.bone_axes = bone_axes

    def set(self, com: np.ndarray, rotations: np.ndarray) -> None:
        """Targets from each bone's centre of mass ``com`` (N_BONES, 3), m, and rotation
        ``rotations`` (N_BONES, 3, 3)."""
        axes = np.transpose(rotations, (0, 2, 1)).reshape(-1, 3)  # R e_k for k = 0, 1, 2 (columns of R)
        self.bone_com.assign(np.ascontiguousarray(com, dtype=np.float64))
        self.bone_axes.assign(np.ascontiguousarray(axes, dtype=np.float64))

"""``StepState``: the device arrays of one simulation state, what a step reads (``state_in``) and
writes (``state_out``).

Skin node positions and velocities, body centres of mass, rotations and velocities (this frame's and
the last's, for the Newton start), the contact figures of the frame that produced it (which decide how
the next frame starts) and what each energy term lags from one frame to the next (contact normal
forces, normals and friction anchors). :class:`softhand.sim.state.State` is its copy on the host.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields

import numpy as np
import warp as wp

from softhand.kernels.newton import ELASTIC_STALE
from softhand.kernels.object_contact import N_CONTACT_STATS
from softhand.sim.arrays import ArrayGroup

MOTION = {
    "x": ("nodes", wp.vec3d), "v": ("nodes", wp.vec3d), "v_last": ("nodes", wp.vec3d),
    "com": ("bodies", wp.vec3d), "rot": ("bodies", wp.mat33d), "vel": ("bodies", wp.vec3d),
    "omega": ("bodies", wp.vec3d), "vel_last": ("bodies", wp.vec3d), "omega_last": ("bodies", wp.vec3d),
}  # fmt: skip
"""The motion arrays: name -> (what they are per, dtype). Positions in m, velocities in m/s and rad/s."""


class StepState:
    """One state on the device.

    Attributes:
        x, v, v_last: (n_nodes,) skin node positions, velocities and the frame before's velocities.
        com, rot, vel, omega, vel_last, omega_last: (n_bodies,) the same for the bodies (bones, then
            objects): centres of mass, rotations, linear and angular velocities.
        contact_stats: (worlds, N_CONTACT_STATS) each world's contact figures measured at the end of
            the frame.
        x_elastic, elastic_age: (n_nodes,) the skin node positions where the solver last computed the
            skin's elastic Hessian blocks on the way to this state, and (worlds,) how many Newton
            iterations ago (``kernels.newton.elastic_due``; ``ELASTIC_STALE`` when the next rebuild
            must recompute them).
        lagged: each energy term's lagged arrays by term name (``EnergyTerm.new_lag``).

    A state of a batch of worlds holds every world's nodes, then every world's bodies
    (kernels/worlds.py).
    """

    def __init__(self, n_nodes: int, n_bodies: int, worlds: int, lagged: Mapping[str, ArrayGroup], device) -> None:
        counts = {"nodes": n_nodes, "bodies": n_bodies}
        for name, (per, dtype) in MOTION.items():
            setattr(self, name, wp.zeros(counts[per], dtype=dtype, device=device))
        self.contact_stats = wp.zeros((worlds, N_CONTACT_STATS), dtype=wp.float64, device=device)
        self.x_elastic = wp.zeros(n_nodes, dtype=wp.vec3d, device=device)
        self.elastic_age = wp.full(worlds, ELASTIC_STALE, dtype=int, device=device)
        self.lagged = dict(lagged)

    def arrays(self) -> dict[str, wp.array]:
        """Every array by name: the motion's, ``contact_stats``, ``x_elastic``, ``elastic_age`` and
        ``{term}_lag_{field}``."""
        out = {name: getattr(self, name) for name in MOTION}
        out.update(contact_stats=self.contact_stats, x_elastic=self.x_elastic, elastic_age=self.elastic_age)
        for term, group in self.lagged.items():
            out.update({f"{term}_lag_{f.name}": getattr(group, f.name) for f in fields(group)})
        return out

    def place(self, x: np.ndarray, bodies: np.ndarray, com: np.ndarray, rot: np.ndarray) -> None:
        """Put the skin nodes at ``x`` (n_nodes, 3) m and the bodies ``bodies`` (indices) at ``com``
        (m) and ``rot`` (3x3), all at rest; the other bodies (objects) stay as they are. The next
        rebuild recomputes the skin's elastic blocks."""
        self.x.assign(np.ascontiguousarray(x, dtype=np.float64))
        self.elastic_age.fill_(ELASTIC_STALE)
        self.v.zero_()
        self.v_last.zero_()
        for a, values in ((self.com, com), (self.rot, rot), (self.vel, 0.0), (self.omega, 0.0), (self.vel_last, 0.0), (self.omega_last, 0.0)):
            host = a.numpy()
            host[bodies] = values
            a.assign(host)

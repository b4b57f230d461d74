"""The per-frame Newton solve of the incremental potential, on the device, as a fixed launch sequence.

One Newton iteration: gradient and SPD-projected Hessian blocks of every term, refilled into a BSR matrix
of fixed sparsity, a block-Jacobi preconditioned CG solve, and a backtracking line search on the total
energy. All decisions (CG convergence, step acceptance, Newton convergence) are made by kernels on
device-side scalars and looped with ``wp.capture_while``, so on CUDA the whole frame is one graph.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import warp as wp
import warp.sparse as wsp

from softhand.checks import integer, number
from softhand.kernels import (
    elasticity,
    floor_contact,
    hand_energy,
    integrator,
    joint_axes,
    launch,
    linalg,
    newton,
    object_contact,
    object_pair_contact,
    sample_contact,
    springs,
)
from softhand.sim.arrays import ContactLag, JointAxes, ObjectSamples, SampleLag, SkinObjectPairs
from softhand.sim.model import HandModel

SAMPLE_MARGIN = 0.03
"""m: an object sample looks for a skin triangle this close at the start of a frame (its contact and
friction act only once it is below the triangle; the step bound acts from this far: 2.7 m/s of
relative speed per 1/90 s frame)."""
CG_UNROLL = 3
"""CG iterations per pass of its device-side loop (kernels.linalg.BlockCG): fewer passes, fewer
conditional-node launches on CUDA (docs/performance.md, "Where the settings come from")."""
ALLOWANCE_FRACTION = 0.5
"""How deep into an object (as a fraction of its half thickness) a skin node may go in one Newton step
or in the frame's first move (kernels.object_contact.contact_step_bound)."""


@dataclass(frozen=True)
class SolverSettings:
    """Iteration budget and tolerances of one frame.

    Attributes:
        max_newton: Newton iterations per frame at most (the frames of contact starting or ending
            take up to 10 in the pinch; ``stats["converged"]`` is False for a frame that ran out).
        newton_tol: converged when the whole Newton step's infinity norm is below this (m; rotations
            count ``kernels.newton.ROTATION_SCALE`` m/rad, objects ``kernels.newton.OBJECT_SCALE`` times).
        max_cg: CG iterations per Newton iteration at most.
        cg_tol: CG stops at this relative residual.
        max_line_search: step halvings at most.
        hessian_period: the matrix (every term's Hessian, the preconditioner) is rebuilt on a frame's
            first Newton iteration and every ``hessian_period``-th after it; the iterations between
            reuse it with fresh gradients (the line search keeps every step a descent step), unless
            the last step was far from converged or the skin touched an object in the last frame
            (``kernels.newton.hessian_due``). 1 is plain Newton; the default 8 builds it once per
            frame in free motion (which takes 1-3 iterations), for the same iterations and residual.
        start_extrapolation: Newton starts at ``x + h (v + c (v - v_last))`` with this ``c`` in [0, 1]
            (``kernels.integrator.carried_step``): 1 keeps the last frame's acceleration, 0 only its
            velocity; after a frame with contacts it is 0 whatever this says. Smooth motion then often
            converges in one Newton iteration.
    """

    max_newton: int = 16
    newton_tol: float = 1e-4
    max_cg: int = 30
    cg_tol: float = 1e-2
    max_line_search: int = 10
    hessian_period: int = 8
    start_extrapolation: float = 1.0

    def __post_init__(self) -> None:
        for name in ("max_newton", "max_cg", "max_line_search", "hessian_period"):
            integer(name, getattr(self, name))
        for name in ("newton_tol", "cg_tol"):
            number(name, getattr(self, name), positive=True)
        if not 0.0 <= number("start_extrapolation", self.start_extrapolation) <= 1.0:
            raise ValueError(f"start_extrapolation must be a number in [0, 1], got {self.start_extrapolation!r}")


def _hessian_layout(model: HandModel, spring_arrays: dict, spring_blocks: int, device) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Block rows and columns of the Hessian blocks each term's kernel writes, by term, in the order
    the terms' blocks follow each other in ``hess_values`` (one place: the slices come from it)."""
    tets = model.tets
    tet_rows = np.repeat(tets, 4, axis=1).ravel()
    tet_cols = np.tile(tets, (1, 4)).ravel()
    n_springs = len(model.springs["stiffness"])
    rows = wp.zeros(spring_blocks, dtype=int, device=device)
    cols = wp.zeros(spring_blocks, dtype=int, device=device)
    wp.launch(
        springs.spring_pattern,
        n_springs,
        [
            spring_arrays["kind_a"], spring_arrays["index_a"], spring_arrays["kind_b"], spring_arrays["index_b"],
            spring_arrays["hess_offset"], model.n_nodes, rows, cols,
        ],
        device=device,
    )  # fmt: skip
    ra = model.n_nodes + 2 * model.axes.body_a + 1
    rb = model.n_nodes + 2 * model.axes.body_b + 1
    axis_rows = np.stack([ra, ra, rb, rb], axis=1).ravel()
    axis_cols = np.stack([ra, rb, ra, rb], axis=1).ravel()
    ft = model.n_nodes + 2 * model.sample_body
    floor_rows = np.stack([ft, ft, ft + 1, ft + 1], axis=1).ravel()
    floor_cols = np.stack([ft, ft + 1, ft, ft + 1], axis=1).ravel()
    # Skin node / object pairs: (node, object translation, object rotation) squared, row-major.
    nodes = np.repeat(model.skin_nodes, len(model.object_shape_kind)) if len(model.object_shape_kind) else np.zeros(0, int)
    bodies = np.tile(newton.N_BONES + np.arange(len(model.object_shape_kind)), len(model.skin_nodes))
    slots = np.stack([nodes, model.n_nodes + 2 * bodies, model.n_nodes + 2 * bodies + 1], axis=1)
    pair_rows = np.repeat(slots, 3, axis=1).ravel()
    pair_cols = np.tile(slots, (1, 3)).ravel()
    # Object sample / other object pairs: (A translation, A rotation, B translation, B rotation) squared.
    ta = model.n_nodes + 2 * model.sample_body[model.pair_sample]
    tb = model.n_nodes + 2 * (newton.N_BONES + model.pair_object)
    body_slots = np.stack([ta, ta + 1, tb, tb + 1], axis=1)
    object_rows = np.repeat(body_slots, 4, axis=1).ravel()
    object_cols = np.tile(body_slots, (1, 4)).ravel()
    return {
        "tets": (tet_rows, tet_cols),
        "springs": (rows.numpy(), cols.numpy()),
        "axes": (axis_rows, axis_cols),
        "floor": (floor_rows, floor_cols),
        "contact": (pair_rows, pair_cols),
        "object_pairs": (object_rows, object_cols),
    }


class NewtonSolver:
    """Device arrays and the launch sequence of one implicit frame for a :class:`HandModel`."""

    def __init__(
        self,
        model: HandModel,
        settings: SolverSettings,
        device: wp.context.Device,
        floor: float,
        friction_eps: float,
        contact_stiffness: float,
    ) -> None:
        self.model = model
        self.floor_height = float(floor)
        self.friction_eps = float(friction_eps)
        self.settings = settings
        self.device = device
        d = device
        n, nb = model.n_nodes, len(model.bodies.mass)
        self.n_nodes, self.n_bodies, self.n_blocks = n, nb, model.n_blocks

        def vec(a):
            return wp.array(np.asarray(a, dtype=np.float64).reshape(-1, 3), dtype=wp.vec3d, device=d)

        # State: current, previous frame, velocities, trial.
        self.x = vec(model.rest_positions)
        self.x_prev = vec(model.rest_positions)
        self.v = wp.zeros(n, dtype=wp.vec3d, device=d)
        bodies = model.bodies
        self.com = vec(bodies.rest_com)
        self.com_prev = vec(bodies.rest_com)
        self.rot = wp.array(bodies.rest_rot, dtype=wp.mat33d, device=d)
        self.rot_prev = wp.array(bodies.rest_rot, dtype=wp.mat33d, device=d)
        self.vel = vec(bodies.velocity)
        self.omega = vec(bodies.angular_velocity)
        # The frame before's velocities, for the Newton start (SolverSettings.start_extrapolation).
        self.v_last = wp.zeros_like(self.v)
        self.vel_last = wp.zeros_like(self.vel)
        self.omega_last = wp.zeros_like(self.omega)
        self.x_trial = wp.zeros_like(self.x)
        self.com_trial = wp.zeros_like(self.com)
        self.rot_trial = wp.zeros_like(self.rot)

        # Static data.
        self.tets = wp.array(model.tets, dtype=wp.vec4i, device=d)
        self.dm_inv = wp.array(model.dm_inv, dtype=wp.mat33d, device=d)
        self.rest_volume = wp.array(model.rest_volume, dtype=wp.float64, device=d)
        s = model.springs
        self.springs = {
            "kind_a": wp.array(s["kind_a"], dtype=int, device=d),
            "index_a": wp.array(s["index_a"], dtype=int, device=d),
            "local_a": vec(s["local_a"]),
            "kind_b": wp.array(s["kind_b"], dtype=int, device=d),
            "index_b": wp.array(s["index_b"], dtype=int, device=d),
            "local_b": vec(s["local_b"]),
            "stiffness": wp.array(s["stiffness"], dtype=wp.float64, device=d),
        }
        offsets, spring_blocks = springs.hessian_offsets(s["kind_a"], s["kind_b"])
        self.springs["hess_offset"] = wp.array(offsets, dtype=int, device=d)
        a = model.axes
        self.axes = JointAxes(
            wp.array(a.body_a, dtype=int, device=d),
            vec(a.axis_a),
            wp.array(a.body_b, dtype=int, device=d),
            vec(a.axis_b),
            wp.array(a.target, dtype=wp.float64, device=d),
            wp.array(a.stiffness, dtype=wp.float64, device=d),
            wp.array(a.one_sided, dtype=int, device=d),
        )
        axes_local = model.bodies.moment_axes.transpose(0, 2, 1).reshape(-1, 3)
        self.principal_axes = vec(axes_local)
        self.n_samples = len(model.sample_body)
        self.samples = ObjectSamples(
            wp.array(model.sample_body, dtype=int, device=d),
            vec(model.sample_local),
            wp.array(model.sample_stiffness, dtype=wp.float64, device=d),
            wp.array(model.sample_friction, dtype=wp.float64, device=d),
            wp.zeros(self.n_samples, dtype=wp.float64, device=d),
            wp.zeros(self.n_samples, dtype=wp.vec3d, device=d),
        )
        self.contact_stats = wp.zeros(object_contact.N_CONTACT_STATS, dtype=wp.float64, device=d)
        n_obj = len(model.object_shape_kind)
        self.n_skin = len(model.skin_nodes) if n_obj else 0
        self.n_objects = n_obj
        self.assume_contact()
        self.contact_stiffness = float(contact_stiffness)
        if n_obj:
            self.contact_allowance = wp.array(ALLOWANCE_FRACTION * model.object_thickness, dtype=wp.float64, device=d)
            shape = (self.n_skin, n_obj)
            # Mesh objects' surfaces for the skin's distance queries (kept alive with the solver).
            self.object_meshes = [
                None if m is None else wp.Mesh(points=wp.array(m[0], dtype=wp.vec3, device=d), indices=wp.array(m[1].ravel(), dtype=int, device=d))
                for m in model.object_meshes
            ]
            self.contact = SkinObjectPairs(
                wp.array(model.skin_nodes, dtype=int, device=d),
                wp.array(newton.N_BONES + np.arange(n_obj), dtype=int, device=d),
                wp.array(model.object_shape_kind, dtype=int, device=d),
                vec(model.object_shape_size),
                wp.array([0 if m is None else m.id for m in self.object_meshes], dtype=wp.uint64, device=d),
                vec(-model.object_com_local),
                wp.array(model.object_friction, dtype=wp.float64, device=d),
            )
            self.contact_lag = ContactLag(
                wp.zeros(shape, dtype=wp.float64, device=d),
                wp.zeros(shape, dtype=wp.vec3d, device=d),
                wp.zeros(shape, dtype=wp.vec3d, device=d),
            )
            # Object samples against skin triangles (kernels/sample_contact.py): faces around each skin node.
            faces = model.surface_faces
            local = np.searchsorted(model.skin_nodes, faces)
            owner = local.ravel()
            order = np.argsort(owner, kind="stable")
            counts = np.bincount(owner, minlength=self.n_skin)
            self.node_face_offsets = wp.array(np.concatenate([[0], np.cumsum(counts)]), dtype=int, device=d)
            self.node_faces = wp.array((order // 3).astype(np.int32), dtype=int, device=d)
            self.faces = wp.array(faces, dtype=wp.vec3i, device=d)
            self.sample_lag = SampleLag(
                wp.zeros(self.n_samples, dtype=int, device=d),
                wp.zeros(self.n_samples, dtype=wp.vec3d, device=d),
                wp.zeros(self.n_samples, dtype=wp.vec3d, device=d),
                wp.zeros(self.n_samples, dtype=wp.float64, device=d),
                wp.zeros(self.n_samples, dtype=wp.vec3d, device=d),
            )
        self.n_object_pairs = len(model.pair_sample)
        if self.n_object_pairs:
            self.object_pairs = [
                wp.array(model.pair_sample, dtype=int, device=d), wp.array(model.pair_object, dtype=int, device=d),
                *self.samples.points, *self.contact.shapes[1:],
            ]  # fmt: skip
            self.object_pair_friction = wp.array(model.pair_friction, dtype=wp.float64, device=d)
            self.object_pair_lag = ContactLag(
                wp.zeros(self.n_object_pairs, dtype=wp.float64, device=d),
                wp.zeros(self.n_object_pairs, dtype=wp.vec3d, device=d),
                wp.zeros(self.n_object_pairs, dtype=wp.vec3d, device=d),
            )
        self.body_damping = wp.array(model.body_damping, dtype=wp.float64, device=d)
        self.element_block = launch.element_block(d)

        # Linear system with a fixed sparsity pattern.
        self.n_springs = len(s["stiffness"])
        self.n_axes = len(a.stiffness)
        layout = _hessian_layout(model, self.springs, spring_blocks, d)
        sizes = [len(r) for r, _ in layout.values()]
        self.hess_values = wp.zeros(sum(sizes), dtype=wp.mat33d, device=d)
        ends = np.cumsum([0, *sizes])
        hess = {name: self.hess_values[int(a) : int(b)] if b > a else None for name, a, b in zip(layout, ends[:-1], ends[1:])}
        self.hess_tets, self.hess_springs, self.hess_axes = hess["tets"], hess["springs"], hess["axes"]
        self.hess_floor, self.hess_contact, self.hess_object_pairs = hess["floor"], hess["contact"], hess["object_pairs"]
        rows = np.concatenate([r for r, _ in layout.values()]).astype(np.int32)
        cols = np.concatenate([c for _, c in layout.values()]).astype(np.int32)
        # warp.sparse builds the pattern once; every iteration refills its values by a gather.
        self.matrix = wsp.bsr_zeros(self.n_blocks, self.n_blocks, wp.mat33d, device=d)
        wsp.bsr_set_from_triplets(
            self.matrix,
            wp.array(rows, dtype=int, device=d),
            wp.array(cols, dtype=int, device=d),
            self.hess_values,
            prune_numerical_zeros=False,
        )
        self.matrix.nnz_sync()
        nnz = self.matrix.nnz
        row_offsets = self.matrix.offsets.numpy()[: self.n_blocks + 1]
        dest_offsets, source_order, diag_index = linalg.refill_plan(rows, cols, row_offsets, self.matrix.columns.numpy()[:nnz])
        self.nnz = nnz
        self.dest_offsets = wp.array(dest_offsets, dtype=int, device=d)
        self.source_order = wp.array(source_order, dtype=int, device=d)
        self.diag_index = wp.array(diag_index, dtype=int, device=d)
        self.grad = wp.zeros(self.n_blocks, dtype=wp.vec3d, device=d)
        self.step = wp.zeros_like(self.grad)
        self.precond = wp.zeros(self.n_blocks, dtype=wp.mat33d, device=d)
        # CUDA threads per row: the rows of objects in contact scenes are ten times the hand's longest.
        self.gather_lanes = launch.lanes_for(int(np.diff(dest_offsets).max()), 12, 8, 128)
        matvec_lanes = launch.lanes_for(int(np.diff(row_offsets).max()), 6, 32, 256)
        self.cg = linalg.BlockCG(self.n_blocks, settings.max_cg, settings.cg_tol, d, matvec_lanes, CG_UNROLL)

        # Device-side scalars.
        ls = np.zeros(newton.N_LS_SCALARS)
        ls[newton.TOL] = settings.newton_tol
        self.ls = wp.array(ls, dtype=wp.float64, device=d)
        nt = np.zeros(newton.N_NEWTON_INTS, dtype=np.int32)
        nt[newton.N_MAX] = settings.max_newton
        nt[newton.LS_MAX] = settings.max_line_search
        self.nt = wp.array(nt, dtype=int, device=d)
        self.energy_history = wp.zeros(settings.max_newton + 1, dtype=wp.float64, device=d)
        self.inverted = wp.zeros(1, dtype=int, device=d)

    # --- energy terms -------------------------------------------------------------------------
    def _energy(self, x, com, rot, slot: int) -> None:
        """Total energy of the state (x, com, rot) into ``ls[slot]`` (which the caller zeroed)."""
        m, d = self.model, self.device
        out = self.ls[slot : slot + 1]
        sp = self.springs
        hand_energy.launch_hand_energy(
            (len(m.tets), self.n_springs, self.n_axes, self.n_samples),
            (x, com, rot),
            (self.tets, self.dm_inv, self.rest_volume, m.mu, m.lam),
            [sp[k] for k in ("kind_a", "index_a", "local_a", "kind_b", "index_b", "local_b", "stiffness")],
            self.axes, self.samples, self.floor_height, self.friction_eps, out, d,
        )  # fmt: skip
        if self.n_skin:
            wp.launch(
                sample_contact.sample_energy,
                self.n_samples,
                [
                    *self.samples.points, self.faces, *self.sample_lag, self.samples.friction,
                    self.contact_stiffness, self.friction_eps, x, com, rot, out,
                ],  # fmt: skip
                device=d,
                block_dim=self.element_block,
            )
            wp.launch(
                object_contact.contact_energy,
                (self.n_skin, self.n_objects),
                [*self.contact, self.contact_stiffness, self.friction_eps, *self.contact_lag, x, com, rot, out],
                device=d,
                block_dim=self.element_block,
            )
        if self.n_object_pairs:
            wp.launch(
                object_pair_contact.object_pair_energy,
                self.n_object_pairs,
                [*self.object_pairs, self.samples.stiffness, self.object_pair_friction, self.friction_eps, *self.object_pair_lag, com, rot, out],
                device=d,
                block_dim=self.element_block,
            )

    def _gradients(self, tet_hessians: bool) -> None:
        """Every term's gradient into ``grad`` and Hessian blocks into ``hess_values`` (the tets' only
        if ``tet_hessians``: they cost more than all the rest)."""
        m, d = self.model, self.device
        self.grad.zero_()
        tet_inputs = [self.x, self.tets, self.dm_inv, self.rest_volume, m.mu, m.lam]
        if tet_hessians:
            wp.launch(elasticity.tet_gradient_hessian, len(m.tets), [*tet_inputs, 1, self.grad, self.hess_tets], device=d, block_dim=self.element_block)
        else:
            wp.launch(elasticity.tet_gradient, len(m.tets), [*tet_inputs, self.grad], device=d, block_dim=self.element_block)
        sp = self.springs
        wp.launch(
            springs.spring_gradient_hessian,
            self.n_springs,
            [
                sp["kind_a"], sp["index_a"], sp["local_a"], sp["kind_b"], sp["index_b"], sp["local_b"], sp["stiffness"],
                self.x, self.com, self.rot, sp["hess_offset"], self.n_nodes, 1, self.grad, self.hess_springs,
            ],
            device=d,
            block_dim=self.element_block,
        )  # fmt: skip
        wp.launch(
            joint_axes.axis_gradient_hessian,
            self.n_axes,
            [*self.axes, self.rot, self.n_nodes, 1, self.grad, self.hess_axes],
            device=d,
            block_dim=self.element_block,
        )
        if self.n_samples:
            wp.launch(
                floor_contact.floor_gradient_hessian,
                self.n_samples,
                [*self.samples, self.com, self.rot, self.floor_height, self.friction_eps, self.n_nodes, 1, self.grad, self.hess_floor],
                device=d,
                block_dim=self.element_block,
            )
        if self.n_skin:
            wp.launch(
                object_contact.contact_gradient_hessian,
                (self.n_skin, self.n_objects),
                [
                    *self.contact, self.contact_stiffness, self.friction_eps, *self.contact_lag,
                    self.x, self.com, self.rot, self.n_nodes, self.grad, self.hess_contact,
                ],
                device=d,
                block_dim=self.element_block,
            )  # fmt: skip
        if self.n_object_pairs:
            wp.launch(
                object_pair_contact.object_pair_gradient_hessian,
                self.n_object_pairs,
                [
                    *self.object_pairs, self.samples.stiffness, self.object_pair_friction, self.friction_eps, *self.object_pair_lag,
                    self.com, self.rot, self.n_nodes, self.grad, self.hess_object_pairs,
                ],
                device=d,
                block_dim=self.element_block,
            )  # fmt: skip

    # --- linear solve -------------------------------------------------------------------------
    def _sample_contacts(self, add_blocks: int) -> None:
        # Their triangles change from frame to frame: gradient and blocks go straight into the matrix.
        if self.n_skin:
            A = self.matrix
            wp.launch(
                sample_contact.sample_gradient_hessian,
                self.n_samples,
                [
                    *self.samples.points, self.faces, *self.sample_lag, self.samples.friction, self.contact_stiffness,
                    self.friction_eps, self.x, self.com, self.rot, self.n_nodes, self.grad, add_blocks, A.offsets,
                    A.columns, A.values,
                ],
                device=self.device,
                block_dim=self.element_block,
            )  # fmt: skip

    def _fresh_system(self) -> None:
        """Gradient, matrix and block-Jacobi preconditioner at the current state."""
        d, A = self.device, self.matrix
        self._gradients(tet_hessians=True)
        linalg.launch_rows(
            linalg.gather_blocks, linalg.gather_blocks_lanes, self.nnz, [self.dest_offsets, self.source_order, self.hess_values, A.values], self.gather_lanes, d
        )
        self._sample_contacts(add_blocks=1)
        wp.launch(linalg.invert_blocks, self.n_blocks, [A.values, self.diag_index, self.precond], device=d)

    def _lagged_system(self) -> None:
        """Gradient at the current state; matrix and preconditioner kept from an earlier iteration."""
        self._gradients(tet_hessians=False)
        self._sample_contacts(add_blocks=0)

    def _linear_system(self) -> None:
        wp.capture_if(self.nt[newton.HESSIAN_DUE : newton.HESSIAN_DUE + 1], self._fresh_system, self._lagged_system)

    # --- line search --------------------------------------------------------------------------
    def _line_search_trial(self) -> None:
        d = self.device
        wp.launch(
            newton.trial_state,
            self.n_nodes + self.n_bodies,
            [self.ls, self.nt, self.grad, self.x, self.com, self.rot, self.step, self.n_nodes, self.x_trial, self.com_trial, self.rot_trial],
            device=d,
        )
        self._energy(self.x_trial, self.com_trial, self.rot_trial, newton.E_TRIAL)
        wp.launch(newton.line_search_decide, 1, [self.ls, self.nt], device=d)

    def _newton_iteration(self) -> None:
        d = self.device
        self._linear_system()
        self.cg.launch(self.matrix, self.precond, self.grad, self.step)
        self._bound_step(self.x, self.com, self.rot)
        # The first trial is taken outside the loop: on CUDA each loop pass costs a launch of its own.
        self._line_search_trial()
        wp.capture_while(self.nt[newton.LS_CONTINUE : newton.LS_CONTINUE + 1], self._line_search_trial)
        wp.launch(
            newton.accept_trial,
            self.n_nodes + self.n_bodies,
            [self.ls, self.nt, self.step, self.n_nodes, self.x_trial, self.com_trial, self.rot_trial, self.x, self.com, self.rot],
            device=d,
        )
        wp.launch(newton.newton_decide, 1, [self.ls, self.nt, self.energy_history, self.contact_stats, self.settings.hessian_period], device=d)

    def carried_arrays(self) -> dict[str, wp.array]:
        """Every array a frame carries over to the next, by name (:class:`softhand.sim.state.State`):
        positions and velocities (this frame's and the last's), spring targets, the contacts' lagged
        data and the last frame's contact figures. The rest is rebuilt each frame."""
        out = {
            "x": self.x, "x_prev": self.x_prev, "v": self.v, "v_last": self.v_last,
            "com": self.com, "com_prev": self.com_prev, "rot": self.rot, "rot_prev": self.rot_prev,
            "vel": self.vel, "omega": self.omega, "vel_last": self.vel_last, "omega_last": self.omega_last,
            "spring_targets": self.springs["local_b"], "contact_stats": self.contact_stats,
            "floor_normal_force": self.samples.floor_force, "floor_anchor": self.samples.floor_anchor,
        }  # fmt: skip
        if self.n_skin:
            out.update({f"contact_lag_{f.name}": getattr(self.contact_lag, f.name) for f in fields(self.contact_lag)})
            out.update({f"sample_lag_{f.name}": getattr(self.sample_lag, f.name) for f in fields(self.sample_lag)})
        if self.n_object_pairs:
            out.update({f"object_pair_lag_{f.name}": getattr(self.object_pair_lag, f.name) for f in fields(self.object_pair_lag)})
        return out

    def assume_contact(self) -> None:
        """Count the frame before the first (and a reset) as one with contacts when there are objects,
        so that the first frame runs plain Newton (``kernels.newton.hessian_due``)."""
        if self.n_objects:
            self.contact_stats.assign(np.array([0.0, 1.0, 0.0, 1.0]))

    def _bound_step(self, x, com, rot) -> None:
        """Cap ``ls[ALPHA]`` so that ``alpha step`` from (x, com, rot) keeps skin nodes out of objects
        and objects' samples out of the skin."""
        if self.n_skin:
            alpha = self.ls[newton.ALPHA : newton.ALPHA + 1]
            wp.launch(
                object_contact.contact_step_bound,
                (self.n_skin, self.n_objects),
                [*self.contact.shapes, self.contact_allowance, x, com, rot, self.step, self.n_nodes, alpha],
                device=self.device,
                block_dim=self.element_block,
            )
            wp.launch(
                sample_contact.sample_step_bound,
                self.n_samples,
                [
                    *self.samples.points, self.faces, *self.sample_lag.triangle, newton.N_BONES,
                    self.contact_allowance, x, com, rot, self.step, self.n_nodes, alpha,
                ],
                device=self.device,
                block_dim=self.element_block,
            )  # fmt: skip

    def forget_contacts(self) -> None:
        """Drop every contact's friction anchor (after a reset the hand is elsewhere): the next frame
        anchors each contact where it is."""
        self.samples.floor_force.zero_()
        if self.n_skin:
            self.sample_lag.force.zero_()
            self.contact_lag.force.zero_()
        if self.n_object_pairs:
            self.object_pair_lag.force.zero_()

    def _lag_contacts(self) -> None:
        """The lagged contact data, from the frame's start state: each contact's normal force, normal and
        friction anchor (kernels/friction.py), and each object sample's skin triangle."""
        d = self.device
        if self.n_samples:
            wp.launch(
                floor_contact.floor_lag,
                self.n_samples,
                [*self.samples.points, self.samples.stiffness, self.com_prev, self.rot_prev, self.floor_height, self.friction_eps, self.samples.floor_force, self.samples.floor_anchor],
                device=d,
                block_dim=self.element_block,
            )
        if self.n_skin:
            wp.launch(
                sample_contact.sample_lag,
                self.n_samples,
                [
                    *self.samples.points, self.contact.nodes, self.node_face_offsets, self.node_faces, self.faces,
                    SAMPLE_MARGIN, self.x_prev, self.com_prev, self.rot_prev, self.contact_stiffness, self.friction_eps, *self.sample_lag,
                ],
                device=d,
                block_dim=self.element_block,
            )  # fmt: skip
            wp.launch(
                object_contact.contact_lag,
                (self.n_skin, self.n_objects),
                [*self.contact.shapes, self.contact_stiffness, self.friction_eps, self.x_prev, self.com_prev, self.rot_prev, *self.contact_lag],
                device=d,
                block_dim=self.element_block,
            )
        if self.n_object_pairs:
            wp.launch(
                object_pair_contact.object_pair_lag,
                self.n_object_pairs,
                [*self.object_pairs, self.samples.stiffness, self.friction_eps, self.com_prev, self.rot_prev, *self.object_pair_lag],
                device=d,
                block_dim=self.element_block,
            )

    # --- one frame ----------------------------------------------------------------------------
    def frame(self, dt: float, damping: float, gravity: np.ndarray) -> None:
        """Launch one implicit Euler frame: inertial targets, the Newton loop, velocities (the
        control's targets are in their springs' rows already)."""
        d, m = self.device, self.model
        g = m.groups
        sp_target = self.springs["local_b"]
        gvec = wp.vec3d(*gravity)
        wp.launch(integrator.node_inertia_targets, self.n_nodes, [self.x_prev, self.v, dt, damping, gvec, g["node_inertia"].start, sp_target], device=d)
        wp.launch(
            integrator.body_inertia_targets,
            self.n_bodies,
            [self.com_prev, self.vel, self.rot_prev, self.omega, self.principal_axes, dt, self.body_damping, gvec, g["body_inertia"].start, g["body_rot_inertia"].start, sp_target],
            device=d,
        )
        self._lag_contacts()
        # Newton starts where the velocities and accelerations carry the state, or short of it where
        # that would pass a skin node through an object or an object's sample into the skin.
        wp.launch(
            integrator.carried_step,
            self.n_nodes + self.n_bodies,
            [
                self.v, self.vel, self.omega, self.v_last, self.vel_last, self.omega_last, dt, float(self.settings.start_extrapolation),
                self.contact_stats, self.n_nodes, self.step,
            ],  # fmt: skip
            device=d,
        )
        wp.launch(newton.line_search_begin, 1, [self.ls, self.nt], device=d)
        self._bound_step(self.x_prev, self.com_prev, self.rot_prev)
        wp.launch(
            integrator.apply_step,
            self.n_nodes + self.n_bodies,
            [self.x_prev, self.com_prev, self.rot_prev, self.step, self.ls[newton.ALPHA : newton.ALPHA + 1], self.n_nodes, self.x, self.com, self.rot],
            device=d,
        )
        self.cg.counters[linalg.CG_TOTAL : linalg.CG_TOTAL + 1].zero_()
        self.ls[newton.E0 : newton.E_TRIAL + 1].zero_()
        self._energy(self.x, self.com, self.rot, newton.E0)
        self._energy(self.x_prev, self.com_prev, self.rot_prev, newton.E_TRIAL)
        wp.launch(
            newton.keep_better_start,
            self.n_nodes + self.n_bodies,
            [self.ls, self.n_nodes, self.x_prev, self.com_prev, self.rot_prev, self.x, self.com, self.rot],
            device=d,
        )
        wp.launch(newton.newton_begin, 1, [self.ls, self.nt, self.energy_history], device=d)
        wp.capture_while(self.nt[newton.N_CONTINUE : newton.N_CONTINUE + 1], self._newton_iteration)
        wp.launch(integrator.finish_nodes, self.n_nodes, [self.x, self.x_prev, dt, self.v, self.v_last], device=d)
        wp.launch(
            integrator.finish_bodies,
            self.n_bodies,
            [self.com, self.rot, self.com_prev, self.rot_prev, dt, self.vel, self.omega, self.vel_last, self.omega_last],
            device=d,
        )
        self.inverted.zero_()
        wp.launch(elasticity.count_inverted, len(m.tets), [self.x, self.tets, self.inverted], device=d)
        self.measure_contacts(self.contact_stats, with_samples=True)

    def measure_contacts(self, stats_out: wp.array, with_samples: bool) -> None:
        """The contact figures of the current state (``kernels.object_contact.N_CONTACT_STATS``) into
        ``stats_out``; the object samples against the skin only ``with_samples`` (their triangles
        are chosen at a frame's start)."""
        d = self.device
        stats_out.zero_()
        if self.n_samples:
            wp.launch(
                floor_contact.floor_penetration,
                self.n_samples,
                [*self.samples.points, self.com, self.rot, self.samples.stiffness, self.floor_height, stats_out],
                device=d,
            )
        if self.n_skin:
            if with_samples:
                wp.launch(
                    sample_contact.sample_penetration,
                    self.n_samples,
                    [
                        *self.samples.points, self.faces, *self.sample_lag.triangle, self.contact_stiffness,
                        self.x, self.com, self.rot, stats_out,
                    ],  # fmt: skip
                    device=d,
                )
            wp.launch(
                object_contact.contact_penetration,
                (self.n_skin, self.n_objects),
                [*self.contact.shapes, self.contact_stiffness, self.x, self.com, self.rot, stats_out],
                device=d,
            )
        if self.n_object_pairs:
            wp.launch(
                object_pair_contact.object_pair_penetration,
                self.n_object_pairs,
                [*self.object_pairs, self.samples.stiffness, self.com, self.rot, stats_out],
                device=d,
            )

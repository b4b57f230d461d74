"""The per-frame Newton solve of the incremental potential, on the device, as a fixed launch sequence.

One Newton iteration: gradient and SPD-projected Hessian blocks of every energy term
(:mod:`softhand.sim.terms`, iterated in one list), refilled into a BSR matrix of fixed sparsity, a
block-Jacobi preconditioned CG solve, and a backtracking line search on the total energy. All decisions
(CG convergence, step acceptance, Newton convergence) are made by kernels on device-side scalars and
looped with ``wp.capture_while``, so on CUDA the whole frame is one graph.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp
import warp.sparse as wsp

from softhand.checks import integer, number
from softhand.kernels import integrator, launch, linalg, newton, object_contact
from softhand.sim.model import HandModel
from softhand.sim.terms import EnergyTerm, TermContext, build_terms
from softhand.sim.terms.fused_energy import energy_terms

CG_UNROLL = 3
"""CG iterations per pass of its device-side loop (kernels.linalg.BlockCG): fewer passes, fewer
conditional-node launches on CUDA (docs/performance.md, "Where the settings come from")."""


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


class NewtonSolver:
    """Device arrays and the launch sequence of one implicit frame for a :class:`HandModel`.

    The state it steps (skin nodes ``x``, bodies ``com`` and ``rot``, their last frame's values and
    velocities) is its own arrays; everything else each term owns (:attr:`terms`)."""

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
        self.settings = settings
        self.device = device
        d = device
        n, nb = model.n_nodes, len(model.bodies.mass)
        self.n_nodes, self.n_bodies, self.n_blocks = n, nb, model.n_blocks
        ctx = TermContext(model, d, launch.element_block(d), float(floor), float(friction_eps), float(contact_stiffness))
        self.terms: list[EnergyTerm] = build_terms(ctx)
        self._energy_terms = energy_terms(self.terms, d)
        self.tets, self.springs = self.term("tets"), self.term("springs")

        # State: current, previous frame, velocities, trial.
        self.x = ctx.vec3(model.rest_positions)
        self.x_prev = ctx.vec3(model.rest_positions)
        self.v = wp.zeros(n, dtype=wp.vec3d, device=d)
        bodies = model.bodies
        self.com = ctx.vec3(bodies.rest_com)
        self.com_prev = ctx.vec3(bodies.rest_com)
        self.rot = wp.array(bodies.rest_rot, dtype=wp.mat33d, device=d)
        self.rot_prev = wp.array(bodies.rest_rot, dtype=wp.mat33d, device=d)
        self.vel = ctx.vec3(bodies.velocity)
        self.omega = ctx.vec3(bodies.angular_velocity)
        # The frame before's velocities, for the Newton start (SolverSettings.start_extrapolation).
        self.v_last = wp.zeros_like(self.v)
        self.vel_last = wp.zeros_like(self.vel)
        self.omega_last = wp.zeros_like(self.omega)
        self.x_trial = wp.zeros_like(self.x)
        self.com_trial = wp.zeros_like(self.com)
        self.rot_trial = wp.zeros_like(self.rot)
        self.principal_axes = ctx.vec3(bodies.moment_axes.transpose(0, 2, 1).reshape(-1, 3))
        self.body_damping = wp.array(model.body_damping, dtype=wp.float64, device=d)
        self.n_objects = len(model.object_shape_kind)
        self.contact_stats = wp.zeros(object_contact.N_CONTACT_STATS, dtype=wp.float64, device=d)
        self.assume_contact()
        self._build_matrix(settings)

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

    def term(self, name: str) -> EnergyTerm:
        """The term called ``name`` (``EnergyTerm.name``); a ``KeyError`` if the scene has none."""
        for t in self.terms:
            if t.name == name:
                return t
        raise KeyError(f"no energy term {name!r} in this scene; it has {', '.join(t.name for t in self.terms)}")

    def _build_matrix(self, settings: SolverSettings) -> None:
        """The Hessian's fixed sparsity pattern from every term's blocks, each term's slice of the
        block values, the gather plan that refills the matrix, and the CG solver."""
        d = self.device
        patterns = [t.hessian_pattern() for t in self.terms]
        sizes = [len(rows) for rows, _ in patterns]
        self.hess_values = wp.zeros(sum(sizes), dtype=wp.mat33d, device=d)
        ends = np.cumsum([0, *sizes])
        for t, a, b in zip(self.terms, ends[:-1], ends[1:]):
            t.hessian = self.hess_values[int(a) : int(b)] if b > a else None
        rows = np.concatenate([r for r, _ in patterns]).astype(np.int32)
        cols = np.concatenate([c for _, c in patterns]).astype(np.int32)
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

    # --- energy terms -------------------------------------------------------------------------
    def _energy(self, x, com, rot, slot: int) -> None:
        """Total energy of the state (x, com, rot) into ``ls[slot]`` (which the caller zeroed)."""
        out = self.ls[slot : slot + 1]
        for t in self._energy_terms:
            t.add_energy(x, com, rot, out)

    # --- linear solve -------------------------------------------------------------------------
    def _fresh_system(self) -> None:
        """Gradient, matrix and block-Jacobi preconditioner at the current state."""
        d, A = self.device, self.matrix
        self.grad.zero_()
        for t in self.terms:
            t.add_gradient(self.x, self.com, self.rot, self.grad, with_hessian=True)
        linalg.launch_rows(
            linalg.gather_blocks, linalg.gather_blocks_lanes, self.nnz, [self.dest_offsets, self.source_order, self.hess_values, A.values], self.gather_lanes, d
        )
        for t in self.terms:
            t.add_to_matrix(self.x, self.com, self.rot, self.grad, A, add_blocks=True)
        wp.launch(linalg.invert_blocks, self.n_blocks, [A.values, self.diag_index, self.precond], device=d)

    def _lagged_system(self) -> None:
        """Gradient at the current state; matrix and preconditioner kept from an earlier iteration."""
        self.grad.zero_()
        for t in self.terms:
            t.add_gradient(self.x, self.com, self.rot, self.grad, with_hessian=False)
        for t in self.terms:
            t.add_to_matrix(self.x, self.com, self.rot, self.grad, self.matrix, add_blocks=False)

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
        positions and velocities (this frame's and the last's), the last frame's contact figures and
        what each term lags (spring targets, contact normal forces, normals, friction anchors). The
        rest is rebuilt each frame."""
        out = {
            "x": self.x, "x_prev": self.x_prev, "v": self.v, "v_last": self.v_last,
            "com": self.com, "com_prev": self.com_prev, "rot": self.rot, "rot_prev": self.rot_prev,
            "vel": self.vel, "omega": self.omega, "vel_last": self.vel_last, "omega_last": self.omega_last,
            "contact_stats": self.contact_stats,
        }  # fmt: skip
        for t in self.terms:
            out.update(t.carried())
        return out

    def assume_contact(self) -> None:
        """Count the frame before the first (and a reset) as one with contacts when there are objects,
        so that the first frame runs plain Newton (``kernels.newton.hessian_due``)."""
        if self.n_objects:
            self.contact_stats.assign(np.array([0.0, 1.0, 0.0, 1.0]))

    def _bound_step(self, x, com, rot) -> None:
        """Cap ``ls[ALPHA]`` so that ``alpha step`` from (x, com, rot) keeps every contact from passing through."""
        alpha = self.ls[newton.ALPHA : newton.ALPHA + 1]
        for t in self.terms:
            t.bound_step(x, com, rot, self.step, alpha)

    def forget_contacts(self) -> None:
        """Drop every contact's friction anchor (after a reset the hand is elsewhere): the next frame
        anchors each contact where it is."""
        for t in self.terms:
            t.forget()

    # --- one frame ----------------------------------------------------------------------------
    def frame(self, dt: float, damping: float, gravity: np.ndarray) -> None:
        """Launch one implicit Euler frame: inertial targets, the Newton loop, velocities (the
        control's targets are in their springs' rows already)."""
        d, g = self.device, self.model.groups
        sp_target = self.springs.targets
        gvec = wp.vec3d(*gravity)
        wp.launch(integrator.node_inertia_targets, self.n_nodes, [self.x_prev, self.v, dt, damping, gvec, g["node_inertia"].start, sp_target], device=d)
        wp.launch(
            integrator.body_inertia_targets,
            self.n_bodies,
            [self.com_prev, self.vel, self.rot_prev, self.omega, self.principal_axes, dt, self.body_damping, gvec, g["body_inertia"].start, g["body_rot_inertia"].start, sp_target],
            device=d,
        )
        for t in self.terms:
            t.lag(self.x_prev, self.com_prev, self.rot_prev)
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
        self.tets.count_inverted(self.x, self.inverted)
        self.measure_contacts(self.contact_stats, with_lagged=True)

    def measure_contacts(self, stats_out: wp.array, with_lagged: bool) -> None:
        """The contact figures of the current state (``kernels.object_contact.N_CONTACT_STATS``) into
        ``stats_out``; the terms that need their lagged data (the object samples' skin triangles,
        chosen at a frame's start) only ``with_lagged``."""
        stats_out.zero_()
        for t in self.terms:
            t.measure(self.x, self.com, self.rot, stats_out, with_lagged)

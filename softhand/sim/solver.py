"""The per-frame Newton solve of the incremental potential, on the device, as a fixed launch sequence.

One Newton iteration: gradient and SPD-projected Hessian blocks of every energy term
(:mod:`softhand.sim.terms`, iterated in one list), refilled into a BSR matrix of fixed sparsity, a
block-Jacobi preconditioned CG solve, and a backtracking line search on the total energy. All decisions
(CG convergence, step acceptance, Newton convergence) are made by kernels on device-side scalars and
looped with ``wp.capture_while``, so on CUDA the whole frame is one graph. A model of a batch of
worlds (:func:`softhand.sim.batch.stack_models`) is one block-diagonal system: every scalar is per
world, each loop goes on while a world is still in it, and a world that is done takes no more work.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp
import warp.sparse as wsp

from softhand.checks import integer, number
from softhand.kernels import integrator, launch, linalg, newton
from softhand.kernels.object_contact import N_CONTACT_STATS
from softhand.kernels.worlds import world_layout
from softhand.sim.control import Control
from softhand.sim.model import HandModel
from softhand.sim.step_state import StepState
from softhand.sim.terms import EnergyTerm, TermContext, build_terms
from softhand.sim.terms.fused_energy import energy_terms

CG_UNROLL = 3
"""CG iterations per pass of its device-side loop (kernels.linalg.BlockCG): fewer passes, fewer
conditional-node launches on CUDA (docs/performance.md, "Where the settings come from")."""


@dataclass(frozen=True)
class SolverSettings:
    """Iteration budget and tolerances of one frame.

    Attributes:
        max_newton: Newton iterations per frame at most (``stats["converged"]`` is False for a
            frame that ran out). The pinch's frames take up to 7; a 12 mm ball leaving the floor in
            a tip pinch 45 and a cube struck at 2 m/s 40-50 (they converge linearly, the object's
            contacts switching between iterates), which at 16 ended unconverged (3 of 297 and 24-34
            of 105 frames). 48 bounds the worst frame at about 0.3 s on a CPU; set 16 where a frame
            must never take longer than about 0.1 s.
        newton_tol: converged when the whole Newton step's infinity norm is below this (m; rotations
            count ``kernels.newton.ROTATION_SCALE`` m/rad, objects ``kernels.newton.OBJECT_SCALE`` times).
        max_cg: CG iterations per Newton iteration at most.
        max_cg_contact: the same in a frame after one where the skin touched an object, while its
            line searches succeed: one that fails retakes the iteration with ``max_cg`` for the rest
            of the frame. Contact frames converge in about as many Newton iterations with half the
            CG iterations per solve (H100 pinch p95 3.8 -> 2.7 ms), free motion does not
            (docs/performance.md).
        cg_tol: CG stops at this relative residual.
        max_line_search: step halvings at most.
        hessian_period: the matrix (every term's Hessian, the preconditioner) is rebuilt on a frame's
            first Newton iteration and every ``hessian_period``-th after it; the iterations between
            reuse it with fresh gradients (the line search keeps every step a descent step), unless
            the last step was far from converged or the skin touched an object in the last frame
            (``kernels.newton.hessian_due``). 1 is plain Newton; the default 8 builds it once per
            frame in free motion (which takes 1-3 iterations), for the same iterations and residual.
            The skin's elastic blocks, the costliest part of a rebuild, are kept while young, their age
            counted in iterations across frames (``kernels.newton.elastic_due``): where contacts force
            the rebuilds, until they are ``hessian_period`` iterations old; in a free frame, at its
            first iteration after a frame of one.
        start_extrapolation: Newton starts at ``x + h (v + c (v - v_last))`` with this ``c`` in [0, 1]
            (``kernels.integrator.carried_step``): 1 keeps the last frame's acceleration, 0 only its
            velocity; after a frame with contacts it is 0 whatever this says. Smooth motion then often
            converges in one Newton iteration.
        float32_matvec: on CUDA, CG's mat-vecs read a float32 copy of the matrix, made at each build
            and summed in float64 (``kernels.linalg.float32_copy``): half the bytes of a batch's main
            cost (H100, 1,024 fist worlds: 19,900 against 18,300 hand-frames/s), but a world of a
            batch then ends the 90-frame fist up to 1.2e-6 m from its scene alone (measured; float64
            keeps it within 1e-6 m). Off by default; the CPU (where it saved no time) always reads
            the float64 matrix.
    """

    max_newton: int = 48
    newton_tol: float = 1e-4
    max_cg: int = 30
    max_cg_contact: int = 15
    cg_tol: float = 1e-2
    max_line_search: int = 10
    hessian_period: int = 8
    start_extrapolation: float = 1.0
    float32_matvec: bool = False

    def __post_init__(self) -> None:
        for name in ("max_newton", "max_cg", "max_cg_contact", "max_line_search", "hessian_period"):
            integer(name, getattr(self, name))
        for name in ("newton_tol", "cg_tol"):
            number(name, getattr(self, name), positive=True)
        if not 0.0 <= number("start_extrapolation", self.start_extrapolation) <= 1.0:
            raise ValueError(f"start_extrapolation must be a number in [0, 1], got {self.start_extrapolation!r}")
        if not isinstance(self.float32_matvec, bool):
            raise ValueError(f"float32_matvec must be True or False, got {self.float32_matvec!r}")


class NewtonSolver:
    """The launch sequence of one implicit frame for a :class:`HandModel`: :meth:`step` reads a state
    and the control and writes the next state (:class:`~softhand.sim.step_state.StepState`), as Newton's
    ``solver.step(state_in, state_out, control, ...)`` does. The model's arrays live in the energy terms
    (:attr:`terms`) and are not written while stepping, but for the target rows of the springs'
    second ends (:attr:`Springs.targets <softhand.sim.terms.springs.Springs.targets>`: the inertia and
    tracking springs'), which each step writes from ``state_in`` and the control. The solver's own
    arrays are the frame's scratch (trial positions, gradient, matrix, the loop scalars).

    Args:
        model: the hand and scene.
        settings: iteration budget and tolerances.
        device: where it runs.
        floor: m, the floor's height.
        friction_eps: m, the slip below which friction sticks.
        contact_stiffness: N/m, the skin-object penalty stiffness.
        dt: s, the step (the model's stiffnesses were built for it).
        damping: mass-proportional damping of the skin nodes, 1/s.
        gravity: (3,) m/s^2.
    """

    def __init__(
        self,
        model: HandModel,
        settings: SolverSettings,
        device: wp.context.Device,
        floor: float,
        friction_eps: float,
        contact_stiffness: float,
        dt: float,
        damping: float,
        gravity: np.ndarray,
    ) -> None:
        self.model = model
        self.settings = settings
        self.device = device
        self.dt, self.damping, self.gravity = float(dt), float(damping), wp.vec3d(*gravity)
        d = device
        n, nb = model.n_nodes, len(model.bodies.mass)
        self.n_nodes, self.n_bodies, self.n_blocks = n, nb, model.n_blocks
        self.worlds = model.worlds
        self.layout = world_layout(n, model.world_nodes, model.world_bodies)
        self.ctx = TermContext(model, d, launch.element_block(d), float(floor), float(friction_eps), float(contact_stiffness))
        self.terms: list[EnergyTerm] = build_terms(self.ctx)
        self._energy_terms = energy_terms(self.terms, d, model.worlds)
        self.tets, self.springs = self.term("tets"), self.term("springs")
        self.n_objects = len(model.object_shape_kind)

        # The frame's scratch: Newton's trial state, the bodies' principal axes and damping.
        self.x_trial = wp.zeros(n, dtype=wp.vec3d, device=d)
        self.com_trial = wp.zeros(nb, dtype=wp.vec3d, device=d)
        self.rot_trial = wp.zeros(nb, dtype=wp.mat33d, device=d)
        self.principal_axes = self.ctx.vec3(model.bodies.moment_axes.transpose(0, 2, 1).reshape(-1, 3))
        self.body_damping = wp.array(model.body_damping, dtype=wp.float64, device=d)
        self._build_matrix(settings)

        # Device-side scalars: a row per scalar, a column per world (kernels/newton.py).
        W = self.worlds
        ls = np.zeros((newton.N_LS_SCALARS, W))
        ls[newton.TOL] = settings.newton_tol
        self.ls = wp.array(ls, dtype=wp.float64, device=d)
        nt = np.zeros((newton.N_NEWTON_INTS, W), dtype=np.int32)
        nt[newton.N_MAX] = settings.max_newton
        nt[newton.LS_MAX] = settings.max_line_search
        nt[newton.ALWAYS] = 1
        self.nt = wp.array(nt, dtype=int, device=d)
        self.loop = wp.zeros(newton.N_LOOP_COUNTS, dtype=int, device=d)
        """How many worlds are still in the Newton loop, the line search, and rebuilding their matrix."""
        self.energy_history = wp.zeros((settings.max_newton + 1, W), dtype=wp.float64, device=d)
        self.inverted = wp.zeros(W, dtype=int, device=d)
        rows = newton.STAT_CONTACTS + N_CONTACT_STATS + settings.max_newton + 1
        self.frame_stats = wp.zeros((rows, W), dtype=wp.float64, device=d)
        on_gpu = wp.get_device(d).is_cuda  # the memory's device, not launch.is_cuda's launch choices
        self.frame_stats_host = wp.zeros((rows, W), dtype=wp.float64, device="cpu", pinned=True) if on_gpu else self.frame_stats
        """The frame's figures (``kernels.newton.frame_stats``) where the host reads them: on CUDA a
        pinned copy that the frame's graph writes, so a frame needs no copy after it but the wait."""

    def new_state(self) -> StepState:
        """A state of this scene at its start: the hand at rest in its rest pose, the objects where and
        as fast as the model places them, no contact lagged."""
        m = self.model
        lagged = {t.name: lag for t in self.terms if (lag := t.new_lag()) is not None}
        state = StepState(self.n_nodes, self.n_bodies, self.worlds, lagged, self.device)
        state.x.assign(m.rest_positions)
        state.com.assign(m.bodies.rest_com)
        state.rot.assign(m.bodies.rest_rot)
        state.vel.assign(m.bodies.velocity)
        state.omega.assign(m.bodies.angular_velocity)
        state.x_elastic.assign(m.rest_positions)
        self.assume_contact(state)
        return state

    def refresh_elastic(self, state: StepState) -> None:
        """Recompute the skin's elastic Hessian blocks where ``state`` says the solver last computed
        them (``state.x_elastic``), as they were when it got there: after ``state``'s arrays were
        written from elsewhere (``Simulator.set_state``), so that stepping on is as it would have been."""
        every, s = self._row(newton.ALWAYS), state
        for t in self.terms:
            if t.elastic:  # the gradient it adds too lands in self.grad, which every iteration zeroes first
                t.add_gradient(s.x_elastic, s.com, s.rot, s.lagged, every, every, self.grad)
        self.elastic_refill.launch(self.hess_values, self.matrix.columns, self.layout, every, self.elastic_sums)

    def term(self, name: str) -> EnergyTerm:
        """The term called ``name`` (``EnergyTerm.name``); a ``KeyError`` if the scene has none."""
        for t in self.terms:
            if t.name == name:
                return t
        raise KeyError(f"no energy term {name!r} in this scene; it has {', '.join(t.name for t in self.terms)}")

    def _build_matrix(self, settings: SolverSettings) -> None:
        """The Hessian's fixed sparsity pattern from every term's blocks, each term's slice of the
        block values, the gather plans that refill the matrix, and the CG solver.

        The skin's elastic blocks, most of the sources (57,936 of 70,206 for the default hand and a
        cube), are summed per matrix block into a slice of their own after ``hess_values``' terms
        (``elastic_refill``, where they are recomputed); the matrix is refilled from those sums and
        the other terms' blocks (``refill``), so that a rebuild that keeps the elastic blocks does not
        sum them again."""
        d = self.device
        patterns = [t.hessian_pattern() for t in self.terms]
        sizes = [len(rows) for rows, _ in patterns]
        rows = np.concatenate([r for r, _ in patterns]).astype(np.int32)
        cols = np.concatenate([c for _, c in patterns]).astype(np.int32)
        n_sources = len(rows)
        nnz = len(np.unique(rows.astype(np.int64) * self.n_blocks + cols))
        self.hess_values = wp.zeros(n_sources + nnz, dtype=wp.mat33d, device=d)
        # warp.sparse builds the pattern once; every iteration refills its values by a gather.
        self.matrix = wsp.bsr_zeros(self.n_blocks, self.n_blocks, wp.mat33d, device=d)
        wsp.bsr_set_from_triplets(
            self.matrix,
            wp.array(rows, dtype=int, device=d),
            wp.array(cols, dtype=int, device=d),
            self.hess_values[:n_sources],
            prune_numerical_zeros=False,
        )
        self.matrix.nnz_sync()
        if self.matrix.nnz != nnz:
            raise RuntimeError(f"the matrix pattern has {self.matrix.nnz} blocks, {nnz} expected")
        row_offsets = self.matrix.offsets.numpy()[: self.n_blocks + 1]
        columns = self.matrix.columns.numpy()[:nnz]
        ends = np.cumsum([0, *sizes])
        for t, a, b in zip(self.terms, ends[:-1], ends[1:]):
            t.hessian = self.hess_values[int(a) : int(b)] if b > a else None
        self.elastic_sums = self.hess_values[n_sources:]
        elastic = np.concatenate([np.full(size, t.elastic) for t, size in zip(self.terms, sizes)])
        (skin,), (others,) = np.nonzero(elastic), np.nonzero(~elastic)
        self.elastic_refill = linalg.Refill(skin, rows[skin], cols[skin], row_offsets, columns, d)
        pattern_rows = np.repeat(np.arange(self.n_blocks), np.diff(row_offsets))
        # Each block's elastic sum first: it adds up as the elastic blocks did when they came first.
        sources = np.concatenate([n_sources + np.arange(nnz), others])
        self.refill = linalg.Refill(sources, np.concatenate([pattern_rows, rows[others]]), np.concatenate([columns, cols[others]]), row_offsets, columns, d)
        self.nnz = nnz
        self.diag_index = wp.array(self.refill.diag_index, dtype=int, device=d)
        self.grad = wp.zeros(self.n_blocks, dtype=wp.vec3d, device=d)
        self.direction = wp.zeros_like(self.grad)
        self.precond = wp.zeros(self.n_blocks, dtype=wp.mat33d, device=d)
        self.matvec_values = wp.zeros(nnz, dtype=wp.mat33f, device=d) if settings.float32_matvec and launch.is_cuda(d) else None
        matvec_lanes, long_lanes = linalg.matvec_lanes(row_offsets)
        self.cg = linalg.BlockCG(
            self.n_blocks, settings.max_cg, settings.cg_tol, d, matvec_lanes, CG_UNROLL, self.layout, self.worlds, row_offsets, long_lanes
        )  # fmt: skip

    def _row(self, k: int) -> wp.array:
        """Row ``k`` of the Newton counters (kernels/newton.py): an int per world."""
        return self.nt[k]

    # --- energy terms -------------------------------------------------------------------------
    def _energy(self, x, com, rot, slot: int, active: wp.array) -> None:
        """Total energy of the state (x, com, rot) in the worlds ``active`` into their ``ls[slot]``
        (which the caller zeroed)."""
        out, lagged = self.ls[slot], self._out.lagged
        for t in self._energy_terms:
            t.add_energy(x, com, rot, lagged, active, out)

    # --- linear solve -------------------------------------------------------------------------
    def _fresh_system(self) -> None:
        """Gradient at the current iterate; matrix and block-Jacobi preconditioner there too in the
        worlds whose matrix is due (``HESSIAN_DUE``), kept from an earlier iteration in the others; the
        skin's elastic blocks only where ``ELASTIC_DUE`` (else those of an earlier rebuild)."""
        d, A, s = self.device, self.matrix, self._out
        active, due, elastic_due = self._row(newton.N_CONTINUE), self._row(newton.HESSIAN_DUE), self._row(newton.ELASTIC_DUE)
        self.grad.zero_()
        for t in self.terms:
            t.add_gradient(s.x, s.com, s.rot, s.lagged, active, elastic_due if t.elastic else due, self.grad)
        wp.launch(newton.record_elastic_point, self.n_nodes, [self.nt, self.layout, s.x, s.x_elastic], device=d)
        self.elastic_refill.launch(self.hess_values, A.columns, self.layout, elastic_due, self.elastic_sums)
        self.refill.launch(self.hess_values, A.columns, self.layout, due, A.values)
        for t in self.terms:
            t.add_to_matrix(s.x, s.com, s.rot, s.lagged, active, due, self.grad, A)
        wp.launch(linalg.invert_blocks, self.n_blocks, [A.values, self.diag_index, self.layout, due, self.precond], device=d)
        if self.matvec_values is not None:
            wp.launch(linalg.float32_copy, self.nnz, [A.values, A.columns, self.layout, due, self.matvec_values], device=d)

    def _lagged_system(self) -> None:
        """Gradient at the current iterate; matrix and preconditioner kept from an earlier iteration."""
        s, active = self._out, self._row(newton.N_CONTINUE)
        self.grad.zero_()
        for t in self.terms:
            t.add_gradient(s.x, s.com, s.rot, s.lagged, active, None, self.grad)
        for t in self.terms:
            t.add_to_matrix(s.x, s.com, s.rot, s.lagged, active, None, self.grad, self.matrix)

    def _linear_system(self) -> None:
        wp.capture_if(self.loop[newton.LOOP_MATRIX : newton.LOOP_MATRIX + 1], self._fresh_system, self._lagged_system)

    # --- line search --------------------------------------------------------------------------
    def _line_search_trial(self) -> None:
        d, s = self.device, self._out
        wp.launch(
            newton.trial_state,
            self.n_nodes + self.n_bodies,
            [self.ls, self.nt, self.grad, s.x, s.com, s.rot, self.direction, self.layout, self.x_trial, self.com_trial, self.rot_trial],
            device=d,
        )
        self._energy(self.x_trial, self.com_trial, self.rot_trial, newton.E_TRIAL, self._row(newton.LS_CONTINUE))
        wp.launch(newton.line_search_decide, self.worlds, [self.ls, self.nt, self.loop], device=d)

    def _newton_iteration(self) -> None:
        d, s = self.device, self._out
        self._linear_system()
        active = self._row(newton.N_CONTINUE)
        self.cg.launch(self.matrix, self.precond, self.grad, self.direction, active, self.matvec_values)
        self._bound_step(s.x, s.com, s.rot, active)
        # The first trial is taken outside the loop: on CUDA each loop pass costs a launch of its own.
        self._line_search_trial()
        wp.capture_while(self.loop[newton.LOOP_LINE_SEARCH : newton.LOOP_LINE_SEARCH + 1], self._line_search_trial)
        wp.launch(
            newton.accept_trial,
            self.n_nodes + self.n_bodies,
            [self.ls, self.nt, self.direction, self.layout, self.x_trial, self.com_trial, self.rot_trial, s.x, s.com, s.rot, self.loop],
            device=d,
        )
        # Whether the matrix is due depends on the contacts of the frame before (the state stepped from).
        inputs = [self.ls, self.nt, self.energy_history, self._in.contact_stats, self.settings.hessian_period, self.settings.max_cg]
        wp.launch(newton.newton_decide, self.worlds, [*inputs, self.cg.counters, self.loop], device=d)

    def assume_contact(self, state: StepState) -> None:
        """Count the frame before ``state`` as one with contacts when there are objects, so that the
        next frame (the first, or the first after a reset) runs plain Newton (``kernels.newton.hessian_due``)."""
        if self.n_objects:
            state.contact_stats.assign(np.tile([0.0, 1.0, 0.0, 1.0], (self.worlds, 1)))

    def _bound_step(self, x, com, rot, active: wp.array) -> None:
        """Cap the worlds' ``ls[ALPHA]`` so that ``alpha step`` from (x, com, rot) keeps every contact
        from passing through, in the worlds ``active``."""
        alpha, lagged = self.ls[newton.ALPHA], self._out.lagged
        for t in self.terms:
            t.bound_step(x, com, rot, lagged, active, self.direction, alpha)

    def forget_contacts(self, state: StepState) -> None:
        """Drop every contact's friction anchor in ``state`` (after a reset the hand is elsewhere): the
        next frame anchors each contact where it is."""
        for t in self.terms:
            t.forget(state.lagged)

    # --- one frame ---------------------------------------------------------------------------
    def step(self, state_in: StepState, state_out: StepState, control: Control) -> None:
        """Launch one implicit Euler frame from ``state_in`` toward ``control``'s targets into
        ``state_out`` (another state of this scene; ``state_in`` is only read): the frame's spring
        targets, the contacts' lag, the Newton loop, the velocities and the contact figures."""
        if state_in is state_out:
            raise ValueError("state_out must be another state than state_in")
        self._in, self._out = s0, s1 = state_in, state_out
        d, g, dt, n = self.device, self.model.groups, self.dt, self.n_nodes
        targets = self.springs.targets
        wp.launch(integrator.node_inertia_targets, n, [dt, self.damping, self.gravity, g["node_inertia"].start, s0.x, s0.v, targets], device=d)
        wp.launch(
            integrator.body_inertia_targets,
            self.n_bodies,
            [
                self.principal_axes, dt, self.body_damping, self.gravity, g["body_inertia"].start,
                g["body_rot_inertia"].start, s0.com, s0.vel, s0.rot, s0.omega, targets,
            ],  # fmt: skip
            device=d,
        )
        wp.copy(targets, control.bone_com, dest_offset=g["track"].start, count=len(control.bone_com))
        wp.copy(targets, control.bone_axes, dest_offset=g["track_rot"].start, count=len(control.bone_axes))
        for t in self.terms:
            t.update_lag(s0.x, s0.com, s0.rot, s0.lagged, s1.lagged)
        wp.copy(s1.x_elastic, s0.x_elastic)
        # Newton starts where the velocities and accelerations carry the state, or short of it where
        # that would pass a skin node through an object or an object's sample into the skin.
        wp.launch(
            integrator.carried_step,
            n + self.n_bodies,
            [
                dt, float(self.settings.start_extrapolation), self.layout, s0.v, s0.vel, s0.omega, s0.v_last,
                s0.vel_last, s0.omega_last, s0.contact_stats, self.direction,
            ],  # fmt: skip
            device=d,
        )
        every = self._row(newton.ALWAYS)
        wp.launch(newton.line_search_begin, self.worlds, [self.ls, self.nt], device=d)
        self._bound_step(s0.x, s0.com, s0.rot, every)
        wp.launch(
            integrator.apply_step,
            n + self.n_bodies,
            [self.layout, s0.x, s0.com, s0.rot, self.direction, self.ls[newton.ALPHA], s1.x, s1.com, s1.rot],
            device=d,
        )
        self.cg.counters[linalg.CG_TOTAL].zero_()
        self.ls[newton.E0 : newton.E_TRIAL + 1].zero_()
        self._energy(s1.x, s1.com, s1.rot, newton.E0, every)
        self._energy(s0.x, s0.com, s0.rot, newton.E_TRIAL, every)
        inputs = [self.ls, self.layout, s0.x, s0.com, s0.rot, s1.x, s1.com, s1.rot, self.loop]
        wp.launch(newton.keep_better_start, n + self.n_bodies, inputs, device=d)
        st = self.settings
        inputs = [self.ls, self.nt, self.energy_history, s0.contact_stats, s0.elastic_age, st.hessian_period, st.max_cg, st.max_cg_contact]
        wp.launch(newton.newton_begin, self.worlds, [*inputs, self.cg.counters, self.loop], device=d)
        wp.capture_while(self.loop[newton.LOOP_NEWTON : newton.LOOP_NEWTON + 1], self._newton_iteration)
        wp.launch(integrator.finish_nodes, n, [dt, s0.x, s0.v, s1.x, s1.v, s1.v_last], device=d)
        wp.launch(
            integrator.finish_bodies,
            self.n_bodies,
            [dt, s0.com, s0.rot, s0.vel, s0.omega, s1.com, s1.rot, s1.vel, s1.omega, s1.vel_last, s1.omega_last],
            device=d,
        )
        self.inverted.zero_()
        self.tets.count_inverted(s1.x, self.inverted)
        self.measure_contacts(s1, s1.contact_stats, with_lagged=True)
        inputs = [self.nt, self.ls, self.cg.counters, self.inverted, s1.contact_stats, self.energy_history, self.frame_stats, s1.elastic_age]
        wp.launch(newton.frame_stats, self.worlds, inputs, device=d)
        if self.frame_stats_host is not self.frame_stats:
            wp.copy(self.frame_stats_host, self.frame_stats)

    def measure_contacts(self, state: StepState, stats_out: wp.array, with_lagged: bool) -> None:
        """The contact figures of ``state`` (``kernels.object_contact.N_CONTACT_STATS``) into
        ``stats_out``; the terms that need their lagged data (the object samples' skin triangles,
        chosen at a frame's start) only ``with_lagged``."""
        stats_out.zero_()
        for t in self.terms:
            t.measure(state.x, state.com, state.rot, state.lagged, stats_out, with_lagged)

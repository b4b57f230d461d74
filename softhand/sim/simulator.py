"""``Simulator``: the soft hand stepped one implicit frame at a time (docs/architecture.md, "The simulator").

Each frame minimises the incremental potential over skin nodes and the 16 bones: inertia and damping,
gravity, stable Neo-Hookean skin, skin–bone coupling, joint anchors, joint axes and limits, and the
tracking springs that pull every bone toward the pose given to :meth:`Simulator.set_target`.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterable, Sequence

import numpy as np
import warp as wp

from softhand.checks import number, vector3, warp_device
from softhand.hand.anthropometry import N_BONES
from softhand.hand.kinematics import check_pose, exp_so3
from softhand.hand.model import Hand
from softhand.kernels import linalg, newton
from softhand.kernels.object_contact import N_CONTACT_STATS
from softhand.sim.control import Control
from softhand.sim.model import Material, build_hand_model
from softhand.sim.objects import RIGID_OBJECT_TYPES
from softhand.sim.solver import NewtonSolver, SolverSettings
from softhand.sim.state import State

START_PENETRATION_WARNING = 1e-3
"""m: a contact deeper than this at the start of the first frame (or the first after
:meth:`Simulator.reset`), or after it, means the scene started overlapped, and :meth:`Simulator.step`
warns. (An object resting on something sinks at most ``sim_model.RESTING_DEPTH``, whatever its mass.)"""


class Simulator:
    """A soft hand (and, with grasping, rigid objects) simulated by implicit Euler steps in Warp.

    After each :meth:`step`, ``stats`` holds ``newton_iterations``, ``matrix_builds`` (Newton iterations
    that rebuilt the Hessian; the others reused it, ``SolverSettings.hessian_period``),
    ``linear_iterations`` (CG, summed),
    ``residual`` (infinity norm of the last accepted Newton step, m), ``converged``, ``energy`` (the
    frame's incremental potential up to a constant, J) and ``energy_history`` (after each Newton
    iteration), ``max_penetration`` (m), ``contacts`` (samples and skin nodes in contact),
    ``normal_force`` (N, summed over those contacts), ``inverted_tets``, ``replaced`` (the hand was
    moved onto a target that jumped, see ``replace_distance``) and ``seconds`` (wall time).

    Args:
        hand: the hand to simulate (:func:`softhand.load_hand`).
        objects: rigid objects (:class:`~softhand.sim.objects.Box`, ``Sphere``, ``Capsule``, ``MeshObject``),
            simulated in the same solve; they touch the floor and the skin (the skin's surface nodes
            against each object's signed distance, the object's surface samples against the skin's
            triangles).
        floor: height of the floor plane y = floor (m); the hand does not touch it (as in the paper).
        gravity: (3,) m/s^2.
        dt: time step (s), one frame per :meth:`step`.
        friction: Coulomb coefficient for contacts.
        device: Warp device, ``"cpu"`` or ``"cuda"`` (``"cuda:N"``).
        material: skin and skeleton settings (:class:`~softhand.sim.model.Material`).
        settings: iteration budget and tolerances (:class:`~softhand.sim.solver.SolverSettings`).
        replace_distance: a target whose root is farther than this from the last target's (m) is a
            jump no hand makes in one frame (a tracker that lost the hand and found it elsewhere):
            the next :meth:`step` first moves the simulated hand rigidly onto the new root, at rest
            velocity, instead of dragging the skin through space; objects stay. ``stats["replaced"]``
            says so.
    """

    def __init__(
        self,
        hand: Hand,
        objects: Sequence = (),
        floor: float = 0.0,
        gravity: Sequence[float] = (0.0, -9.81, 0.0),
        dt: float = 1.0 / 90.0,
        friction: float = 0.8,
        device: str = "cpu",
        material: Material | None = None,
        settings: SolverSettings | None = None,
        replace_distance: float = 0.1,
    ) -> None:
        if not isinstance(hand, Hand):
            raise ValueError(f"hand must be a softhand.Hand, got {type(hand).__name__}")
        if isinstance(objects, (*RIGID_OBJECT_TYPES, str)) or not isinstance(objects, Iterable | None):
            raise ValueError(f"objects must be a list of softhand objects, got {type(objects).__name__}")
        objects = tuple(objects or ())
        for i, o in enumerate(objects):
            if not isinstance(o, RIGID_OBJECT_TYPES):
                raise ValueError(f"objects[{i}] must be a softhand Box, Sphere, Capsule or MeshObject, got {type(o).__name__}")
        if material is not None and not isinstance(material, Material):
            raise ValueError(f"material must be a softhand.Material, got {type(material).__name__}")
        if settings is not None and not isinstance(settings, SolverSettings):
            raise ValueError(f"settings must be a softhand.SolverSettings, got {type(settings).__name__}")
        self.hand = hand
        self._dt = number("dt", dt, positive=True)
        self.floor = number("floor", floor)
        self.friction = number("friction", friction, minimum=0.0)
        self.replace_distance = number("replace_distance", replace_distance, positive=True)
        self.gravity = vector3("gravity", gravity)
        self.material = material or Material()
        self.settings = settings or SolverSettings()
        self.device = warp_device("device", device)
        self.objects = objects
        self.model = build_hand_model(hand, self.material, self.dt, objects, self.friction)
        self.frame = 0
        self.stats: dict = {}
        with wp.ScopedDevice(self.device):
            self._solver = NewtonSolver(
                self.model,
                self.settings,
                self.device,
                self.floor,
                self.material.stick_distance,
                self.material.contact_stiffness,
                self.dt,
                self.material.damping,
                self.gravity,
            )
            # The state and the next: each step reads one and writes the other, then they swap; the
            # frame is one captured graph per direction.
            self._states = [self._solver.new_state(), self._solver.new_state()]
        self._current = 0
        self.control = Control(self.device)
        self._graphs: list = [None, None]
        self._start_contacts = wp.zeros(N_CONTACT_STATS, dtype=wp.float64, device=self.device)
        self._joint_minus_com = hand.joint_positions - self.model.bodies.rest_com[:N_BONES]
        self._target_root = np.zeros(3)
        self._replace_at: np.ndarray | None = None  # (4, 4) root frame to move the hand onto
        self.set_target(hand.zero_pose())

    @property
    def dt(self) -> float:
        """The time step, s: fixed at construction (the model's stiffnesses and the captured frame
        depend on it); build another Simulator for another step."""
        return self._dt

    # --- driving --------------------------------------------------------------------------------
    def set_target(self, q: np.ndarray) -> None:
        """Pull the bones toward pose ``q`` (the retargeted intermediate hand) from the next step on.

        A root more than ``replace_distance`` from the last target's re-places the hand at the next
        step (see the class). ``q`` must be finite, real and plausible (:func:`~softhand.hand.kinematics.check_pose`).
        """
        q = check_pose(self.hand.skeleton, q)
        T = self.hand.bone_transforms(q)
        if np.linalg.norm(T[0, :3, 3] - self._target_root) > self.replace_distance:
            self._replace_at = T[0]
        self._target_root = T[0, :3, 3].copy()
        R = T[:, :3, :3]
        self.control.set(T[:, :3, 3] - np.einsum("bij,bj->bi", R, self._joint_minus_com), R)

    def reset(self, q: np.ndarray | None = None) -> None:
        """Start over at frame 0 with the hand at rest, placed rigidly at the root pose of ``q`` (the
        rest pose if None), at zero velocity; objects stay as they are. The target becomes ``q``."""
        q = self.hand.zero_pose() if q is None else check_pose(self.hand.skeleton, q)
        R = exp_so3(q[3:6])
        t = q[0:3]
        self._place_hand(self.model.rest_positions @ R.T + t, self.model.bodies.rest_com[:N_BONES] @ R.T + t,
                         np.broadcast_to(R, (N_BONES, 3, 3)))  # fmt: skip
        self._solver.assume_contact(self._state)
        self.frame = 0
        self.stats = {}
        self.set_target(q)
        self._replace_at = None  # the hand is at q's root already

    def _replace_hand(self, root: np.ndarray) -> None:
        """Move every skin node and bone rigidly so that the root bone's frame becomes ``root`` (4, 4),
        at rest velocity (:meth:`_place_hand`). Objects stay."""
        current = self.bone_transforms()[0]
        turn = root[:3, :3] @ current[:3, :3].T
        shift = root[:3, 3] - turn @ current[:3, 3]
        state = self._state
        self._place_hand(self.vertices() @ turn.T + shift, state.com.numpy()[:N_BONES] @ turn.T + shift,
                         np.einsum("ij,bjk->bik", turn, state.rot.numpy()[:N_BONES]))  # fmt: skip

    def _place_hand(self, x: np.ndarray, com: np.ndarray, rot: np.ndarray) -> None:
        """Put the skin nodes at ``x`` (N, 3) and the bones' centres and rotations at ``com``
        (N_BONES, 3) and ``rot`` (N_BONES, 3, 3) at rest; drop the contacts' friction anchors. Objects stay."""
        self._state.place(x, com, rot)
        self._solver.forget_contacts(self._state)

    @property
    def _state(self):
        """The current state (a :class:`~softhand.sim.step_state.StepState`): what the next step starts from."""
        return self._states[self._current]

    def step(self) -> None:
        """Advance one frame of ``dt`` seconds. In the first frame (and the first after :meth:`reset`)
        a ``RuntimeWarning`` says if a contact is deeper than :data:`START_PENETRATION_WARNING` at its
        start or end: the scene started with an object inside the hand, the floor or another object."""
        solver, k = self._solver, self._current
        start = time.perf_counter()
        replaced = self._replace_at is not None
        if replaced:
            self._replace_hand(self._replace_at)
            self._replace_at = None
        with wp.ScopedDevice(self.device):
            start_depth = 0.0
            if self.frame == 0:
                solver.measure_contacts(self._state, self._start_contacts, with_lagged=False)
                start_depth = float(self._start_contacts.numpy()[0])
            # The whole frame is one captured graph on either device (Newton, CG and line-search loops
            # included, as conditional nodes): on the CPU too, replaying it is faster than launching
            # with bitwise equal results (docs/performance.md).
            state_in, state_out = self._states[k], self._states[1 - k]
            if self._graphs[k] is None:
                with wp.ScopedCapture(self.device) as capture:
                    solver.step(state_in, state_out, self.control)
                self._graphs[k] = capture.graph
            wp.capture_launch(self._graphs[k])
            nt = solver.nt.numpy()
            ls = solver.ls.numpy()
            cg_int = solver.cg.counters.numpy()
            inverted = int(solver.inverted.numpy()[0])
            contact = state_out.contact_stats.numpy()
            history = solver.energy_history.numpy()[: int(nt[newton.N_ITER]) + 1].copy()
        self._current = 1 - k
        self.frame += 1
        self.stats = {
            "newton_iterations": int(nt[newton.N_ITER]),
            "matrix_builds": int(nt[newton.MATRIX_BUILDS]),
            "linear_iterations": int(cg_int[linalg.CG_TOTAL]),
            "residual": float(ls[newton.RESIDUAL]),
            "converged": bool(nt[newton.CONVERGED]),
            "energy": float(ls[newton.E0]),
            "energy_history": history,
            "max_penetration": float(contact[0]),
            "contacts": int(contact[1]),
            "normal_force": float(contact[2]),
            "inverted_tets": inverted,
            "replaced": replaced,
            "seconds": time.perf_counter() - start,
        }
        depth = max(start_depth, float(contact[0]))
        if self.frame == 1 and depth > START_PENETRATION_WARNING:
            warnings.warn(
                f"in the first frame a contact is {depth * 1e3:.1f} mm deep: an object started inside the hand, the floor "
                "or another object; place the objects clear of each other and of the hand, or reset(q) the hand to a "
                "root pose clear of them",
                RuntimeWarning,
                stacklevel=2,
            )

    # --- the whole state --------------------------------------------------------------------------
    def get_state(self) -> State:
        """A copy of the dynamic state (positions, velocities, contact memory, frame count) and of the
        control in force (the target of :meth:`set_target`):
        :meth:`set_state` on this or another simulator of the same hand, objects and settings continues
        from it bit for bit."""
        arrays = {name: a.numpy().copy() for name, a in self._state_arrays().items()}
        return State(self.frame, arrays, self._target_root.copy(), None if self._replace_at is None else self._replace_at.copy())

    def set_state(self, state: State) -> None:
        """Continue from ``state`` (:meth:`get_state`). A state of another scene (other arrays or
        shapes) is a ``ValueError``, and the simulation is left as it was."""
        if not isinstance(state, State):
            raise ValueError(f"state must be a softhand.State, got {type(state).__name__}")
        carried = self._state_arrays()
        if set(state.arrays) != set(carried):
            raise ValueError(f"state: holds {sorted(state.arrays)}, this simulator carries {sorted(carried)} (another scene)")
        checked = {}
        for name, a in carried.items():
            values, like = np.asarray(state.arrays[name]), a.numpy()  # like: this array's shape and dtype as numpy sees them
            if values.shape != like.shape or not np.all(np.isfinite(values)):
                raise ValueError(f"state: {name!r} has shape {values.shape} or non-finite values; this simulator's is {like.shape}")
            checked[name] = np.ascontiguousarray(values, dtype=like.dtype)
        for name, a in carried.items():  # only once every array is known good: a bad state changes nothing
            a.assign(checked[name])
        self.frame = int(state.frame)
        self._target_root = np.asarray(state.target_root, dtype=np.float64).copy()
        self._replace_at = None if state.replace_at is None else np.asarray(state.replace_at, dtype=np.float64).copy()
        self.stats = {}

    def _state_arrays(self) -> dict[str, wp.array]:
        """The current state's arrays and the control in force, by name."""
        return {**self._state.arrays(), **self.control.arrays()}

    # --- reading the state ----------------------------------------------------------------------
    def vertices(self) -> np.ndarray:
        """(N, 3) tet node positions (m), a copy."""
        return self._state.x.numpy().copy()

    def bone_transforms(self) -> np.ndarray:
        """(N_BONES, 4, 4) world transforms of the bone frames (origin at each bone's proximal joint)."""
        R = self._state.rot.numpy()[:N_BONES]
        com = self._state.com.numpy()[:N_BONES]
        T = np.zeros((N_BONES, 4, 4))
        T[:, :3, :3] = R
        T[:, :3, 3] = com + np.einsum("bij,bj->bi", R, self._joint_minus_com)
        T[:, 3, 3] = 1.0
        return T

    def object_transforms(self) -> np.ndarray:
        """(n_objects, 4, 4) world transforms of the objects' frames."""
        n = len(self.objects)
        R = self._state.rot.numpy()[N_BONES:].reshape(n, 3, 3)
        com = self._state.com.numpy()[N_BONES:].reshape(n, 3)
        T = np.zeros((n, 4, 4))
        T[:, :3, :3] = R
        T[:, :3, 3] = com - np.einsum("bij,bj->bi", R, self.model.object_com_local)
        T[:, 3, 3] = 1.0
        return T

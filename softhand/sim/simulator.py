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

from softhand.checks import integer, number, vector3, warp_device
from softhand.hand.anthropometry import N_BONES
from softhand.hand.kinematics import bone_transforms, check_poses, exp_so3
from softhand.hand.model import Hand
from softhand.kernels import newton
from softhand.kernels.object_contact import N_CONTACT_STATS
from softhand.sim.batch import stack_models
from softhand.sim.control import Control, PoseTargets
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

    **Worlds.** With ``worlds=N`` the simulator steps N independent scenes in one set of launches per
    frame (one block-diagonal solve; a world that has converged takes no more work): the same hand
    mesh (each world may have its own uniformly scaled :class:`~softhand.hand.model.Hand`) and the same
    list of object kinds (each world its own poses, sizes, masses and friction). Then
    :meth:`set_target` and :meth:`reset` take ``(N, n_dofs)`` (or ``(n_dofs,)`` for every world),
    :meth:`vertices` is ``(N, V, 3)``, :meth:`bone_transforms` ``(N, 16, 4, 4)``,
    :meth:`object_transforms` ``(N, n_objects, 4, 4)`` and every ``stats`` value but ``seconds`` an
    array over the worlds (``energy_history`` a list); world k matches the same scene simulated alone.
    ``worlds=1`` keeps the shapes of one scene.

    Args:
        hand: the hand to simulate (:func:`softhand.load_hand`), or one per world (alike but for a
            uniform scale: one mesh and skeleton).
        objects: rigid objects (:class:`~softhand.sim.objects.Box`, ``Sphere``, ``Capsule``, ``MeshObject``),
            simulated in the same solve; they touch the floor and the skin (the skin's surface nodes
            against each object's signed distance, the object's surface samples against the skin's
            triangles). With worlds: one list for every world, or a list of lists, one per world (the
            same kinds in the same order).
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
        worlds: how many independent scenes to step at once (see above); by default the count of
            ``hand`` or of ``objects`` where they are per world, else 1.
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
        worlds: int | None = None,
    ) -> None:
        hands, world_objects = _per_world(hand, objects, worlds)
        hand, objects = hands[0], world_objects[0]
        if material is not None and not isinstance(material, Material):
            raise ValueError(f"material must be a softhand.Material, got {type(material).__name__}")
        if settings is not None and not isinstance(settings, SolverSettings):
            raise ValueError(f"settings must be a softhand.SolverSettings, got {type(settings).__name__}")
        self.hand = hand
        self.hands = hands
        """The hand of each world."""
        self.worlds = len(hands)
        self._dt = number("dt", dt, positive=True)
        self.floor = number("floor", floor)
        self.friction = number("friction", friction, minimum=0.0)
        self.replace_distance = number("replace_distance", replace_distance, positive=True)
        self.gravity = vector3("gravity", gravity)
        self.material = material or Material()
        self.settings = settings or SolverSettings()
        self.device = warp_device("device", device)
        self.objects = objects
        """World 0's objects (each world's: :attr:`world_objects`)."""
        self.world_objects = world_objects
        models: dict = {}  # alike worlds share one model: a batch of one scene builds it once
        keys = [(id(h), tuple(id(o) for o in objs)) for h, objs in zip(hands, world_objects)]
        for key, h, objs in zip(keys, hands, world_objects):
            if key not in models:
                models[key] = build_hand_model(h, self.material, self.dt, objs, self.friction)
        self.model = stack_models([models[key] for key in keys])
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
        self.control = Control(self.device, self.worlds)
        self._graphs: list = [None, None]
        W, nb = self.worlds, self.model.world_bodies
        self._start_contacts = wp.zeros((W, N_CONTACT_STATS), dtype=wp.float64, device=self.device)
        # The body indices of each world's bones, world after world.
        self._bones = (np.arange(W)[:, None] * nb + np.arange(N_BONES)).ravel()
        rest_com = self.model.bodies.rest_com[self._bones].reshape(W, N_BONES, 3)
        self._joint_minus_com = np.stack([h.joint_positions for h in hands]) - rest_com
        self._pose_targets = PoseTargets(hands, self._joint_minus_com, self.device)
        self._target_root = np.zeros((W, 3))
        self._replace_at: np.ndarray | None = None  # (W, 4, 4) root frames to move the hands onto, NaN where none
        self.set_target(hand.zero_pose())

    @property
    def dt(self) -> float:
        """The time step, s: fixed at construction (the model's stiffnesses and the captured frame
        depend on it); build another Simulator for another step."""
        return self._dt

    # --- driving --------------------------------------------------------------------------------
    def set_target(self, q: np.ndarray) -> None:
        """Pull the bones toward pose ``q`` (the retargeted intermediate hand) from the next step on:
        ``(n_dofs,)``, or with worlds ``(worlds, n_dofs)`` (a pose per world; one pose is every world's).

        A root more than ``replace_distance`` from the last target's re-places the hand at the next
        step (see the class). ``q`` must be finite, real and plausible (:func:`~softhand.hand.kinematics.check_pose`).
        """
        q = check_poses(self.hand.skeleton, q, self.worlds)
        roots = q[:, 0:3]  # the root bone's origin is the pose's translation
        jumped = np.linalg.norm(roots - self._target_root, axis=1) > self.replace_distance
        if jumped.any():
            if self._replace_at is None:
                self._replace_at = np.full((self.worlds, 4, 4), np.nan)
            for k in np.flatnonzero(jumped):
                self._replace_at[k] = bone_transforms(self.hands[k].skeleton, q[k])[0]
        self._target_root = roots.copy()
        self._pose_targets.write(q, self.control)

    def reset(self, q: np.ndarray | None = None) -> None:
        """Start over at frame 0 with the hand at rest, placed rigidly at the root pose of ``q`` (the
        rest pose if None; with worlds one pose or one per world), at zero velocity; objects stay as
        they are. The target becomes ``q``."""
        q = check_poses(self.hand.skeleton, self.hand.zero_pose() if q is None else q, self.worlds)
        W = self.worlds
        R = np.stack([exp_so3(r) for r in q[:, 3:6]])
        t = q[:, None, 0:3]
        rest_x = self.model.rest_positions.reshape(W, -1, 3)
        rest_com = self.model.bodies.rest_com[self._bones].reshape(W, N_BONES, 3)
        self._place_hands(rest_x @ R.transpose(0, 2, 1) + t, rest_com @ R.transpose(0, 2, 1) + t, np.repeat(R, N_BONES, axis=0))
        self._solver.assume_contact(self._state)
        self.frame = 0
        self.stats = {}
        self.set_target(q)
        self._replace_at = None  # the hands are at q's roots already

    def _replace_hands(self, roots: np.ndarray) -> None:
        """Move every skin node and bone of each world whose ``roots`` (W, 4, 4) entry is not NaN
        rigidly so that its root bone's frame becomes it, at rest velocity (:meth:`_place_hands`).
        Objects, and the other worlds' hands, stay."""
        W, state = self.worlds, self._state
        x = state.x.numpy().reshape(W, -1, 3)
        com = state.com.numpy()[self._bones].reshape(W, N_BONES, 3)
        rot = state.rot.numpy()[self._bones].reshape(W, N_BONES, 3, 3)
        current = self._bone_transforms()[:, 0]
        for w in np.flatnonzero(~np.isnan(roots[:, 0, 0])):
            turn = roots[w, :3, :3] @ current[w, :3, :3].T
            shift = roots[w, :3, 3] - turn @ current[w, :3, 3]
            x[w], com[w], rot[w] = x[w] @ turn.T + shift, com[w] @ turn.T + shift, np.einsum("ij,bjk->bik", turn, rot[w])
        self._place_hands(x, com, rot.reshape(-1, 3, 3))

    def _place_hands(self, x: np.ndarray, com: np.ndarray, rot: np.ndarray) -> None:
        """Put the skin nodes at ``x`` (W, N, 3) and the bones' centres and rotations at ``com``
        (W, N_BONES, 3) and ``rot`` (W N_BONES, 3, 3), at rest; drop the contacts' friction anchors.
        Objects stay."""
        self._state.place(x.reshape(-1, 3), self._bones, com.reshape(-1, 3), rot)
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
        replaced = np.zeros(self.worlds, dtype=bool)
        if self._replace_at is not None:
            replaced = ~np.isnan(self._replace_at[:, 0, 0])
            self._replace_hands(self._replace_at)
            self._replace_at = None
        with wp.ScopedDevice(self.device):
            start_depth = 0.0
            if self.frame == 0:
                solver.measure_contacts(self._state, self._start_contacts, with_lagged=False)
                start_depth = float(self._start_contacts.numpy()[:, 0].max())
            # The whole frame is one captured graph on either device (Newton, CG and line-search loops
            # included, as conditional nodes): on the CPU too, replaying it is faster than launching
            # with bitwise equal results (docs/performance.md).
            state_in, state_out = self._states[k], self._states[1 - k]
            if self._graphs[k] is None:
                with wp.ScopedCapture(self.device) as capture:
                    solver.step(state_in, state_out, self.control)
                self._graphs[k] = capture.graph
            wp.capture_launch(self._graphs[k])
            wp.synchronize_device(self.device)
            table = solver.frame_stats_host.numpy().copy()
        self._current = 1 - k
        self.frame += 1
        iterations = table[newton.STAT_ITERATIONS].astype(int)
        contact, history = table[newton.STAT_CONTACTS :][:N_CONTACT_STATS].T, table[newton.STAT_CONTACTS + N_CONTACT_STATS :]
        stats = {
            "newton_iterations": iterations,
            "matrix_builds": table[newton.STAT_BUILDS].astype(int),
            "linear_iterations": table[newton.STAT_CG].astype(int),
            "residual": table[newton.STAT_RESIDUAL],
            "converged": table[newton.STAT_CONVERGED] != 0,
            "energy": table[newton.STAT_ENERGY],
            "energy_history": [history[: it + 1, w].copy() for w, it in enumerate(iterations)],
            "max_penetration": contact[:, 0].copy(),
            "contacts": contact[:, 1].astype(int),
            "normal_force": contact[:, 2].copy(),
            "inverted_tets": table[newton.STAT_INVERTED].astype(int),
            "replaced": replaced,
        }
        if self.worlds == 1:  # one scene: plain numbers
            stats = {name: v[0] if name == "energy_history" else v[0].item() for name, v in stats.items()}
        self.stats = {**stats, "seconds": time.perf_counter() - start}
        depth = max(start_depth, float(contact[:, 0].max()))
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
        replace_at = None if self._replace_at is None else self._one_or_all(self._replace_at.copy())
        return State(self.frame, arrays, self._one_or_all(self._target_root.copy()), replace_at)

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
        self._target_root = np.asarray(state.target_root, dtype=np.float64).reshape(self.worlds, 3).copy()
        self._replace_at = None if state.replace_at is None else np.asarray(state.replace_at, dtype=np.float64).reshape(self.worlds, 4, 4).copy()
        self._solver.refresh_elastic(self._state)
        self.stats = {}

    def _state_arrays(self) -> dict[str, wp.array]:
        """The current state's arrays and the control in force, by name."""
        return {**self._state.arrays(), **self.control.arrays()}

    # --- reading the state ----------------------------------------------------------------------
    def _one_or_all(self, values: np.ndarray) -> np.ndarray:
        """``values`` (worlds, ...) as the API gives them: without the world axis for one world."""
        return values[0] if self.worlds == 1 else values

    def vertices(self) -> np.ndarray:
        """(N, 3) tet node positions (m), a copy; with worlds (worlds, N, 3)."""
        return self._one_or_all(self._state.x.numpy().reshape(self.worlds, -1, 3).copy())

    def _bodies(self, first: int, count: int, worlds: slice) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (w, count, 3, 3) and centres of mass (w, count, 3) of bodies ``first ..`` of each
        world in ``worlds``; only those worlds' bodies come from the device."""
        nb, (start, stop, _) = self.model.world_bodies, worlds.indices(self.worlds)
        s = self._state
        rot = s.rot[start * nb : stop * nb].numpy().reshape(stop - start, nb, 3, 3)[:, first : first + count]
        com = s.com[start * nb : stop * nb].numpy().reshape(stop - start, nb, 3)[:, first : first + count]
        return rot, com

    def _bone_transforms(self, worlds: slice = slice(None)) -> np.ndarray:
        """(w, N_BONES, 4, 4) bone transforms of the worlds ``worlds``."""
        R, com = self._bodies(0, N_BONES, worlds)
        T = np.zeros((len(R), N_BONES, 4, 4))
        T[..., :3, :3] = R
        T[..., :3, 3] = com + np.einsum("wbij,wbj->wbi", R, self._joint_minus_com[worlds])
        T[..., 3, 3] = 1.0
        return T

    def _object_transforms(self, worlds: slice = slice(None)) -> np.ndarray:
        """(w, n_objects, 4, 4) object transforms of the worlds ``worlds``."""
        n = len(self.objects)
        R, com = self._bodies(N_BONES, n, worlds)
        T = np.zeros((len(R), n, 4, 4))
        T[..., :3, :3] = R
        T[..., :3, 3] = com - np.einsum("wbij,wbj->wbi", R, self.model.object_com_local.reshape(self.worlds, n, 3)[worlds])
        T[..., 3, 3] = 1.0
        return T

    def bone_transforms(self) -> np.ndarray:
        """(N_BONES, 4, 4) world transforms of the bone frames (origin at each bone's proximal joint);
        with worlds (worlds, N_BONES, 4, 4)."""
        return self._one_or_all(self._bone_transforms())

    def object_transforms(self) -> np.ndarray:
        """(n_objects, 4, 4) world transforms of the objects' frames; with worlds (worlds, n_objects, 4, 4)."""
        return self._one_or_all(self._object_transforms())


def _per_world(hand, objects, worlds) -> tuple[list[Hand], list[tuple]]:
    """The hand and the objects of each world, checked: ``hand`` a Hand or one per world, ``objects``
    a list of objects or one list per world, ``worlds`` their count (None: theirs, else 1)."""
    hands = list(hand) if isinstance(hand, Sequence) else [hand]
    for k, h in enumerate(hands):
        if not isinstance(h, Hand):
            raise ValueError(f"hand must be a softhand.Hand or a list of them, got {type(h).__name__}" + (f" at hand[{k}]" if len(hands) > 1 else ""))
    if isinstance(objects, (*RIGID_OBJECT_TYPES, str)) or not isinstance(objects, Iterable | None):
        raise ValueError(f"objects must be a list of softhand objects, got {type(objects).__name__}")
    objects = list(objects or ())
    nested = bool(objects) and all(isinstance(o, Sequence) and not isinstance(o, str) for o in objects)
    lists = [tuple(o) for o in objects] if nested else [tuple(objects)]
    counts = {len(hands), len(lists)} - {1}
    if worlds is not None:
        counts.add(integer("worlds", worlds))
    if len(counts) > 1:
        raise ValueError(f"worlds: {worlds} worlds, {len(hands)} hands and {len(lists)} object lists do not agree")
    n = counts.pop() if counts else 1
    hands, lists = hands * (n // len(hands)), lists * (n // len(lists))
    for w, objs in enumerate(lists):
        where = f"objects[{w}]" if nested else "objects"
        for i, o in enumerate(objs):
            if not isinstance(o, RIGID_OBJECT_TYPES):
                raise ValueError(f"{where}[{i}] must be a softhand Box, Sphere, Capsule or MeshObject, got {type(o).__name__}")
        if [type(o) for o in objs] != [type(o) for o in lists[0]]:
            raise ValueError(f"{where}: every world needs the same kinds of objects in the same order as world 0's")
    return hands, lists


class WorldView:
    """World ``k`` of a batch :class:`Simulator` seen as one scene's simulator, read-only: its hand,
    objects, frame, vertices, bone and object transforms and stats, for what records one scene
    (:class:`~softhand.io.usd.UsdRecorder`). It reads the batch's current state: make a view, then step
    the batch."""

    def __init__(self, sim: Simulator, k: int) -> None:
        if not 0 <= integer("k", k, minimum=0) < sim.worlds:
            raise ValueError(f"k: the batch has worlds 0 to {sim.worlds - 1}, got {k}")
        self.batch, self.k = sim, k
        self.hand, self.objects = sim.hands[k], sim.world_objects[k]
        self.dt, self.floor, self.gravity, self.friction = sim.dt, sim.floor, sim.gravity, sim.friction

    @property
    def frame(self) -> int:
        return self.batch.frame

    @property
    def stats(self) -> dict:
        """The batch's stats of this world."""
        s = self.batch.stats
        return {name: v if name == "seconds" or self.batch.worlds == 1 else v[self.k] for name, v in s.items()}

    def vertices(self) -> np.ndarray:
        n = self.batch.model.world_nodes
        return self.batch._state.x[self.k * n : (self.k + 1) * n].numpy().copy()  # only this world's from the device

    def bone_transforms(self) -> np.ndarray:
        return self.batch._bone_transforms(slice(self.k, self.k + 1))[0]

    def object_transforms(self) -> np.ndarray:
        return self.batch._object_transforms(slice(self.k, self.k + 1))[0]

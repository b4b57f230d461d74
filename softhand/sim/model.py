"""The simulation model of a hand: masses, bone bodies and every energy term's static data (numpy).

Built once from a :class:`~softhand.hand.model.Hand` and the material settings; the simulator copies it to the
device. Unknown blocks follow kernels/springs.py: node i is block i, bone b's centre of mass block
``N + 2b`` and its rotation increment block ``N + 2b + 1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softhand.checks import number
from softhand.hand.anthropometry import N_BONES, palm_metacarpals
from softhand.hand.kinematics import axis_angle_matrix, exp_so3
from softhand.hand.model import Hand
from softhand.hand.skeleton import N_ROOT_DOFS, PARENTS
from softhand.kernels import springs
from softhand.kernels.elasticity import snh_lame

BONE_DENSITY = 1900.0
"""kg/m^3, cortical bone."""
BONE_RADIUS_FRACTION = 0.4
"""Bone radius as a fraction of the skin radius around it."""
RESTING_DEPTH = 1e-4
"""m: how deep an object's weight at :data:`STANDARD_GRAVITY` presses its samples into what it rests
on, at most (their stiffness grows with the mass from ``Material.contact_stiffness``)."""
STANDARD_GRAVITY = 9.81
"""m/s^2."""


@dataclass(frozen=True)
class Material:
    """Settings of the soft hand (SI units); the defaults are soft tissue and a firm skeleton.

    Attributes:
        youngs_modulus: skin Young's modulus, Pa (soft tissue: 10–100 kPa).
        poisson_ratio: skin Poisson ratio (0.45–0.49).
        density: skin density, kg/m^3.
        damping: mass-proportional damping rate, 1/s (drag toward the last frame's positions).
        coupling_stiffness: N/m of each skin node's tie to its bone.
        joint_stiffness: N/m of each joint's anchor tie between parent and child.
        axis_stiffness: N m of each joint-axis constraint (penalty on a dot product of unit axes).
        limit_stiffness: N m of each joint limit (penalty on sin of the excess angle).
        track_stiffness: N/m pulling each bone's centre of mass to the target pose.
        track_rotation_stiffness: N m/rad pulling each bone's orientation to the target pose.
        contact_stiffness: N/m of the penalty at each contact sample (at 4000 the close of a 3 cm,
            300 g cube in the whole hand pressed 1.25 mm deep; 0.95 mm at 8000, docs/performance.md).
        stick_distance: m, the elastic give of static friction: a contact this far from its friction
            anchor feels the full Coulomb force, and beyond it the anchor slides (kernels/friction.py).
    """

    youngs_modulus: float = 50e3
    poisson_ratio: float = 0.45
    density: float = 1050.0
    damping: float = 2.0
    coupling_stiffness: float = 2000.0
    joint_stiffness: float = 5e4
    axis_stiffness: float = 100.0
    limit_stiffness: float = 400.0
    track_stiffness: float = 2000.0
    track_rotation_stiffness: float = 4.0
    contact_stiffness: float = 8000.0
    stick_distance: float = 1e-4

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            object.__setattr__(self, name, number(name, getattr(self, name), minimum=0.0))  # frozen: normalise once
        if not 0.0 <= self.poisson_ratio < 0.5:
            raise ValueError(f"poisson_ratio must be in [0, 0.5), got {self.poisson_ratio!r}")
        if self.youngs_modulus <= 0.0 or self.density <= 0.0:
            raise ValueError("youngs_modulus and density must be positive")
        if self.stick_distance <= 0.0:  # friction's smoothing divides by it
            raise ValueError(f"stick_distance must be a positive distance in metres, got {self.stick_distance!r}")


@dataclass
class SpringSet:
    """Zero-length springs (kernels/springs.py layout), appended in groups."""

    kind_a: list = field(default_factory=list)
    index_a: list = field(default_factory=list)
    local_a: list = field(default_factory=list)
    kind_b: list = field(default_factory=list)
    index_b: list = field(default_factory=list)
    local_b: list = field(default_factory=list)
    stiffness: list = field(default_factory=list)

    def add(self, kind_a, index_a, local_a, kind_b, index_b, local_b, stiffness) -> slice:
        """Append springs (each argument broadcast to the group's size); return their index range."""
        n = max(np.size(a) for a in (index_a, index_b, stiffness))
        start = len(self.stiffness)
        self.kind_a += [int(kind_a)] * n
        self.index_a += list(np.broadcast_to(index_a, n).astype(int))
        self.local_a += list(np.broadcast_to(local_a, (n, 3)))
        self.kind_b += [int(kind_b)] * n
        self.index_b += list(np.broadcast_to(index_b, n).astype(int))
        self.local_b += list(np.broadcast_to(local_b, (n, 3)))
        self.stiffness += list(np.broadcast_to(stiffness, n).astype(float))
        return slice(start, start + n)

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "kind_a": np.array(self.kind_a, dtype=np.int32),
            "index_a": np.array(self.index_a, dtype=np.int32),
            "local_a": np.array(self.local_a, dtype=np.float64).reshape(-1, 3),
            "kind_b": np.array(self.kind_b, dtype=np.int32),
            "index_b": np.array(self.index_b, dtype=np.int32),
            "local_b": np.array(self.local_b, dtype=np.float64).reshape(-1, 3),
            "stiffness": np.array(self.stiffness, dtype=np.float64),
        }


@dataclass(frozen=True)
class Bodies:
    """Rigid bodies (bones first, then objects): mass (kg), initial centre of mass (m) and rotation,
    principal axes (columns, body frame) and second moments ``int rho (r . e_k)^2 dV`` (kg m^2),
    initial velocity (m/s) and angular velocity (rad/s)."""

    mass: np.ndarray
    rest_com: np.ndarray
    rest_rot: np.ndarray
    moment_axes: np.ndarray
    moments: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray

    @staticmethod
    def concatenate(*parts: "Bodies") -> "Bodies":
        """The bodies of ``parts``, one after another."""
        return Bodies(*(np.concatenate([getattr(p, f) for p in parts]) for f in parts[0].__dataclass_fields__))


def _cylinder_parts(hand: Hand) -> list[list[tuple[np.ndarray, np.ndarray, float]]]:
    """Each bone as cylinders (start, end, radius): one per phalanx, the four metacarpals for the palm."""
    parts: list[list[tuple[np.ndarray, np.ndarray, float]]] = [[] for _ in range(N_BONES)]
    joints = hand.joint_positions
    for b in range(1, N_BONES):
        parts[b].append((joints[b], hand.bone_ends[b], BONE_RADIUS_FRACTION * hand.bone_radii[b]))
    palm_r = BONE_RADIUS_FRACTION * 0.5 * hand.bone_radii[0]
    for base, mcp in palm_metacarpals(joints, hand.length):
        parts[0].append((base, mcp, palm_r))
    return parts


def bone_bodies(hand: Hand) -> Bodies:
    """Mass, centre of mass and principal second moments of each bone, from cylinders of bone."""
    mass = np.zeros(N_BONES)
    com = np.zeros((N_BONES, 3))
    axes = np.zeros((N_BONES, 3, 3))
    moments = np.zeros((N_BONES, 3))
    for b, cylinders in enumerate(_cylinder_parts(hand)):
        ms, cs, Js = [], [], []
        for start, end, r in cylinders:
            axis = end - start
            length = float(np.linalg.norm(axis))
            d = axis / length
            m = BONE_DENSITY * np.pi * r * r * length
            # Second moment of a solid cylinder about its centre: m l^2/12 along the axis, m r^2/4 across.
            J = m * length**2 / 12.0 * np.outer(d, d) + m * r * r / 4.0 * (np.eye(3) - np.outer(d, d))
            ms.append(m)
            cs.append(0.5 * (start + end))
            Js.append(J)
        mass[b] = sum(ms)
        com[b] = sum(m * c for m, c in zip(ms, cs)) / mass[b]
        J = sum(Ji + m * np.outer(c - com[b], c - com[b]) for m, c, Ji in zip(ms, cs, Js))
        w, v = np.linalg.eigh(J)
        moments[b] = w
        axes[b] = v
    zero = np.zeros((N_BONES, 3))
    return Bodies(mass, com, np.broadcast_to(np.eye(3), (N_BONES, 3, 3)).copy(), axes, moments, zero, zero.copy())


def object_bodies(objects) -> Bodies:
    """The rigid objects as bodies: their centre of mass, rotation and velocities at the start."""
    n = len(objects)
    mass = np.array([o.total_mass() for o in objects])
    rot = np.array([exp_so3(o.rotation) for o in objects]).reshape(n, 3, 3)
    com = np.array([o.position + R @ o.com_local() for o, R in zip(objects, rot)]).reshape(n, 3)
    moments, axes = [], []
    for o, m in zip(objects, mass):
        w, v = np.linalg.eigh(m * o.unit_second_moment())
        moments.append(w)
        axes.append(v)
    vel = np.array([o.velocity + np.cross(o.angular_velocity, R @ o.com_local()) for o, R in zip(objects, rot)]).reshape(n, 3)
    omega = np.array([o.angular_velocity for o in objects]).reshape(n, 3)
    return Bodies(mass, com, rot, np.array(axes).reshape(n, 3, 3), np.array(moments).reshape(n, 3), vel, omega)


def node_masses(hand: Hand, density: float) -> np.ndarray:
    """Lumped node masses (kg): a quarter of each adjacent tet's mass."""
    from softhand.hand.tetmesh import signed_volumes

    m = np.zeros(hand.n_vertices)
    np.add.at(m, hand.tets.ravel(), np.repeat(signed_volumes(hand.rest_vertices, hand.tets) * density / 4.0, 4))
    return m


@dataclass(frozen=True)
class AxisTerms:
    """Dot-product joint terms (kernels/joint_axes.py layout)."""

    body_a: np.ndarray
    axis_a: np.ndarray
    body_b: np.ndarray
    axis_b: np.ndarray
    target: np.ndarray
    stiffness: np.ndarray
    one_sided: np.ndarray


def _perpendicular(a: np.ndarray) -> np.ndarray:
    t = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = np.cross(a, t)
    return p / np.linalg.norm(p)


def joint_axis_terms(hand: Hand, material: Material) -> AxisTerms:
    """Axis constraints and limits of every joint, from the skeleton's DOF axes (rest frame).

    A DOF rotates by q about its axis ``n``; with ``b`` a child axis perpendicular to ``n`` the limit
    ``q >= lo`` is ``b_q . (R(n, lo) (n x b)) = sin(q - lo) >= 0`` and ``q <= hi`` is
    ``b_q . (-R(n, hi) (n x b)) = sin(hi - q) >= 0``.
    """
    sk = hand.skeleton
    rows: list[tuple] = []
    for bone in range(1, N_BONES):
        dofs = np.flatnonzero(sk.dof_bones == bone)
        parent = int(PARENTS[bone])
        limits = sk.dof_limits[N_ROOT_DOFS + dofs]
        axes = sk.dof_axes[dofs]
        if len(dofs) == 1:
            n = axes[0]
            b1 = _perpendicular(n)
            b2 = np.cross(n, b1)
            rows += [(parent, n, bone, b1, 0.0, material.axis_stiffness, 0), (parent, n, bone, b2, 0.0, material.axis_stiffness, 0)]
            lo, hi = limits[0]
            rows += [
                (parent, axis_angle_matrix(n, lo) @ np.cross(n, b1), bone, b1, 0.0, material.limit_stiffness, 1),
                (parent, -axis_angle_matrix(n, hi) @ np.cross(n, b1), bone, b1, 0.0, material.limit_stiffness, 1),
            ]
        elif len(dofs) == 2:
            a1, a2 = axes
            rows.append((parent, a1, bone, a2, float(a1 @ a2), material.axis_stiffness, 0))
            # First rotation, about the parent's a1: the child's a2 turns by q1.
            (lo1, hi1), (lo2, hi2) = limits
            c1 = np.cross(a1, a2)
            rows += [
                (parent, axis_angle_matrix(a1, lo1) @ c1, bone, a2, 0.0, material.limit_stiffness, 1),
                (parent, -axis_angle_matrix(a1, hi1) @ c1, bone, a2, 0.0, material.limit_stiffness, 1),
            ]
            # Second rotation, about the child's a2: seen from the child the parent's a1 turns by -q2,
            # to cos(q2) a1 + sin(q2) (a1 x a2).
            rows += [
                (parent, a1, bone, np.cos(lo2) * c1 - np.sin(lo2) * a1, 0.0, material.limit_stiffness, 1),
                (parent, a1, bone, -(np.cos(hi2) * c1 - np.sin(hi2) * a1), 0.0, material.limit_stiffness, 1),
            ]
        else:
            raise ValueError(f"bone {hand.bone_names[bone]} has {len(dofs)} DOFs; joints of 1 or 2 are supported")
    cols = list(zip(*rows))
    return AxisTerms(
        body_a=np.array(cols[0], dtype=np.int32),
        axis_a=np.array(cols[1], dtype=np.float64),
        body_b=np.array(cols[2], dtype=np.int32),
        axis_b=np.array(cols[3], dtype=np.float64),
        target=np.array(cols[4], dtype=np.float64),
        stiffness=np.array(cols[5], dtype=np.float64),
        one_sided=np.array(cols[6], dtype=np.int32),
    )


@dataclass(frozen=True)
class HandModel:
    """Everything static about a simulated hand (numpy arrays, SI units).

    Bodies are the 16 bones, then the objects. The springs come in named groups (``groups``): node
    inertia, body translational inertia, body rotational inertia (3 per body, along the principal
    axes), bone tracking position and orientation (3 per bone), whose fixed ends are rewritten every
    frame, then the static ties (coupling, joint anchors). The object samples (``sample_*``) are
    points of the objects, from their centres of mass in their body frames; they touch the floor, the
    skin (kernels/sample_contact.py) and, as the pairs ``pair_sample`` x ``pair_object`` with the
    coefficients ``pair_friction``, every other object (kernels/object_pair_contact.py).
    """

    n_nodes: int
    rest_positions: np.ndarray
    tets: np.ndarray
    dm_inv: np.ndarray
    rest_volume: np.ndarray
    mu: float
    lam: float
    node_mass: np.ndarray
    bodies: Bodies
    springs: dict[str, np.ndarray]
    groups: dict[str, slice]
    axes: AxisTerms
    object_com_local: np.ndarray
    sample_body: np.ndarray
    sample_local: np.ndarray
    sample_stiffness: np.ndarray
    sample_friction: np.ndarray
    body_damping: np.ndarray
    skin_nodes: np.ndarray
    surface_faces: np.ndarray
    object_shape_kind: np.ndarray
    object_shape_size: np.ndarray
    object_thickness: np.ndarray
    object_meshes: tuple
    object_friction: np.ndarray
    pair_sample: np.ndarray
    pair_object: np.ndarray
    pair_friction: np.ndarray
    worlds: int = 1
    """Worlds of the batch the arrays hold (:func:`softhand.sim.batch.stack_models`): 1 for one scene."""

    @property
    def n_blocks(self) -> int:
        return self.n_nodes + 2 * len(self.bodies.mass)

    @property
    def world_nodes(self) -> int:
        """Skin nodes of one world."""
        return self.n_nodes // self.worlds

    @property
    def world_bodies(self) -> int:
        """Bodies of one world: its 16 bones, then its objects."""
        return len(self.bodies.mass) // self.worlds

    @property
    def world_objects(self) -> int:
        """Objects of one world."""
        return len(self.object_shape_kind) // self.worlds

    @property
    def object_body(self) -> np.ndarray:
        """The body index of each object (of every world)."""
        k = np.arange(len(self.object_shape_kind))
        per = max(self.world_objects, 1)
        return (k // per) * self.world_bodies + N_BONES + k % per

    @property
    def world_skin_nodes(self) -> int:
        """Skin surface nodes of one world."""
        return len(self.skin_nodes) // self.worlds


def build_hand_model(hand: Hand, material: Material, dt: float, objects=(), friction: float = 0.8) -> HandModel:
    """The model of ``hand`` and rigid ``objects`` with ``material`` for time step ``dt`` (s).

    Targets of the springs start at the initial state; ``friction`` is the Coulomb coefficient of
    objects that do not set their own.

    Inertia with mass-proportional damping ``c`` is a spring to the predicted position: ``m/(2h^2)
    |x - x_pred|^2 + c m/(2h) |x - x_n|^2`` equals ``m (1 + c h)/(2h^2) |x - x_target|^2`` up to a constant,
    so the inertia springs get stiffness ``m (1 + c h) / h^2`` (and second moments for rotations).
    """
    from softhand.hand.tetmesh import signed_volumes

    x = hand.rest_vertices
    tets = hand.tets
    d = x[tets[:, 1:]] - x[tets[:, :1]]
    dm = np.transpose(d, (0, 2, 1))
    bodies = bone_bodies(hand)
    if objects:
        bodies = Bodies.concatenate(bodies, object_bodies(objects))
    n_bodies = len(bodies.mass)
    masses = node_masses(hand, material.density)
    mu, lam = snh_lame(material.youngs_modulus, material.poisson_ratio)
    n = hand.n_vertices
    bones = np.arange(N_BONES)
    zero = np.zeros(3)
    body_damping = np.concatenate([np.full(N_BONES, material.damping), np.zeros(n_bodies - N_BONES)])
    inertia = (1.0 + material.damping * dt) / dt**2
    body_inertia = (1.0 + body_damping * dt) / dt**2

    s = SpringSet()
    groups = {
        "node_inertia": s.add(springs.NODE, np.arange(n), zero, springs.FIXED, 0, x, inertia * masses),
        "body_inertia": s.add(
            springs.BODY_POINT, np.arange(n_bodies), zero, springs.FIXED, 0, bodies.rest_com, body_inertia * bodies.mass
        ),
        "body_rot_inertia": s.add(
            springs.BODY_VECTOR,
            np.repeat(np.arange(n_bodies), 3),
            bodies.moment_axes.transpose(0, 2, 1).reshape(-1, 3),
            springs.FIXED,
            0,
            np.einsum("bij,bjk->bki", bodies.rest_rot, bodies.moment_axes).reshape(-1, 3),
            (body_inertia[:, None] * bodies.moments).reshape(-1),
        ),
        "track": s.add(springs.BODY_POINT, bones, zero, springs.FIXED, 0, bodies.rest_com[:N_BONES], material.track_stiffness),
        "track_rot": s.add(
            springs.BODY_VECTOR,
            np.repeat(bones, 3),
            np.tile(np.eye(3), (N_BONES, 1)),
            springs.FIXED,
            0,
            np.tile(np.eye(3), (N_BONES, 1)),
            # sum_k k/2 |R e_k - R_t e_k|^2 = k |d|^2 for a small turn d: k = stiffness / 2.
            0.5 * material.track_rotation_stiffness,
        ),
    }
    a = hand.attachment
    groups["coupling"] = s.add(
        springs.BODY_POINT, a.bones, x[a.nodes] - bodies.rest_com[a.bones], springs.NODE, a.nodes, zero, material.coupling_stiffness
    )
    children = np.arange(1, N_BONES)
    parents = PARENTS[1:]
    joints = hand.joint_positions[children]
    groups["joint_anchor"] = s.add(
        springs.BODY_POINT,
        parents,
        joints - bodies.rest_com[parents],
        springs.BODY_POINT,
        children,
        joints - bodies.rest_com[children],
        material.joint_stiffness,
    )
    samples = [o.surface_samples() - o.com_local() for o in objects]
    sample_body = np.concatenate([np.full(len(p), N_BONES + k) for k, p in enumerate(samples)]) if objects else np.zeros(0)
    friction_of = [friction if o.friction is None else o.friction for o in objects]
    # Stiff enough that an object's weight on a sixth of its samples (a box's face) sinks it at most
    # RESTING_DEPTH: the penalty's resting depth does not grow with the mass.
    sample_stiffness = [np.full(len(p), max(material.contact_stiffness, 6.0 * o.total_mass() * STANDARD_GRAVITY / (len(p) * RESTING_DEPTH)))
                        for o, p in zip(objects, samples)]  # fmt: skip
    owner = sample_body.astype(int) - N_BONES
    pairs = [(s, o) for s in range(len(owner)) for o in range(len(objects)) if o != owner[s]]
    pair_sample, pair_object = (np.array(c, dtype=np.int32).reshape(-1) for c in zip(*pairs)) if pairs else (np.zeros(0, np.int32),) * 2
    return HandModel(
        n_nodes=n,
        rest_positions=x.copy(),
        tets=tets.astype(np.int32),
        dm_inv=np.linalg.inv(dm),
        rest_volume=signed_volumes(x, tets),
        mu=mu,
        lam=lam,
        node_mass=masses,
        bodies=bodies,
        springs=s.arrays(),
        groups=groups,
        axes=joint_axis_terms(hand, material),
        object_com_local=np.array([o.com_local() for o in objects]).reshape(-1, 3),
        sample_body=sample_body.astype(np.int32),
        sample_local=np.concatenate(samples).reshape(-1, 3) if objects else np.zeros((0, 3)),
        sample_stiffness=np.concatenate(sample_stiffness) if objects else np.zeros(0),
        body_damping=body_damping,
        skin_nodes=np.unique(hand.surface_faces).astype(np.int32),
        surface_faces=hand.surface_faces.astype(np.int32),
        object_shape_kind=np.array([o.contact_shape()[0] for o in objects], dtype=np.int32),
        object_shape_size=np.array([o.contact_shape()[1] for o in objects]).reshape(-1, 3),
        object_thickness=np.array([o.half_thickness() for o in objects], dtype=np.float64),
        object_meshes=tuple(o.contact_mesh() for o in objects),
        object_friction=np.array(friction_of, dtype=np.float64),
        sample_friction=np.concatenate([np.full(len(p), f) for p, f in zip(samples, friction_of)]) if objects else np.zeros(0),
        pair_sample=pair_sample,
        pair_object=pair_object,
        pair_friction=0.5 * (np.array(friction_of)[owner[pair_sample]] + np.array(friction_of)[pair_object]) if pairs else np.zeros(0),
    )

"""Rigid objects for the hand to grasp: boxes, spheres, capsules and watertight meshes (SI units).

Each object has a mass (or a density), an initial pose (position of its frame's origin, rotation vector)
and velocity, a Coulomb friction coefficient, and gives the simulator its centre of mass, principal
second moments ``int rho (r . e)^2 dV`` and surface sample points (body frame) for contact.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from softhand.checks import number, vector3


def _normalise(obj, name: str, value) -> None:
    """Store a checked field on a frozen object; arrays become read-only, so that an object cannot
    change after its checks (a simulator copies it when it is built)."""
    if isinstance(value, np.ndarray):
        value.setflags(write=False)
    object.__setattr__(obj, name, value)


@dataclass(kw_only=True, frozen=True)
class RigidObject:
    """Common state of a rigid object; use :class:`Box`, :class:`Sphere`, :class:`Capsule` or
    :class:`MeshObject`.

    Attributes:
        mass: kg (give mass or density).
        density: kg/m^3, used when mass is None (default 500).
        position: (3,) m, the object frame's origin.
        rotation: (3,) rotation vector of the object frame, rad.
        velocity: (3,) m/s; angular_velocity: (3,) rad/s (world frame).
        friction: Coulomb coefficient with the hand and the floor; None takes the simulator's.
    """

    mass: float | None = None
    density: float | None = None
    position: tuple = (0.0, 0.0, 0.0)
    rotation: tuple = (0.0, 0.0, 0.0)
    velocity: tuple = (0.0, 0.0, 0.0)
    angular_velocity: tuple = (0.0, 0.0, 0.0)
    friction: float | None = None

    def _validate_common(self) -> None:
        _normalise(self, "position", vector3("position", self.position))
        _normalise(self, "rotation", vector3("rotation", self.rotation))
        _normalise(self, "velocity", vector3("velocity", self.velocity))
        _normalise(self, "angular_velocity", vector3("angular_velocity", self.angular_velocity))
        if self.mass is not None:
            _normalise(self, "mass", number("mass", self.mass, positive=True))
        if self.density is not None:
            _normalise(self, "density", number("density", self.density, positive=True))
        if self.friction is not None:
            _normalise(self, "friction", number("friction", self.friction, minimum=0.0))

    def _mass_from(self, volume: float) -> float:
        if self.mass is not None:
            return self.mass
        return (self.density if self.density is not None else 500.0) * volume

    # Interface used by the simulator ---------------------------------------------------------
    def volume(self) -> float:
        raise NotImplementedError

    def com_local(self) -> np.ndarray:
        """Centre of mass in the object frame, m."""
        return np.zeros(3)

    def unit_second_moment(self) -> np.ndarray:
        """int (r r^T) dV / V about the centre of mass (m^2), body frame."""
        raise NotImplementedError

    def surface_samples(self) -> np.ndarray:
        """(S, 3) points on the surface (object frame), for contact."""
        raise NotImplementedError

    def half_thickness(self) -> float:
        """Half the object's thinnest dimension (m): how deep a point can go before it is nearer to
        the far side."""
        raise NotImplementedError

    def total_mass(self) -> float:
        return self._mass_from(self.volume())

    def contact_shape(self) -> tuple[int, np.ndarray]:
        """(kind, size) of the shape the skin contacts (kernels/object_contact.py)."""
        raise NotImplementedError

    def contact_mesh(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(vertices (V, 3) m in the object frame, faces (F, 3)) of the surface the skin's nodes query
        for their distance, or None for an analytic shape."""
        return None


@dataclass(frozen=True)
class Box(RigidObject):
    """An axis-aligned (in its frame) box of ``half_extents`` (3,) m; its frame is at its centre."""

    half_extents: tuple = (0.005, 0.005, 0.005)

    def __post_init__(self) -> None:
        _normalise(self, "half_extents", vector3("half_extents", self.half_extents, positive=True))
        self._validate_common()

    def volume(self) -> float:
        return float(8.0 * np.prod(self.half_extents))

    def unit_second_moment(self) -> np.ndarray:
        return np.diag(self.half_extents**2 / 3.0)

    def contact_shape(self) -> tuple[int, np.ndarray]:
        return 0, self.half_extents.copy()

    def half_thickness(self) -> float:
        return float(self.half_extents.min())

    def surface_samples(self) -> np.ndarray:
        # Corners, points along every edge and a grid on every face, so that edges and faces touch too.
        t = np.linspace(-1.0, 1.0, 5)
        g = np.stack(np.meshgrid(t, t, t, indexing="ij"), axis=-1).reshape(-1, 3)
        on_surface = np.any(np.abs(g) == 1.0, axis=1)
        return g[on_surface] * self.half_extents


@dataclass(frozen=True)
class Sphere(RigidObject):
    """A sphere of ``radius`` m; its frame is at its centre."""

    radius: float = 0.01

    def __post_init__(self) -> None:
        _normalise(self, "radius", number("radius", self.radius, positive=True))
        self._validate_common()

    def volume(self) -> float:
        return 4.0 / 3.0 * np.pi * self.radius**3

    def unit_second_moment(self) -> np.ndarray:
        return np.eye(3) * self.radius**2 / 5.0

    def contact_shape(self) -> tuple[int, np.ndarray]:
        return 1, np.array([self.radius, 0.0, 0.0])

    def half_thickness(self) -> float:
        return self.radius

    def surface_samples(self) -> np.ndarray:
        import trimesh

        return trimesh.creation.icosphere(subdivisions=2, radius=self.radius).vertices.copy()


@dataclass(frozen=True)
class Capsule(RigidObject):
    """A capsule of ``radius`` m whose axis runs along its frame's y from -half_height to +half_height."""

    radius: float = 0.01
    half_height: float = 0.02

    def __post_init__(self) -> None:
        _normalise(self, "radius", number("radius", self.radius, positive=True))
        _normalise(self, "half_height", number("half_height", self.half_height, positive=True))
        self._validate_common()

    def _mesh(self):
        import trimesh

        # trimesh's capsule runs along z from 0 to height: centre it and turn its axis to y.
        m = trimesh.creation.capsule(height=2.0 * self.half_height, radius=self.radius, count=[16, 16])
        m.apply_translation(-m.bounds.mean(axis=0))
        m.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2.0, [1.0, 0.0, 0.0]))
        return m

    def volume(self) -> float:
        return np.pi * self.radius**2 * (2.0 * self.half_height + 4.0 / 3.0 * self.radius)

    def unit_second_moment(self) -> np.ndarray:
        return _unit_second_moment_of_mesh(self._mesh())

    def contact_shape(self) -> tuple[int, np.ndarray]:
        return 2, np.array([self.radius, self.half_height, 0.0])

    def half_thickness(self) -> float:
        return self.radius

    def surface_samples(self) -> np.ndarray:
        return self._mesh().vertices.copy()


@dataclass(frozen=True)
class MeshObject(RigidObject):
    """A watertight triangle mesh (a file trimesh reads, or a ``trimesh.Trimesh``), in metres."""

    mesh: object = None

    def __post_init__(self) -> None:
        import trimesh

        source = self.mesh
        if isinstance(source, (str, os.PathLike)):
            if not os.path.isfile(source):
                raise FileNotFoundError(f"mesh: no file at {str(source)!r}")
            try:
                source = trimesh.load(source, force="mesh")
            except Exception as e:  # trimesh raises many kinds for unreadable files
                raise ValueError(f"mesh: {str(self.mesh)!r} is not a mesh trimesh can read ({e})") from None
        if not isinstance(source, trimesh.Trimesh):
            raise ValueError(f"mesh must be a path or a trimesh.Trimesh, got {type(self.mesh).__name__}")
        if not np.all(np.isfinite(source.vertices)):
            raise ValueError("mesh must have finite vertices (it contains NaN or inf)")
        if not source.is_watertight or source.volume <= 0.0:
            raise ValueError("mesh must be watertight with outward faces (positive volume)")
        _normalise(self, "mesh", source)
        self._validate_common()

    def volume(self) -> float:
        return float(self.mesh.volume)

    def com_local(self) -> np.ndarray:
        return np.asarray(self.mesh.center_mass, dtype=np.float64)

    def unit_second_moment(self) -> np.ndarray:
        return _unit_second_moment_of_mesh(self.mesh)

    def surface_samples(self) -> np.ndarray:
        return np.asarray(self.mesh.vertices, dtype=np.float64).copy()

    def half_thickness(self) -> float:
        return float(0.5 * self.mesh.extents.min())

    def contact_shape(self) -> tuple[int, np.ndarray]:
        return 3, np.zeros(3)

    def contact_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.mesh.vertices, dtype=np.float64), np.asarray(self.mesh.faces, dtype=np.int32)


def _unit_second_moment_of_mesh(mesh) -> np.ndarray:
    """int r r^T dV / V about the centre of mass, from trimesh's inertia tensor at unit density."""
    inertia = np.asarray(mesh.moment_inertia) / mesh.volume  # I = tr(J) 1 - J per unit mass
    return 0.5 * np.trace(inertia) * np.eye(3) - inertia


RIGID_OBJECT_TYPES = (Box, Sphere, Capsule, MeshObject)

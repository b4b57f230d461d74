"""Named groups of the solver's device arrays. Each group iterates over its arrays in the order the
kernels take them, so ``*group`` passes them all and a name says which one a launch uses."""

from __future__ import annotations

from dataclasses import dataclass, fields

import warp as wp


class ArrayGroup:
    """A dataclass of arrays that unpacks (``*group``) in field order."""

    def __iter__(self):
        return (getattr(self, f.name) for f in fields(self))


@dataclass
class JointAxes(ArrayGroup):
    """The dot-product joint terms (kernels/joint_axes.py): the two bodies, their axes in body frames,
    the target dot product, the stiffness and whether the term is one-sided (a limit)."""

    body_a: wp.array
    axis_a: wp.array
    body_b: wp.array
    axis_b: wp.array
    target: wp.array
    stiffness: wp.array
    one_sided: wp.array


@dataclass
class ObjectSamples(ArrayGroup):
    """Points on the objects' surfaces (their body and position in its frame, from the centre of mass)
    with their contact stiffness and their object's friction: they touch the floor
    (kernels/floor_contact.py), the skin (kernels/sample_contact.py) and the other objects
    (kernels/object_pair_contact.py)."""

    body: wp.array
    local: wp.array
    stiffness: wp.array
    friction: wp.array

    @property
    def points(self) -> tuple[wp.array, wp.array]:
        """(body, local): where the samples are."""
        return self.body, self.local


@dataclass
class FloorLag(ArrayGroup):
    """What a sample's floor contact keeps from the frame's start: its normal force and friction anchor."""

    force: wp.array
    anchor: wp.array


@dataclass
class SkinObjectPairs(ArrayGroup):
    """Every skin node against every object (kernels/object_contact.py): the nodes, the objects'
    bodies, their shapes (kind, size, mesh id, centre-of-mass offset) and their friction."""

    nodes: wp.array
    bodies: wp.array
    shape_kind: wp.array
    shape_size: wp.array
    mesh: wp.array
    com_offset: wp.array
    friction: wp.array

    @property
    def shapes(self) -> tuple[wp.array, ...]:
        """The geometry without the friction: what the step bound and the penetration need."""
        return self.nodes, self.bodies, self.shape_kind, self.shape_size, self.mesh, self.com_offset


@dataclass
class ContactLag(ArrayGroup):
    """What a contact keeps from the frame's start (kernels/friction.py): normal force, normal and
    friction anchor."""

    force: wp.array
    normal: wp.array
    anchor: wp.array

    @classmethod
    def zeros(cls, shape, device) -> "ContactLag":
        """Zeroed arrays of ``shape`` (one per contact) on ``device``."""
        return cls(wp.zeros(shape, dtype=wp.float64, device=device), wp.zeros(shape, dtype=wp.vec3d, device=device),
                   wp.zeros(shape, dtype=wp.vec3d, device=device))  # fmt: skip


@dataclass
class SampleLag(ArrayGroup):
    """An object sample's contact with the skin, chosen at the frame's start: the skin triangle, its
    normal and the barycentric weights of the nearest point, then the normal force and the friction
    anchor's offset from that point."""

    face: wp.array
    normal: wp.array
    weights: wp.array
    force: wp.array
    anchor: wp.array

    @property
    def triangle(self) -> tuple[wp.array, wp.array, wp.array]:
        """(face, normal, weights): where on the skin the sample presses."""
        return self.face, self.normal, self.weights

"""A batch of worlds as one model: ``W`` copies of one scene whose arrays are laid end to end, so that
every kernel steps them all in one launch (kernels/worlds.py has the layout).

The worlds share the hand's mesh and skeleton and the list of object kinds; the hand's size (a
uniformly scaled hand), the objects' poses, sizes, masses and friction may differ from world to world.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from softhand.kernels import springs
from softhand.sim.model import AxisTerms, Bodies, HandModel

SAME_IN_EVERY_WORLD = ("tets", "surface_faces", "object_shape_kind")
"""Arrays that make a scene's topology: equal in every world of a batch."""


def _check_alike(models: Sequence[HandModel]) -> None:
    first = models[0]
    for k, m in enumerate(models[1:], start=1):
        for name in SAME_IN_EVERY_WORLD:
            if not np.array_equal(getattr(m, name), getattr(first, name)):
                raise ValueError(f"worlds: world {k}'s {name} differ from world 0's; a batch's worlds share the hand's mesh and the object kinds")
        for name, sizes in (
            ("bodies", (len(m.bodies.mass), len(first.bodies.mass))),
            ("object samples", (len(m.sample_body), len(first.sample_body))),
            ("springs", (len(m.springs["stiffness"]), len(first.springs["stiffness"]))),
        ):
            if sizes[0] != sizes[1]:
                raise ValueError(f"worlds: world {k} has {sizes[0]} {name}, world 0 {sizes[1]}; a batch's worlds must be alike")
        if m.mu != first.mu or m.lam != first.lam:
            raise ValueError(f"worlds: world {k}'s skin material differs from world 0's")
        if not all(np.array_equal(m.springs[key], first.springs[key]) for key in ("kind_a", "kind_b")):
            raise ValueError(f"worlds: world {k}'s springs differ in kind from world 0's")


def _stacked_springs(models: Sequence[HandModel]) -> tuple[dict[str, np.ndarray], dict[str, slice]]:
    """Every world's springs, group after group (a group's springs world after world, so that a group
    stays one range), with node and body indices moved to each world's."""
    n, nb = models[0].n_nodes, len(models[0].bodies.mass)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in models[0].springs}
    groups: dict[str, slice] = {}
    start = 0
    for name, group in models[0].groups.items():
        for w, m in enumerate(models):
            for key in parts:
                values = m.springs[key][group]
                if key in ("index_a", "index_b"):
                    kind = m.springs["kind_" + key[-1]][group]
                    shift = np.select([kind == springs.NODE, (kind == springs.BODY_POINT) | (kind == springs.BODY_VECTOR)], [w * n, w * nb], 0)
                    values = values + shift.astype(values.dtype)
                parts[key].append(values)
        size = group.stop - group.start
        groups[name] = slice(start, start + size * len(models))
        start += size * len(models)
    return {k: np.concatenate(v) for k, v in parts.items()}, groups


def stack_models(models: Sequence[HandModel]) -> HandModel:
    """One model of the worlds ``models`` (alike: one hand mesh, one list of object kinds), their arrays
    end to end: nodes world after world, then bodies world after world, each term's elements world
    after world (a spring group's springs too). A ``ValueError`` if the worlds are not alike."""
    if not models:
        raise ValueError("worlds: a batch needs at least one world")
    if len(models) == 1:
        return models[0]
    _check_alike(models)
    W = len(models)
    n, nb = models[0].n_nodes, len(models[0].bodies.mass)
    n_obj, n_samples = len(models[0].object_shape_kind), len(models[0].sample_body)
    node_shift = [w * n for w in range(W)]
    body_shift = [w * nb for w in range(W)]

    def cat(name: str, shifts=None) -> np.ndarray:
        values = [getattr(m, name) for m in models]
        if shifts is not None:
            values = [v + s for v, s in zip(values, shifts)]
        return np.concatenate(values)

    spring_arrays, groups = _stacked_springs(models)
    axes = AxisTerms(**{
        f.name: np.concatenate([getattr(m.axes, f.name) + (body_shift[w] if f.name.startswith("body") else 0) for w, m in enumerate(models)])
        for f in dataclasses.fields(AxisTerms)
    })  # fmt: skip
    bodies = Bodies.concatenate(*(m.bodies for m in models))
    first = models[0]
    return dataclasses.replace(
        first,
        n_nodes=n * W,
        rest_positions=cat("rest_positions"),
        tets=cat("tets", node_shift).astype(np.int32),
        dm_inv=cat("dm_inv"),
        rest_volume=cat("rest_volume"),
        node_mass=cat("node_mass"),
        bodies=bodies,
        springs=spring_arrays,
        groups=groups,
        axes=axes,
        object_com_local=cat("object_com_local"),
        sample_body=cat("sample_body", body_shift).astype(np.int32),
        sample_local=cat("sample_local"),
        sample_stiffness=cat("sample_stiffness"),
        sample_friction=cat("sample_friction"),
        body_damping=cat("body_damping"),
        skin_nodes=cat("skin_nodes", node_shift).astype(np.int32),
        surface_faces=cat("surface_faces", node_shift).astype(np.int32),
        object_shape_kind=cat("object_shape_kind").astype(np.int32),
        object_shape_size=cat("object_shape_size").reshape(-1, 3),
        object_thickness=cat("object_thickness"),
        object_meshes=tuple(mesh for m in models for mesh in m.object_meshes),
        object_friction=cat("object_friction"),
        pair_sample=cat("pair_sample", [w * n_samples for w in range(W)]).astype(np.int32),
        pair_object=cat("pair_object", [w * n_obj for w in range(W)]).astype(np.int32),
        pair_friction=cat("pair_friction"),
        worlds=W,
    )

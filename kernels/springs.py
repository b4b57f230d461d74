"""Zero-length springs between endpoints on tet nodes, rigid bodies or fixed targets.

One kernel serves every quadratic tie of the simulator: node inertia (node to its inertial prediction),
body inertia (body point or body axis to its prediction), skin-bone coupling (body point to node), joint
anchors (body point to body point) and pose tracking (body point or axis to a target). Each spring is
``k/2 |p_A - p_B|^2`` with endpoints of four kinds:

- ``FIXED``: a world point ``local`` (m), no unknowns;
- ``NODE``: tet node ``index``, unknown block ``index``;
- ``BODY_POINT``: ``c_b + R_b local`` of body ``index`` (``local`` from its centre of mass, body frame);
- ``BODY_VECTOR``: ``R_b local`` (an axis carried by the body's rotation only).

Unknowns are 3-blocks: node i is block i, body b's translation is block ``n_nodes + 2b`` and its rotation
increment ``n_nodes + 2b + 1``, a world-frame rotation vector ``d`` with ``R <- exp(d) R``. For a body
endpoint with lever ``a = R local`` the point moves as ``dp = dc + d x a + 1/2 d x (d x a)``, which gives
the exact gradient and Hessian below; ``project_spd`` keeps only the Gauss–Newton part ``J^T k J``
(positive semi-definite), dropping the lever's second-order term.
"""

import numpy as np
import warp as wp

from . import MODULE_OPTIONS
from .worlds import body_world, node_world

wp.set_module_options(MODULE_OPTIONS)

FIXED = wp.constant(0)
NODE = wp.constant(1)
BODY_POINT = wp.constant(2)
BODY_VECTOR = wp.constant(3)

SLOTS_PER_KIND = {0: 0, 1: 1, 2: 2, 3: 1}
"""Unknown blocks an endpoint of each kind moves (FIXED, NODE, BODY_POINT, BODY_VECTOR).

A spring with ``n = SLOTS_PER_KIND[kind_a] + SLOTS_PER_KIND[kind_b]`` unknown blocks writes ``n * n``
Hessian blocks, from its ``hess_offset`` on, row-major over its slots in the order (A translation,
A rotation, B translation, B rotation), skipping the slots its endpoints do not have."""


@wp.func
def endpoint_position(kind: int, index: int, local: wp.vec3d, x: wp.array(dtype=wp.vec3d), body_com: wp.array(dtype=wp.vec3d), body_rot: wp.array(dtype=wp.mat33d)):
    if kind == NODE:
        return x[index]
    if kind == BODY_POINT:
        return body_com[index] + body_rot[index] * local
    if kind == BODY_VECTOR:
        return body_rot[index] * local
    return local


@wp.func
def spring_stretch(
    kind_a: int, index_a: int, local_a: wp.vec3d, kind_b: int, index_b: int, local_b: wp.vec3d,
    x: wp.array(dtype=wp.vec3d), body_com: wp.array(dtype=wp.vec3d), body_rot: wp.array(dtype=wp.mat33d),
):  # fmt: skip
    """p_A - p_B of one spring."""
    return endpoint_position(kind_a, index_a, local_a, x, body_com, body_rot) - endpoint_position(
        kind_b, index_b, local_b, x, body_com, body_rot
    )


@wp.func
def lever_curvature(f: wp.vec3d, a: wp.vec3d):
    """Hessian term of a body point's second-order motion ``1/2 d x (d x a)`` under a force f:
    ``sym(f a^T) - (f . a) I`` on the body's rotation block."""
    return wp.float64(0.5) * (wp.outer(f, a) + wp.outer(a, f)) - wp.dot(f, a) * wp.identity(3, dtype=wp.float64)


@wp.func
def endpoint_lever(kind: int, index: int, local: wp.vec3d, body_rot: wp.array(dtype=wp.mat33d)):
    if kind == BODY_POINT or kind == BODY_VECTOR:
        return body_rot[index] * local
    return wp.vec3d()


@wp.func
def translation_dof(kind: int, index: int, n_nodes: int):
    if kind == NODE:
        return index
    if kind == BODY_POINT:
        return n_nodes + 2 * index
    return -1


@wp.func
def rotation_dof(kind: int, index: int, n_nodes: int):
    if kind == BODY_POINT or kind == BODY_VECTOR:
        return n_nodes + 2 * index + 1
    return -1


@wp.func
def slot_dof(slot: int, kind_a: int, index_a: int, kind_b: int, index_b: int, n_nodes: int):
    if slot == 0:
        return translation_dof(kind_a, index_a, n_nodes)
    if slot == 1:
        return rotation_dof(kind_a, index_a, n_nodes)
    if slot == 2:
        return translation_dof(kind_b, index_b, n_nodes)
    return rotation_dof(kind_b, index_b, n_nodes)


@wp.func
def _kind_slots(kind: int):
    if kind == BODY_POINT:
        return 2
    if kind == NODE or kind == BODY_VECTOR:
        return 1
    return 0


@wp.func
def slot_count(kind_a: int, kind_b: int):
    return _kind_slots(kind_a) + _kind_slots(kind_b)


@wp.func
def slot_jacobian(slot: int, lever_a: wp.vec3d, lever_b: wp.vec3d):
    """d(p_A - p_B)/d(slot unknowns): +I, -[a_A]x, -I, +[a_B]x."""
    if slot == 0:
        return wp.identity(3, dtype=wp.float64)
    if slot == 1:
        return -wp.skew(lever_a)
    if slot == 2:
        return -wp.identity(3, dtype=wp.float64)
    return wp.skew(lever_b)


@wp.kernel
def spring_pattern(
    # Model:
    kind_a: wp.array(dtype=int),
    index_a: wp.array(dtype=int),
    kind_b: wp.array(dtype=int),
    index_b: wp.array(dtype=int),
    hess_offset: wp.array(dtype=int),
    n_nodes: int,
    # Out:
    rows_out: wp.array(dtype=int),
    cols_out: wp.array(dtype=int),
):
    """Block (row, column) of each Hessian block a spring writes (see SLOTS_PER_KIND)."""
    s = wp.tid()
    n = slot_count(kind_a[s], kind_b[s])
    ri = int(0)
    for i in range(4):
        r = slot_dof(i, kind_a[s], index_a[s], kind_b[s], index_b[s], n_nodes)
        if r >= 0:
            rj = int(0)
            for j in range(4):
                c = slot_dof(j, kind_a[s], index_a[s], kind_b[s], index_b[s], n_nodes)
                if c >= 0:
                    rows_out[hess_offset[s] + ri * n + rj] = r
                    cols_out[hess_offset[s] + ri * n + rj] = c
                    rj += 1
            ri += 1


@wp.func
def spring_world(kind_a: int, index_a: int, world_nodes: int, world_bodies: int) -> int:
    """The world of a spring, its first end's (a node or a body, never fixed)."""
    if kind_a == NODE:
        return node_world(index_a, world_nodes)
    return body_world(index_a, world_bodies)


@wp.func
def spring_energy_at(
    s: int,
    kind_a: wp.array(dtype=int),
    index_a: wp.array(dtype=int),
    local_a: wp.array(dtype=wp.vec3d),
    kind_b: wp.array(dtype=int),
    index_b: wp.array(dtype=int),
    local_b: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
) -> wp.float64:
    """Spring ``s``'s energy (J)."""
    d = spring_stretch(kind_a[s], index_a[s], local_a[s], kind_b[s], index_b[s], local_b[s], x_in, body_com_in, body_rot_in)
    return wp.float64(0.5) * stiffness[s] * wp.dot(d, d)


@wp.kernel
def spring_energy(
    # Model:
    kind_a: wp.array(dtype=int),
    index_a: wp.array(dtype=int),
    local_a: wp.array(dtype=wp.vec3d),
    kind_b: wp.array(dtype=int),
    index_b: wp.array(dtype=int),
    local_b: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    world_nodes: int,
    world_bodies: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    active_in: wp.array(dtype=int),
    # Data out:
    energy_out: wp.array(dtype=wp.float64),
):
    """Add every spring's energy (J) to its world's ``energy_out[world]``, in the worlds ``active_in``."""
    s = wp.tid()
    w = spring_world(kind_a[s], index_a[s], world_nodes, world_bodies)
    if active_in[w] != 0:
        e = spring_energy_at(s, kind_a, index_a, local_a, kind_b, index_b, local_b, stiffness, x_in, body_com_in, body_rot_in)
        wp.atomic_add(energy_out, w, e)


@wp.kernel
def spring_gradient_hessian(
    # Model:
    kind_a: wp.array(dtype=int),
    index_a: wp.array(dtype=int),
    local_a: wp.array(dtype=wp.vec3d),
    kind_b: wp.array(dtype=int),
    index_b: wp.array(dtype=int),
    local_b: wp.array(dtype=wp.vec3d),
    stiffness: wp.array(dtype=wp.float64),
    hess_offset: wp.array(dtype=int),
    n_nodes: int,
    world_nodes: int,
    world_bodies: int,
    # Data in:
    x_in: wp.array(dtype=wp.vec3d),
    body_com_in: wp.array(dtype=wp.vec3d),
    body_rot_in: wp.array(dtype=wp.mat33d),
    # In:
    project_spd: int,
    active_in: wp.array(dtype=int),
    # Data out:
    grad_out: wp.array(dtype=wp.vec3d),
    hess_out: wp.array(dtype=wp.mat33d),
):
    """Add each spring's gradient to ``grad_out`` (per unknown block); write its Hessian blocks; in
    the worlds ``active_in``."""
    s = wp.tid()
    if active_in[spring_world(kind_a[s], index_a[s], world_nodes, world_bodies)] == 0:
        return
    ka = kind_a[s]
    kb = kind_b[s]
    k = stiffness[s]
    d = spring_stretch(ka, index_a[s], local_a[s], kb, index_b[s], local_b[s], x_in, body_com_in, body_rot_in)
    f = k * d  # gradient with respect to p_A (and -f with respect to p_B)
    lever_a = endpoint_lever(ka, index_a[s], local_a[s], body_rot_in)
    lever_b = endpoint_lever(kb, index_b[s], local_b[s], body_rot_in)
    for i in range(4):
        dof = slot_dof(i, ka, index_a[s], kb, index_b[s], n_nodes)
        if dof >= 0:
            wp.atomic_add(grad_out, dof, wp.transpose(slot_jacobian(i, lever_a, lever_b)) * f)
    n = slot_count(ka, kb)
    ri = int(0)
    for i in range(4):
        if slot_dof(i, ka, index_a[s], kb, index_b[s], n_nodes) < 0:
            continue
        Ji = slot_jacobian(i, lever_a, lever_b)
        rj = int(0)
        for j in range(4):
            if slot_dof(j, ka, index_a[s], kb, index_b[s], n_nodes) < 0:
                continue
            H = k * wp.transpose(Ji) * slot_jacobian(j, lever_a, lever_b)
            if project_spd == 0 and i == j and (i == 1 or i == 3):
                # Second-order motion of the lever, under the endpoint's force f_E.
                a = lever_a
                fe = f
                if i == 3:
                    a = lever_b
                    fe = -f
                H = H + lever_curvature(fe, a)
            hess_out[hess_offset[s] + ri * n + rj] = H
            rj += 1
        ri += 1


def hessian_offsets(kind_a, kind_b):
    """Where each spring's Hessian blocks start in the output, and the total number of blocks."""
    slots = np.array([SLOTS_PER_KIND[int(a)] + SLOTS_PER_KIND[int(b)] for a, b in zip(kind_a, kind_b)], dtype=np.int64)
    counts = slots * slots
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)
    return offsets, int(counts.sum())

"""Which world an element, a node, a body or an unknown block belongs to, for a batch of worlds.

A batch of ``W`` worlds (independent copies of one scene) is one set of arrays: the skin nodes of
world 0, of world 1, ..., then the bodies of world 0 (its 16 bones, then its objects), of world 1,
...; every term's elements world after world. Unknown block ``k`` is node ``k`` for ``k < n_nodes``
(all worlds' nodes) and body ``(k - n_nodes) // 2`` after. Every per-world scalar (energies, step
lengths, CG sums, loop counters, contact figures) sits at index ``world`` of its row.
"""

import warp as wp

from . import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)

N_BONES = 16


@wp.func
def node_world(node: int, world_nodes: int) -> int:
    """The world of skin node ``node`` (a world has ``world_nodes``)."""
    return node // world_nodes


@wp.func
def body_world(body: int, world_bodies: int) -> int:
    """The world of body ``body`` (a world has ``world_bodies``: 16 bones, then its objects)."""
    return body // world_bodies


@wp.func
def object_index(body: int, world_bodies: int) -> int:
    """The index of object body ``body`` among all worlds' objects (world after world)."""
    w = body // world_bodies
    return w * (world_bodies - N_BONES) + body - w * world_bodies - N_BONES


@wp.struct
class WorldLayout:
    """How a batch's arrays of unknowns split into worlds: ``n_nodes`` skin nodes (``world_nodes`` a
    world), then the bodies (``world_bodies`` a world), each two unknown blocks (translation, rotation)."""

    n_nodes: int
    world_nodes: int
    world_bodies: int


def world_layout(n_nodes: int, world_nodes: int, world_bodies: int) -> WorldLayout:
    """A :class:`WorldLayout` with these sizes."""
    layout = WorldLayout()
    layout.n_nodes, layout.world_nodes, layout.world_bodies = n_nodes, world_nodes, world_bodies
    return layout


@wp.func
def thread_world(layout: WorldLayout, i: int) -> int:
    """The world of thread ``i`` of a launch with a thread per node (``i < n_nodes``) then per body."""
    if i < layout.n_nodes:
        return i // layout.world_nodes
    return (i - layout.n_nodes) // layout.world_bodies


@wp.func
def block_world(layout: WorldLayout, k: int) -> int:
    """The world of unknown block ``k`` (a node's, or a body's translation or rotation)."""
    if k < layout.n_nodes:
        return k // layout.world_nodes
    return (k - layout.n_nodes) // (2 * layout.world_bodies)


@wp.func
def first_block(layout: WorldLayout, k: int) -> bool:
    """Whether block ``k`` is its world's first (its first node's), where the world's bookkeeping is done."""
    return k < layout.n_nodes and k % layout.world_nodes == 0

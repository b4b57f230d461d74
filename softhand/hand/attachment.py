"""Skin–bone attachment: which tet nodes each bone carries, in bone-local coordinates.

A finger bone carries the interior nodes whose distance to its axis is below ``reach`` times the skin
radius there; the palm carries the interior nodes near the four metacarpals (from the wrist to each MCP
joint). Each node goes to the bone it is relatively nearest to. A bone that finds fewer than
``min_nodes`` that way (a coarse mesh may have no interior node in a fingertip) takes its nearest
unclaimed nodes instead, so that every bone is tied to the skin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softhand.hand.anthropometry import N_BONES, RestGeometry, palm_metacarpals


@dataclass(frozen=True)
class Attachment:
    """Attached nodes: node index, carrying bone and rest position in that bone's frame (metres)."""

    nodes: np.ndarray
    bones: np.ndarray
    local: np.ndarray


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ab = b - a
    t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1), t


def _relative_distances(vertices: np.ndarray, geometry: RestGeometry, length: float) -> np.ndarray:
    """(16, N) distance of every node to each bone's axis divided by the skin radius there."""
    rel = np.empty((N_BONES, len(vertices)))
    for b, seg in enumerate(geometry.segments, start=1):
        d, t = _segment_distance(vertices, seg.start, seg.end)
        rel[b] = d / (seg.r_start + t * (seg.r_end - seg.r_start))
    palm = np.full(len(vertices), np.inf)
    half_thickness = geometry.radii[0]
    for base, mcp in palm_metacarpals(geometry.joint_positions, length):
        palm = np.minimum(palm, _segment_distance(vertices, base, mcp)[0] / half_thickness)
    rel[0] = palm
    return rel


def attach_skin(
    vertices: np.ndarray,
    surface_nodes: np.ndarray,
    geometry: RestGeometry,
    length: float,
    reach: float = 0.6,
    min_nodes: int = 6,
) -> Attachment:
    """Assign interior tet nodes to the bones they surround (rest pose, bone frames at the joints)."""
    rel = _relative_distances(vertices, geometry, length)
    interior = np.ones(len(vertices), dtype=bool)
    interior[surface_nodes] = False
    nearest = np.argmin(rel, axis=0)
    claimed = interior & (rel[nearest, np.arange(len(vertices))] < reach)
    owner = np.where(claimed, nearest, -1)
    for b in range(N_BONES):
        if np.count_nonzero(owner == b) >= min_nodes:
            continue
        order = np.argsort(np.where(owner == -1, rel[b], np.inf))
        owner[order[: min_nodes - np.count_nonzero(owner == b)]] = b
    nodes = np.flatnonzero(owner >= 0).astype(np.int32)
    bones = owner[nodes].astype(np.int32)
    local = vertices[nodes] - geometry.joint_positions[bones]
    return Attachment(nodes, bones, local)

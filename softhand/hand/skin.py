"""The hand's skin surface: a signed distance field built from the skeleton, meshed by marching cubes.

The field is a smooth union of tapered capsules (one per phalanx), a rounded palm slab with knuckle
fillers toward each MCP joint, a rounded wrist end and a thenar pad along the thumb metacarpal. Distances
are in metres and negative inside. The tapered-capsule ("round cone") distance is the exact formula of
Inigo Quilez's "distance functions" article; the polynomial smooth minimum is from the same author.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from softhand.hand.anthropometry import FINGER_BONE_START, FINGERS, HandProportions, RestGeometry, Segment

if TYPE_CHECKING:
    import trimesh  # imported where a surface is meshed: the simulator runs without it

GRID_CELLS_PER_LENGTH = 150
"""Marching-cubes cells per hand length (about 1.4 mm for the 0.214 m hand)."""


def round_cone_sdf(p: np.ndarray, a: np.ndarray, b: np.ndarray, ra: float, rb: float) -> np.ndarray:
    """Signed distance from points ``p`` (n, 3) to the tapered capsule from ``a`` (radius ra) to ``b`` (rb)."""
    ba = b - a
    l2 = float(ba @ ba)
    rr = ra - rb
    a2 = l2 - rr * rr
    il2 = 1.0 / l2
    pa = p - a
    y = pa @ ba
    z = y - l2
    x2 = np.sum((pa * l2 - np.outer(y, ba)) ** 2, axis=1)
    y2 = y * y * l2
    z2 = z * z * l2
    k = np.sign(rr) * rr * rr * x2
    near_b = np.sign(z) * a2 * z2 > k
    near_a = np.sign(y) * a2 * y2 < k
    side = (np.sqrt(np.maximum(x2 * a2 * il2, 0.0)) + y * rr) * il2 - ra
    out = np.where(near_a, np.sqrt(x2 + y2) * il2 - ra, side)
    return np.where(near_b, np.sqrt(x2 + z2) * il2 - rb, out)


def round_box_sdf(p: np.ndarray, center: np.ndarray, half: np.ndarray, rounding: float) -> np.ndarray:
    """Signed distance to an axis-aligned box of half extents ``half`` with edges rounded by ``rounding``."""
    q = np.abs(p - center) - (half - rounding)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return outside + inside - rounding


def smooth_union(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum of two distance fields; ``k`` (metres) is the blend width."""
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k * 0.25


def _segment_sdf(p: np.ndarray, s: Segment) -> np.ndarray:
    return round_cone_sdf(p, s.start, s.end, s.r_start, s.r_end)


def hand_sdf(points: np.ndarray, geometry: RestGeometry, proportions: HandProportions, length: float) -> np.ndarray:
    """Signed distance (metres) of ``points`` (n, 3) to the rest-pose skin of a right hand."""
    L = float(length)
    palm = proportions.palm
    mcps = {f: geometry.joint_positions[FINGER_BONE_START[f]] for f in FINGERS}
    slab_proximal = -palm.proximal_edge * L
    pinky_z = mcps["pinky"][2]  # the slab ends at the most proximal knuckle
    center = np.array([(palm.radial_edge + palm.ulnar_edge) * 0.5 * L, palm.dorsal_offset * L, 0.0])
    z_hi, z_lo = slab_proximal, pinky_z
    center[2] = 0.5 * (z_hi + z_lo)
    half = np.array([(palm.ulnar_edge - palm.radial_edge) * 0.5 * L, palm.half_thickness * L, 0.5 * (z_hi - z_lo)])
    d = round_box_sdf(points, center, half, palm.rounding * L)

    wrist_y = palm.dorsal_offset * L
    wrist_z = slab_proximal + palm.rounding * L * 0.3
    wr = palm.wrist_radius * L
    d = smooth_union(
        d,
        round_cone_sdf(
            points,
            np.array([palm.radial_edge * L + wr, wrist_y, wrist_z]),
            np.array([palm.ulnar_edge * L - wr, wrist_y, wrist_z]),
            wr,
            wr,
        ),
        palm.blend * L,
    )
    # Knuckle fillers carry the palm's distal edge out to each MCP joint (the edge is not straight).
    for f in FINGERS:
        m = mcps[f]
        base = np.array([m[0], palm.dorsal_offset * L, m[2] + palm.knuckle_filler * L])
        r = palm.half_thickness * L
        d = smooth_union(d, round_cone_sdf(points, base, m, r, geometry.segments[FINGER_BONE_START[f] - 1].r_start), palm.blend * L)

    thumb1 = geometry.segments[FINGER_BONE_START["thumb"] - 1]
    palmar = np.array([0.0, -palm.thenar_palmar_offset * L, 0.0])
    thenar = round_cone_sdf(points, thumb1.start + palmar, thumb1.end + 0.5 * palmar, palm.thenar_radius * L, thumb1.r_end)
    d = smooth_union(d, thenar, 2.0 * palm.blend * L)

    # Fingers: each finger's phalanges blend at their joints, then the finger blends into the palm.
    # Fingers are not blended with each other, so that they stay apart beyond the finger webs.
    result = None
    for f in (*FINGERS, "thumb"):
        first = FINGER_BONE_START[f] - 1
        finger = _segment_sdf(points, geometry.segments[first])
        for k in (1, 2):
            finger = smooth_union(finger, _segment_sdf(points, geometry.segments[first + k]), 0.01 * L)
        with_palm = smooth_union(d, finger, palm.blend * L)
        result = with_palm if result is None else np.minimum(result, with_palm)
    return result


@dataclass(frozen=True)
class SkinField:
    """The skin's signed distance sampled on a regular grid (metres)."""

    values: np.ndarray
    origin: np.ndarray
    spacing: float

    def surface(self, offset: float = 0.0) -> trimesh.Trimesh:
        """The closed, outward-oriented surface ``sdf = offset`` (offset > 0 inflates), by marching cubes."""
        import trimesh
        from skimage.measure import marching_cubes

        verts, faces, _, _ = marching_cubes(self.values, level=offset, spacing=(self.spacing,) * 3)
        mesh = trimesh.Trimesh(verts + self.origin, faces, process=True)
        mesh = max(mesh.split(only_watertight=False), key=lambda m: len(m.faces))
        mesh.fix_normals()
        if not mesh.is_watertight or mesh.volume <= 0.0:
            raise RuntimeError("marching cubes produced a skin that is not a closed, outward surface")
        return mesh


def skin_field(geometry: RestGeometry, proportions: HandProportions, length: float) -> SkinField:
    """Sample :func:`hand_sdf` of a right hand on a grid of ``GRID_CELLS_PER_LENGTH`` cells per length."""
    L = float(length)
    spacing = L / GRID_CELLS_PER_LENGTH
    pts = np.concatenate([geometry.joint_positions, geometry.bone_ends, geometry.tips])
    margin = 0.12 * L
    lo = pts.min(axis=0) - margin
    hi = pts.max(axis=0) + margin
    shape = np.ceil((hi - lo) / spacing).astype(int) + 1
    axes = [lo[i] + spacing * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return SkinField(hand_sdf(grid, geometry, proportions, L).reshape(shape), lo, spacing)

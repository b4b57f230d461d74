"""Tetrahedral meshes: tetrahedralisation of the skin with pytetwild, orientation, boundary, quality."""

from __future__ import annotations

import os
import sys
import tempfile
import types

import numpy as np

# Outward faces of a positively oriented tet (a, b, c, d), one opposite each vertex.
_TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


def import_pytetwild():
    """The pytetwild module (its optional pyvista import satisfied by a stand-in where pyvista is absent)."""
    # pytetwild imports pyvista at import time for an optional helper we do not use.
    if "pyvista" not in sys.modules:
        try:
            import pyvista  # noqa: F401
        except ImportError:
            sys.modules["pyvista"] = types.ModuleType("pyvista")
    import pytetwild

    return pytetwild


def signed_volumes(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volume (m^3) of each tet: ``det(x1-x0, x2-x0, x3-x0) / 6``."""
    x = vertices[tets]
    return np.linalg.det(np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]], axis=-1)) / 6.0


def mean_ratio_quality(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Mean-ratio quality ``12 (3V)^(2/3) / sum(edge^2)`` per tet: 1 regular, 0 flat, negative inverted."""
    x = vertices[tets]
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    edge_sq = sum(np.sum((x[:, i] - x[:, j]) ** 2, axis=1) for i, j in pairs)
    v = signed_volumes(vertices, tets)
    return np.sign(v) * 12.0 * np.cbrt(3.0 * np.abs(v)) ** 2 / edge_sq


def winding_numbers(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, chunk: int = 128) -> np.ndarray:
    """Generalised winding number of each point (m) about a closed triangle surface: 1 inside an
    outward-wound surface, 0 outside (Jacobson et al. 2013, solid angles by Van Oosterom & Strackee)."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    out = np.empty(len(points))
    corners = [np.asarray(vertices, dtype=np.float64)[faces[:, k]] for k in range(3)]
    for start in range(0, len(points), chunk):
        p = points[start : start + chunk, None]
        a, b, c = (x[None] - p for x in corners)
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        det = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
        den = la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc + np.einsum("pfi,pfi->pf", b, c) * la
        den += np.einsum("pfi,pfi->pf", c, a) * lb
        out[start : start + chunk] = np.arctan2(det, den).sum(axis=1) / (2.0 * np.pi)
    return out


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """(F, 3) faces that belong to exactly one tet, wound outward (counter-clockwise seen from outside)."""
    faces = tets[:, _TET_FACES].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1].astype(np.int32)


def tetrahedralize(
    vertices: np.ndarray, faces: np.ndarray, edge_length_fac: float, epsilon: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positively oriented tets of the closed surface (vertices, faces), unused vertices removed.

    ``edge_length_fac`` is the target edge length and ``epsilon`` the surface envelope, both relative
    to the bounding-box diagonal (fTetWild's parameters).
    """
    pytetwild = import_pytetwild()
    # fTetWild writes a scratch "__tracked_surface.stl" into the working directory: keep it out of the user's.
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="softhand-tetwild-") as scratch:
        os.chdir(scratch)
        try:
            v, t = pytetwild.tetrahedralize(
                np.asarray(vertices, dtype=np.float64),
                np.asarray(faces, dtype=np.int32),
                edge_length_fac=edge_length_fac,
                epsilon=epsilon,
                quiet=True,
            )
        finally:
            os.chdir(cwd)
    t = np.asarray(t, dtype=np.int64)
    flip = signed_volumes(v, t) < 0.0
    t[flip] = t[flip][:, [0, 2, 1, 3]]
    used, t = np.unique(t, return_inverse=True)
    return np.ascontiguousarray(v[used]), t.reshape(-1, 4).astype(np.int32)

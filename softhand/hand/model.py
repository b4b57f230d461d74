"""The simulated hand: skeleton, tetrahedral skin, skin–bone attachment; build, save and load.

``build_hand`` makes a hand of any length from the anthropometric proportions (needs pytetwild and
scikit-image); ``load_hand`` reads a saved one (numpy only, well under a second), by default the shipped
right hand of 0.214 m (the paper's simulated hand).
"""

from __future__ import annotations

import os
import textwrap
import time
import tokenize
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np

from softhand.checks import file_path, number
from softhand.files import check_output_path, write_atomically
from softhand.hand import kinematics
from softhand.hand.anthropometry import DEFAULT_PROPORTIONS, N_BONES, TIP_ORDER, HandProportions, rest_geometry
from softhand.hand.attachment import Attachment, attach_skin
from softhand.hand.skeleton import BONE_NAMES, N_ROOT_DOFS, PARENTS, Skeleton, build_skeleton

FORMAT_VERSION = 1
"""Version of the ``.npz`` hand format; ``load_hand`` refuses any other."""

SHIPPED_ASSETS = {res: f"hand_right_0214_{res}.npz" for res in ("coarse", "default", "fine")}
"""The paper's simulated hand (right, 0.214 m) prebuilt at each resolution, in assets/."""
SIDES = ("right", "left")
MIN_LENGTH, MAX_LENGTH = 0.10, 0.30


@dataclass(frozen=True)
class Resolution:
    """fTetWild settings of one mesh resolution (both relative to the bounding-box diagonal)."""

    edge_length_fac: float
    epsilon: float


RESOLUTIONS = {
    "coarse": Resolution(edge_length_fac=0.09, epsilon=7e-3),
    "default": Resolution(edge_length_fac=0.08, epsilon=5e-3),
    "fine": Resolution(edge_length_fac=0.04, epsilon=1e-3),
}

ENVELOPE_SHRINK = 0.15
"""Mean inward shift of fTetWild's simplified surface, in envelope widths. Measured on the default hand:
uninflated, the tet volume fell 3.2% short of the designed skin at epsilon 5e-3 and 5.2% at 8e-3;
inflated by 0.22 envelopes it overshot by 1.3% (5e-3) and 2.1% (7e-3), so the zero-error shift is ~0.15.
The skin handed to fTetWild is inflated by that much so that the tets keep the designed volume."""


TETWILD_ATTEMPTS = 4


MIN_TET_QUALITY = 0.2
"""Smallest acceptable mean-ratio quality; fTetWild's optimised meshes of this hand measure >= 0.31."""

MAX_TETS_PER_IDEAL_TET = 17.0
"""Most tets per regular tet of the target edge length that fits in the volume. Good meshes of this
hand measure 8.7 (fine) to 12.4 (default), coarse ones 10-11.5; the bad outputs seen had 2.5-3x the
usual count."""

THIN_SKIN = 1e-4
"""Depth (m) below each boundary face that must be inside the skin: no sheet of skin is this thin.
A CI build once gave a coarse hand (2.6x the usual tets) with a boundary face that failed this."""


def _tet_mesh_defect(
    vertices: np.ndarray, tets: np.ndarray, faces: np.ndarray, design_volume: float, edge_length: float
) -> str | None:
    """Why a tet mesh of the skin is unusable, or None: the boundary must be closed, consistently and
    outward wound, with no sheet thinner than ``THIN_SKIN``; the tets positive, of decent quality, of
    about the count the ``edge_length`` (m) asks for, and holding the designed volume within 2%."""
    import trimesh

    from softhand.hand.tetmesh import mean_ratio_quality, signed_volumes

    boundary = trimesh.Trimesh(vertices, faces, process=False)
    if not (boundary.is_watertight and boundary.is_winding_consistent):
        return "the boundary is not closed and consistently wound"
    volumes = signed_volumes(vertices, tets)
    if not np.all(volumes > 0.0):
        return "a tet is inverted or flat"
    if abs(volumes.sum() / design_volume - 1.0) >= 0.02:
        return f"the tets hold {volumes.sum() / design_volume:.1%} of the designed volume"
    quality = mean_ratio_quality(vertices, tets).min()
    if quality <= MIN_TET_QUALITY:
        return f"the worst tet's quality is {quality:.2f}"
    ideal_tets = volumes.sum() / (edge_length**3 / (6.0 * np.sqrt(2.0)))
    if len(tets) > MAX_TETS_PER_IDEAL_TET * ideal_tets:
        return f"{len(tets)} tets, {len(tets) / ideal_tets:.0f} per ideal tet"
    if _thinnest_skin(vertices, faces, boundary.triangles_center, boundary.face_normals) < THIN_SKIN:
        return f"the skin is thinner than {THIN_SKIN * 1e3:.1f} mm somewhere"
    return None


def _thinnest_skin(vertices: np.ndarray, faces: np.ndarray, centroids: np.ndarray, normals: np.ndarray) -> float:
    """Smallest skin thickness (m, up to 2 ``THIN_SKIN``) below a boundary face, by ray casting on the CPU."""
    import warp as wp

    from softhand.kernels.skin_thickness import thickness_below_faces

    def vec3s(a: np.ndarray) -> wp.array:
        return wp.array(np.asarray(a, dtype=np.float32), dtype=wp.vec3, device="cpu")

    mesh = wp.Mesh(vec3s(vertices), wp.array(np.asarray(faces, dtype=np.int32).ravel(), dtype=wp.int32, device="cpu"))
    thickness = wp.zeros(len(faces), dtype=float, device="cpu")
    # The ray starts 1 um below its face: far above float32 round-off at hand scale (~1e-8 m).
    inputs = [mesh.id, vec3s(centroids), vec3s(-normals), 1e-6, 2.0 * THIN_SKIN, thickness]
    wp.launch(thickness_below_faces, dim=len(faces), inputs=inputs, device="cpu")
    return float(thickness.numpy().min())


class Hand:
    """A soft hand: 16 bones in MANO order over a tetrahedral skin (SI units, rest pose at the origin).

    Build one with :func:`build_hand` or read one with :func:`load_hand`; the arrays are read-only.
    """

    def __init__(
        self,
        *,
        length: float,
        side: str,
        resolution: str,
        skeleton: Skeleton,
        rest_vertices: np.ndarray,
        tets: np.ndarray,
        surface_faces: np.ndarray,
        attachment: Attachment,
        bone_ends: np.ndarray,
        bone_radii: np.ndarray,
        design_volume: float,
        build_seconds: float,
    ) -> None:
        self.length = float(length)
        self.side = side
        self.resolution = resolution
        self.skeleton = skeleton
        self.rest_vertices = _frozen(rest_vertices, np.float64)
        self.tets = _frozen(tets, np.int32)
        self.surface_faces = _frozen(surface_faces, np.int32)
        self.attachment = Attachment(
            _frozen(attachment.nodes, np.int32), _frozen(attachment.bones, np.int32), _frozen(attachment.local, np.float64)
        )
        self.bone_ends = _frozen(bone_ends, np.float64)
        self.bone_radii = _frozen(bone_radii, np.float64)
        self.design_volume = float(design_volume)
        self.build_seconds = float(build_seconds)

    def scaled(self, factor: float) -> "Hand":
        """This hand uniformly scaled by ``factor`` about its origin (the wrist crease): the same mesh,
        skeleton and joint limits, every length times ``factor`` (a batch's worlds of other hand sizes)."""
        f = number("factor", factor, positive=True)
        sk = self.skeleton
        a = self.attachment
        return Hand(
            length=self.length * f, side=self.side, resolution=self.resolution,
            skeleton=replace(sk, joint_positions=sk.joint_positions * f, tip_local=sk.tip_local * f),
            rest_vertices=self.rest_vertices * f, tets=self.tets, surface_faces=self.surface_faces,
            attachment=Attachment(a.nodes, a.bones, a.local * f), bone_ends=self.bone_ends * f, bone_radii=self.bone_radii * f,
            design_volume=self.design_volume * f**3, build_seconds=self.build_seconds,
        )  # fmt: skip

    # --- skeleton -------------------------------------------------------------------------------
    @property
    def bone_names(self) -> tuple[str, ...]:
        """The 16 bone names in MANO order."""
        return BONE_NAMES

    @property
    def parents(self) -> np.ndarray:
        """(16,) parent bone of each bone (-1 for the wrist)."""
        return PARENTS.copy()

    @property
    def n_dofs(self) -> int:
        """Length of a pose vector ``q``."""
        return self.skeleton.n_dofs

    @property
    def dof_names(self) -> tuple[str, ...]:
        return self.skeleton.dof_names

    @property
    def dof_limits(self) -> np.ndarray:
        """(n_dofs, 2) lower and upper limit of each DOF, radians (root rows are ±inf)."""
        return self.skeleton.dof_limits.copy()

    @property
    def joint_positions(self) -> np.ndarray:
        """(16, 3) rest position of each bone's proximal joint, metres."""
        return self.skeleton.joint_positions.copy()

    @property
    def tip_names(self) -> tuple[str, ...]:
        return TIP_ORDER

    def zero_pose(self) -> np.ndarray:
        """The rest pose: flat open hand, wrist crease centre at the origin."""
        return np.zeros(self.n_dofs)

    def bone_transforms(self, q: np.ndarray) -> np.ndarray:
        """(16, 4, 4) world transforms of the bones at pose ``q`` (identity rotations at rest)."""
        return kinematics.bone_transforms(self.skeleton, q)

    def fingertips(self, q: np.ndarray) -> np.ndarray:
        """(5, 3) skin fingertips at pose ``q``, thumb, index, middle, ring, pinky (metres)."""
        return kinematics.fingertips(self.skeleton, q)

    def fingertip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """(15, n_dofs) d fingertips / d q; rows 3i..3i+2 belong to fingertip i."""
        return kinematics.fingertip_jacobian(self.skeleton, q)

    # --- skin -----------------------------------------------------------------------------------
    @property
    def n_vertices(self) -> int:
        return len(self.rest_vertices)

    @property
    def n_tets(self) -> int:
        return len(self.tets)

    def volume(self) -> float:
        """Total rest volume of the tets, m^3."""
        from softhand.hand.tetmesh import signed_volumes

        return float(signed_volumes(self.rest_vertices, self.tets).sum())

    def summary(self) -> dict:
        """Headline figures of the hand (SI units)."""
        from softhand.hand.tetmesh import mean_ratio_quality

        quality = mean_ratio_quality(self.rest_vertices, self.tets)
        return {
            "side": self.side,
            "length_m": self.length,
            "resolution": self.resolution,
            "bones": len(self.bone_names),
            "dofs": self.n_dofs,
            "vertices": self.n_vertices,
            "surface_vertices": int(len(np.unique(self.surface_faces))),
            "tets": self.n_tets,
            "surface_faces": len(self.surface_faces),
            "attached_nodes": int(len(self.attachment.nodes)),
            "volume_m3": self.volume(),
            "design_volume_m3": self.design_volume,
            "quality_min": float(quality.min()),
            "quality_median": float(np.median(quality)),
            "build_seconds": self.build_seconds,
        }

    # --- files ----------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write the hand to ``path`` (``.npz``, format version :data:`FORMAT_VERSION`) atomically."""
        path = check_output_path(path, "path", (".npz",))
        arrays = {
            "format_version": np.int64(FORMAT_VERSION),
            "length": np.float64(self.length),
            "side": np.str_(self.side),
            "resolution": np.str_(self.resolution),
            "joint_positions": self.skeleton.joint_positions,
            "dof_names": np.array(self.skeleton.dof_names),
            "dof_limits": self.skeleton.dof_limits,
            "dof_bones": self.skeleton.dof_bones,
            "dof_axes": self.skeleton.dof_axes,
            "tip_bones": self.skeleton.tip_bones,
            "tip_local": self.skeleton.tip_local,
            "rest_vertices": self.rest_vertices,
            "tets": self.tets,
            "surface_faces": self.surface_faces,
            "attachment_nodes": self.attachment.nodes,
            "attachment_bones": self.attachment.bones,
            "attachment_local": self.attachment.local,
            "bone_ends": self.bone_ends,
            "bone_radii": self.bone_radii,
            "design_volume": np.float64(self.design_volume),
            "build_seconds": np.float64(self.build_seconds),
        }

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:  # a file object: np.savez would append .npz to another suffix
                np.savez_compressed(f, **arrays)

        write_atomically(path, write)

    def __repr__(self) -> str:
        return (
            f"Hand(side={self.side!r}, length={self.length:.3f} m, resolution={self.resolution!r}, "
            f"{self.n_tets} tets, {self.n_vertices} nodes)"
        )


def _frozen(a: np.ndarray, dtype) -> np.ndarray:
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


def _check_length(length: float) -> float:
    try:
        value = float(length)
    except (TypeError, ValueError):
        raise ValueError(f"length must be a number in metres, got {length!r}") from None
    if not np.isfinite(value) or not (MIN_LENGTH <= value <= MAX_LENGTH):
        raise ValueError(
            f"length must be a hand length in metres between {MIN_LENGTH} and {MAX_LENGTH} "
            f"(wrist crease to middle fingertip), got {length!r}"
        )
    return value


def _check_choice(name: str, value: str, choices) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


BUILD_STAGES = ("skin surface", "tetrahedra (fTetWild)", "skeleton and skin attachment")
"""The stages :func:`build_hand` reports to its ``progress`` callback, in order."""


def _require_build_dependencies() -> None:
    """Building a hand needs the ``build`` extra (pytetwild, scikit-image); say so before any work."""
    from softhand.hand.tetmesh import import_pytetwild

    for name, load in (("pytetwild", import_pytetwild), ("skimage", lambda: __import__("skimage.measure"))):
        try:
            load()
        except ImportError:
            raise ImportError(f"building a hand needs {name}: pip install 'softhand[build]'", name=name) from None


def build_hand(
    length: float = 0.214,
    side: str = "right",
    resolution: str = "default",
    proportions: HandProportions = DEFAULT_PROPORTIONS,
    progress: Callable[[str], None] | None = None,
) -> Hand:
    """Build a hand ``length`` metres long (wrist crease to middle fingertip).

    The skin is meshed from the skeleton and tetrahedralised with fTetWild, whose output differs from
    run to run (the shipped asset, not a rebuild, is the reference hand). ``side="left"`` is the exact
    mirror image of the right hand built in the same call. ``progress`` is called with the name of each
    stage as it starts (e.g. :class:`softhand.progress.StageBar`).
    """
    from softhand.hand.skin import skin_field
    from softhand.hand.tetmesh import boundary_faces, tetrahedralize

    length = _check_length(length)
    _check_choice("side", side, SIDES)
    _check_choice("resolution", resolution, tuple(RESOLUTIONS))
    _require_build_dependencies()
    settings = RESOLUTIONS[resolution]
    stage = progress or (lambda name: None)
    start = time.perf_counter()
    stage(BUILD_STAGES[0])
    geometry = rest_geometry(length, proportions)
    field = skin_field(geometry, proportions, length)
    design = field.surface()
    envelope = settings.epsilon * float(np.linalg.norm(np.ptp(design.vertices, axis=0)))
    surface = field.surface(offset=ENVELOPE_SHRINK * envelope)
    # fTetWild's output varies from run to run, even on one thread, and now and then is unusable (seen:
    # coarse hands with 2.5-3x the usual tets, a non-manifold boundary or a sliver of skin); check each
    # result and run it again if need be.
    edge_length = settings.edge_length_fac * float(np.linalg.norm(np.ptp(surface.vertices, axis=0)))
    stage(BUILD_STAGES[1])
    for _ in range(TETWILD_ATTEMPTS):
        vertices, tets = tetrahedralize(surface.vertices, surface.faces, settings.edge_length_fac, settings.epsilon)
        faces = boundary_faces(tets)
        defect = _tet_mesh_defect(vertices, tets, faces, design.volume, edge_length)
        if defect is None:
            break
    else:
        raise RuntimeError(f"fTetWild gave no usable tet mesh in {TETWILD_ATTEMPTS} attempts (last: {defect})")
    stage(BUILD_STAGES[2])
    tips = _skin_tips(vertices, faces, geometry)
    skeleton = build_skeleton(geometry, tips)
    attachment = attach_skin(vertices, np.unique(faces), geometry, length)
    hand = Hand(
        length=length,
        side="right",
        resolution=resolution,
        skeleton=skeleton,
        rest_vertices=vertices,
        tets=tets,
        surface_faces=faces,
        attachment=attachment,
        bone_ends=geometry.bone_ends,
        bone_radii=geometry.radii,
        design_volume=design.volume,
        build_seconds=time.perf_counter() - start,
    )
    return mirror_hand(hand) if side == "left" else hand


def mirror_hand(hand: Hand) -> Hand:
    """The mirror image (x -> -x) of ``hand``: a right hand becomes a left hand and vice versa."""
    m = np.array([-1.0, 1.0, 1.0])
    a = hand.attachment
    return Hand(
        length=hand.length,
        side="left" if hand.side == "right" else "right",
        resolution=hand.resolution,
        skeleton=hand.skeleton.mirrored(),
        rest_vertices=hand.rest_vertices * m,
        # Mirroring flips orientation: swap two indices of each tet and reverse each face.
        tets=hand.tets[:, [0, 2, 1, 3]],
        surface_faces=hand.surface_faces[:, ::-1],
        attachment=Attachment(a.nodes, a.bones, a.local * m),
        bone_ends=hand.bone_ends * m,
        bone_radii=hand.bone_radii,
        design_volume=hand.design_volume,
        build_seconds=hand.build_seconds,
    )


def _skin_tips(vertices: np.ndarray, faces: np.ndarray, geometry) -> np.ndarray:
    """(5, 3) where each distal phalanx's axis, continued, leaves the skin: the fingertip."""
    from softhand.hand.anthropometry import FINGER_BONE_START
    from softhand.hand.geometry import ray_surface_hits

    tips = np.empty((5, 3))
    for i, finger in enumerate(TIP_ORDER):
        b = FINGER_BONE_START[finger] + 2
        hit = ray_surface_hits(geometry.bone_ends[b], geometry.directions[b], vertices, faces)
        tips[i] = geometry.tips[i] if hit is None else hit
    return tips


_RANKS = {
    "format_version": 0, "length": 0, "side": 0, "resolution": 0, "joint_positions": 2, "dof_names": 1,
    "dof_limits": 2, "dof_bones": 1, "dof_axes": 2, "tip_bones": 1, "tip_local": 2, "rest_vertices": 2,
    "tets": 2, "surface_faces": 2, "attachment_nodes": 1, "attachment_bones": 1, "attachment_local": 2,
    "bone_ends": 2, "bone_radii": 1, "design_volume": 0, "build_seconds": 0,
}  # fmt: skip
"""The arrays of a hand file and their numbers of dimensions."""
_TEXT_KEYS = ("side", "resolution", "dof_names")
"""The arrays of a hand file that hold text; the others hold real numbers."""
_UNREADABLE = (OSError, EOFError, ValueError, TypeError, RuntimeError, MemoryError, zipfile.BadZipFile,
               zlib.error, tokenize.TokenError)  # fmt: skip
"""What reading a damaged or hand-made .npz raises: zipfile's errors (RuntimeError for an encrypted or
unsupported member), zlib's, numpy's .npy header parser letting ast's and tokenize's through, and
a MemoryError for a member whose header claims more data than memory holds."""


def load_hand(path: str | os.PathLike | None = None, *, resolution: str = "default") -> Hand:
    """Read a hand saved by :meth:`Hand.save`; with no ``path``, the shipped right hand of 0.214 m
    at ``resolution`` ("coarse", "default" or "fine").

    A missing file is a ``FileNotFoundError``, one that may not be read a ``PermissionError``, and
    one that holds no softhand hand (empty, truncated, not an ``.npz``, arrays missing, of the wrong
    type or not fitting together) a one-line ``ValueError``; all name the path."""
    if path is None:
        _check_choice("resolution", resolution, tuple(SHIPPED_ASSETS))
        try:
            source = resources.files("softhand.assets").joinpath(SHIPPED_ASSETS[resolution])
        except ModuleNotFoundError:
            # Not installed, imported from a source checkout: the assets folder beside the package.
            return _read(Path(__file__).resolve().parents[1] / "assets" / SHIPPED_ASSETS[resolution])
        with resources.as_file(source) as p:
            return _read(Path(p))
    p = file_path("path", path)
    if not p.is_file():
        raise FileNotFoundError(f"path: no hand file at {str(p)!r}")
    return _read(p)


def _hand_arrays(path: Path) -> dict:
    """The members of the ``.npz`` file ``path`` that a hand is made of (others are ignored, nothing is
    unpickled); a file that is no readable ``.npz`` archive is a ``ValueError`` naming it."""
    try:
        with open(path, "rb") as f:
            if zipfile.is_zipfile(f):
                with np.load(f, allow_pickle=False) as z:
                    return {k: z[k] for k in _RANKS if k in z.files}
            empty = path.stat().st_size == 0
            problem = "the file is empty" if empty else "not a zip archive: truncated, or another kind of file"
    except PermissionError:
        raise PermissionError(f"path: {str(path)!r} is not readable (permission denied)") from None
    except _UNREADABLE as e:
        problem = textwrap.shorten(str(e), 120, placeholder=" ...")  # a member's header can be 10 kB
    raise ValueError(f"path: {str(path)!r} is not a softhand .npz hand file ({problem})")


def _mistyped(data: dict) -> list[str]:
    """The members of a hand file that are not arrays of text (:data:`_TEXT_KEYS`) or real numbers
    with the numbers of dimensions of :data:`_RANKS`."""
    return [k for k, v in data.items() if not (isinstance(v, np.ndarray) and v.ndim == _RANKS[k]
                                               and v.dtype.kind in ("U" if k in _TEXT_KEYS else "fiu"))]  # fmt: skip


def _listed(names: list[str]) -> str:
    """``names`` comma-separated, shortened to about a line's third."""
    return textwrap.shorten(", ".join(names), 60, placeholder=", ...")


def _read(path: Path) -> Hand:
    data = _hand_arrays(path)
    missing = [k for k in _RANKS if k not in data]
    if "format_version" in data:
        version = data["format_version"]
        if not isinstance(version, np.ndarray) or version.shape != () or not np.issubdtype(version.dtype, np.integer):
            raise ValueError(f"path: {str(path)!r} has no integer format_version")
        if int(version) != FORMAT_VERSION:
            raise ValueError(
                f"path: {str(path)!r} has hand format version {int(version)}, "
                f"this softhand reads version {FORMAT_VERSION}; rebuild it with softhand build-hand"
            )
    if missing:
        raise ValueError(f"path: {str(path)!r} is not a softhand hand file (missing {_listed(missing)})")
    mistyped = _mistyped(data)
    if mistyped:
        raise ValueError(f"path: {str(path)!r} is not a softhand hand file (wrong type or rank: {_listed(mistyped)})")
    skeleton = Skeleton(
        joint_positions=data["joint_positions"],
        dof_names=tuple(str(s) for s in data["dof_names"]),
        dof_limits=data["dof_limits"],
        dof_bones=data["dof_bones"],
        dof_axes=data["dof_axes"],
        tip_bones=data["tip_bones"],
        tip_local=data["tip_local"],
    )
    hand = Hand(
        length=float(data["length"]),
        side=str(data["side"]),
        resolution=str(data["resolution"]),
        skeleton=skeleton,
        rest_vertices=data["rest_vertices"],
        tets=data["tets"],
        surface_faces=data["surface_faces"],
        attachment=Attachment(data["attachment_nodes"], data["attachment_bones"], data["attachment_local"]),
        bone_ends=data["bone_ends"],
        bone_radii=data["bone_radii"],
        design_volume=float(data["design_volume"]),
        build_seconds=float(data["build_seconds"]),
    )
    _check_consistent(hand, path)
    return hand


def _indices_within(a: np.ndarray, shape: tuple[int, ...], bound: int) -> bool:
    return a.shape == shape and np.issubdtype(a.dtype, np.integer) and bool(np.all((a >= 0) & (a < bound)))


def _finite_of_shape(a: np.ndarray, shape: tuple[int, ...]) -> bool:
    return a.shape == shape and np.issubdtype(a.dtype, np.number) and bool(np.all(np.isfinite(a)))


def _check_consistent(hand: Hand, path: Path) -> None:
    """Reject files whose arrays do not fit together (truncated or hand-edited files)."""
    n = hand.n_vertices
    problems = []
    if hand.side not in SIDES:
        problems.append(f"side {hand.side!r}")
    if hand.rest_vertices.ndim != 2 or hand.rest_vertices.shape[1] != 3 or not np.all(np.isfinite(hand.rest_vertices)):
        problems.append("rest_vertices")
    if hand.tets.ndim != 2 or hand.tets.shape[1] != 4 or hand.tets.min(initial=0) < 0 or hand.tets.max(initial=0) >= n:
        problems.append("tets")
    faces = hand.surface_faces
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.min(initial=0) < 0 or faces.max(initial=0) >= n:
        problems.append("surface_faces")
    sk = hand.skeleton
    n_joint_dofs = hand.n_dofs - N_ROOT_DOFS
    if not (np.isfinite(hand.length) and hand.length > 0.0):
        problems.append("length")
    if (
        sk.joint_positions.shape != (N_BONES, 3) or sk.dof_limits.shape != (hand.n_dofs, 2)
        or not _indices_within(sk.dof_bones, (n_joint_dofs,), N_BONES) or not _finite_of_shape(sk.dof_axes, (n_joint_dofs, 3))
        or not _indices_within(sk.tip_bones, (5,), N_BONES) or not _finite_of_shape(sk.tip_local, (5, 3))
        or not _finite_of_shape(sk.joint_positions, (N_BONES, 3))
    ):  # fmt: skip
        problems.append("skeleton")
    at = hand.attachment
    if not (_indices_within(at.nodes, (len(at.nodes),), n) and _indices_within(at.bones, (len(at.nodes),), N_BONES)
            and _finite_of_shape(at.local, (len(at.nodes), 3))):  # fmt: skip
        problems.append("attachment")
    if not (_finite_of_shape(hand.bone_ends, (N_BONES, 3)) and _finite_of_shape(hand.bone_radii, (N_BONES,))):
        problems.append("bones")
    if problems:
        raise ValueError(f"path: {str(path)!r} holds an inconsistent hand ({', '.join(problems)})")

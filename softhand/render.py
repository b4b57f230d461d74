"""Headless shaded pictures of one frame of a USD recording (a ray caster over ``wp.Mesh``, CPU or CUDA).

:func:`load_scene` reads a stage written by :class:`~softhand.usd.UsdRecorder` at one time code: the skin
mesh (``/World/Hand/Skin``), every object under ``/World/Objects`` (its Cube, Sphere, Capsule or Mesh shape
tessellated into triangles and placed by its transforms at that time) and the floor (``/World/Floor``).
:func:`frame_camera` places a pinhole camera that looks at the hand and objects from the front and above;
:func:`scene_camera` is the one :func:`render_stage` uses, and :meth:`Camera.project` maps world points
to the pixels that camera renders them at. :func:`render_scene` casts one ray per pixel
(kernels/raycast.py); :func:`save_png` writes the picture atomically.
:func:`render_stage` and :func:`render_to_png` do all of it in one call. Metres, radians, +Y up.
"""

from __future__ import annotations

import numbers
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from kernels.raycast import render_image

from .checks import warp_device
from .files import write_atomically
from .preview import check_png_path

SKIN_PATH = "/World/Hand/Skin"
OBJECTS_PATH = "/World/Objects"
FLOOR_PATH = "/World/Floor"

SKIN_COLOR = (0.93, 0.72, 0.60)
"""Linear RGB albedo of the skin (material 0)."""
OBJECT_COLORS = ((0.30, 0.50, 0.90), (0.35, 0.75, 0.40), (0.65, 0.40, 0.85), (0.20, 0.70, 0.75), (0.90, 0.80, 0.25))
"""Albedos of the objects in stage order (material k + 1 for object k), repeated when there are more."""
FLOOR_COLORS = ((0.78, 0.78, 0.78), (0.62, 0.62, 0.62))
"""The two greys of the floor's checkerboard."""
BACKGROUND_COLOR = (0.86, 0.89, 0.94)
"""What rays that hit nothing see."""
LIGHT_DIRECTION = (0.35, 1.0, 0.55)
"""Direction toward the directional light (normalised when used)."""
AMBIENT = 0.3
"""Fraction of the light that reaches every surface, shadowed or not."""
CHECKER_SIZE = 0.02
"""Side of the floor's checkerboard squares, m."""
CREASE_ANGLE = np.radians(40.0)
"""Where the vertex normals differ more from a face's normal, the face is shaded flat (a box's edges)."""
MAX_IMAGE_SIDE = 16384
"""Largest width or height in pixels."""


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: eye (3,) m, orthonormal ``right``, ``up``, ``forward`` (viewing direction),
    vertical field of view ``fov_y`` (rad) and the image size in pixels."""

    eye: np.ndarray
    right: np.ndarray
    up: np.ndarray
    forward: np.ndarray
    fov_y: float
    width: int
    height: int

    @classmethod
    def look_at(cls, eye, target, fov_y: float, width: int, height: int, up=(0.0, 1.0, 0.0)) -> "Camera":
        """The camera at ``eye`` looking at ``target`` (m), rolled so that ``up`` points up in the image."""
        width, height = _image_size(width, height)
        if not 0.0 < fov_y < np.pi:
            raise ValueError(f"fov_y must be an angle in (0, pi) rad, got {fov_y!r}")
        eye = np.asarray(eye, dtype=np.float64)
        forward = np.asarray(target, dtype=np.float64) - eye
        right = np.cross(forward, np.asarray(up, dtype=np.float64))
        if np.linalg.norm(forward) == 0.0 or np.linalg.norm(right) < 1e-9 * np.linalg.norm(forward):
            raise ValueError("look_at: eye and target must differ and the view must not be along up")
        forward /= np.linalg.norm(forward)
        right /= np.linalg.norm(right)
        return cls(eye, right, np.cross(right, forward), forward, float(fov_y), width, height)

    @property
    def tan_half_fov(self) -> float:
        return float(np.tan(0.5 * self.fov_y))

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) pixel coordinates (column, row) of world points (N, 3) m; pixel (r, c) covers
        ``[c, c + 1) x [r, r + 1)``, row 0 at the top. Points behind the camera give NaN."""
        d = np.asarray(points, dtype=np.float64).reshape(-1, 3) - self.eye
        depth = d @ self.forward
        with np.errstate(divide="ignore", invalid="ignore"):
            x = (d @ self.right) / (depth * self.tan_half_fov * self.width / self.height)
            y = (d @ self.up) / (depth * self.tan_half_fov)
        pixels = np.stack([(x + 1.0) * 0.5 * self.width, (1.0 - y) * 0.5 * self.height], axis=1)
        pixels[depth <= 0.0] = np.nan
        return pixels


DEFAULT_ELEVATION = float(np.radians(35.0))
"""rad: the default camera looks down on the scene from 35 degrees above the horizontal..."""
DEFAULT_AZIMUTH = float(np.radians(30.0))
"""rad: ...and from 30 degrees off the front (+Z) toward +X."""


def frame_camera(
    lo: np.ndarray,
    hi: np.ndarray,
    width: int = 640,
    height: int = 480,
    elevation: float = DEFAULT_ELEVATION,
    azimuth: float = DEFAULT_AZIMUTH,
    fov_y: float = np.radians(40.0),
    fill: float = 0.85,
) -> Camera:
    """A camera looking at the centre of the box ``[lo, hi]`` (m) from the front (+Z) and above, far
    enough that the box's corners fill at most ``fill`` of the image's width and height.

    Args:
        elevation: angle of the eye above the horizontal plane through the centre, rad, in (-pi/2, pi/2).
        azimuth: turn of the eye about +Y from +Z toward +X, rad.
    """
    if not abs(elevation) < 0.5 * np.pi:
        raise ValueError(f"elevation must be in (-pi/2, pi/2) rad, got {elevation!r}")
    if not 0.0 < fill <= 1.0:
        raise ValueError(f"fill must be in (0, 1], got {fill!r}")
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    centre = 0.5 * (lo + hi)
    toward_eye = np.array([np.sin(azimuth) * np.cos(elevation), np.sin(elevation), np.cos(azimuth) * np.cos(elevation)])
    oriented = Camera.look_at(centre + toward_eye, centre, fov_y, width, height)
    corners = np.stack(np.meshgrid(*zip(lo, hi), indexing="ij"), axis=-1).reshape(-1, 3) - centre
    tan_y = fill * oriented.tan_half_fov
    tan_x = tan_y * oriented.width / oriented.height
    # A corner at (x, y, z) in the camera's basis is inside the picture when the eye is at least this far.
    distance = np.max(
        np.maximum(np.abs(corners @ oriented.right) / tan_x, np.abs(corners @ oriented.up) / tan_y) - corners @ oriented.forward
    )
    distance = max(distance, 1e-3)
    return Camera.look_at(centre + distance * toward_eye, centre, fov_y, width, height)


@dataclass(frozen=True)
class Floor:
    """The floor plane y = ``height`` (m) over ``lo <= (x, z) <= hi`` (m)."""

    height: float
    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True)
class Scene:
    """Triangles of one frame in world coordinates (m): ``vertices`` (V, 3), ``faces`` (F, 3) int32,
    ``face_material`` (F,) int32 (0 skin, k + 1 object k), ``n_objects``, the ``floor`` (or None) and the
    stage time code ``frame`` they are at."""

    vertices: np.ndarray
    faces: np.ndarray
    face_material: np.ndarray
    n_objects: int
    floor: Floor | None
    frame: float

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) corners of the box around the hand and objects, m."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def material_colors(self) -> np.ndarray:
        """(1 + n_objects, 3) albedo of every material."""
        return np.array([SKIN_COLOR] + [OBJECT_COLORS[k % len(OBJECT_COLORS)] for k in range(self.n_objects)])


def load_scene(path: str | os.PathLike, frame: float | None = None) -> Scene:
    """The triangles of a softhand USD recording at time code ``frame`` (the simulated frame; None: the
    last recorded one)."""
    from pxr import Usd, UsdGeom

    stage = _open_stage(path)
    skin = UsdGeom.Mesh(stage.GetPrimAtPath(SKIN_PATH))
    time = Usd.TimeCode(_time_code(skin, frame, path))
    parts = [_mesh_triangles(skin, time)]
    objects = stage.GetPrimAtPath(OBJECTS_PATH)
    if objects.IsValid():
        parts += [_shape_triangles(prim, time) for prim in Usd.PrimRange(objects) if _is_shape(prim)]
    offsets = np.cumsum([0] + [len(v) for v, _ in parts])
    return Scene(
        vertices=np.concatenate([v for v, _ in parts]),
        faces=np.concatenate([f + o for (_, f), o in zip(parts, offsets)]).astype(np.int32),
        face_material=np.concatenate([np.full(len(f), k, dtype=np.int32) for k, (_, f) in enumerate(parts)]),
        n_objects=len(parts) - 1,
        floor=_floor(stage, time),
        frame=time.GetValue(),
    )


def render_scene(scene: Scene, camera: Camera, device: str = "cpu") -> np.ndarray:
    """An (height, width, 3) uint8 RGB picture of ``scene`` seen by ``camera``, ray cast on the
    Warp ``device`` ("cpu" or "cuda")."""
    device = warp_device("device", device)
    floor = scene.floor
    with wp.ScopedDevice(device):
        points = wp.array(scene.vertices, dtype=wp.vec3)
        indices = wp.array(scene.faces.reshape(-1), dtype=wp.int32)
        mesh = wp.Mesh(points=points, indices=indices)
        image = wp.empty((camera.height, camera.width), dtype=wp.vec3)
        light = np.asarray(LIGHT_DIRECTION) / np.linalg.norm(LIGHT_DIRECTION)
        wp.launch(
            render_image,
            dim=(camera.height, camera.width),
            inputs=[
                mesh.id,
                indices,
                wp.array(_vertex_normals(scene.vertices, scene.faces), dtype=wp.vec3),
                wp.array(scene.face_material, dtype=wp.int32),
                wp.array(scene.material_colors(), dtype=wp.vec3),
                float(np.cos(CREASE_ANGLE)),
                int(floor is not None),
                floor.height if floor is not None else 0.0,
                wp.vec2(floor.lo) if floor is not None else wp.vec2(),
                wp.vec2(floor.hi) if floor is not None else wp.vec2(),
                CHECKER_SIZE,
                wp.vec3(FLOOR_COLORS[0]),
                wp.vec3(FLOOR_COLORS[1]),
                wp.vec3(BACKGROUND_COLOR),
                wp.vec3(light),
                AMBIENT,
                1e-4 * max(1.0, float(np.abs(scene.vertices).max())),
                wp.vec3(camera.eye),
                wp.vec3(camera.right),
                wp.vec3(camera.up),
                wp.vec3(camera.forward),
                camera.tan_half_fov,
            ],
            outputs=[image],
        )
        rgb = image.numpy()
    return np.clip(rgb * 255.0 + 0.5, 0.0, 255.0).astype(np.uint8)


def scene_camera(
    scene: Scene, width: int = 640, height: int = 480, elevation: float = DEFAULT_ELEVATION, azimuth: float = DEFAULT_AZIMUTH
) -> Camera:
    """The camera :func:`render_stage` sees ``scene`` with: :func:`frame_camera` of its hand and objects
    (elevation and azimuth in radians, as there)."""
    return frame_camera(*scene.bounds(), width, height, elevation=elevation, azimuth=azimuth)


def render_stage(
    path: str | os.PathLike,
    frame: float | None = None,
    width: int = 640,
    height: int = 480,
    device: str = "cpu",
    elevation: float = DEFAULT_ELEVATION,
    azimuth: float = DEFAULT_AZIMUTH,
) -> np.ndarray:
    """An (height, width, 3) uint8 picture of frame ``frame`` (None: the last) of a softhand USD
    recording, seen by :func:`scene_camera`, ray cast on the Warp ``device``."""
    scene = load_scene(path, frame)
    return render_scene(scene, scene_camera(scene, width, height, elevation, azimuth), device)


def save_png(image: np.ndarray, path: str | os.PathLike) -> None:
    """Write an (H, W, 3) uint8 picture as a PNG, atomically (a temporary file beside it, then a rename:
    a failure leaves no half-written file)."""
    from PIL import Image

    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8 or 0 in image.shape:
        raise ValueError(f"image must be an (H, W, 3) uint8 array, got {image.dtype} of shape {image.shape}")
    write_atomically(check_png_path(path, "path"), lambda tmp: Image.fromarray(image).save(tmp, format="PNG"))


def render_to_png(
    path: str | os.PathLike,
    out: str | os.PathLike,
    frame: float | None = None,
    width: int = 640,
    height: int = 480,
    device: str = "cpu",
    elevation: float = DEFAULT_ELEVATION,
    azimuth: float = DEFAULT_AZIMUTH,
) -> float:
    """Render frame ``frame`` (None: the last) of the recording ``path`` into the PNG ``out``, and return
    the time code rendered. ``out`` is checked before rendering."""
    check_png_path(out, "out")
    scene = load_scene(path, frame)
    save_png(render_scene(scene, scene_camera(scene, width, height, elevation, azimuth), device), out)
    return scene.frame


# Reading the stage -----------------------------------------------------------------------------------


def _open_stage(path: str | os.PathLike):
    from pxr import Tf, Usd, UsdGeom

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"path: no file at {str(p)!r}")
    try:
        stage = Usd.Stage.Open(str(p))
        if stage is None:
            raise Tf.ErrorException("no stage")
    except Tf.ErrorException:
        raise ValueError(f"path: {str(p)!r} is not a file USD can open") from None
    skin = stage.GetPrimAtPath(SKIN_PATH)
    if not (skin.IsValid() and skin.IsA(UsdGeom.Mesh)):
        raise ValueError(f"path: {str(p)!r} is not a softhand recording (no Mesh at {SKIN_PATH})")
    return stage


def _time_code(skin, frame: float | None, path) -> float:
    """The time code to read: ``frame`` checked against the skin's recorded samples."""
    samples = skin.GetPointsAttr().GetTimeSamples()
    if not samples:
        raise ValueError(f"path: {str(path)!r} has no recorded frames (the skin's points have no time samples)")
    first, last = samples[0], samples[-1]
    if frame is None:
        return float(last)
    if isinstance(frame, bool) or not isinstance(frame, numbers.Real) or not first <= frame <= last:
        raise ValueError(f"frame must be a number in [{first:g}, {last:g}] (the recording's frames), got {frame!r}")
    return float(frame)


def _to_world(prim, time, points: np.ndarray) -> np.ndarray:
    from pxr import UsdGeom

    M = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time))  # row-vector convention
    return points @ M[:3, :3] + M[3, :3]


def _mesh_triangles(mesh, time) -> tuple[np.ndarray, np.ndarray]:
    """World vertices and triangles (polygons split into fans) of a ``UsdGeom.Mesh`` at ``time``."""
    points = np.asarray(mesh.GetPointsAttr().Get(time), dtype=np.float64).reshape(-1, 3)
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(time), dtype=np.int64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(time), dtype=np.int64)
    n_tris = np.maximum(counts - 2, 0)
    corner = np.repeat(np.cumsum(counts) - counts, n_tris)  # first index of each triangle's polygon
    k = np.arange(n_tris.sum()) - np.repeat(np.cumsum(n_tris) - n_tris, n_tris)  # triangle k of its polygon
    faces = indices[np.stack([corner, corner + k + 1, corner + k + 2], axis=1)]
    return _to_world(mesh.GetPrim(), time, points), faces


def _is_shape(prim) -> bool:
    from pxr import UsdGeom

    return prim.IsA(UsdGeom.Cube) or prim.IsA(UsdGeom.Sphere) or prim.IsA(UsdGeom.Capsule) or prim.IsA(UsdGeom.Mesh)


def _shape_triangles(prim, time) -> tuple[np.ndarray, np.ndarray]:
    """World vertices and triangles of an object's Cube, Sphere, Capsule or Mesh prim at ``time``."""
    import trimesh
    from pxr import UsdGeom

    if prim.IsA(UsdGeom.Mesh):
        return _mesh_triangles(UsdGeom.Mesh(prim), time)
    if prim.IsA(UsdGeom.Cube):
        size = UsdGeom.Cube(prim).GetSizeAttr().Get(time)
        shape = trimesh.creation.box(extents=(size, size, size))
    elif prim.IsA(UsdGeom.Sphere):
        shape = trimesh.creation.icosphere(subdivisions=3, radius=UsdGeom.Sphere(prim).GetRadiusAttr().Get(time))
    else:
        capsule = UsdGeom.Capsule(prim)
        # trimesh's capsule runs along z: centre it and turn z to the prim's axis.
        shape = trimesh.creation.capsule(
            height=capsule.GetHeightAttr().Get(time), radius=capsule.GetRadiusAttr().Get(time), count=[24, 24]
        )
        shape.apply_translation(-shape.bounds.mean(axis=0))
        axis = {"X": (0.0, 1.0, 0.0), "Y": (-1.0, 0.0, 0.0), "Z": None}[capsule.GetAxisAttr().Get(time)]
        if axis is not None:
            shape.apply_transform(trimesh.transformations.rotation_matrix(0.5 * np.pi, axis))
    return _to_world(prim, time, np.asarray(shape.vertices, dtype=np.float64)), np.asarray(shape.faces, dtype=np.int64)


def _floor(stage, time) -> Floor | None:
    from pxr import UsdGeom

    prim = stage.GetPrimAtPath(FLOOR_PATH)
    if not (prim.IsValid() and prim.IsA(UsdGeom.Mesh)):
        return None
    points = _to_world(prim, time, np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(time), dtype=np.float64))
    return Floor(float(points[:, 1].mean()), points[:, [0, 2]].min(axis=0), points[:, [0, 2]].max(axis=0))


# Helpers ---------------------------------------------------------------------------------------------


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit normals at the vertices (zero where no face touches)."""
    tri = vertices[faces]
    face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_normals)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0.0)


def _image_size(width, height) -> tuple[int, int]:
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 0 < value <= MAX_IMAGE_SIDE:
            raise ValueError(f"{name} must be a whole number of pixels in [1, {MAX_IMAGE_SIDE}], got {value!r}")
    return int(width), int(height)

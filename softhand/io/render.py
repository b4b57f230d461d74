"""Headless shaded pictures and videos of a USD recording (a ray caster over ``wp.Mesh``, CPU or CUDA).

:func:`load_scene` reads a stage written by :class:`~softhand.io.usd.UsdRecorder` at one time code: the skin
mesh (``/World/Hand/Skin``), every object under ``/World/Objects`` (its Cube, Sphere, Capsule or Mesh shape
tessellated into triangles and placed by its transforms at that time) and the floor (``/World/Floor``).
:func:`frame_camera` places a pinhole camera that looks at the hand and objects from a chosen direction
(by default from low in front of the fingertips and thumb, the side a pinch happens on); :func:`key_light`
is the light that comes with it;
:func:`scene_camera` is the one :func:`render_stage` uses, and :meth:`Camera.project` maps world points
to the pixels that camera renders them at. :func:`render_scene` casts one ray per pixel
(kernels/raycast.py); :func:`save_png` writes the picture atomically.
:func:`render_stage` and :func:`render_to_png` do all of it in one call; :func:`render_video` renders a
range of frames into an MP4 or GIF with one camera. Metres, radians, +Y up.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from softhand.checks import number, warp_device
from softhand.files import check_output_path, write_atomically
from softhand.io.preview import check_png_path
from softhand.io.surface import vertex_normals
from softhand.kernels.raycast import render_image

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
KEY_LIGHT = (0.4, 0.6, 1.0)
"""Direction toward the directional light in the camera's (right, up, back toward the eye) basis
(normalised when used): over the camera's right shoulder, about 35 degrees off the view, so that what
the camera sees is lit and the shadows fall behind and below what casts them (see :func:`key_light`)."""
AMBIENT = 0.3
"""Fraction of the light that reaches every surface, shadowed or not."""
CHECKER_SIZE = 0.02
"""Side of the floor's checkerboard squares, m."""
CREASE_ANGLE = np.radians(40.0)
"""Where the vertex normals differ more from a face's normal, the face is shaded flat (a box's edges)."""
MAX_IMAGE_SIDE = 16384
"""Largest width or height in pixels."""
VIDEO_SUFFIXES = (".mp4", ".gif")
"""What :func:`render_video` writes: H.264 MP4 (through imageio-ffmpeg) or an animated GIF (Pillow)."""
GIF_MAX_FPS = 50.0
"""Most frames per second of a GIF: its delays are whole 10 ms and players slow down shorter ones."""
CAMERA_SAMPLES = 9
"""Frames of a clip (evenly spaced, first and last included) whose bounds frame its one camera."""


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


DEFAULT_ELEVATION = float(np.radians(20.0))
"""rad: the default camera looks down on the scene from 20 degrees above the horizontal (a hand held palm
down over the floor shows its palm only from below the floor; from this low the pinch is seen side on)..."""
DEFAULT_AZIMUTH = float(np.radians(210.0))
"""rad: ...from 210 degrees about +Y from +Z toward +X: the eye is on the -Z, -X side, where the shipped
right hand's fingertips (rest direction -Z) and thumb (-X) point, facing the thumb-index pinch and the
object in it (from +Z, behind the wrist, the back of the hand hides a 1 cm cube)."""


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
    """A camera looking at the centre of the box ``[lo, hi]`` (m) from the direction given by ``elevation``
    and ``azimuth``, far enough that the box's corners fill at most ``fill`` of the image's width and height.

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
    stage = _open_stage(path)
    return _stage_scene(stage, _time_code(stage, frame, path))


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
        wp.launch(
            render_image,
            dim=(camera.height, camera.width),
            inputs=[
                mesh.id,
                indices,
                wp.array(vertex_normals(scene.vertices, scene.faces), dtype=wp.vec3),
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
                wp.vec3(key_light(camera)),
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


def key_light(camera: Camera) -> np.ndarray:
    """(3,) unit world direction toward the light :func:`render_scene` shades with for ``camera``:
    :data:`KEY_LIGHT` turned with the camera, so the light comes from the viewer's side whatever the view."""
    light = np.array([camera.right, camera.up, -camera.forward]).T @ np.asarray(KEY_LIGHT, dtype=np.float64)
    return light / np.linalg.norm(light)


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
    return _render_frame(path, frame, width, height, device, elevation, azimuth)[0]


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
    image, rendered = _render_frame(path, frame, width, height, device, elevation, azimuth)
    save_png(image, out)
    return rendered


def _render_frame(path, frame, width, height, device, elevation, azimuth) -> tuple[np.ndarray, float]:
    """The picture of :func:`render_stage` and the time code it shows."""
    scene = load_scene(path, frame)
    return render_scene(scene, scene_camera(scene, width, height, elevation, azimuth), device), scene.frame


def render_video(
    path: str | os.PathLike,
    out: str | os.PathLike,
    frames: tuple[float | None, float | None] | None = None,
    width: int = 640,
    height: int = 480,
    device: str = "cpu",
    elevation: float = DEFAULT_ELEVATION,
    azimuth: float = DEFAULT_AZIMUTH,
    fps: float | None = None,
    progress: bool = False,
) -> int:
    """Render the recorded frames of ``path`` with time codes in ``frames = (A, B)`` (inclusive; None:
    all of them; an end None: from the first or to the last) into the video ``out`` (``.mp4``: H.264;
    ``.gif``: looping), and return how many frames it holds. The stage is opened once; one camera,
    :func:`frame_camera` of the hand and objects over the clip (the union of their bounds at
    :data:`CAMERA_SAMPLES` of its frames), sees every frame, so the picture does not jitter. Writing is
    atomic: a temporary file beside ``out`` that any failure (an interrupt too) removes. ``out`` is
    checked before rendering.

    Args:
        fps: frames per second (default: the stage's timeCodesPerSecond, 1/dt of the simulation, which
            plays a recording of one frame per time code in real time). A GIF keeps every k-th frame,
            k the least that plays at most :data:`GIF_MAX_FPS`, with delays rounded to 10 ms along the
            clip so that it keeps real time (90 fps: every 2nd frame, 20 or 30 ms each).
        width, height: pixels; an MP4's are rounded up to even numbers (H.264 in yuv420p needs them).
        elevation, azimuth: the camera's direction, rad, as in :func:`frame_camera`.
        progress: show a progress bar of the frames (tqdm, on stderr).
    """
    import sys

    from tqdm import tqdm

    out = check_output_path(out, "out", VIDEO_SUFFIXES)
    width, height = _image_size(width, height)
    device = warp_device("device", device)
    gif = out.suffix.lower() == ".gif"
    if not gif:
        width, height = width + width % 2, height + height % 2
    stage = _open_stage(path)
    times = _clip_frames(stage, frames, path)
    fps = stage.GetTimeCodesPerSecond() if fps is None else number("fps", fps, positive=True)
    step = math.ceil(fps / GIF_MAX_FPS - 1e-9) if gif else 1
    times = times[::step]
    camera = frame_camera(*_clip_bounds(stage, times), width, height, elevation=elevation, azimuth=azimuth)
    with tqdm(total=len(times), desc="render", unit="frame", file=sys.stderr, disable=not progress) as bar:

        def images() -> Iterator[np.ndarray]:
            for t in times:
                yield render_scene(_stage_scene(stage, t), camera, device)
                bar.update()

        if gif:
            write_atomically(out, lambda tmp: _write_gif(tmp, images(), fps / step))
        else:
            write_atomically(out, lambda tmp: _write_mp4(tmp, images(), (width, height), fps))
    return len(times)


# Writing videos --------------------------------------------------------------------------------------


def _write_mp4(path: Path, images: Iterable[np.ndarray], size: tuple[int, int], fps: float) -> None:
    """H.264 (yuv420p) of (H, W, 3) uint8 pictures of ``size`` (W, H, even) at ``fps`` frames per second."""
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(path), size, fps=fps, codec="libx264", pix_fmt_out="yuv420p", macro_block_size=1, ffmpeg_log_level="error"
    )
    writer.send(None)  # starts ffmpeg
    try:
        for image in images:
            writer.send(image)
    finally:
        writer.close()


def _write_gif(path: Path, images: Iterable[np.ndarray], fps: float) -> None:
    """A looping GIF of (H, W, 3) uint8 pictures shown at ``fps`` per second, each frame's delay the
    whole 10 ms that keep the clip on real time (an adaptive 256-colour palette per frame)."""
    from PIL import Image

    pictures = [Image.fromarray(image).quantize() for image in images]
    shown_at = np.round(np.arange(len(pictures) + 1) / fps * 100.0) * 10.0  # ms, in whole 10 ms
    delays = np.diff(shown_at).astype(int).tolist()
    pictures[0].save(path, format="GIF", save_all=True, append_images=pictures[1:], duration=delays, loop=0)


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


def _stage_scene(stage, frame: float) -> Scene:
    """The triangles of an open recording at time code ``frame`` (read through the composed stage, so
    samples from value clips count)."""
    from pxr import Usd, UsdGeom

    time = Usd.TimeCode(frame)
    parts = [_mesh_triangles(UsdGeom.Mesh(stage.GetPrimAtPath(SKIN_PATH)), time)]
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


def _recorded_frames(stage, path) -> list[float]:
    """The time codes of the skin's samples (the recorded frames), in order; none is an error."""
    from pxr import UsdGeom

    samples = UsdGeom.Mesh(stage.GetPrimAtPath(SKIN_PATH)).GetPointsAttr().GetTimeSamples()
    if not samples:
        raise ValueError(f"path: {str(path)!r} has no recorded frames (the skin's points have no time samples)")
    return [float(t) for t in samples]


def _time_code(stage, frame: float | None, path) -> float:
    """The time code to read: ``frame`` checked against the recorded frames."""
    samples = _recorded_frames(stage, path)
    first, last = samples[0], samples[-1]
    if frame is None:
        return float(last)
    if isinstance(frame, bool) or not isinstance(frame, numbers.Real) or not first <= frame <= last:
        raise ValueError(f"frame must be a number in [{first:g}, {last:g}] (the recording's frames), got {frame!r}")
    return float(frame)


def _clip_frames(stage, frames: tuple[float | None, float | None] | None, path) -> list[float]:
    """The recorded frames with time codes in ``frames = (A, B)`` (None: all; an end None: the first or
    last recorded frame), checked."""
    samples = _recorded_frames(stage, path)
    if frames is None:
        return samples
    first, last = samples[0], samples[-1]
    try:
        a, b = (end if value is None else value for value, end in zip(frames, (first, last), strict=True))
        ok = all(not isinstance(t, bool) and isinstance(t, numbers.Real) for t in (a, b)) and first <= a <= b <= last
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(
            f"frames must be (A, B) in [{first:g}, {last:g}] (the recording's frames; None: its end), got {frames!r}"
        )
    chosen = [t for t in samples if a <= t <= b]
    if not chosen:
        raise ValueError(f"frames {frames!r} holds no recorded frame")
    return chosen


def _clip_bounds(stage, times: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners of the box around the hand and objects at :data:`CAMERA_SAMPLES` of ``times``
    (evenly spaced, first and last included), m."""
    picked = np.unique(np.linspace(0, len(times) - 1, min(CAMERA_SAMPLES, len(times))).round().astype(int))
    bounds = [_stage_scene(stage, times[k]).bounds() for k in picked]
    return np.min([lo for lo, _ in bounds], axis=0), np.max([hi for _, hi in bounds], axis=0)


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


def _image_size(width, height) -> tuple[int, int]:
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 0 < value <= MAX_IMAGE_SIDE:
            raise ValueError(f"{name} must be a whole number of pixels in [1, {MAX_IMAGE_SIDE}], got {value!r}")
    return int(width), int(height)

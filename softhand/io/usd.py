"""``UsdRecorder``: a simulation streamed to a USD stage anyone can open, safe against crashes.

A recording at ``out.usda`` (or ``.usdc``) is the file itself and a folder beside it,
``out.usda.frames/``: ``scene.usdc`` holds every prim with its topology and schemas (the layout is in
:mod:`softhand.io.usd_scene`), ``manifest.usdc`` names the time-varying attributes, and each flush adds one
value clip ``00000.usdc``, ``00001.usdc``... with the time samples of its frames. ``out.usda`` is a small
root layer: the stage's settings, ``scene.usdc`` as its sublayer, and the clips written so far (USD value
clips, openusd.org "Sequencable, Re-timable Animated Value Clips"). Move or copy the file together with
its folder.

Frames wait in memory until ``flush_frames`` of them (one simulated second by default) are recorded,
then the clip is written and the root rewritten to name it, each to a temporary name inside the folder
and renamed into place (POSIX rename is atomic). So memory stays bounded whatever the length, and a
process killed at any moment leaves at ``out.usda`` a stage that opens and holds every frame up to the
last flush; nothing is written beside the output but the file and its folder. A temporary inside the
folder survives a kill only within a write (milliseconds per flush) and is removed by the next recorder
of that path. The files are not fsync'ed: a kill cannot lose them, a power cut can.
"""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path

import numpy as np

from softhand.files import check_output_path, require_free_space
from softhand.hand.kinematics import check_pose
from softhand.hand.model import Hand
from softhand.io.surface import vertex_normals
from softhand.io.usd_scene import (
    define_static_scene,
    hand_skeleton_layout,
    local_transforms,
    matrix_quaternions,
    tracked_skeleton_layout,
    with_tips,
)
from softhand.sim.simulator import Simulator, WorldView
from softhand.tracking.tracked_hand import TrackedHand

SUFFIXES = (".usda", ".usdc")
FOLDER_SUFFIX = ".frames"
TEMPORARY_PREFIX = "tmp-"
RECORDING_FILE = re.compile(r"^(\d{5,}|scene|manifest)\.usdc$")  # what a recording's folder holds
# Characters a usda asset path or name cannot carry as written (USD has no escapes for them).
UNSAFE_NAME = re.compile(r"[@\\\"\x00-\x1f]")


def frames_folder(path: str | os.PathLike) -> Path:
    """The folder of a recording's value clips: ``out.usda`` -> ``out.usda.frames``."""
    path = Path(path)
    return path.with_name(path.name + FOLDER_SUFFIX)


def frames_per_clip(dt: float) -> int:
    """The default frames of a value clip: one simulated second of steps of ``dt`` s."""
    return max(1, round(1.0 / dt))


def check_recording_path(path: str | os.PathLike, name: str, hand: Hand, dt: float, tetmesh: bool = False) -> Path:
    """``path`` as a Path if a recording of ``hand`` (step ``dt``, s) can start there: a ``.usda`` or
    ``.usdc`` that can be written, with twice its first clip's uncompressed arrays free (about 4 MB
    for the default hand); errors name ``name``."""
    values_per_frame = 2 * len(np.unique(hand.surface_faces)) + (len(hand.rest_vertices) if tetmesh else 0) + 3 * 21
    p = check_output_path(path, name, SUFFIXES, needed_bytes=2 * 12 * values_per_frame * frames_per_clip(dt))
    if UNSAFE_NAME.search(p.name):
        raise ValueError(f"{name}: a USD asset path cannot hold @, a backslash, a double quote or control characters, got {str(p)!r}")
    return p


class UsdRecorder:
    """Streams a :class:`~softhand.sim.simulator.Simulator` frame by frame into a ``.usda`` / ``.usdc`` file.

    Args:
        path: the output file; its folder must exist and be writable. The frames go to a folder beside
            it (:func:`frames_folder`); an earlier recording at the same path is replaced.
        sim: the simulator to record.
        tetmesh: also write the tetrahedral mesh (time-sampled points of every node).
        flush_frames: frames per value clip (default one simulated second, ``round(1 / sim.dt)``): a
            crash loses at most the frames recorded since the last flush.

    Raises:
        OSError: from :meth:`record` or :meth:`close` when a clip cannot be written (a full disk, say);
            the frames flushed before stay readable at ``path``.
    """

    def __init__(self, path: str | os.PathLike, sim: Simulator, tetmesh: bool = False, flush_frames: int | None = None) -> None:
        from pxr import Usd

        from softhand.checks import integer

        if not isinstance(sim, (Simulator, WorldView)):
            raise ValueError(f"sim must be a softhand.Simulator (or a WorldView of one), got {type(sim).__name__}")
        self.path = check_recording_path(path, "path", sim.hand, sim.dt, tetmesh)
        self.flush_frames = frames_per_clip(sim.dt) if flush_frames is None else integer("flush_frames", flush_frames, minimum=1)
        self.folder = frames_folder(self.path)
        if self.folder.exists() and not self.folder.is_dir():
            raise ValueError(f"path: {str(self.folder)!r} (the recording's frames) exists and is not a folder")
        self.sim = sim
        self._closed = False
        self._clips: list[tuple[float, str]] = []  # (first time code, file name) of each written clip
        self._root_clips = -1  # how many clips the root on disk names (-1: no root written yet)
        self._first: float | None = None
        self._last_recorded: float | None = None
        self._last_flushed: float | None = None
        self._pending: dict[str, list[tuple[float, object]]] = {}
        self._pending_frames = 0

        hand = sim.hand
        self._skin_ids, compact = np.unique(hand.surface_faces, return_inverse=True)
        self._skin_faces = compact.reshape(-1, 3)
        self._tetmesh = bool(tetmesh)
        stage = Usd.Stage.CreateInMemory()
        paths = define_static_scene(stage, sim, hand.bone_transforms(hand.zero_pose()), self._tetmesh)
        self._hand_parents = hand_skeleton_layout(hand.skeleton.tip_bones).parents
        self._tracked_parents = tracked_skeleton_layout().parents
        self._varying = _varying_attributes(paths, len(sim.objects), self._tetmesh)

        # In this order, the file at path names only files that exist at every instant, also when it
        # replaces an earlier recording: first an empty stage, then the old clips go, then the new scene.
        self.folder.mkdir(exist_ok=True)
        self._write_root(scene=False)
        self._remove_recording_files()
        self._export(stage.GetRootLayer(), "scene.usdc")
        self._export(_attribute_layer(self._varying), "manifest.usdc")
        self._write_root()

    # Recording ------------------------------------------------------------------------------------

    def record(self, tracked: TrackedHand | None = None, target: np.ndarray | None = None) -> None:
        """Add one time sample (at time code ``sim.frame``) of the skin, bones and objects and, if
        given, the tracked hand's joints and the target pose ``target`` (the simulated hand's DOF
        vector; the target and tracked skeletons are hidden at frames without them)."""
        from pxr import Gf, UsdGeom, Vt

        if self._closed:
            raise ValueError("record: this recorder is closed")
        if tracked is not None and not isinstance(tracked, TrackedHand):
            raise ValueError(f"tracked must be a softhand.TrackedHand or None, got {type(tracked).__name__}")
        hand = self.sim.hand
        if target is not None:
            target = check_pose(hand.skeleton, target, "target")
        t = float(self.sim.frame)
        if self._last_recorded is not None and t <= self._last_recorded:
            raise ValueError(f"record: frame {t:g} is not after the last recorded frame {self._last_recorded:g} "
                             "(a reset simulator needs a new recorder)")  # fmt: skip
        x = self.sim.vertices()
        skin = x[self._skin_ids]
        values = {
            "skin.points": _points(skin),
            "skin.normals": Vt.Vec3fArray.FromNumpy(vertex_normals(skin, self._skin_faces).astype(np.float32)),
            "skin.extent": _extent(skin),
        }
        if self._tetmesh:
            values["tets.points"] = _points(x)
            values["tets.extent"] = _extent(x)
        self._add_animation(values, "hand_animation", with_tips(self.sim.bone_transforms(), hand.skeleton), self._hand_parents)
        if target is not None:
            self._add_animation(values, "target_animation", with_tips(hand.bone_transforms(target), hand.skeleton), self._hand_parents)
        values["target.visibility"] = UsdGeom.Tokens.inherited if target is not None else UsdGeom.Tokens.invisible
        shown = tracked is not None and tracked.valid
        if shown:
            joints = np.repeat(np.eye(4)[None], len(tracked.joints), axis=0)
            joints[:, :3, 3] = tracked.joints
            self._add_animation(values, "tracked_animation", joints, self._tracked_parents)
        values["tracked.visibility"] = UsdGeom.Tokens.inherited if shown else UsdGeom.Tokens.invisible
        for k, T in enumerate(self.sim.object_transforms()):
            values[f"object{k}.translate"] = Gf.Vec3d(*T[:3, 3].tolist())
            qx, qy, qz, qw = matrix_quaternions(T[None, :3, :3])[0]
            values[f"object{k}.orient"] = Gf.Quatd(float(qw), float(qx), float(qy), float(qz))
        for key, value in values.items():
            self._pending.setdefault(key, []).append((t, value))
        self._first = t if self._first is None else self._first
        self._last_recorded = t
        self._pending_frames += 1
        if self._pending_frames >= self.flush_frames:
            self.flush()

    def _add_animation(self, values: dict, name: str, world: np.ndarray, parents: np.ndarray) -> None:
        from pxr import Vt

        translations, rotations = local_transforms(world, parents)
        values[f"{name}.translations"] = Vt.Vec3fArray.FromNumpy(translations.astype(np.float32))
        values[f"{name}.rotations"] = Vt.QuatfArray.FromNumpy(rotations.astype(np.float32))

    # Files ----------------------------------------------------------------------------------------

    def flush(self) -> None:
        """Write the frames recorded since the last flush as one value clip and name it in the root
        layer: after this, a crash cannot lose them."""
        if not self._pending_frames:
            return
        clip = _attribute_layer(self._varying)
        size = 0
        for key, samples in self._pending.items():
            attribute = self._varying[key][0]
            for t, value in samples:
                clip.SetTimeSample(attribute, t, value)
                size += 12 * len(value) if hasattr(value, "__len__") else 32
        name = f"{len(self._clips):05d}.usdc"
        first = min(samples[0][0] for samples in self._pending.values())
        self._export(clip, name, size)
        self._pending = {}
        self._pending_frames = 0
        self._clips.append((first, name))
        self._last_flushed = self._last_recorded
        self._write_root()

    def close(self) -> None:
        """Flush the last frames and leave the recording complete (safe to call twice)."""
        if self._closed:
            return
        self.flush()
        if self._root_clips != len(self._clips):  # a flush interrupted between its clip and the root
            self._write_root()
        self._closed = True

    def __enter__(self) -> "UsdRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        """Close on success and on failure alike: what was recorded before an error or Ctrl-C is kept."""
        if exc_type is None:
            self.close()
            return
        try:
            self.close()
        except OSError:
            pass  # the run's own error is the one to report

    def _write_root(self, scene: bool = True) -> None:
        """The root layer at ``path``: the stage settings, the scene as sublayer (unless ``scene`` is
        False: an empty stage) and the clips written so far."""
        from pxr import Sdf

        text = _root_text(self.sim.dt, self.folder.name if scene else None, self._clips, self._first, self._last_flushed)
        layer = Sdf.Layer.CreateAnonymous(".usda")
        if not layer.ImportFromString(text):
            raise ValueError(f"path: USD could not build the root layer for {str(self.path)!r}")
        tmp = self.folder / f"{TEMPORARY_PREFIX}root{self.path.suffix.lower()}"
        self._export(layer, tmp.name, final=self.path)
        self._root_clips = len(self._clips)

    def _export(self, layer, name: str, size: int = 0, final: Path | None = None) -> None:
        """``layer`` (about ``size`` bytes of samples) to ``folder/name`` (or ``final``) by way of a
        temporary in the folder; a failure (no space, say) is an ``OSError`` of one line and leaves the
        files as they were."""
        destination = final if final is not None else self.folder / name
        tmp = self.folder / (name if name.startswith(TEMPORARY_PREFIX) else TEMPORARY_PREFIX + name)
        require_free_space(self.folder, 2 * size + (1 << 20), "no space left for the recording's next frames", f"; {self._kept()}")
        try:
            if not layer.Export(str(tmp)):
                raise OSError(errno.EIO, "USD refused the write")
            os.replace(tmp, destination)
        except Exception as e:
            tmp.unlink(missing_ok=True)
            raise OSError(getattr(e, "errno", None) or errno.EIO, f"could not write {str(destination)!r} ({_reason(e)}); {self._kept()}") from None

    def _kept(self) -> str:
        if self._last_flushed is None:
            return "no frame was written"
        return f"frames {self._first:g}-{self._last_flushed:g} are kept in {str(self.path)!r}"

    def _remove_recording_files(self) -> None:
        """Delete the clips and temporaries of an earlier recording at this path (nothing else)."""
        for entry in self.folder.iterdir():
            if entry.is_file() and (RECORDING_FILE.match(entry.name) or entry.name.startswith(TEMPORARY_PREFIX)):
                entry.unlink()


def read_joint_transforms(stage, root: str, time: float) -> np.ndarray:
    """World transforms (J, 4, 4), column-vector convention, of the joints of the skeleton under the
    ``SkelRoot`` ``root`` (``"/World/Hand"``, ``"/World/Target"``, ``"/World/Tracked"``) of a recording
    at time code ``time``, as UsdSkel computes them."""
    from pxr import Usd, UsdGeom, UsdSkel

    skel_root = UsdSkel.Root(stage.GetPrimAtPath(root))
    if not skel_root:
        raise ValueError(f"root: no SkelRoot at {root!r}")
    cache = UsdSkel.Cache()
    cache.Populate(skel_root, Usd.TraverseInstanceProxies())
    query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath(f"{root}/Skeleton")))
    in_skeleton = np.array(query.ComputeJointSkelTransforms(Usd.TimeCode(time)), dtype=np.float64)
    to_world = np.array(UsdGeom.XformCache(Usd.TimeCode(time)).GetLocalToWorldTransform(skel_root.GetPrim()), dtype=np.float64)
    return np.transpose(in_skeleton @ to_world, (0, 2, 1))


def _reason(error: Exception) -> str:
    """The gist of a failed write: the OS's reason, or the quoted message at the end of a USD error."""
    if isinstance(error, OSError) and error.strerror:
        return error.strerror
    quoted = re.findall(r"'([^']*)'", str(error))
    return quoted[-1] if quoted else (str(error).strip().splitlines() or [type(error).__name__])[-1]


def _points(x: np.ndarray):
    from pxr import Vt

    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(x, dtype=np.float32))


def _extent(x: np.ndarray):
    from pxr import Vt

    return Vt.Vec3fArray([tuple(x.min(axis=0).tolist()), tuple(x.max(axis=0).tolist())])


def _varying_attributes(paths: dict[str, str], n_objects: int, tetmesh: bool) -> dict[str, tuple]:
    """key -> (attribute path, value type) of every time-sampled attribute of the recording."""
    from pxr import Sdf

    T = Sdf.ValueTypeNames
    out = {
        "skin.points": (f"{paths['skin']}.points", T.Point3fArray),
        "skin.normals": (f"{paths['skin']}.normals", T.Normal3fArray),
        "skin.extent": (f"{paths['skin']}.extent", T.Float3Array),
        "target.visibility": ("/World/Target.visibility", T.Token),
        "tracked.visibility": ("/World/Tracked.visibility", T.Token),
    }
    if tetmesh:
        out["tets.points"] = (f"{paths['tets']}.points", T.Point3fArray)
        out["tets.extent"] = (f"{paths['tets']}.extent", T.Float3Array)
    for name in ("hand_animation", "target_animation", "tracked_animation"):
        out[f"{name}.translations"] = (f"{paths[name]}.translations", T.Float3Array)
        out[f"{name}.rotations"] = (f"{paths[name]}.rotations", T.QuatfArray)
    for k in range(n_objects):
        out[f"object{k}.translate"] = (f"/World/Objects/object{k}.xformOp:translate", T.Double3)
        out[f"object{k}.orient"] = (f"/World/Objects/object{k}.xformOp:orient", T.Quatd)
    return {key: (Sdf.Path(path), type_name) for key, (path, type_name) in out.items()}


def _attribute_layer(varying: dict[str, tuple]):
    """An anonymous layer declaring the time-varying attributes (the manifest, or a clip to fill)."""
    from pxr import Sdf

    layer = Sdf.Layer.CreateAnonymous(".usdc")
    for path, type_name in varying.values():
        prim = Sdf.CreatePrimInLayer(layer, path.GetPrimPath())
        if not prim.attributes.get(path.name):
            Sdf.AttributeSpec(prim, path.name, type_name)
    return layer


def _root_text(dt: float, folder: str | None, clips: list[tuple[float, str]], first: float | None, last: float | None) -> str:
    """The root layer: stage settings, the scene in ``folder`` as sublayer (none if None), and the value
    clips written so far."""
    rate = 1.0 / dt
    start = 0.0 if first is None else first
    end = start if last is None else last
    clip_metadata = ""
    if clips and folder is not None:
        assets = ", ".join(f"@./{folder}/{name}@" for _, name in clips)
        active = ", ".join(f"({t:.17g}, {k})" for k, (t, _) in enumerate(clips))
        clip_metadata = f"""(
    clips = {{
        dictionary default = {{
            double2[] active = [{active}]
            asset[] assetPaths = [{assets}]
            asset manifestAssetPath = @./{folder}/manifest.usdc@
            string primPath = "/World"
        }}
    }}
)"""
    return f"""#usda 1.0
(
    defaultPrim = "World"
    doc = "softhand recording: the prims and the frames (value clips) are in the folder beside this file"
    endTimeCode = {end:.17g}
    framesPerSecond = {rate:.17g}
    metersPerUnit = 1
    startTimeCode = {start:.17g}
    subLayers = [{"" if folder is None else f"@./{folder}/scene.usdc@"}]
    timeCodesPerSecond = {rate:.17g}
    upAxis = "Y"
)

over "World" {clip_metadata}
{{
}}
"""

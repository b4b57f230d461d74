"""``UsdRecorder``: a simulation written to a USD stage anyone can open (usdview, Omniverse, Blender).

Layout of the stage (Y up, metres, ``timeCodesPerSecond = 1/dt``, time code = simulated frame):

- ``/World/Hand/Skin``: the skin surface, a ``UsdGeom.Mesh`` with time-sampled points (topology once);
- ``/World/Hand/Tets``: optionally the tetrahedral mesh, a ``UsdGeom.TetMesh``;
- ``/World/Hand/Bones/<bone>``: one Xform per bone, its frame at the bone's proximal joint;
- ``/World/Objects/object<k>``: one Xform per rigid object, with its shape (Cube, Sphere, Capsule or
  Mesh) as the child ``Shape``;
- ``/World/Tracked``, ``/World/Target``: the tracked joints and the target (intermediate) hand's joints
  and fingertips as points, when given to :meth:`UsdRecorder.record`;
- ``/World/Floor``: a 1 m square at the floor height.

The stage is built in memory and written by :meth:`UsdRecorder.close` to a temporary file beside the
destination, then renamed over it: a failed run leaves no half-written file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .files import check_output_path, write_atomically
from .kinematics import check_pose, tips_of_bones
from .simulator import Simulator
from .tracking import TrackedHand

SUFFIXES = (".usda", ".usdc")


def _usd_matrix(T: np.ndarray):
    """A 4x4 column-vector transform as USD's row-vector Gf.Matrix4d."""
    from pxr import Gf

    return Gf.Matrix4d(*np.asarray(T, dtype=np.float64).T.ravel().tolist())


def _define_shape(stage, path: str, obj) -> None:
    """The USD prim of a rigid object's shape in its frame."""
    from pxr import Gf, UsdGeom, Vt

    from .objects import Box, Capsule, MeshObject, Sphere

    if isinstance(obj, Box):
        cube = UsdGeom.Cube.Define(stage, path)
        cube.CreateSizeAttr(2.0)
        cube.AddScaleOp().Set(Gf.Vec3f(*obj.half_extents.tolist()))
        cube.CreateExtentAttr(Vt.Vec3fArray([(-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)]))
    elif isinstance(obj, Sphere):
        sphere = UsdGeom.Sphere.Define(stage, path)
        sphere.CreateRadiusAttr(obj.radius)
        sphere.CreateExtentAttr(Vt.Vec3fArray([(-obj.radius,) * 3, (obj.radius,) * 3]))
    elif isinstance(obj, Capsule):
        capsule = UsdGeom.Capsule.Define(stage, path)
        capsule.CreateRadiusAttr(obj.radius)
        capsule.CreateHeightAttr(2.0 * obj.half_height)
        capsule.CreateAxisAttr(UsdGeom.Tokens.y)
        r, h = obj.radius, obj.half_height + obj.radius
        capsule.CreateExtentAttr(Vt.Vec3fArray([(-r, -h, -r), (r, h, r)]))
    elif isinstance(obj, MeshObject):
        mesh = UsdGeom.Mesh.Define(stage, path)
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(obj.mesh.vertices, dtype=np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(obj.mesh.faces)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(np.asarray(obj.mesh.faces).reshape(-1).astype(int).tolist()))
        lo, hi = obj.mesh.bounds
        mesh.CreateExtentAttr(Vt.Vec3fArray([tuple(lo), tuple(hi)]))
    UsdGeom.Gprim(stage.GetPrimAtPath(path)).CreateDisplayColorAttr(Vt.Vec3fArray([(0.3, 0.5, 0.9)]))


class UsdRecorder:
    """Records a :class:`~softhand.simulator.Simulator` frame by frame into a ``.usda`` / ``.usdc`` file.

    Args:
        path: the output file; its folder must exist and be writable.
        sim: the simulator to record.
        tetmesh: also write the tetrahedral mesh (time-sampled points of every node).
    """

    def __init__(self, path: str | os.PathLike, sim: Simulator, tetmesh: bool = False) -> None:
        from pxr import Usd, UsdGeom, Vt

        if not isinstance(sim, Simulator):
            raise ValueError(f"sim must be a softhand.Simulator, got {type(sim).__name__}")
        self.path = check_output_path(path, "path", SUFFIXES)
        self.sim = sim
        self._closed = False
        self._first = None
        self._last = None
        hand = sim.hand
        stage = Usd.Stage.CreateInMemory()
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(1.0 / sim.dt)
        stage.SetFramesPerSecond(1.0 / sim.dt)
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        UsdGeom.Xform.Define(stage, "/World/Hand")

        faces = hand.surface_faces
        self._skin_ids, compact = np.unique(faces, return_inverse=True)
        skin = UsdGeom.Mesh.Define(stage, "/World/Hand/Skin")
        skin.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(faces)))
        skin.CreateFaceVertexIndicesAttr(Vt.IntArray(compact.reshape(-1).astype(int).tolist()))
        skin.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
        skin.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        skin.CreateDisplayColorAttr(Vt.Vec3fArray([(0.93, 0.72, 0.6)]))
        self._skin_points = skin.CreatePointsAttr()
        self._skin_extent = skin.CreateExtentAttr()

        self._tet_points = None
        if tetmesh:
            tets = UsdGeom.TetMesh.Define(stage, "/World/Hand/Tets")
            tets.CreateTetVertexIndicesAttr(Vt.Vec4iArray.FromNumpy(np.ascontiguousarray(hand.tets, dtype=np.int32)))
            tets.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
            tets.CreateSurfaceFaceVertexIndicesAttr(Vt.Vec3iArray.FromNumpy(np.ascontiguousarray(faces, dtype=np.int32)))
            tets.CreateVisibilityAttr(UsdGeom.Tokens.invisible)
            self._tet_points = tets.CreatePointsAttr()
            self._tet_extent = tets.CreateExtentAttr()

        UsdGeom.Scope.Define(stage, "/World/Hand/Bones")
        self._bone_ops = []
        for name in hand.bone_names:
            xf = UsdGeom.Xform.Define(stage, f"/World/Hand/Bones/{name}")
            self._bone_ops.append(xf.AddTransformOp())

        self._object_ops = []
        if sim.objects:
            UsdGeom.Scope.Define(stage, "/World/Objects")
        for k, obj in enumerate(sim.objects):
            xf = UsdGeom.Xform.Define(stage, f"/World/Objects/object{k}")
            self._object_ops.append(xf.AddTransformOp())
            _define_shape(stage, f"/World/Objects/object{k}/Shape", obj)

        self._tracked = UsdGeom.Points.Define(stage, "/World/Tracked")
        self._tracked.CreateDisplayColorAttr(Vt.Vec3fArray([(0.1, 0.4, 0.9)]))
        self._tracked.CreateWidthsAttr(Vt.FloatArray([0.006]))
        self._target = UsdGeom.Points.Define(stage, "/World/Target")
        self._target.CreateDisplayColorAttr(Vt.Vec3fArray([(0.2, 0.8, 0.3)]))
        self._target.CreateWidthsAttr(Vt.FloatArray([0.006]))

        floor = UsdGeom.Mesh.Define(stage, "/World/Floor")
        y = sim.floor
        floor.CreatePointsAttr(Vt.Vec3fArray([(-0.5, y, -0.5), (-0.5, y, 0.5), (0.5, y, 0.5), (0.5, y, -0.5)]))
        floor.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
        floor.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
        floor.CreateExtentAttr(Vt.Vec3fArray([(-0.5, y, -0.5), (0.5, y, 0.5)]))
        floor.CreateDisplayColorAttr(Vt.Vec3fArray([(0.6, 0.6, 0.6)]))
        self.stage = stage

    def record(self, tracked: TrackedHand | None = None, target: np.ndarray | None = None) -> None:
        """Write one time sample (at time code ``sim.frame``) of the skin, bones and, if given, the
        tracked hand's joints and the target pose ``target`` (the simulated hand's DOF vector)."""
        from pxr import Vt

        if self._closed:
            raise ValueError("record: this recorder is closed")
        if tracked is not None and not isinstance(tracked, TrackedHand):
            raise ValueError(f"tracked must be a softhand.TrackedHand or None, got {type(tracked).__name__}")
        target_points = None
        if target is not None:
            hand = self.sim.hand
            target = check_pose(hand.skeleton, target, "target")
            T = hand.bone_transforms(target)
            target_points = np.concatenate([T[:, :3, 3], tips_of_bones(hand.skeleton, T[:, :3, :3], T[:, :3, 3])])
        t = float(self.sim.frame)
        x = self.sim.vertices()
        skin = x[self._skin_ids]
        self._skin_points.Set(Vt.Vec3fArray.FromNumpy(skin.astype(np.float32)), t)
        self._skin_extent.Set(Vt.Vec3fArray([tuple(skin.min(axis=0)), tuple(skin.max(axis=0))]), t)
        if self._tet_points is not None:
            self._tet_points.Set(Vt.Vec3fArray.FromNumpy(x.astype(np.float32)), t)
            self._tet_extent.Set(Vt.Vec3fArray([tuple(x.min(axis=0)), tuple(x.max(axis=0))]), t)
        for op, T in zip(self._bone_ops, self.sim.bone_transforms()):
            op.Set(_usd_matrix(T), t)
        for op, T in zip(self._object_ops, self.sim.object_transforms()):
            op.Set(_usd_matrix(T), t)
        if tracked is not None and tracked.valid:
            self._tracked.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(tracked.joints, dtype=np.float32)), t)
        if target_points is not None:
            self._target.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(target_points.astype(np.float32)), t)
        self._first = t if self._first is None else self._first
        self._last = t

    def close(self) -> None:
        """Write the file (atomically: a temporary file beside it, then a rename)."""
        if self._closed:
            return
        self._closed = True
        self.stage.SetStartTimeCode(self._first or 0.0)
        self.stage.SetEndTimeCode(self._last or 0.0)

        def export(tmp: Path) -> None:
            if not self.stage.GetRootLayer().Export(str(tmp)):
                raise OSError(f"path: USD could not write {str(tmp)!r}")

        write_atomically(self.path, export)

    def __enter__(self) -> "UsdRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self._closed = True  # a failed run writes nothing

"""The prims of a softhand USD recording: what other tools read (UsdSkel, UsdPhysics, UsdGeom).

Layout of the stage (Y up, metres, ``timeCodesPerSecond = 1/dt``, time code = simulated frame):

- ``/World/Hand`` (``SkelRoot``): ``Skin``, the skin surface (a deforming ``Mesh``: time-sampled points
  and vertex normals, topology once); ``Tets``, optionally the tetrahedral mesh (``TetMesh``, hidden);
  ``Skeleton`` (``UsdSkel.Skeleton``, the 16 bones and the 5 fingertips, each joint's frame at the
  bone's proximal joint) animated by ``Skeleton/Animation`` (``SkelAnimation``, joint transforms
  time-sampled);
- ``/World/Target``, ``/World/Tracked`` (``SkelRoot`` each): the target (intermediate) hand on the same
  skeleton, and the tracker's 21 joints as a skeleton of joint positions (no orientations), visible at
  the frames :meth:`~softhand.io.usd.UsdRecorder.record` was given them;
- ``/World/Objects/object<k>``: one rigid body per object (``RigidBodyAPI``, ``MassAPI``; translate and
  orient ops time-sampled) with its shape as the child ``Shape`` (``CollisionAPI``; Cube, Sphere,
  Capsule or Mesh) and the simulator's friction as a physics material;
- ``/World/Floor``: a 1 m square at the floor height (``CollisionAPI``, static);
- ``/World/PhysicsScene``: ``UsdPhysics.Scene`` with the simulator's gravity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softhand.hand.kinematics import tips_of_bones
from softhand.hand.skeleton import BONE_NAMES, PARENTS, Skeleton
from softhand.io.render import FLOOR_COLORS, OBJECT_COLORS, SKIN_COLOR
from softhand.sim.objects import Box, Capsule, MeshObject, RigidObject, Sphere
from softhand.sim.simulator import Simulator

DIGITS = ("thumb", "index", "middle", "ring", "pinky")
# The parents of the tracked joints, in TrackedHand order (wrist, then each digit palm to tip).
TRACKED_PARENTS = np.array([-1] + [0 if k == 0 else 1 + 4 * d + k - 1 for d in range(5) for k in range(4)], dtype=np.int64)


@dataclass(frozen=True)
class SkeletonLayout:
    """A UsdSkel joint hierarchy: ``names`` (one per joint), ``parents`` (-1 for the root), and the
    joint paths ``wrist/index1/...`` that UsdSkel takes as its ``joints`` tokens."""

    names: tuple[str, ...]
    parents: np.ndarray

    @property
    def paths(self) -> list[str]:
        out: list[str] = []
        for name, parent in zip(self.names, self.parents):
            out.append(name if parent < 0 else f"{out[parent]}/{name}")
        return out


def hand_skeleton_layout(tip_bones: np.ndarray) -> SkeletonLayout:
    """The simulated hand's 16 bones (MANO order) and a fingertip joint on each distal bone."""
    names = BONE_NAMES + tuple(f"{d}_tip" for d in DIGITS)
    parents = np.concatenate([PARENTS, np.asarray(tip_bones)]).astype(np.int64)
    return SkeletonLayout(names, parents)


def tracked_skeleton_layout() -> SkeletonLayout:
    """The tracker's 21 joints: wrist, then each digit from its palm joint to its tip."""
    names = ("wrist",) + tuple(f"{d}{k}" if k < 4 else f"{d}_tip" for d in DIGITS for k in range(1, 5))
    return SkeletonLayout(names, TRACKED_PARENTS)


def local_transforms(world: np.ndarray, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint transforms relative to the parent joint: translations (J, 3) and quaternions (J, 4) as
    (x, y, z, w), from world (J, 4, 4) column-vector rigid transforms."""
    R, t = world[:, :3, :3], world[:, :3, 3]
    Rp = np.where(parents[:, None, None] >= 0, R[np.maximum(parents, 0)], np.eye(3))
    tp = np.where(parents[:, None] >= 0, t[np.maximum(parents, 0)], 0.0)
    local_R = np.einsum("jki,jkl->jil", Rp, R)
    local_t = np.einsum("jki,jk->ji", Rp, t - tp)
    return local_t, matrix_quaternions(local_R)


def matrix_quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotation matrices (J, 3, 3) (Shepperd's method: the largest of
    w, x, y, z is found first, so no branch divides by a small number)."""
    m = R
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    candidates = np.stack([trace, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    pick = np.argmax(candidates, axis=1)
    q = np.empty((len(R), 4))
    for k in range(4):
        s = pick == k
        if not s.any():
            continue
        a = m[s]
        if k == 0:
            w = 0.5 * np.sqrt(1.0 + trace[s])
            q[s] = np.stack([(a[:, 2, 1] - a[:, 1, 2]) / (4 * w), (a[:, 0, 2] - a[:, 2, 0]) / (4 * w), (a[:, 1, 0] - a[:, 0, 1]) / (4 * w), w], axis=1)
        else:
            i, j, l = k - 1, k % 3, (k + 1) % 3
            v = 0.5 * np.sqrt(1.0 + a[:, i, i] - a[:, j, j] - a[:, l, l])
            out = np.empty((int(s.sum()), 4))
            out[:, i] = v
            out[:, j] = (a[:, j, i] + a[:, i, j]) / (4 * v)
            out[:, l] = (a[:, l, i] + a[:, i, l]) / (4 * v)
            out[:, 3] = (a[:, l, j] - a[:, j, l]) / (4 * v)
            q[s] = out
    return q


def define_skeleton(stage, root_path: str, layout: SkeletonLayout, rest_world: np.ndarray):
    """A ``SkelRoot`` at ``root_path`` with ``Skeleton`` and ``Skeleton/Animation`` (bound to it) on
    ``layout``, rest and bind pose ``rest_world`` (J, 4, 4); returns the animation prim."""
    from pxr import UsdSkel, Vt

    UsdSkel.Root.Define(stage, root_path)
    skeleton = UsdSkel.Skeleton.Define(stage, f"{root_path}/Skeleton")
    skeleton.CreateJointsAttr(Vt.TokenArray(layout.paths))
    skeleton.CreateJointNamesAttr(Vt.TokenArray(list(layout.names)))
    skeleton.CreateBindTransformsAttr(Vt.Matrix4dArray([usd_matrix(T) for T in rest_world]))
    local = np.array([np.linalg.inv(rest_world[p]) @ T if p >= 0 else T for T, p in zip(rest_world, layout.parents)])
    skeleton.CreateRestTransformsAttr(Vt.Matrix4dArray([usd_matrix(T) for T in local]))
    animation = UsdSkel.Animation.Define(stage, f"{root_path}/Skeleton/Animation")
    animation.CreateJointsAttr(Vt.TokenArray(layout.paths))
    animation.CreateScalesAttr(Vt.Vec3hArray([(1.0, 1.0, 1.0)] * len(layout.names)))
    animation.CreateTranslationsAttr()
    animation.CreateRotationsAttr()
    UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([animation.GetPath()])
    return animation.GetPrim()


def define_shape(stage, path: str, obj: RigidObject, color: tuple[float, float, float]) -> None:
    """The USD prim of a rigid object's shape in its frame, with its collision schema and ``color``."""
    from pxr import Gf, UsdGeom, UsdPhysics, Vt

    if isinstance(obj, Box):
        shape = UsdGeom.Cube.Define(stage, path)
        shape.CreateSizeAttr(2.0)
        shape.AddScaleOp().Set(Gf.Vec3f(*obj.half_extents.tolist()))
        shape.CreateExtentAttr(Vt.Vec3fArray([(-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)]))
    elif isinstance(obj, Sphere):
        shape = UsdGeom.Sphere.Define(stage, path)
        shape.CreateRadiusAttr(obj.radius)
        shape.CreateExtentAttr(Vt.Vec3fArray([(-obj.radius,) * 3, (obj.radius,) * 3]))
    elif isinstance(obj, Capsule):
        shape = UsdGeom.Capsule.Define(stage, path)
        shape.CreateRadiusAttr(obj.radius)
        shape.CreateHeightAttr(2.0 * obj.half_height)
        shape.CreateAxisAttr(UsdGeom.Tokens.y)
        r, h = obj.radius, obj.half_height + obj.radius
        shape.CreateExtentAttr(Vt.Vec3fArray([(-r, -h, -r), (r, h, r)]))
    elif isinstance(obj, MeshObject):
        shape = UsdGeom.Mesh.Define(stage, path)
        shape.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(obj.mesh.vertices, dtype=np.float32)))
        shape.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(obj.mesh.faces)))
        shape.CreateFaceVertexIndicesAttr(Vt.IntArray(np.asarray(obj.mesh.faces).reshape(-1).astype(int).tolist()))
        lo, hi = obj.mesh.bounds
        shape.CreateExtentAttr(Vt.Vec3fArray([tuple(lo), tuple(hi)]))
        UsdPhysics.MeshCollisionAPI.Apply(shape.GetPrim()).CreateApproximationAttr(UsdPhysics.Tokens.convexHull)
    else:
        raise ValueError(f"objects: no USD shape for {type(obj).__name__}")
    shape.CreateDisplayColorAttr(Vt.Vec3fArray([color]))
    UsdPhysics.CollisionAPI.Apply(shape.GetPrim())


def define_rigid_body(stage, path: str, obj: RigidObject, friction: float, color: tuple[float, float, float]) -> None:
    """An object's Xform as a UsdPhysics rigid body: mass, centre of mass and principal inertia (kg,
    m, kg m^2), its shape and its friction material; translate and orient ops for the time samples."""
    from pxr import Gf, UsdGeom, UsdPhysics

    body = UsdGeom.Xform.Define(stage, path)
    body.AddTranslateOp()
    body.AddOrientOp(UsdGeom.XformOp.PrecisionDouble)
    UsdPhysics.RigidBodyAPI.Apply(body.GetPrim())
    mass = UsdPhysics.MassAPI.Apply(body.GetPrim())
    m = obj.total_mass()
    mass.CreateMassAttr(m)
    mass.CreateCenterOfMassAttr(Gf.Vec3f(*obj.com_local().tolist()))
    S = obj.unit_second_moment()
    moments, axes = np.linalg.eigh(m * (np.trace(S) * np.eye(3) - S))
    if np.linalg.det(axes) < 0.0:
        axes[:, 2] *= -1.0
    x, y, z, w = matrix_quaternions(axes[None])[0]
    mass.CreateDiagonalInertiaAttr(Gf.Vec3f(*moments.tolist()))
    mass.CreatePrincipalAxesAttr(Gf.Quatf(float(w), float(x), float(y), float(z)))
    define_shape(stage, f"{path}/Shape", obj, color)
    _bind_friction(stage, stage.GetPrimAtPath(f"{path}/Shape"), friction)


def _bind_friction(stage, prim, friction: float) -> None:
    from pxr import UsdPhysics, UsdShade

    path = "/World/Looks/Friction"
    material = UsdShade.Material.Get(stage, path)
    if not material:
        material = UsdShade.Material.Define(stage, path)
        physics = UsdPhysics.MaterialAPI.Apply(material.GetPrim())
        physics.CreateStaticFrictionAttr(friction)
        physics.CreateDynamicFrictionAttr(friction)
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material, UsdShade.Tokens.weakerThanDescendants, "physics")


def define_static_scene(stage, sim: Simulator, rest_bones: np.ndarray, tetmesh: bool) -> dict[str, str]:
    """Every prim of the recording of ``sim`` with its topology and schemas, no time samples;
    ``rest_bones`` (16, 4, 4) is the skeleton's rest pose. Returns the prim paths the recorder fills."""
    from pxr import Gf, UsdGeom, UsdPhysics, Vt

    hand = sim.hand
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    scene = UsdPhysics.Scene.Define(stage, "/World/PhysicsScene")
    g = np.asarray(sim.gravity, dtype=np.float64)
    magnitude = float(np.linalg.norm(g))
    scene.CreateGravityDirectionAttr(Gf.Vec3f(*(g / magnitude if magnitude > 0 else np.array([0.0, -1.0, 0.0])).tolist()))
    scene.CreateGravityMagnitudeAttr(magnitude)

    tips = np.asarray(hand.skeleton.tip_bones)
    layout = hand_skeleton_layout(tips)
    rest = with_tips(rest_bones, hand.skeleton)
    paths = {"hand_animation": str(define_skeleton(stage, "/World/Hand", layout, rest).GetPath())}
    faces = hand.surface_faces
    _, compact = np.unique(faces, return_inverse=True)
    skin = UsdGeom.Mesh.Define(stage, "/World/Hand/Skin")
    skin.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(faces)))
    skin.CreateFaceVertexIndicesAttr(Vt.IntArray(compact.reshape(-1).astype(int).tolist()))
    skin.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    skin.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    skin.CreateDisplayColorAttr(Vt.Vec3fArray([SKIN_COLOR]))
    skin.CreatePointsAttr()
    skin.CreateNormalsAttr()
    skin.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    skin.CreateExtentAttr()
    paths["skin"] = "/World/Hand/Skin"
    if tetmesh:
        tets = UsdGeom.TetMesh.Define(stage, "/World/Hand/Tets")
        tets.CreateTetVertexIndicesAttr(Vt.Vec4iArray.FromNumpy(np.ascontiguousarray(hand.tets, dtype=np.int32)))
        tets.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
        tets.CreateSurfaceFaceVertexIndicesAttr(Vt.Vec3iArray.FromNumpy(np.ascontiguousarray(faces, dtype=np.int32)))
        tets.CreateVisibilityAttr(UsdGeom.Tokens.invisible)
        tets.CreatePointsAttr()
        tets.CreateExtentAttr()
        paths["tets"] = "/World/Hand/Tets"

    paths["target_animation"] = str(define_skeleton(stage, "/World/Target", layout, rest).GetPath())
    tracked_rest = np.repeat(np.eye(4)[None], 21, axis=0)
    paths["tracked_animation"] = str(define_skeleton(stage, "/World/Tracked", tracked_skeleton_layout(), tracked_rest).GetPath())
    for root in ("/World/Target", "/World/Tracked"):
        UsdGeom.Imageable(stage.GetPrimAtPath(root)).CreateVisibilityAttr()

    if sim.objects:
        UsdGeom.Scope.Define(stage, "/World/Objects")
    for k, obj in enumerate(sim.objects):
        define_rigid_body(stage, f"/World/Objects/object{k}", obj, sim.friction, OBJECT_COLORS[k % len(OBJECT_COLORS)])

    floor = UsdGeom.Mesh.Define(stage, "/World/Floor")
    y = sim.floor
    floor.CreatePointsAttr(Vt.Vec3fArray([(-0.5, y, -0.5), (-0.5, y, 0.5), (0.5, y, 0.5), (0.5, y, -0.5)]))
    floor.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    floor.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
    floor.CreateExtentAttr(Vt.Vec3fArray([(-0.5, y, -0.5), (0.5, y, 0.5)]))
    floor.CreateDisplayColorAttr(Vt.Vec3fArray([FLOOR_COLORS[1]]))
    UsdPhysics.CollisionAPI.Apply(floor.GetPrim())
    return paths


def with_tips(bones: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """(21, 4, 4): the 16 bone transforms (16, 4, 4) and a frame at each fingertip (the distal bone's
    orientation), the joints of :func:`hand_skeleton_layout`."""
    tips = bones[skeleton.tip_bones].copy()
    tips[:, :3, 3] = tips_of_bones(skeleton, bones[:, :3, :3], bones[:, :3, 3])
    return np.concatenate([bones, tips])


def usd_matrix(T: np.ndarray):
    """A 4x4 column-vector transform as USD's row-vector Gf.Matrix4d."""
    from pxr import Gf

    return Gf.Matrix4d(*np.asarray(T, dtype=np.float64).T.ravel().tolist())

"""USD recording: read back with pxr (UsdGeom, UsdSkel, UsdPhysics), validated with usd-core's
validators, streamed in value clips, safe on errors."""

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdPhysics, UsdValidation

import softhand as sh
from softhand.io.usd import UsdRecorder, frames_folder, read_joint_transforms
from softhand.io.usd_scene import matrix_quaternions, with_tips


def record(hand, path, frames=4, tetmesh=True, objects=(), flush_frames=None, close=True):
    """Record a flexing index finger: returns the simulator, the recorder and per frame (vertices,
    bone transforms, target pose, object transforms)."""
    sim = sh.Simulator(hand, objects=list(objects))
    rec = UsdRecorder(path, sim, tetmesh=tetmesh, flush_frames=flush_frames)
    q = hand.zero_pose()
    expected = []
    for f in range(frames):
        q[hand.dof_names.index("index_pip_flexion")] = 0.3 * (f + 1)
        sim.set_target(q)
        sim.step()
        rec.record(target=q)
        expected.append((sim.vertices(), sim.bone_transforms(), q.copy(), sim.object_transforms()))
    if close:
        rec.close()
    return sim, rec, expected


def validation_errors(stage) -> list[str]:
    context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    return [e.GetMessage() for e in context.Validate(stage) if e.GetType() == UsdValidation.ValidationErrorType.Error]


def test_recording_reads_back_exactly(hand, tmp_path):
    path = tmp_path / "out.usda"
    sim, _, expected = record(hand, path, flush_frames=3)  # two clips: frames 1-3 and 4
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == pytest.approx(90.0)
    assert stage.GetFramesPerSecond() == pytest.approx(90.0)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 4.0)
    assert stage.GetDefaultPrim().GetPath() == "/World"
    skin = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Hand/Skin"))
    ids = np.unique(hand.surface_faces)
    counts = np.array(skin.GetFaceVertexCountsAttr().Get())
    assert np.all(counts == 3) and len(counts) == len(hand.surface_faces)
    tets = UsdGeom.TetMesh(stage.GetPrimAtPath("/World/Hand/Tets"))
    for t, (x, T, q, _) in enumerate(expected, start=1):
        np.testing.assert_allclose(np.array(skin.GetPointsAttr().Get(t)), x[ids], atol=1e-6)
        np.testing.assert_allclose(np.array(tets.GetPointsAttr().Get(t)), x, atol=1e-6)
        assert len(UsdGeom.TetMesh.FindInvertedElements(tets, Usd.TimeCode(t))) == 0
        # UsdSkel gives the simulation's bone frames, and the target skeleton the target pose's.
        np.testing.assert_allclose(read_joint_transforms(stage, "/World/Hand", t), with_tips(T, hand.skeleton), atol=1e-6)
        np.testing.assert_allclose(read_joint_transforms(stage, "/World/Target", t)[:16], hand.bone_transforms(q), atol=1e-6)
        # Outward unit normals: the faces (right-handed) enclose a positive volume, and the vertex
        # normals agree with the faces they touch.
        normals = np.array(skin.GetNormalsAttr().Get(t))
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
        tri = x[ids][np.array(skin.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)]
        face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        assert np.einsum("fi,fi->", face_normals, tri[:, 0]) / 6.0 == pytest.approx(hand.volume(), rel=0.05)
        corner_normals = normals[np.array(skin.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)].sum(axis=1)
        assert np.mean(np.einsum("fi,fi->f", face_normals, corner_normals) > 0) > 0.99
    assert UsdGeom.Imageable(stage.GetPrimAtPath("/World/Target")).ComputeVisibility(2) == UsdGeom.Tokens.inherited
    assert UsdGeom.Imageable(stage.GetPrimAtPath("/World/Tracked")).ComputeVisibility(2) == UsdGeom.Tokens.invisible
    assert skin.GetNormalsInterpolation() == UsdGeom.Tokens.vertex


def test_objects_are_rigid_bodies_with_their_mass_and_the_scene_has_gravity(hand, tmp_path):
    path = tmp_path / "objects.usdc"
    box = sh.Box(half_extents=(0.01, 0.02, 0.015), mass=0.05, position=(0.0, 0.05, 0.12))
    ball = sh.Sphere(radius=0.02, density=800.0, position=(0.1, 0.05, 0.12))
    sim, _, expected = record(hand, path, frames=3, tetmesh=False, objects=(box, ball))
    stage = Usd.Stage.Open(str(path))
    scene = UsdPhysics.Scene(stage.GetPrimAtPath("/World/PhysicsScene"))
    assert scene.GetGravityMagnitudeAttr().Get() == pytest.approx(9.81)
    assert tuple(scene.GetGravityDirectionAttr().Get()) == pytest.approx((0.0, -1.0, 0.0))
    for k, obj in enumerate((box, ball)):
        prim = stage.GetPrimAtPath(f"/World/Objects/object{k}")
        assert prim.HasAPI(UsdPhysics.RigidBodyAPI) and prim.HasAPI(UsdPhysics.MassAPI)
        assert stage.GetPrimAtPath(f"/World/Objects/object{k}/Shape").HasAPI(UsdPhysics.CollisionAPI)
        mass = UsdPhysics.MassAPI(prim)
        m = obj.total_mass()
        assert mass.GetMassAttr().Get() == pytest.approx(m, rel=1e-6)
        # Principal moments and axes rebuild the inertia tensor m (tr(S) I - S).
        S = obj.unit_second_moment()
        inertia = m * (np.trace(S) * np.eye(3) - S)
        axes = np.array(Gf.Matrix3d(mass.GetPrincipalAxesAttr().Get().GetNormalized()).GetTranspose())
        moments = np.array(mass.GetDiagonalInertiaAttr().Get())
        np.testing.assert_allclose(axes @ np.diag(moments) @ axes.T, inertia, rtol=1e-5, atol=1e-12)
        for t, (*_, objects) in enumerate(expected, start=1):
            M = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t)).T
            np.testing.assert_allclose(M, objects[k], atol=1e-6)
    assert stage.GetPrimAtPath("/World/Floor").HasAPI(UsdPhysics.CollisionAPI)
    assert not validation_errors(stage)


def test_written_files_pass_usd_validation(hand, tmp_path):
    for name in ("out.usda", "out.usdc"):
        path = tmp_path / name
        record(hand, path, frames=2)
        assert not validation_errors(Usd.Stage.Open(str(path)))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.usda", "out.usda.frames", "out.usdc", "out.usdc.frames"]
    assert sorted(p.name for p in frames_folder(tmp_path / "out.usda").iterdir()) == ["00000.usdc", "manifest.usdc", "scene.usdc"]


def test_frames_stream_to_disk_as_they_are_recorded(hand, tmp_path):
    """Before close, the file holds every flushed frame; a recorder at the same path replaces the old
    recording's clips."""
    path = tmp_path / "live.usda"
    _, rec, expected = record(hand, path, frames=5, tetmesh=False, flush_frames=2, close=False)
    stage = Usd.Stage.Open(str(path))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 4.0)
    np.testing.assert_allclose(read_joint_transforms(stage, "/World/Hand", 4)[:16], expected[3][1], atol=1e-6)
    del stage
    assert rec._pending_frames == 1  # the fifth frame is still in memory
    rec.close()
    assert Usd.Stage.Open(str(path)).GetEndTimeCode() == 5.0
    record(hand, path, frames=1, tetmesh=False)
    assert sorted(p.name for p in frames_folder(path).iterdir()) == ["00000.usdc", "manifest.usdc", "scene.usdc"]


def test_bad_paths_raise_and_a_failed_run_keeps_its_frames(hand, tmp_path):
    sim = sh.Simulator(hand)
    with pytest.raises(ValueError, match="path"):
        UsdRecorder(tmp_path / "out.obj", sim)
    with pytest.raises(FileNotFoundError, match="path"):
        UsdRecorder(tmp_path / "missing" / "out.usda", sim)
    (tmp_path / "taken.usda").mkdir()
    with pytest.raises(ValueError, match="directory"):
        UsdRecorder(tmp_path / "taken.usda", sim)
    with pytest.raises(ValueError, match="path"):
        UsdRecorder(None, sim)
    with pytest.raises(ValueError, match="flush_frames"):
        UsdRecorder(tmp_path / "x.usda", sim, flush_frames=0)
    for name in ('q"uote.usda', "back\\slash.usda", "at@.usda"):
        with pytest.raises(ValueError, match="path"):
            UsdRecorder(tmp_path / name, sim)
    with UsdRecorder(tmp_path / "target.usda", sim) as rec:
        with pytest.raises(ValueError, match="target"):
            rec.record(target=np.zeros(3))
    # An error midway closes the recording: the frames before it are kept.
    with pytest.raises(RuntimeError, match="simulated failure"):
        with UsdRecorder(tmp_path / "failed.usda", sim) as rec:
            sim.step()
            rec.record()
            raise RuntimeError("simulated failure")
    assert Usd.Stage.Open(str(tmp_path / "failed.usda")).GetEndTimeCode() == sim.frame
    with UsdRecorder(tmp_path / "reset.usda", sim) as rec:
        rec.record()
        with pytest.raises(ValueError, match="not after the last recorded frame"):
            rec.record()  # the same frame again (as after sim.reset())
    assert not [p for p in tmp_path.rglob("*") if p.name.startswith((".", "tmp-"))]


def test_a_failed_write_is_one_oserror_and_keeps_the_flushed_frames(hand, tmp_path, monkeypatch):
    path = tmp_path / "full.usda"
    _, rec, _ = record(hand, path, frames=2, tetmesh=False, flush_frames=2, close=False)
    import softhand.files as files

    monkeypatch.setattr(files.shutil, "disk_usage", lambda folder: type("Usage", (), {"free": 1000})())
    sim = rec.sim
    with pytest.raises(OSError, match="no space left") as failure:
        for _ in range(2):
            sim.step()
            rec.record()
    assert "\n" not in str(failure.value)
    monkeypatch.undo()
    assert Usd.Stage.Open(str(path)).GetEndTimeCode() == 2.0
    assert not [p for p in tmp_path.rglob("*") if p.name.startswith((".", "tmp-"))]


def test_quaternions_of_matrices():
    rng = np.random.default_rng(3)
    R = np.linalg.qr(rng.normal(size=(50, 3, 3)))[0]
    R *= np.sign(np.linalg.det(R))[:, None, None]
    R[:4] = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]  # 180 deg turns
    for M, (x, y, z, w) in zip(R, matrix_quaternions(R)):
        assert np.linalg.norm([x, y, z, w]) == pytest.approx(1.0)
        np.testing.assert_allclose(np.array(Gf.Matrix3d(Gf.Rotation(Gf.Quatd(w, x, y, z))).GetTranspose()), M, atol=1e-12)


def test_the_end_is_the_last_frame_when_the_target_comes_and_goes(hand, tmp_path):
    """The target only at some frames (tracking lost at a clip's end): every clip ends at its last frame."""
    sim = sh.Simulator(hand)
    path = tmp_path / "gaps.usda"
    with UsdRecorder(path, sim, flush_frames=4) as rec:
        for f in range(1, 13):
            sim.step()
            rec.record(target=hand.zero_pose() if f in (2, 10) else None)
            if f == 4:
                assert Usd.Stage.Open(str(path)).GetEndTimeCode() == 4.0
    stage = Usd.Stage.Open(str(path))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 12.0)
    target = UsdGeom.Imageable(stage.GetPrimAtPath("/World/Target"))
    assert [target.ComputeVisibility(t) for t in (2, 3, 10, 12)] == ["inherited", "invisible", "inherited", "invisible"]


def test_an_interrupted_flush_is_completed_by_close(hand, tmp_path, monkeypatch):
    """Ctrl-C between a clip and the root that names it: close() still names the clip."""
    sim = sh.Simulator(hand)
    path = tmp_path / "interrupted.usda"
    rec = UsdRecorder(path, sim, flush_frames=2)
    write_root = rec._write_root
    calls = {"n": 0}

    def interrupted_once(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 1:
            raise KeyboardInterrupt
        write_root(*args, **kwargs)

    monkeypatch.setattr(rec, "_write_root", interrupted_once)
    with pytest.raises(KeyboardInterrupt):
        for _ in range(2):
            sim.step()
            rec.record()
    rec.close()
    assert Usd.Stage.Open(str(path)).GetEndTimeCode() == 2.0

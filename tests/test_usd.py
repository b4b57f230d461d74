"""USD recording: read back with pxr, validated with usd-core's validators, atomic and safe on errors."""

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdValidation

import softhand as sh
from softhand.usd import UsdRecorder


def record(hand, path, frames=4, tetmesh=True):
    sim = sh.Simulator(hand)
    rec = UsdRecorder(path, sim, tetmesh=tetmesh)
    q = hand.zero_pose()
    expected = []
    rec.record(target=q)
    expected.append((sim.vertices(), sim.bone_transforms()))
    for f in range(frames):
        q[hand.dof_names.index("index_pip_flexion")] = 0.3 * (f + 1)
        sim.set_target(q)
        sim.step()
        rec.record(target=q)
        expected.append((sim.vertices(), sim.bone_transforms()))
    rec.close()
    return sim, expected


def test_recording_reads_back_exactly(hand, tmp_path):
    path = tmp_path / "out.usda"
    sim, expected = record(hand, path)
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == pytest.approx(90.0)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 4.0)
    assert stage.GetDefaultPrim().GetPath() == "/World"
    skin = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Hand/Skin"))
    ids = np.unique(hand.surface_faces)
    counts = np.array(skin.GetFaceVertexCountsAttr().Get())
    assert np.all(counts == 3) and len(counts) == len(hand.surface_faces)
    tets = UsdGeom.TetMesh(stage.GetPrimAtPath("/World/Hand/Tets"))
    for t, (x, T) in enumerate(expected):
        np.testing.assert_allclose(np.array(skin.GetPointsAttr().Get(t)), x[ids], atol=1e-6)
        np.testing.assert_allclose(np.array(tets.GetPointsAttr().Get(t)), x, atol=1e-6)
        for b, name in enumerate(hand.bone_names):
            xf = UsdGeom.Xformable(stage.GetPrimAtPath(f"/World/Hand/Bones/{name}"))
            M = np.array(xf.ComputeLocalToWorldTransform(t)).T  # USD is row-vector
            np.testing.assert_allclose(M, T[b], atol=1e-9)
        assert len(UsdGeom.TetMesh.FindInvertedElements(tets, Usd.TimeCode(t))) == 0
    target = UsdGeom.Points(stage.GetPrimAtPath("/World/Target"))
    assert len(target.GetPointsAttr().Get(3)) == 16 + 5


def test_written_files_pass_usd_validation(hand, tmp_path):
    for name in ("out.usda", "out.usdc"):
        path = tmp_path / name
        record(hand, path, frames=2)
        stage = Usd.Stage.Open(str(path))
        context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
        errors = [e for e in context.Validate(stage) if e.GetType() == UsdValidation.ValidationErrorType.Error]
        assert not errors, [e.GetMessage() for e in errors]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.usda", "out.usdc"]


def test_bad_paths_raise_and_leave_nothing(hand, tmp_path):
    sim = sh.Simulator(hand)
    with pytest.raises(ValueError, match="path"):
        UsdRecorder(tmp_path / "out.obj", sim)
    with pytest.raises(FileNotFoundError, match="path"):
        UsdRecorder(tmp_path / "missing" / "out.usda", sim)
    (tmp_path / "taken.usda").mkdir()
    with pytest.raises(ValueError, match="directory"):
        UsdRecorder(tmp_path / "taken.usda", sim)
    # A run that fails midway writes no file.
    with pytest.raises(ValueError, match="path"):
        UsdRecorder(None, sim)
    with UsdRecorder(tmp_path / "target.usda", sim) as rec:
        with pytest.raises(ValueError, match="target"):
            rec.record(target=np.zeros(3))
    (tmp_path / "target.usda").unlink()
    with pytest.raises(RuntimeError, match="simulated failure"):
        with UsdRecorder(tmp_path / "failed.usda", sim) as rec:
            rec.record()
            raise RuntimeError("simulated failure")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.usda"]


def test_matrix_convention():
    from softhand.usd import _usd_matrix

    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    assert _usd_matrix(T).ExtractTranslation() == Gf.Vec3d(1.0, 2.0, 3.0)

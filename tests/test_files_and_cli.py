"""Saving and loading hands, bad input, and the command line."""

import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

import softhand as sh
from softhand.cli import main


def assert_same_hand(a: sh.Hand, b: sh.Hand) -> None:
    assert (a.length, a.side, a.resolution, a.design_volume) == (b.length, b.side, b.resolution, b.design_volume)
    assert a.dof_names == b.dof_names
    for name in ("rest_vertices", "tets", "surface_faces", "bone_ends", "bone_radii", "dof_limits", "joint_positions"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for name in ("nodes", "bones", "local"):
        np.testing.assert_array_equal(getattr(a.attachment, name), getattr(b.attachment, name))
    for name in ("dof_bones", "dof_axes", "tip_bones", "tip_local"):
        np.testing.assert_array_equal(getattr(a.skeleton, name), getattr(b.skeleton, name))


def test_save_load_round_trip_is_exact(hand, tmp_path):
    for h in (hand, sh.mirror_hand(hand)):
        path = tmp_path / f"{h.side}.npz"
        h.save(path)
        back = sh.load_hand(path)
        assert_same_hand(h, back)
        q = np.random.default_rng(0).normal(size=h.n_dofs) * 0.3
        np.testing.assert_array_equal(h.fingertips(q), back.fingertips(q))
    assert sorted(os.listdir(tmp_path)) == ["left.npz", "right.npz"], "no temporary files left behind"


def test_shipped_hand_is_the_papers(hand):
    assert hand.side == "right" and hand.length == pytest.approx(0.214)
    assert hand.rest_vertices.flags.writeable is False


@pytest.mark.parametrize("length", [0.0, -0.19, float("nan"), float("inf"), 5.0, 0.01, "long", None])
def test_bad_length_raises(length):
    with pytest.raises(ValueError, match="length"):
        sh.build_hand(length=length)


def test_bad_side_and_resolution_raise():
    with pytest.raises(ValueError, match="side"):
        sh.build_hand(0.19, side="middle")
    with pytest.raises(ValueError, match="resolution"):
        sh.build_hand(0.19, resolution="ultra")


def test_bad_arguments_are_named_before_the_build_extra_is_asked_for(monkeypatch):
    """Without pytetwild (the build extra) a bad length is still the ValueError that names it; a good
    one gets the ImportError that names the extra."""
    import softhand.hand.model as model

    def missing() -> None:
        raise ImportError("building a hand needs pytetwild: pip install 'softhand[build]'", name="pytetwild")

    monkeypatch.setattr(model, "_require_build_dependencies", missing)
    with pytest.raises(ValueError, match="length"):
        sh.build_hand(length=-0.19)
    with pytest.raises(ValueError, match="side"):
        sh.build_hand(0.19, side="middle")
    with pytest.raises(ImportError, match="softhand\\[build\\]"):
        sh.build_hand(0.19)


def test_missing_file_raises_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="path"):
        sh.load_hand(tmp_path / "nope.npz")


def test_corrupt_files_raise_value_error(hand, tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"this is not a zip file" * 10)
    with pytest.raises(ValueError, match="path"):
        sh.load_hand(junk)

    good = tmp_path / "good.npz"
    hand.save(good)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ValueError, match="path"):
        sh.load_hand(truncated)

    with np.load(good) as z:
        data = {k: z[k] for k in z.files}
    for name, change in [
        ("version", {"format_version": np.int64(99)}),
        ("missing", {"tets": None}),
        ("inconsistent", {"tets": data["tets"] + len(data["rest_vertices"])}),
        ("short_dof_bones", {"dof_bones": data["dof_bones"][:-1]}),  # crashed the retargeter's kernel
        ("attachment", {"attachment_nodes": data["attachment_nodes"] + len(data["rest_vertices"])}),
        ("nan_length", {"length": np.float64(np.nan)}),
        ("nan_tip", {"tip_local": np.full((5, 3), np.nan)}),
        ("negative_face", {"surface_faces": -data["surface_faces"]}),
        ("version_array", {"format_version": np.array([1, 1])}),
    ]:
        edited = {k: v for k, v in {**data, **change}.items() if v is not None}
        path = tmp_path / f"{name}.npz"
        np.savez(path, **edited)
        with pytest.raises(ValueError, match="path"):
            sh.load_hand(path)

    assert zipfile.is_zipfile(good)


def test_save_to_missing_directory_raises(hand, tmp_path):
    with pytest.raises(FileNotFoundError, match="path"):
        hand.save(tmp_path / "no" / "such" / "dir.npz")
    (tmp_path / "taken.npz").mkdir()
    with pytest.raises(ValueError, match="path"):
        hand.save(tmp_path / "taken.npz")
    with pytest.raises(ValueError, match="path"):
        hand.save(tmp_path / "hand.txt")
    with pytest.raises(ValueError, match="path"):
        hand.save(None)
    with pytest.raises(ValueError, match="path"):
        sh.load_hand(123)


def test_cli_info(capsys, tmp_path):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "tets" in out and "21.4 cm" in out
    png = tmp_path / "hand.png"
    assert main(["info", "--picture", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_user_errors_are_one_line(capsys, tmp_path):
    assert main(["info", "--hand", str(tmp_path / "missing.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.npz" in err[0]
    assert main(["build-hand", "--length", "-1", "--out", str(tmp_path / "x.npz")]) == 2
    assert "length" in capsys.readouterr().err
    assert main(["build-hand", "--out", str(tmp_path / "nodir" / "x.npz")]) == 2
    assert "--out" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.slow
def test_cli_build_hand_end_to_end(tmp_path):
    out = tmp_path / "my.npz"
    run = subprocess.run(
        [sys.executable, "-m", "softhand.cli", "build-hand", "--length", "0.19", "--resolution", "coarse", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["my.npz"], "no scratch files left in the working directory"
    hand = sh.load_hand(out)
    assert hand.length == pytest.approx(0.19) and hand.resolution == "coarse"
    assert np.linalg.norm(hand.fingertips(hand.zero_pose())[2]) == pytest.approx(0.19, rel=0.015)


@pytest.mark.parametrize("resolution", ["coarse", "fine"])
def test_shipped_resolutions(resolution):
    hand = sh.load_hand(resolution=resolution)
    assert hand.resolution == resolution and hand.side == "right"
    assert hand.volume() == pytest.approx(hand.design_volume, rel=0.02)
    if resolution == "fine":
        assert hand.n_tets >= 15000
    with pytest.raises(ValueError, match="resolution"):
        sh.load_hand(resolution="ultra")


DATA = __import__("pathlib").Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.mark.skipif(not (DATA / "leap" / "pinch-57fps.json").is_file(), reason="../shared/data (real Leap recordings) not beside the checkout")
def test_cli_replay_writes_a_usd_that_follows_the_recording(tmp_path, capsys):
    from pxr import Usd

    from softhand.io.usd import read_joint_transforms

    out, plot = tmp_path / "replay.usda", tmp_path / "replay.png"
    recording = str(DATA / "leap" / "pinch-57fps.json")
    assert main(["replay", recording, "--format", "leap", "--frames", "12", "--out", str(out), "--plot", str(plot)]) == 0
    assert "inverted tets   0" in capsys.readouterr().out
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["replay", recording, "--format", "leap", "--out", str(tmp_path / "b.usda"), "--plot", str(tmp_path / "p.jpg")]) == 2
    assert "--plot" in capsys.readouterr().err and not (tmp_path / "b.usda").exists()
    stage = Usd.Stage.Open(str(out))
    assert stage.GetEndTimeCode() == 12.0
    tracked = read_joint_transforms(stage, "/World/Tracked", 12)[:, :3, 3]
    wrist = read_joint_transforms(stage, "/World/Hand", 12)[0, :3, 3]
    # The simulated wrist sits at the tracked hand (within the hand's size), not at the origin.
    assert np.linalg.norm(wrist - tracked[0]) < 0.05
    assert np.linalg.norm(tracked[0]) > 0.1


@pytest.mark.skipif(not (DATA / "leap" / "pinch.json").is_file(), reason="../shared/data (real Leap recordings) not beside the checkout")
def test_cli_replay_keeps_the_recordings_duration_and_counts_glitches(tmp_path, capsys):
    """A 114 Hz recording, cut to its first 0.3 s and given a frame at 1e30 m and one 1 m away, as
    MediaPipe JSON with its own rate: the USD lasts 0.3 s at --dt 0.01, the glitches are held."""
    from pxr import Usd

    leap = sh.read_tracking(DATA / "leap" / "pinch.json", format="leap")[:36]  # 114 Hz: 35 steps of 8.75 ms
    rows = [(f.joints * np.array([1.0, -1.0, -1.0])).tolist() for f in leap]
    rows[10] = (np.array(rows[10]) * 1e30).tolist()
    rows[20] = (np.array(rows[20]) + [1.0, 0.0, 0.0]).tolist()
    recording = tmp_path / "mp.json"
    recording.write_text(json.dumps({"hand": "right", "fps": 114, "frames": rows}))
    out = tmp_path / "r.usda"
    assert main(["replay", str(recording), "--format", "mediapipe", "--dt", "0.01", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "36 frames over 0.31 s" in text and "31 steps of 10.00 ms = 0.30 s" in text
    # Resampled, the 1e30 frame and the 1 m jump each touch two of the 100 Hz frames.
    assert "held: 2 frames without a plausible hand, 2 faster than 10 m/s; 0 re-placed" in text
    assert "inverted tets   0" in text
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == pytest.approx(100.0)
    seconds = (stage.GetEndTimeCode() - stage.GetStartTimeCode()) / stage.GetTimeCodesPerSecond()
    assert seconds == pytest.approx(35 / 114, abs=0.01)
    assert main(["replay", str(recording), "--format", "mediapipe", "--dt", "-1"]) == 2
    assert "--dt" in capsys.readouterr().err


def test_cli_replay_bad_input(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["replay", str(bad), "--format", "leap", "--out", str(tmp_path / "x.usda")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert main(["replay", str(tmp_path / "none.json"), "--format", "leap"]) == 2
    assert not (tmp_path / "x.usda").exists()


def test_cli_bench_prints_the_frame_time(capsys):
    assert main(["bench", "--resolution", "coarse", "--frames", "4", "--no-contact"]) == 0
    out = capsys.readouterr().out
    assert "2254 tets" in out
    line = next(row for row in out.splitlines() if "fist cycle" in row)
    median, p95, mean = (float(v) for v in line.split()[2:7:2])
    assert 0.0 < median <= p95 and mean > 0.0
    assert main(["bench", "--frames", "0"]) == 2
    assert "--frames" in capsys.readouterr().err
    assert main(["bench", "--device", "tpu"]) == 2
    out, err = capsys.readouterr()
    assert "device 'tpu'" in err and "tets" not in out


def test_bench_summary_is_in_milliseconds_per_frame():
    from softhand.study.bench import summarise

    frame = {"newton_iterations": 1, "matrix_builds": 1, "linear_iterations": 20, "residual": 1e-5, "converged": True, "inverted_tets": 0}
    stats = [{**frame, "seconds": s} for s in (0.005, 0.005, 0.008)] + [{**frame, "seconds": 0.050, "newton_iterations": 8, "converged": False}]
    r = summarise(stats)
    assert r["median_ms"] == pytest.approx(6.5) and r["mean_ms"] == pytest.approx(17.0)
    assert 8.0 < r["p95_ms"] < 50.0 and r["newton"] == pytest.approx(2.75) and r["unconverged"] == 1


def test_cli_demo_writes_the_scene_with_its_cube(tmp_path, capsys):
    from pxr import Usd, UsdGeom

    out = tmp_path / "demo.usda"
    assert main(["demo", "--frames", "12", "--out", str(out)]) == 0
    assert "softhand demo" in capsys.readouterr().out
    stage = Usd.Stage.Open(str(out))
    assert stage.GetEndTimeCode() == 12.0
    cube = stage.GetPrimAtPath("/World/Objects/object0")
    shape = UsdGeom.Cube(stage.GetPrimAtPath("/World/Objects/object0/Shape"))
    local = np.array(shape.GetLocalTransformation(0))
    edge = shape.GetSizeAttr().Get() * local[0, 0]  # a size-2 cube scaled by the half extents
    assert cube.IsValid() and abs(edge - 0.01) < 1e-9
    assert main(["demo", "--frames", "0", "--out", str(tmp_path / "none.usda")]) == 2
    assert "--frames" in capsys.readouterr().err
    assert not (tmp_path / "none.usda").exists()


@pytest.mark.slow
def test_cli_experiment_writes_the_results_table(tmp_path, capsys):
    args = ["experiment", "--lengths", "0.18", "--trials", "1", "--tasks", "fine", "--strategies", "ours", "--no-plot"]
    assert main([*args, "--out-dir", str(tmp_path)]) == 0
    header = (tmp_path / "results.csv").read_text().splitlines()[0].split(",")
    assert header[:8] == ["strategy", "task", "hand_length", "trial", "success", "time_s", "grasp_gap_mm", "max_penetration_mm"]
    assert "ours" in (tmp_path / "results.md").read_text()


def test_cli_version_help_defaults_and_quiet_warp(capsys):
    import subprocess
    import sys

    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.strip() == f"softhand {sh.__version__}"
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 640)" in text and "(default: 20.0)" in text and "A:B" in text
    with pytest.raises(SystemExit):
        main(["replay", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: ours)" in text and "auto" in text and "--video" in text
    # Warp says nothing unless asked: no banner, no module loads, no note about a missing CUDA driver.
    quiet = subprocess.run([sys.executable, "-m", "softhand.cli", "bench", "--resolution", "coarse", "--frames", "2", "--no-contact"],
                           capture_output=True, text=True, timeout=300)  # fmt: skip
    assert quiet.returncode == 0, quiet.stderr
    assert "Warp" not in quiet.stdout + quiet.stderr and "Module" not in quiet.stdout
    loud = subprocess.run([sys.executable, "-m", "softhand.cli", "--verbose", "info"], capture_output=True, text=True, timeout=300)
    assert loud.returncode == 0 and "Warp" in loud.stdout + loud.stderr


def test_cli_takes_a_hand_file_in_demo_and_replay(hand, tmp_path, capsys):
    saved = tmp_path / "mine.npz"
    hand.save(saved)
    assert main(["demo", "--hand", str(saved), "--frames", "3", "--out", str(tmp_path / "d.usda")]) == 0
    assert main(["demo", "--hand", str(tmp_path / "none.npz"), "--frames", "3", "--out", str(tmp_path / "e.usda")]) == 2
    assert "none.npz" in capsys.readouterr().err and not (tmp_path / "e.usda").exists()


def test_cli_checks_outputs_before_running(tmp_path, capsys):
    for argv, flag in (
        (["demo", "--out", str(tmp_path / "nodir" / "x.usda")], "--out"),
        (["demo", "--out", str(tmp_path / "x.usd")], "--out"),
        (["demo", "--out", "/proc/x.usda"], "--out"),
        (["demo", "--video", str(tmp_path / "x.avi")], "--video"),
        (["replay", "x.json", "--format", "leap", "--out", "/proc/x.usda"], "--out"),
        (["render", "x.usda", "--out", str(tmp_path / "x.jpg")], "--out"),
        (["info", "--picture", str(tmp_path / "nodir" / "x.png")], "--picture"),
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and flag in err[0], (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_cli_renders_a_video_of_a_frame_range(tmp_path, capsys):
    from PIL import Image

    out = tmp_path / "demo.usda"
    assert main(["demo", "--frames", "6", "--out", str(out)]) == 0
    gif = tmp_path / "clip.gif"
    assert main(["render", str(out), "--frames", "2:5", "--width", "64", "--height", "48", "--out", str(gif)]) == 0
    assert "2 frames" in capsys.readouterr().out  # frames 2-5 at 90 Hz, shown at 45 fps: every second one
    assert Image.open(gif).n_frames == 2
    assert main(["render", str(out), "--frames", "2:5", "--out", str(tmp_path / "x.png")]) == 2
    assert "--frames" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["render", str(out), "--frames", "two", "--out", str(gif)])
    assert "A:B" in capsys.readouterr().err


@pytest.mark.skipif(not (DATA / "leap" / "pinch.json").is_file(), reason="../shared/data (real Leap recordings) not beside the checkout")
def test_cli_names_the_right_format(tmp_path, capsys):
    recording = str(DATA / "leap" / "pinch.json")
    assert main(["replay", recording, "--format", "openxr", "--out", str(tmp_path / "x.usda")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "format 'leap'" in err[0]
    assert main(["replay", recording, "--format", "auto", "--frames", "3", "--out", str(tmp_path / "x.usda")]) == 0


def test_cli_usage_errors_are_one_line_too(capsys):
    for argv in (["replay", "x.json", "--format", "foo"], ["demo", "--task", "huge"], ["render"], ["nonsense"]):
        with pytest.raises(SystemExit) as done:
            main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert done.value.code == 2 and len(err) == 1 and ": error: " in err[0], (argv, err)
    assert main(["demo", "--length", "-1", "--frames", "2"]) == 2
    assert "--length" in capsys.readouterr().err


def test_pyproject_installs_every_package_of_the_tree():
    """pyproject.toml lists its packages one by one: a subpackage left out installs without its modules."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    text = (root / "pyproject.toml").read_text(encoding="utf-8")
    start = text.index("packages = [")
    listed = set(re.findall(r'"(softhand[\w.]*)"', text[start : text.index("]", start)]))
    found = {".".join(p.parent.relative_to(root).parts) for p in (root / "softhand").glob("**/__init__.py")}
    assert found and found <= listed, f"not in pyproject.toml's packages: {sorted(found - listed)}"

"""softhand replay-many (softhand/replay_many.py): recordings in batches of worlds, in this process and on Ray."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from softhand.replay_many import SUMMARY_COLUMNS, find_recordings, replay_many

EXAMPLE = Path(__file__).resolve().parents[1] / "assets" / "example_pinch_openxr.json"


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> list[Path]:
    """Two cuts of the shipped example recording, 40 and 20 frames, and a file that is no recording."""
    folder = tmp_path_factory.mktemp("recordings")
    data = json.loads(EXAMPLE.read_text())
    for name, n in (("long.json", 40), ("short.json", 20)):
        (folder / name).write_text(json.dumps({**data, "frames": data["frames"][:n]}))
    (folder / "zz_broken.json").write_text("{ not json")
    return find_recordings(str(folder))


def states(folder: Path, name: str) -> dict:
    with np.load(folder / f"{name}.npz") as f:
        return {k: f[k] for k in f.files}


def test_a_batch_replays_each_recording_as_alone_and_reports_the_broken_one(recordings, tmp_path):
    """Both recordings in one batch of two worlds (the short one's world idles once it ends) give the
    same per-frame bone transforms, fingertips and contact figures as each alone; the broken file is a
    summary row with its error, and the others complete."""
    rows = replay_many(recordings, "openxr", tmp_path / "batch", worlds=3, states=True)
    assert [Path(r["recording"]).name for r in rows] == ["long.json", "short.json", "zz_broken.json"]
    assert rows[2]["error"].startswith("ValueError") and rows[2]["frames"] == 0
    assert not rows[0]["error"] and not rows[1]["error"]
    assert rows[0]["frames"] > rows[1]["frames"] > 10
    for name, row in (("long", rows[0]), ("short", rows[1])):
        alone = replay_many([p for p in recordings if p.stem == name], "openxr", tmp_path / name, worlds=1, states=True)
        got, want = states(tmp_path / "batch", name), states(tmp_path / name, name)
        assert got["bone_transforms"].shape == (row["frames"], 16, 4, 4)
        assert got["fingertips"].shape == (row["frames"], 5, 3)
        for key in want:
            np.testing.assert_allclose(got[key], want[key], rtol=0, atol=1e-9)
        assert alone[0]["frames"] == row["frames"]
    tips = states(tmp_path / "batch", "long")["fingertips"]
    assert np.linalg.norm(tips[-1] - tips[0], axis=1).max() > 5e-3, "the hand moved"


def test_ray_gives_the_single_process_results(recordings, tmp_path):
    """The same recordings as Ray tasks on a local Ray (one task per recording here, on the CPU): the
    same rows and the same per-frame states as in this process."""
    pytest.importorskip("ray", reason="Ray is the distributed extra; the test extra installs it")
    single = replay_many(recordings, "openxr", tmp_path / "single", worlds=2, states=True)
    on_ray = replay_many(recordings, "openxr", tmp_path / "ray", worlds=1, states=True, use_ray=True)
    drop = ("seconds",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in on_ray] == [{k: v for k, v in r.items() if k not in drop} for r in single]
    for name in ("long", "short"):
        got, want = states(tmp_path / "ray", name), states(tmp_path / "single", name)
        for key in want:
            np.testing.assert_array_equal(got[key], want[key])


def test_the_cli_writes_usd_per_recording_and_a_summary(recordings, tmp_path):
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "softhand.cli", "replay-many", str(recordings[0].parent / "*[gt].json"), "--format", "openxr",
         "--worlds", "2", "--out-dir", str(out), "--frames", "8"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "2 of 2 recordings" in done.stdout
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == SUMMARY_COLUMNS
    assert [r["frames"] for r in rows] == ["8", "8"]
    from pxr import Usd

    for name in ("long", "short"):
        stage = Usd.Stage.Open(str(out / f"{name}.usda"))
        assert stage.GetEndTimeCode() == 8.0
    bad = subprocess.run([sys.executable, "-m", "softhand.cli", "replay-many", str(tmp_path / "none*"), "--format", "openxr", "--out-dir", str(out)],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert bad.returncode != 0 and "no recording files" in bad.stderr

"""A real importer: Blender (bpy from PyPI, headless) reads a recording as three animated armatures, a
deforming skin and an object that follows its time samples. Slow; skipped where no interpreter with
bpy is found (set SOFTHAND_BLENDER_PYTHON to one: bpy 5.0 needs Python 3.11)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd

import softhand as sh
from softhand.io.usd import read_joint_transforms
from softhand.io.usd_scene import hand_skeleton_layout
from softhand.study import run_demo

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "blender_import.py"


def blender_python() -> str | None:
    for candidate in (os.environ.get("SOFTHAND_BLENDER_PYTHON"), sys.executable):
        if candidate and subprocess.run([candidate, "-c", "import bpy"], capture_output=True).returncode == 0:
            return candidate
    return None


def y_up_to_blender(p: np.ndarray) -> np.ndarray:
    """Blender's importer turns a Y-up stage to its Z-up world: (x, y, z) -> (x, -z, y)."""
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


@pytest.mark.slow
def test_blender_imports_armatures_a_deforming_skin_and_the_objects(tmp_path):
    python = blender_python()
    if python is None:
        pytest.skip("no interpreter with bpy (pip install bpy in a Python 3.11 environment, then SOFTHAND_BLENDER_PYTHON)")
    path = tmp_path / "demo.usda"
    run_demo(str(path), frames=100)  # two clips of 90 and 10 frames
    done = subprocess.run([python, str(SCRIPT), str(path)], capture_output=True, text=True, timeout=600)
    line = next(l for l in done.stdout.splitlines() if l.startswith("SOFTHAND-REPORT "))
    report = json.loads(line.split(" ", 1)[1])
    stage = Usd.Stage.Open(str(path))
    first, last = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    assert report["frame_range"] == [first, last]
    names = list(hand_skeleton_layout(sh.load_hand().skeleton.tip_bones).names)
    assert set(report["armatures"]) == {"Hand", "Target", "Tracked"}
    for root, armature in report["armatures"].items():
        assert len(armature["bones"]) == 21 and armature["animated"]
    hand = report["armatures"]["Hand"]
    assert sorted(hand["bones"]) == sorted(names)
    order = [names.index(b) for b in hand["bones"]]  # Blender lists the bones depth first
    for frame, heads in ((first, hand["heads_first"]), (last, hand["heads_last"])):
        ours = y_up_to_blender(read_joint_transforms(stage, "/World/Hand", frame)[order, :3, 3])
        np.testing.assert_allclose(np.array(heads), ours, atol=1e-5)
    skin = report["meshes"]["Skin"]
    assert "MESH_SEQUENCE_CACHE" in skin["modifiers"]
    assert np.abs(np.array(skin["points_first"]) - np.array(skin["points_last"])).max() > 1e-3  # it deforms
    cube = stage.GetPrimAtPath("/World/Objects/object0").GetAttribute("xformOp:translate").Get(last)
    np.testing.assert_allclose(report["objects"]["object0"]["last"], y_up_to_blender(np.array(cube)), atol=1e-6)
    print(f"Blender {report['blender']} plays the {last - first + 1:g} frames at {report['fps']:g} fps "
          f"(the stage's time codes per second: {stage.GetTimeCodesPerSecond():g})")  # fmt: skip

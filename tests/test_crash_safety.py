"""A recording survives the process: kill -9 at any moment leaves a stage with every flushed frame and
no stray file beside it; Ctrl-C and SIGTERM close it and exit 130 / 143 with one line."""

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from pxr import Usd

from softhand.io.usd import RECORDING_FILE, TEMPORARY_PREFIX, UsdRecorder, frames_folder

RECORD_FOREVER = textwrap.dedent(
    """
    import sys
    import numpy as np
    import softhand as sh

    hand = sh.load_hand()
    sim = sh.Simulator(hand)
    q = hand.zero_pose()
    rec = sh.UsdRecorder(sys.argv[1], sim, flush_frames=10)
    while True:
        q[hand.dof_names.index("index_pip_flexion")] = 0.5 + 0.5 * np.sin(0.1 * sim.frame)
        sim.set_target(q)
        sim.step()
        rec.record(target=q)
    """
)


def recorded_end(path: Path) -> float:
    """The root layer's endTimeCode (0 before the first flush), read as text without USD."""
    try:
        match = re.search(r"endTimeCode = ([0-9.e+-]+)", path.read_text())
    except FileNotFoundError:
        return 0.0
    return float(match.group(1)) if match else 0.0


def wait_for_frames(path: Path, process: subprocess.Popen, frames: float, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while recorded_end(path) < frames:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no flush in time"
        time.sleep(0.05)


def check_survivor(path: Path) -> float:
    """The recording at ``path`` opens with frames 1..end all there; nothing but the file and its
    folder beside it. Returns end."""
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name, frames_folder(path).name]
    stray = [p.name for p in frames_folder(path).iterdir() if not (RECORDING_FILE.match(p.name) or p.name.startswith(TEMPORARY_PREFIX))]
    assert not stray, stray
    stage = Usd.Stage.Open(str(path))
    end = stage.GetEndTimeCode()
    points = stage.GetPrimAtPath("/World/Hand/Skin").GetAttribute("points")
    assert points.GetTimeSamples() == [float(t) for t in range(1, int(end) + 1)]
    assert len(points.Get(end)) > 100
    return end


@pytest.mark.parametrize("extra_delay", [0.0, 0.37, 0.81])
def test_kill_9_keeps_every_flushed_frame(tmp_path, extra_delay):
    path = tmp_path / "run.usda"
    process = subprocess.Popen([sys.executable, "-c", RECORD_FOREVER, str(path)], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)
    try:
        wait_for_frames(path, process, 20.0)
        time.sleep(extra_delay)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    end = check_survivor(path)
    assert end >= 20.0 and end % 10 == 0


def test_the_next_recording_removes_what_a_kill_left_in_the_folder(hand, tmp_path):
    """A kill within a write can leave a temporary inside the folder (never beside the file); the next
    recorder of that path removes it with the old clips, and nothing else of the folder."""
    import softhand as sh

    path = tmp_path / "again.usda"
    folder = frames_folder(path)
    folder.mkdir()
    for name in ("tmp-00003.usdc", "tmp-root.usda", "00007.usdc", "notes.txt"):
        (folder / name).write_text("left by a killed run")
    with UsdRecorder(path, sh.Simulator(hand)) as rec:
        rec.record()
    assert sorted(p.name for p in folder.iterdir()) == ["00000.usdc", "manifest.usdc", "notes.txt", "scene.usdc"]


@pytest.mark.parametrize(("sig", "status", "word"), [(signal.SIGINT, 130, "interrupted (Ctrl-C)"), (signal.SIGTERM, 143, "terminated (SIGTERM)")])
def test_ctrl_c_and_sigterm_close_the_recording(tmp_path, sig, status, word):
    path = tmp_path / "demo.usda"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # A shell's background job ignores SIGINT, and its children inherit that: give the demo Python's own.
    process = subprocess.Popen([sys.executable, "-m", "softhand.cli", "demo", "--out", str(path)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    try:
        wait_for_frames(path, process, 90.0)
        time.sleep(0.3)  # a few frames past the flush, still in memory
        process.send_signal(sig)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == status, err
    last = err.strip().splitlines()[-1]
    assert last == f"softhand demo: {word}; the frames recorded so far are in {path}"
    assert "Traceback" not in err
    end = check_survivor(path)
    assert end > 90.0 and end % 90 != 0  # the frames after the last flush were written on the way out


def test_a_write_error_during_the_run_is_one_line_and_exit_status_2(tmp_path, tmp_path_factory):
    """A real failed write (files limited to 300 kB, as a full disk would stop them): the CLI says so in
    one line, exits 2 and leaves a stage that opens."""
    import resource

    # Kernels compiled first, without the limit: Warp's own cache files (its precompiled header) would
    # otherwise hit it too and print its compiler's complaints (seen on a fresh GPU machine).
    warm = tmp_path_factory.mktemp("warm") / "warm.usda"
    subprocess.run([sys.executable, "-m", "softhand.cli", "demo", "--frames", "2", "--out", str(warm)], capture_output=True, check=True, timeout=300)

    def limit_file_size():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead of killing
        resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))

    path = tmp_path / "full.usda"
    done = subprocess.run([sys.executable, "-m", "softhand.cli", "demo", "--frames", "100", "--out", str(path)],
                          preexec_fn=limit_file_size, capture_output=True, text=True, timeout=300)  # fmt: skip
    lines = [line for line in done.stderr.replace("\r", "\n").splitlines() if line.strip() and not line.startswith("simulate")]
    assert done.returncode == 2
    assert len(lines) == 1 and lines[0].startswith("softhand demo: error: could not write"), lines
    assert Usd.Stage.Open(str(path)) and sorted(p.name for p in tmp_path.iterdir()) == ["full.usda", "full.usda.frames"]

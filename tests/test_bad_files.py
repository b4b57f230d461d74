"""Bad recordings and hand files (#17): one-line ValueErrors that name the file, and format hints."""

import builtins
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

import softhand as sh
from softhand.study.synthetic_hand import SyntheticHand
from softhand.tracking.recordings import TRACKING_FORMATS

from .test_tracking import LEAP_57, LEAP_OLD, QUEST, need

MAX_MESSAGE = 220
"""characters an error message may have besides the path it names."""


def checked(error: BaseException, path: Path) -> str:
    """The message of ``error``, checked: it names ``path``, is one line and is short."""
    text = str(error)
    assert str(path) in text, text
    assert "\n" not in text and len(text) - len(str(path)) < MAX_MESSAGE, text
    return text


def read_error(path: Path, format: str, error: type = ValueError) -> str:
    """The checked message of the ``error`` that reading ``path`` as ``format`` raises."""
    with pytest.raises(error) as info:
        sh.read_tracking(path, format=format)
    return checked(info.value, path)


def load_error(path: Path, error: type = ValueError) -> str:
    """The checked message of the ``error`` that loading the hand file ``path`` raises."""
    with pytest.raises(error) as info:
        sh.load_hand(path)
    return checked(info.value, path)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> dict[str, Path]:
    """Good synthetic recordings of each layout: OpenXR and MediaPipe, ``.npy`` and ``.json``."""
    folder = tmp_path_factory.mktemp("recordings")
    syn = SyntheticHand(0.19)
    xr = np.stack([syn.positions(syn.random_pose(np.random.default_rng(k))) for k in range(3)])
    mp = np.stack([sh.TrackedHand.from_openxr(p).joints * [1.0, -1.0, -1.0] for p in xr])
    paths = {name: folder / name for name in ("openxr.npy", "openxr.json", "mediapipe.npy", "mediapipe.json")}
    np.save(paths["openxr.npy"], xr)
    np.save(paths["mediapipe.npy"], mp)
    paths["openxr.json"].write_text(json.dumps({"hand": "left", "frames": [{"positions": p.tolist()} for p in xr]}))
    paths["mediapipe.json"].write_text(json.dumps({"hand": "right", "fps": 30, "frames": [*mp.tolist(), None]}))
    return paths


def test_the_formats_include_auto(tmp_path):
    assert TRACKING_FORMATS == ("leap", "openxr", "mediapipe", "auto")
    with pytest.raises(ValueError, match="format"):
        sh.read_tracking(tmp_path / "x.json", format="guess")


@pytest.mark.parametrize("name", ["empty.npy", "empty.json"])
def test_empty_file(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(b"")
    for format in TRACKING_FORMATS:
        assert "empty" in read_error(path, format)


def test_truncated_json(tmp_path, recordings):
    path = tmp_path / "cut.json"
    text = recordings["openxr.json"].read_text()
    path.write_text(text[: len(text) // 2])
    for format in TRACKING_FORMATS:
        message = read_error(path, format)
        assert "JSON" in message and "looks like" not in message


@pytest.mark.parametrize("depth", [100_000, 900])  # beyond and within what json.loads can nest
def test_deeply_nested_json(tmp_path, depth):
    path = tmp_path / "deep.json"
    path.write_text('{"frames": ' + "[" * depth + "]" * depth + "}")
    for format in TRACKING_FORMATS:
        read_error(path, format)


@pytest.mark.parametrize(
    "values",
    [
        np.full((4, 26, 3), "SECRET"),
        np.full((4, 26, 3), b"SECRET"),
        np.ones((4, 26, 3), dtype=bool),
        np.ones((4, 26, 3), dtype=complex),
        np.zeros((4, 26, 3), dtype=[("x", "f8")]),
        np.zeros((4, 26, 3), dtype="datetime64[s]"),
    ],
    ids=["str", "bytes", "bool", "complex", "structured", "datetime"],
)
def test_npy_of_the_wrong_type(tmp_path, values):
    path = tmp_path / "typed.npy"
    np.save(path, values, allow_pickle=True)
    for format in TRACKING_FORMATS:
        assert "SECRET" not in read_error(path, format)
    assert read_error(path, "auto").endswith("(format 'auto' took it for an OpenXR recording)")


@pytest.mark.parametrize("shape", [(4, 20, 3), (26, 3), (4, 26), (4, 26, 5), ()])
def test_npy_of_the_wrong_shape(tmp_path, shape):
    path = tmp_path / "shaped.npy"
    np.save(path, np.zeros(shape))
    for format in ("openxr", "mediapipe"):
        assert "must hold" in read_error(path, format)
    assert "no Leap, OpenXR or MediaPipe frames" in read_error(path, "auto")


def _npz_bytes() -> bytes:
    buf = io.BytesIO()
    np.savez(buf, a=np.zeros((4, 26, 3)))
    return buf.getvalue()


def _npy_bytes(values: np.ndarray | None = None) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.zeros((4, 26, 3)) if values is None else values, allow_pickle=True)
    return buf.getvalue()


def _huge_header() -> bytes:
    """A .npy header that promises 10^12 frames, and a few bytes of them."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**12, 26, 3)})
    return buf.getvalue() + bytes(64)


@pytest.mark.parametrize(
    "content",
    [
        _npz_bytes(),
        _npy_bytes()[:300],
        _huge_header(),
        _npy_bytes(np.full((4, 26, 3), "SECRET", dtype=object)),
        bytes(range(256)) * 4,
        b"hello",
        b"\x93NUMPY\x01\x00{'descr'",
    ],
    ids=["npz", "truncated", "huge-header", "pickled", "binary", "text", "cut-header"],
)
def test_npy_that_cannot_be_parsed(tmp_path, content):
    path = tmp_path / "bad.npy"
    path.write_bytes(content)
    for format in TRACKING_FORMATS:
        assert "SECRET" not in read_error(path, format)


@pytest.mark.parametrize(
    "content",
    [bytes(range(256)) * 4, bytes(100), '{"hand": "für"}'.encode("latin-1"), _npy_bytes()],
    ids=["binary", "zeros", "latin-1", "npy"],
)
def test_binary_or_non_utf8_json(tmp_path, content):
    path = tmp_path / "bad.json"
    path.write_bytes(content)
    for format in TRACKING_FORMATS:
        read_error(path, format)


@pytest.mark.parametrize("text", ["5", "-1e999", '"frames"', "null", "true", "[]", "{}", "[1, 2]", '{"frames": 3}'])
def test_json_without_frames(tmp_path, text):
    path = tmp_path / "odd.json"
    path.write_text(text)
    for format in TRACKING_FORMATS:
        read_error(path, format)


def test_recording_without_frames(tmp_path):
    path = tmp_path / "none.npy"
    np.save(path, np.zeros((0, 26, 3)))
    assert "no frames" in read_error(path, "openxr")
    (tmp_path / "none.json").write_text('{"frames": []}')
    for format in ("leap", "openxr", "mediapipe"):
        assert "no frames" in read_error(tmp_path / "none.json", format)


def _refuse_to_open(monkeypatch, path: Path) -> None:
    """Make ``path`` unreadable: chmod 000, and where that does not stop this user (root), ``open``
    refusing it as the system would."""
    path.chmod(0)
    if os.access(path, os.R_OK):
        real_open = builtins.open

        def refusing_open(file, *args, **kwargs):
            if os.fspath(file) == os.fspath(path):
                raise PermissionError(13, "Permission denied", os.fspath(path))
            return real_open(file, *args, **kwargs)

        monkeypatch.setattr(builtins, "open", refusing_open)


@pytest.mark.parametrize("name", ["openxr.npy", "openxr.json"])
def test_unreadable_recording(tmp_path, monkeypatch, recordings, name):
    path = tmp_path / name
    path.write_bytes(recordings[name].read_bytes())
    _refuse_to_open(monkeypatch, path)
    for format in TRACKING_FORMATS:
        read_error(path, format, PermissionError)


def test_missing_recording(tmp_path):
    for name in ("gone.json", "gone.npy"):
        for format in TRACKING_FORMATS:
            read_error(tmp_path / name, format, FileNotFoundError)


def _recording(recordings: dict[str, Path], source: str | Path) -> Path:
    """A synthetic recording by name, or a real one from the shared data (skipped where absent)."""
    return recordings[source] if isinstance(source, str) else need(source)


NAMED = {"leap": "a Leap", "openxr": "an OpenXR", "mediapipe": "a MediaPipe"}
RECORDINGS = [(LEAP_57, "leap"), (LEAP_OLD, "leap"), (QUEST, "openxr"), ("openxr.npy", "openxr"),
              ("openxr.json", "openxr"), ("mediapipe.npy", "mediapipe"), ("mediapipe.json", "mediapipe")]  # fmt: skip
"""Real and synthetic recordings, each with its format."""
IDS = [getattr(source, "name", source) for source, _ in RECORDINGS]


@pytest.mark.parametrize("source, right", RECORDINGS, ids=IDS)
def test_a_wrong_format_suggests_the_right_one(recordings, source, right):
    path = _recording(recordings, source)
    for wrong in (f for f in NAMED if f != right):
        message = read_error(path, wrong)
        assert message.endswith(f": not {NAMED[wrong]} recording; this looks like {NAMED[right]} recording; "
                                f"use format {right!r} (or 'auto')"), message  # fmt: skip


@pytest.mark.parametrize("source, right", RECORDINGS, ids=IDS)
def test_auto_reads_what_the_right_format_reads(recordings, source, right):
    path = _recording(recordings, source)
    auto, named = sh.read_tracking(path, format="auto"), sh.read_tracking(path, format=right)
    assert len(auto) == len(named) > 0
    for a, b in zip(auto, named):
        np.testing.assert_array_equal(a.joints, b.joints)
        assert (a.side, a.valid, a.timestamp) == (b.side, b.valid, b.timestamp)


# --- hand files -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def hand_file(tmp_path_factory) -> Path:
    """A good hand file: the shipped coarse hand, saved."""
    path = tmp_path_factory.mktemp("hands") / "coarse.npz"
    sh.load_hand(resolution="coarse").save(path)
    return path


@pytest.fixture(scope="module")
def hand_arrays(hand_file) -> dict[str, np.ndarray]:
    """The arrays of the good hand file."""
    with np.load(hand_file) as z:
        return {k: z[k] for k in z.files}


def test_missing_hand_file(tmp_path):
    load_error(tmp_path / "gone.npz", FileNotFoundError)


def test_empty_hand_file(tmp_path):
    path = tmp_path / "empty.npz"
    path.write_bytes(b"")
    assert "empty" in load_error(path)


def test_truncated_hand_file(tmp_path, hand_file):
    content = hand_file.read_bytes()
    for size in (10, len(content) // 2, len(content) - 30):
        path = tmp_path / f"cut{size}.npz"
        path.write_bytes(content[:size])
        load_error(path)


@pytest.mark.parametrize(
    "content", [_npy_bytes(), b"hello", bytes(range(256)) * 4, _npz_bytes()], ids=["npy", "text", "binary", "other-npz"]
)
def test_not_a_hand_file(tmp_path, content):
    path = tmp_path / "bad.npz"
    path.write_bytes(content)
    load_error(path)


@pytest.mark.parametrize(
    "change",
    [
        {"length": np.str_("long")},
        {"length": np.array([0.2, 0.3])},
        {"rest_vertices": np.full((10, 3), "SECRET")},
        {"rest_vertices": np.ones((10, 3), dtype=bool)},
        {"side": np.array(["right", "left"])},
        {"dof_names": np.str_("wrist")},
        {"attachment_nodes": np.int64(3)},
        {"bone_radii": np.ones(16, dtype=complex)},
    ],
    ids=["text-length", "two-lengths", "text-vertices", "bool-vertices", "two-sides", "one-name", "scalar-nodes",
         "complex-radii"],  # fmt: skip
)
def test_hand_file_of_the_wrong_content(tmp_path, hand_arrays, change):
    path = tmp_path / "edited.npz"
    np.savez(path, **{**hand_arrays, **change})
    message = load_error(path)
    assert "SECRET" not in message and list(change)[0] in message


def test_hand_file_with_a_member_that_is_no_array(tmp_path, hand_arrays):
    path = tmp_path / "raw.npz"
    np.savez(path, **{k: v for k, v in hand_arrays.items() if k != "tets"})
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr("tets", b"not an array")
    assert "tets" in load_error(path)


def test_unreadable_hand_file(tmp_path, monkeypatch, hand_file):
    path = tmp_path / "locked.npz"
    path.write_bytes(hand_file.read_bytes())
    _refuse_to_open(monkeypatch, path)
    load_error(path, PermissionError)

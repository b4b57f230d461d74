"""softhand render: a shaded picture of a USD recording, checked where the hand and objects project."""

import os

import imageio_ffmpeg
import numpy as np
import pytest
import trimesh
from PIL import Image, ImageSequence
from pxr import Sdf, Usd, UsdGeom, Vt

import softhand as sh
from softhand.cli import main
from softhand.io import render

WIDTH, HEIGHT = 200, 150
FRAME = 2


@pytest.fixture(scope="module")
def recording(hand, tmp_path_factory):
    """Three frames of the hand held above the floor beside a box, a sphere, a capsule and a mesh (on the
    default camera's side of it: in front of the fingertips and thumb)."""
    objects = [
        sh.Box(half_extents=(0.012,) * 3, mass=0.01, position=(-0.13, 0.012, 0.05)),
        sh.Sphere(0.015, mass=0.01, position=(-0.17, 0.015, -0.12)),
        sh.Capsule(0.008, 0.02, mass=0.01, position=(-0.05, 0.008, -0.27), rotation=(0.0, 0.0, np.pi / 2)),
        sh.MeshObject(trimesh.creation.icosphere(subdivisions=2, radius=0.012), mass=0.01, position=(0.09, 0.012, -0.28)),
    ]
    sim = sh.Simulator(hand, objects=objects)
    q = hand.zero_pose()
    q[1] = 0.06
    sim.reset(q)
    path = tmp_path_factory.mktemp("render") / "scene.usda"
    with sh.UsdRecorder(path, sim) as rec:
        rec.record()
        for _ in range(FRAME):
            q[hand.dof_names.index("index_pip_flexion")] += 0.3
            sim.set_target(q)
            sim.step()
            rec.record()
    return path


def labels(image: np.ndarray, n_objects: int) -> np.ndarray:
    """Per pixel: -2 background, -1 floor (grey), 0 skin, k + 1 object k: the albedo nearest in chromaticity.

    Lambert shading under a white light scales an albedo, so a pixel's chromaticity is its material's."""
    albedos = np.array([render.SKIN_COLOR] + list(render.OBJECT_COLORS[:n_objects]) + [(1.0, 1.0, 1.0)])
    chroma = albedos / albedos.sum(axis=1, keepdims=True)
    rgb = image.astype(np.float64)
    pixel = rgb / np.maximum(rgb.sum(axis=2, keepdims=True), 1.0)
    nearest = np.argmin(np.linalg.norm(pixel[:, :, None, :] - chroma, axis=3), axis=2)
    out = np.where(nearest == len(albedos) - 1, -1, nearest)
    background = np.all(image == np.round(np.array(render.BACKGROUND_COLOR) * 255).astype(np.uint8), axis=2)
    return np.where(background, -2, out)


def skin_points(path, frame):
    stage = Usd.Stage.Open(str(path))
    return np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/World/Hand/Skin")).GetPointsAttr().Get(frame))


def test_hand_objects_and_floor_are_where_they_project(recording, device):
    image = render.render_stage(recording, frame=FRAME, width=WIDTH, height=HEIGHT, device=device)
    assert image.shape == (HEIGHT, WIDTH, 3) and image.dtype == np.uint8
    scene = render.load_scene(recording, FRAME)
    assert scene.n_objects == 4
    camera = render.scene_camera(scene, WIDTH, HEIGHT)
    lab = labels(image, scene.n_objects)

    # Every skin vertex lands on a skin pixel, or (on the silhouette) next to one.
    col, row = np.floor(camera.project(skin_points(recording, FRAME))).astype(int).T
    assert np.all((col >= 0) & (col < WIDTH) & (row >= 0) & (row < HEIGHT)), "the hand is in the picture"
    assert np.mean(lab[row, col] == 0) > 0.85  # the rest are on the silhouette of the flat hand
    skin = np.pad(lab == 0, 1)
    near_skin = np.zeros_like(lab, dtype=bool)
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            near_skin |= skin[dr : dr + HEIGHT, dc : dc + WIDTH]
    assert np.all(near_skin[row, col])

    # Each object's centre shows that object's colour.
    stage = Usd.Stage.Open(str(recording))
    for k in range(scene.n_objects):
        xf = UsdGeom.Xformable(stage.GetPrimAtPath(f"/World/Objects/object{k}"))
        centre = np.array(xf.ComputeLocalToWorldTransform(FRAME)).T[:3, 3]
        c, r = np.floor(camera.project(centre)[0]).astype(int)
        assert lab[r, c] == k + 1, f"object{k}"
        assert np.sum(lab == k + 1) > 10

    # Away from everything's projection there is only floor and background, and both are seen.
    lo = np.floor(camera.project(scene.vertices).min(axis=0)).astype(int) - 2
    hi = np.ceil(camera.project(scene.vertices).max(axis=0)).astype(int) + 2
    outside = np.ones_like(lab, dtype=bool)
    outside[max(lo[1], 0) : hi[1], max(lo[0], 0) : hi[0]] = False
    assert outside.sum() > 0.2 * WIDTH * HEIGHT
    assert set(np.unique(lab[outside])) == {-2, -1}


def test_a_stage_without_floor_and_objects_shows_the_hand_on_the_background(recording, tmp_path):
    stage = Usd.Stage.Open(Usd.Stage.Open(str(recording)).Flatten())  # one layer, whatever the recorder's layout
    stage.RemovePrim("/World/Floor")
    stage.RemovePrim("/World/Objects")
    bare = tmp_path / "bare.usda"
    stage.Export(str(bare))
    scene = render.load_scene(bare, FRAME)
    assert scene.floor is None and scene.n_objects == 0
    lab = labels(render.render_stage(bare, FRAME, WIDTH, HEIGHT), 0)
    col, row = np.floor(render.scene_camera(scene, WIDTH, HEIGHT).project(skin_points(bare, FRAME))).astype(int).T
    assert np.mean(lab[row, col] == 0) > 0.85
    assert set(np.unique(lab)) == {-2, 0}


def test_lambert_shading_and_shadow_of_a_square_over_the_floor():
    # A horizontal 2 cm square 5 cm above a floor, seen from straight above.
    s = 0.01
    square = np.array([[-s, 0.05, -s], [s, 0.05, -s], [s, 0.05, s], [-s, 0.05, s]])
    floor = render.Floor(0.0, np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    scene = render.Scene(square, np.array([[0, 2, 1], [0, 3, 2]], dtype=np.int32), np.zeros(2, dtype=np.int32), 0, floor, 0.0)
    camera = render.Camera.look_at((0.0, 0.5, 0.0), (0.0, 0.0, 0.0), np.radians(60.0), 101, 101, up=(0.0, 0.0, -1.0))
    image = render.render_scene(scene, camera).astype(np.float64) / 255.0
    # Image right is +X and image up is -Z here; the square's centre is the middle pixel's centre.
    offset = 50.5 * s / (0.45 * np.tan(np.radians(30.0)))  # pixels from the centre at 0.45 m depth
    np.testing.assert_allclose(camera.project([[0.0, 0.05, 0.0], [s, 0.05, -s]]), [[50.5, 50.5], [50.5 + offset, 50.5 - offset]])
    light = render.key_light(camera)
    lit = render.AMBIENT + (1.0 - render.AMBIENT) * light[1]  # both surfaces face +Y
    np.testing.assert_allclose(image[50, 50], np.array(render.SKIN_COLOR) * lit, atol=1 / 255)
    # The floor under the square's centre along the light is in its shadow, and so only ambient-lit.
    shadow = np.array([0.0, 0.05, 0.0]) - 0.05 / light[1] * light
    c, r = np.floor(camera.project(shadow)[0]).astype(int)
    grey = image[r, c, 0]
    assert any(abs(grey - g[0] * render.AMBIENT) <= 1 / 255 for g in render.FLOOR_COLORS)
    # Far from the square the floor is fully lit.
    grey = image[5, 5, 0]
    assert any(abs(grey - g[0] * lit) <= 1 / 255 for g in render.FLOOR_COLORS)


def test_cli_writes_the_png(recording, tmp_path, capsys):
    out = tmp_path / "frame.png"
    assert main(["render", str(recording), "--frame", "1", "--out", str(out), "--width", "80", "--height", "60"]) == 0
    assert f"frame 1 -> {out}" in capsys.readouterr().out
    with Image.open(out) as png:
        assert png.format == "PNG" and png.size == (80, 60) and png.mode == "RGB"
        written = np.asarray(png)
    np.testing.assert_array_equal(written, render.render_stage(recording, frame=1, width=80, height=60))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frame.png"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--frame", "99"], "frame must be a number in \\[0, 2\\]"),
        (["--width", "0"], "width"),
        (["--height", "-5"], "height"),
        (["--device", "tpu"], "device"),
    ],
)
def test_cli_user_errors_print_one_line(recording, tmp_path, capsys, args, message):
    out = tmp_path / "frame.png"
    assert main(["render", str(recording), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("softhand render: error: ") and err.count("\n") == 1
    assert __import__("re").search(message, err)
    assert not any(tmp_path.iterdir())


def test_bad_recordings_raise(recording, tmp_path):
    with pytest.raises(FileNotFoundError, match="path.*missing.usda"):
        render.render_stage(tmp_path / "missing.usda")
    junk = tmp_path / "junk.usda"
    junk.write_text("not a USD layer\n")
    with pytest.raises(ValueError, match="path.*junk.usda"):
        render.render_stage(junk)
    other = tmp_path / "other.usda"
    stage = Usd.Stage.CreateNew(str(other))
    UsdGeom.Sphere.Define(stage, "/World/Ball")
    stage.Save()
    with pytest.raises(ValueError, match="not a softhand recording"):
        render.render_stage(other)
    for frame in (-1, 2.5, float("nan"), "1", True):
        with pytest.raises(ValueError, match="frame"):
            render.render_stage(recording, frame=frame)
    for size in ({"width": 0}, {"height": -1}, {"width": 2.5}, {"height": 10**6}):
        with pytest.raises(ValueError, match=next(iter(size))):
            render.render_stage(recording, **size)


def test_bad_outputs_raise_and_leave_nothing(recording, tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="out"):
        render.render_to_png(recording, tmp_path / "missing" / "frame.png")
    with pytest.raises(ValueError, match="out"):
        render.render_to_png(recording, tmp_path / "frame.jpg")
    (tmp_path / "taken.png").mkdir()
    with pytest.raises(ValueError, match="directory"):
        render.render_to_png(recording, tmp_path / "taken.png")
    with pytest.raises(ValueError, match="image"):
        render.save_png(np.zeros((4, 4), dtype=np.uint8), tmp_path / "flat.png")

    # A write that fails halfway leaves neither the PNG nor its temporary file.
    def fail_halfway(self, fp, *args, **kwargs):
        with open(fp, "wb") as f:
            f.write(b"\x89PNG half")
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", fail_halfway)
    with pytest.raises(OSError, match="disk full"):
        render.render_to_png(recording, tmp_path / "frame.png", width=40, height=30)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.png"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_directory_raises_permission_error(recording, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(PermissionError, match="out.*not writable"):
            render.render_to_png(recording, locked / "frame.png")
        assert not any(locked.iterdir())
    finally:
        locked.chmod(0o700)


def test_an_unwritable_directory_raises_permission_error_for_any_user(recording, tmp_path, monkeypatch):
    """The same check where the directory's permissions can't show it (root writes anywhere): the
    write-access test is made to deny ``tmp_path`` alone."""
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if str(p) == str(tmp_path) and mode == os.W_OK else real_access(p, mode, **kw))
    with pytest.raises(PermissionError, match="out.*not writable"):
        render.render_to_png(recording, tmp_path / "frame.png")
    assert not any(tmp_path.iterdir())


def test_frame_defaults_to_the_last(recording):
    np.testing.assert_array_equal(
        render.render_stage(recording, width=60, height=40), render.render_stage(recording, frame=FRAME, width=60, height=40)
    )
    assert render.load_scene(recording).frame == FRAME


def test_the_default_camera_sees_a_small_cube_beside_the_hand_and_the_lit_skin(hand):
    """A 1 cm cube on the floor under the gap between the thumb and index tips of the flat rest hand
    (palm down, 2 cm above the floor), where a pinch happens: the default view shows it, and the skin it
    shows is lit by the key light, not in its own shadow. (From behind the wrist and above, the old
    default view, the hand hides it.)"""
    tips = hand.fingertips(hand.zero_pose())
    centre = np.array([0.5 * (tips[0, 0] + tips[1, 0]), 0.005, 0.5 * (tips[0, 2] + tips[1, 2])])
    cube = trimesh.creation.box(extents=(0.01,) * 3)
    skin = hand.rest_vertices + [0.0, 0.02 - hand.rest_vertices[:, 1].min(), 0.0]
    scene = render.Scene(
        np.concatenate([skin, cube.vertices + centre]),
        np.concatenate([hand.surface_faces, cube.faces + len(skin)]).astype(np.int32),
        np.repeat(np.array([0, 1], dtype=np.int32), [len(hand.surface_faces), len(cube.faces)]),
        1,
        render.Floor(0.0, np.array([-0.5, -0.5]), np.array([0.5, 0.5])),
        0.0,
    )
    width, height = 160, 120
    camera = render.scene_camera(scene, width, height)
    image = render.render_scene(scene, camera)
    lab = labels(image, 1)
    c, r = np.floor(camera.project(centre)[0]).astype(int)
    assert 0 <= c < width and 0 <= r < height
    assert lab[r, c] == 1, "the cube is the nearest surface along its centre's ray"
    # At least half of the cube's face-on size in pixels shows (its edge: 1 cm over its depth, in focal lengths).
    edge = 0.01 / ((centre - camera.eye) @ camera.forward) * 0.5 * height / camera.tan_half_fov
    assert np.sum(lab == 1) >= 0.5 * edge**2

    # The key light comes from the viewer's side and from above; the skin seen is mostly directly lit:
    # shading over albedo is AMBIENT (0.3) in shadow, 1 facing the light.
    light = render.key_light(camera)
    assert light @ -camera.forward > np.cos(np.radians(45.0)) and light[1] > 0.0
    shading = (image[lab == 0] / 255.0 / np.array(render.SKIN_COLOR)).mean(axis=1)
    assert np.sum(lab == 0) > 0.05 * width * height
    assert shading.mean() > render.AMBIENT + 0.5 * (1.0 - render.AMBIENT)

    behind = render.scene_camera(scene, width, height, elevation=np.radians(35.0), azimuth=np.radians(30.0))
    assert np.sum(labels(render.render_scene(scene, behind), 1) == 1) == 0


# Videos ----------------------------------------------------------------------------------------------

CLIP_FRAMES = 5
VIDEO = {"width": 64, "height": 48}


def moving_box_recording(path, clips: bool = False):
    """A synthetic recording of time codes 1..CLIP_FRAMES at 90 per second: a 9 x 3 x 21 cm box as the
    skin, 2 cm above the floor, sliding 1 cm along +X a frame, a 1 cm cube on the floor beside it, and the
    floor. ``clips``: the skin's points come from a value clip layer (as a streaming recorder writes them)."""
    box = trimesh.creation.box(extents=(0.09, 0.03, 0.21))
    rest = np.asarray(box.vertices) + [0.0, 0.035, 0.0]
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetTimeCodesPerSecond(90.0)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(CLIP_FRAMES)
    skin = UsdGeom.Mesh.Define(stage, "/World/Hand/Skin")
    skin.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(box.faces)))
    skin.CreateFaceVertexIndicesAttr(Vt.IntArray(box.faces.reshape(-1).tolist()))
    points = skin.CreatePointsAttr()
    if clips:
        clip_path = path.with_name(f"{path.stem}_clip.usda")
        clip = Usd.Stage.CreateNew(str(clip_path))
        points = UsdGeom.Mesh.Define(clip, "/World/Hand/Skin").CreatePointsAttr()
    for t in range(1, CLIP_FRAMES + 1):
        points.Set(Vt.Vec3fArray.FromNumpy((rest + [0.01 * t, 0.0, 0.0]).astype(np.float32)), t)
    if clips:
        clip.Save()
        api = Usd.ClipsAPI(skin.GetPrim())
        api.SetClipAssetPaths([Sdf.AssetPath(f"./{clip_path.name}")])
        api.SetClipPrimPath("/World/Hand/Skin")
        api.SetClipActive([(1.0, 0)])
        api.SetClipTimes([(1.0, 1.0), (float(CLIP_FRAMES), float(CLIP_FRAMES))])
    obj = UsdGeom.Xform.Define(stage, "/World/Objects/object0")
    obj.AddTranslateOp().Set((0.0, 0.005, -0.14))
    UsdGeom.Cube.Define(stage, "/World/Objects/object0/Shape").CreateSizeAttr(0.01)
    floor = UsdGeom.Mesh.Define(stage, "/World/Floor")
    floor.CreatePointsAttr([(-0.5, 0.0, -0.5), (-0.5, 0.0, 0.5), (0.5, 0.0, 0.5), (0.5, 0.0, -0.5)])
    floor.CreateFaceVertexCountsAttr([4])
    floor.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    stage.Save()
    return path


@pytest.fixture
def clip_stage(tmp_path):
    return moving_box_recording(tmp_path / "clip.usda")


def mp4_frames(path) -> tuple[tuple[int, int], list[np.ndarray]]:
    reader = imageio_ffmpeg.read_frames(str(path))
    w, h = next(reader)["size"]
    return (w, h), [np.frombuffer(b, dtype=np.uint8).reshape(h, w, 3) for b in reader]


def test_mp4_and_gif_of_a_frame_range(clip_stage, tmp_path, capsys):
    mp4 = tmp_path / "clip.mp4"
    assert render.render_video(clip_stage, mp4, frames=(2, 4), progress=True, **VIDEO) == 3
    assert "3/3" in capsys.readouterr().err
    assert imageio_ffmpeg.count_frames_and_secs(str(mp4))[0] == 3
    size, frames = mp4_frames(mp4)
    assert size == (64, 48) and len(frames) == 3
    # The box moves between frames (H.264 is lossy: compared with a margin).
    assert np.abs(frames[0].astype(int) - frames[2].astype(int)).max() > 60

    gif = tmp_path / "clip.gif"
    assert render.render_video(clip_stage, gif, frames=(2.0, 4.0), fps=30.0, **VIDEO) == 3
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.size == (64, 48) and im.n_frames == 3 and im.info["loop"] == 0
        delays = [f.info["duration"] for f in ImageSequence.Iterator(im)]
    assert delays == [30, 40, 30]  # 33.3 ms a frame in whole 10 ms, on real time at each frame
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.gif", "clip.mp4", "clip.usda"]


def test_a_gif_keeps_every_kth_frame_on_real_time_and_an_mp4_every_frame(clip_stage, tmp_path):
    # 90 time codes per second: every 2nd frame (45 a second, at most 50), 22.2 ms each on average.
    gif = tmp_path / "all.gif"
    assert render.render_video(clip_stage, gif, **VIDEO) == 3
    with Image.open(gif) as im:
        delays = [f.info["duration"] for f in ImageSequence.Iterator(im)]
    assert len(delays) == 3 and set(delays) <= {20, 30} and sum(delays) == 70  # 66.7 ms in 10 ms
    mp4 = tmp_path / "all.mp4"
    assert render.render_video(clip_stage, mp4, width=63, height=47) == CLIP_FRAMES
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert frames == CLIP_FRAMES and seconds == pytest.approx(CLIP_FRAMES / 90.0, abs=0.02)
    assert mp4_frames(mp4)[0] == (64, 48)  # rounded up to even sizes for yuv420p


def test_one_camera_frames_the_whole_clip(clip_stage, monkeypatch):
    seen = []
    real = render.render_scene

    def spy(scene, camera, device="cpu"):
        seen.append((scene, camera))
        return real(scene, camera, device)

    monkeypatch.setattr(render, "render_scene", spy)
    render.render_video(clip_stage, clip_stage.with_name("clip.mp4"), **VIDEO)
    assert [scene.frame for scene, _ in seen] == [1.0, 2.0, 3.0, 4.0, 5.0]
    cameras = [camera for _, camera in seen]
    assert all(c is cameras[0] for c in cameras)
    for scene, camera in seen:
        col, row = camera.project(scene.vertices).T
        assert np.all((col >= 0) & (col < 64) & (row >= 0) & (row < 48))


def test_a_clip_read_through_value_clips(tmp_path):
    clipped = moving_box_recording(tmp_path / "clipped.usda", clips=True)
    plain = moving_box_recording(tmp_path / "plain.usda")
    np.testing.assert_array_equal(render.load_scene(clipped, 3).vertices, render.load_scene(plain, 3).vertices)
    gif = tmp_path / "clip.gif"
    assert render.render_video(clipped, gif, frames=(1, 3), fps=30, **VIDEO) == 3
    render.render_video(plain, tmp_path / "plain.gif", frames=(1, 3), fps=30, **VIDEO)
    assert gif.read_bytes() == (tmp_path / "plain.gif").read_bytes()


def test_an_open_end_of_frames_is_the_first_or_last_frame(clip_stage, tmp_path):
    assert render.render_video(clip_stage, tmp_path / "a.mp4", frames=(4, None), **VIDEO) == 2
    assert render.render_video(clip_stage, tmp_path / "b.mp4", frames=(None, 2.5), **VIDEO) == 2
    assert render.render_video(clip_stage, tmp_path / "c.mp4", frames=(None, None), **VIDEO) == CLIP_FRAMES


@pytest.mark.parametrize(
    "frames", [(4, 2), (0, 3), (2, 6), (None, 0), (6, None), (1.2, 1.8), (float("nan"), 3), (True, 3), (2,), (1, 2, 3), "2:4", 3]
)
def test_bad_frames_raise_and_write_nothing(clip_stage, tmp_path, frames):
    with pytest.raises(ValueError, match="frames"):
        render.render_video(clip_stage, tmp_path / "clip.mp4", frames=frames, **VIDEO)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.usda"]


def test_bad_video_arguments_raise(clip_stage, tmp_path):
    for name in ("clip.avi", "clip.png", "clip"):
        with pytest.raises(ValueError, match="out"):
            render.render_video(clip_stage, tmp_path / name, **VIDEO)
    with pytest.raises(FileNotFoundError, match="path.*missing.usda"):
        render.render_video(tmp_path / "missing.usda", tmp_path / "clip.mp4", **VIDEO)
    for bad in ({"fps": 0}, {"fps": float("inf")}, {"width": 0}, {"device": "tpu"}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            render.render_video(clip_stage, tmp_path / "clip.gif", **{**VIDEO, **bad})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.usda"]


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
@pytest.mark.parametrize("error", [RuntimeError("render failed"), KeyboardInterrupt()])
def test_a_failure_mid_clip_leaves_no_file(clip_stage, tmp_path, monkeypatch, suffix, error):
    real = render.render_scene
    calls = []

    def fail_on_the_third(scene, camera, device="cpu"):
        calls.append(scene.frame)
        if len(calls) == 3:
            raise error
        return real(scene, camera, device)

    monkeypatch.setattr(render, "render_scene", fail_on_the_third)
    with pytest.raises(type(error)):
        render.render_video(clip_stage, tmp_path / f"clip{suffix}", fps=90 if suffix == ".mp4" else 30, **VIDEO)
    assert len(calls) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.usda"]

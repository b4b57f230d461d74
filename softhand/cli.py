"""The ``softhand`` command line."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

from softhand.files import check_output_path
from softhand.hand.model import BUILD_STAGES, RESOLUTIONS, SIDES, Hand, build_hand, load_hand
from softhand.io.render import MAX_IMAGE_SIDE, VIDEO_SUFFIXES


class Terminated(BaseException):
    """SIGTERM, raised in the main thread like Ctrl-C's KeyboardInterrupt so that open recordings close."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated()


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default, where it has one (not None, not a False flag) and
    the help does not already say it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default is None or action.default is False or action.default is argparse.SUPPRESS or "default" in text:
            return text
        return super()._get_help_string(action)


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``softhand replay: error: ...``) and exit 2,
    as the commands' own errors are; ``--help`` shows the usage."""

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")


def _print_summary(hand: Hand, source: str) -> None:
    s = hand.summary()
    print(f"softhand hand: {source}")
    print(f"  side            {s['side']}")
    print(f"  length          {s['length_m'] * 100:.1f} cm (wrist crease to middle fingertip)")
    print(f"  resolution      {s['resolution']}")
    print(f"  bones / dofs    {s['bones']} / {s['dofs']}")
    print(f"  tets            {s['tets']}")
    print(f"  nodes           {s['vertices']} ({s['surface_vertices']} on the skin, {s['attached_nodes']} tied to bones)")
    print(f"  surface faces   {s['surface_faces']}")
    print(f"  volume          {s['volume_m3'] * 1e6:.1f} cm^3 (designed skin {s['design_volume_m3'] * 1e6:.1f} cm^3)")
    print(f"  tet quality     min {s['quality_min']:.3f}, median {s['quality_median']:.3f} (mean ratio, 1 = regular)")
    print(f"  build time      {s['build_seconds']:.1f} s")


@contextlib.contextmanager
def naming(flag: str, argument: str = "path") -> Iterator[None]:
    """Errors raised inside that start with the API's argument name ``argument`` name the command
    line's ``flag`` instead (``path: ...`` -> ``--hand: ...``)."""
    try:
        yield
    except (ValueError, OSError) as e:
        text = _one_line(e)
        if not text.startswith(argument):
            raise
        raise type(e)(flag + text[len(argument):]) from None


def hand_option(path: str | None, **kwargs) -> Hand:
    """``--hand``: the hand file (None: the shipped hand), with errors that name the flag."""
    with naming("--hand"):
        return load_hand(path, **kwargs)


def _cmd_info(args: argparse.Namespace) -> None:
    if args.picture:
        check_output_path(args.picture, "--picture", (".png",))
    hand = hand_option(args.hand)
    _print_summary(hand, args.hand or "shipped default")
    if args.picture:
        from softhand.io.preview import save_hand_picture

        save_hand_picture(hand, args.picture)
        print(f"  picture         {args.picture}")


def _cmd_build_hand(args: argparse.Namespace) -> None:
    from softhand.progress import StageBar

    out = check_output_path(args.out, "--out", (".npz",))
    with StageBar("build-hand", stages=len(BUILD_STAGES)) as stages:
        hand = build_hand(length=args.length, side=args.side, resolution=args.resolution, progress=stages)
    hand.save(out)
    _print_summary(hand, str(out))


def _cmd_replay_many(args: argparse.Namespace) -> None:
    from softhand.checks import integer, number, warp_device
    from softhand.replay_many import find_recordings, print_progress, replay_many, write_summary

    integer("--worlds", args.worlds)
    if args.frames is not None:
        integer("--frames", args.frames)
    number("--dt", args.dt, positive=True)
    warp_device("--device", args.device)
    hand_option(args.hand)  # a bad --hand fails before any work
    paths = find_recordings(args.recordings)
    out_dir = Path(args.out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"--out-dir: {str(out_dir)!r} is a file")
    options = dict(hand=args.hand, states=args.states, dt=args.dt, device=args.device, strategy=args.strategy, frames=args.frames)
    rows = replay_many(paths, args.format, out_dir, worlds=args.worlds, use_ray=args.ray is not None, ray_address=args.ray or None,
                       progress=print_progress, **options)  # fmt: skip
    write_summary(out_dir / "summary.csv", rows)
    failed = [r for r in rows if r["error"]]
    print(f"softhand replay-many: {len(rows) - len(failed)} of {len(rows)} recordings replayed into {out_dir}/ (summary.csv)")
    for r in failed:
        print(f"  failed: {r['recording']}: {r['error']}")


def _cmd_replay(args: argparse.Namespace) -> None:
    import numpy as np

    from softhand.checks import number, warp_device
    from softhand.io.usd import check_recording_path
    from softhand.replay import replay_recording
    from softhand.tracking.recordings import read_tracking

    if args.frames is not None and args.frames < 1:
        raise ValueError(f"--frames must be a positive number of frames, got {args.frames}")
    dt = number("--dt", args.dt, positive=True)
    if args.fps is not None:
        number("--fps", args.fps, positive=True)
    warp_device("--device", args.device)
    hand = hand_option(args.hand)
    check_recording_path(args.out, "--out", hand, dt, args.tetmesh)
    if args.plot:
        check_output_path(args.plot, "--plot", (".png",))
    if args.video:
        check_output_path(args.video, "--video", VIDEO_SUFFIXES)
    with naming("recording"):
        recorded = read_tracking(args.recording, format=args.format, fps=args.fps)
    if not any(f.valid for f in recorded):
        raise ValueError(f"recording {args.recording!r} has no frame with a tracked hand")
    r = replay_recording(recorded, hand, args.out, strategy=args.strategy, dt=dt, device=args.device,
                         tetmesh=args.tetmesh, frames=args.frames, progress=True, pinch=bool(args.plot))  # fmt: skip
    if args.plot:
        from softhand.io.preview import save_replay_plot

        save_replay_plot(args.plot, np.arange(1, r.frames + 1) * dt, r.fingertip_error, *r.pinch.T)
    timing = r.notes[0] + " (give --fps)" if r.notes else "the recording's timestamps" if args.fps is None else f"--fps {args.fps:g}"
    total = r.total_ms
    print(f"softhand replay: {args.recording} ({args.format}, strategy {args.strategy}, device {args.device})")
    print(f"  recording       {r.recorded_frames} frames over {r.recorded_seconds:.2f} s ({timing})")
    print(f"  frames          {r.frames} steps of {dt * 1e3:.2f} ms = {(r.frames - 1) * dt:.2f} s of USD time")
    print(f"  tracking        held: {r.lost} frames without a plausible hand, {r.glitches} faster than {r.max_speed:g} m/s; "
          f"{r.replaced} re-placed (the hand jumped)")  # fmt: skip
    print(f"  retarget        {r.retarget_ms.mean():.2f} ms per frame (mean)")
    print(f"  simulate        {r.simulate_ms.mean():.1f} ms per frame (mean), {r.unconverged} frames at the iteration budget")
    print(f"  record          {r.record_ms.mean():.2f} ms per frame (mean)")
    print(f"  all             {total.mean():.1f} ms per frame (mean; p95 {np.quantile(total, 0.95):.1f}), real time is {dt * 1e3:.1f}")
    print(f"  inverted tets   {r.inverted_tets} (most in any frame)")
    print(f"  output          {args.out} and its frames in {args.out}.frames/ (USD: Blender, Omniverse, usdview)")
    if args.plot:
        print(f"  plot            {args.plot}")
    if args.video:
        report_video(args.out, args.video, args.device)


def report_video(recording: str, video: str, device: str) -> None:
    """``--video``: render a written recording to ``video`` (.mp4 or .gif) and print a summary line."""
    import time

    from softhand.io.render import render_video

    start = time.perf_counter()
    with naming("--video", "out"):
        frames = render_video(recording, video, device=device, progress=True)
    print(f"  video           {video} ({frames} frames, rendered in {time.perf_counter() - start:.1f} s)")


def frame_range(text: str) -> tuple[float | None, float | None]:
    """``--frames A:B`` (either end may be left out: ``A:``, ``:B``) as (A, B), time codes."""
    first, sep, last = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return (float(first) if first.strip() else None, float(last) if last.strip() else None)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected A:B (first and last frame, either may be left out), got {text!r}") from None


def _cmd_render(args: argparse.Namespace) -> None:
    import time

    import numpy as np

    from softhand.checks import number
    from softhand.io.render import render_to_png, render_video

    if not -90.0 < args.elevation < 90.0:
        raise ValueError(f"--elevation must be between -90 and 90 degrees, got {args.elevation:g}")
    number("--azimuth", args.azimuth)
    for flag, value in (("--width", args.width), ("--height", args.height)):
        if not 1 <= value <= MAX_IMAGE_SIDE:
            raise ValueError(f"{flag} must be a whole number of pixels from 1 to {MAX_IMAGE_SIDE}, got {value}")
    out = check_output_path(args.out, "--out", (".png",) + VIDEO_SUFFIXES)
    video = out.suffix.lower() in VIDEO_SUFFIXES
    if video and args.frame is not None:
        raise ValueError("--frame picks the frame of a .png; give --frames A:B for a video")
    if not video and args.frames is not None:
        raise ValueError(f"--frames A:B makes a video: give --out a {' or '.join(VIDEO_SUFFIXES)} name, or --frame N for a .png")
    start = time.perf_counter()
    view = {"width": args.width, "height": args.height, "device": args.device,
            "elevation": np.radians(args.elevation), "azimuth": np.radians(args.azimuth)}  # fmt: skip
    with naming("file"), naming("--frames", "frames"), naming("--frame", "frame"), naming("--device", "device"):
        if video:
            what = f"{render_video(args.file, out, frames=args.frames, progress=True, **view)} frames written"
        else:
            what = f"frame {render_to_png(args.file, out, frame=args.frame, **view):g}"
    seconds = time.perf_counter() - start
    print(f"softhand render: {args.file} {what} -> {args.out} ({args.width}x{args.height}, {seconds:.2f} s)")


def _cmd_bench(args: argparse.Namespace) -> None:
    from softhand.checks import warp_device
    from softhand.study.bench import GRASP_TASKS, grasp_summary, run_grasp_task, time_fist_cycle

    if args.frames < 1:
        raise ValueError(f"--frames must be a positive number of frames, got {args.frames}")
    warp_device("device", args.device)  # before the header line
    hand = hand_option(args.hand) if args.hand else load_hand(resolution=args.resolution)
    print(f"softhand bench: {hand.n_tets} tets, device {args.device} (ms per frame: median / p95 / mean)")
    rows = [("fist cycle", time_fist_cycle(hand, args.device, args.frames), "")]
    if not args.no_contact:
        for task in GRASP_TASKS:
            plan, result = run_grasp_task(hand, task, args.device)
            g = grasp_summary(plan, result)
            rows.append((task, g, f"  lift {g['lift_mm']:.1f} mm, slip {g['slip_mm']:.2f} mm, penetration {g['penetration_mm']:.2f} mm"))
    for name, r, extra in rows:
        print(f"  {name:12s} {r['median_ms']:6.1f} / {r['p95_ms']:6.1f} / {r['mean_ms']:6.1f}  Newton {r['newton']:.1f}  CG {r['cg']:.0f}{extra}")


def _add_demo_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``softhand demo`` (for :func:`_cmd_demo`)."""
    from softhand.retarget.retargeter import STRATEGIES
    from softhand.study.scenario import TASKS

    parser.add_argument("--out", default="softhand_demo.usda", help="output .usda or .usdc (its frames go to OUT.frames/)")
    parser.add_argument("--length", type=float, default=0.17, help="the synthetic user's hand length, m")
    parser.add_argument("--task", choices=tuple(TASKS), default="fine", help="fine: 1 cm cube, gross: 6 cm cube")
    parser.add_argument("--strategy", choices=STRATEGIES, default="ours", help="retargeting: ours (the constrained fit to the fingertips) or naive (the joint-angle copy baseline)")
    parser.add_argument("--hand", metavar="NPZ", help="the simulated hand, a .npz from build-hand (default: the shipped hand)")
    parser.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    parser.add_argument("--seed", type=int, default=0, help="seeds the user's proportions and motion noise")
    parser.add_argument("--object-size", type=float, metavar="M", help="the cube's edge in metres (default: the task's, 0.01 or 0.06)")
    parser.add_argument("--frames", type=int, help="stop after this many frames (default: the whole trial, about 290)")
    parser.add_argument("--video", metavar="MP4", help="also render the recording to a .mp4 or .gif")


def _cmd_demo(args: argparse.Namespace) -> None:
    """``softhand demo``: :func:`softhand.study.demo.run_demo` with the options of :func:`_add_demo_arguments`; prints the trial."""
    import numpy as np

    from softhand.checks import warp_device
    from softhand.io.usd import check_recording_path
    from softhand.study.demo import run_demo
    from softhand.study.trial import TRIAL_DT

    if args.frames is not None and args.frames < 1:
        raise ValueError(f"--frames must be a positive number of frames, got {args.frames}")
    if args.object_size is not None and not (np.isfinite(args.object_size) and args.object_size > 0.0):
        raise ValueError(f"--object-size must be a positive edge length in metres, got {args.object_size:g}")
    warp_device("--device", args.device)
    hand = hand_option(args.hand)
    check_recording_path(args.out, "--out", hand, TRIAL_DT)
    if args.video:
        check_output_path(args.video, "--video", VIDEO_SUFFIXES)
    with naming("--length", "length"):
        r = run_demo(args.out, args.length, args.task, args.strategy, args.device, args.seed, hand=hand,
                     object_size=args.object_size, frames=args.frames, progress=True)  # fmt: skip
    print(f"softhand demo: {r.task} cube, strategy {r.strategy}, user hand {r.hand_length * 100:.1f} cm "
          f"(scale {r.scale:.3f}), {len(r.time)} frames in {r.wall_seconds:.1f} s")  # fmt: skip
    print(f"  outcome         {r.outcomes[0]}; cube lifted {r.max_lift_mm:.1f} mm, ends {r.final_distance_mm:.1f} mm from B")
    print(f"  grasp gap       {r.grasp_gap_mm:.2f} mm (simulated thumb-index pad distance minus cube size, median while holding)")
    print(f"  penetration     {r.max_penetration_mm:.2f} mm at most")
    print(f"  output          {args.out} and its frames in {args.out}.frames/")
    if args.video:
        report_video(args.out, args.video, args.device)


def _add_experiment_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``softhand experiment`` (for :func:`_cmd_experiment`)."""
    from softhand.retarget.retargeter import STRATEGIES
    from softhand.study.experiment import FULL_LENGTHS, FULL_TRIALS, QUICK_LENGTHS, QUICK_TRIALS
    from softhand.study.scenario import TASKS

    parser.add_argument("--quick", action="store_true",
                        help=f"small version: {len(QUICK_LENGTHS)} hand sizes, {QUICK_TRIALS} trial each (a few minutes on a CPU)")
    parser.add_argument("--trials", type=int, help=f"trials per user and condition (default {FULL_TRIALS}, --quick {QUICK_TRIALS})")
    parser.add_argument("--lengths", type=float, nargs="+", metavar="M", help=f"users' hand lengths, m (default: {len(FULL_LENGTHS)} from {FULL_LENGTHS[0]} to {FULL_LENGTHS[-1]}; --quick {QUICK_LENGTHS})")
    parser.add_argument("--tasks", nargs="+", choices=tuple(TASKS), default=["fine", "gross"], help="fine: 1 cm cube, gross: 6 cm cube")
    parser.add_argument("--strategies", nargs="+", choices=STRATEGIES, default=list(STRATEGIES), help="retargeting strategies to compare")
    parser.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    parser.add_argument("--out-dir", default=".", help="existing folder for results.csv, results.md, results.png")
    parser.add_argument("--seed", type=int, default=0, help="seeds the users and every trial's noise")
    parser.add_argument("--max-attempts", type=int, default=2, help="attempts per trial (the user retries after a failure)")
    parser.add_argument("--no-plot", action="store_true", help="skip results.png (no matplotlib needed)")  # fmt: skip


def _cmd_experiment(args: argparse.Namespace) -> None:
    """``softhand experiment``: :func:`softhand.study.experiment.run_experiment` with the options of
    :func:`_add_experiment_arguments`; prints the summary table and the files written."""
    import time

    from softhand.study.experiment import run_experiment

    if not Path(args.out_dir).is_dir():
        raise FileNotFoundError(f"--out-dir: directory {args.out_dir!r} does not exist")
    check_output_path(Path(args.out_dir) / "results.csv", "--out-dir", (".csv",))
    start = time.perf_counter()
    result = run_experiment(
        lengths=args.lengths, trials=args.trials, tasks=args.tasks, strategies=args.strategies, device=args.device,
        quick=args.quick, out_dir=args.out_dir, seed=args.seed, max_attempts=args.max_attempts, plot=not args.no_plot,
    )  # fmt: skip
    print(result.table.read_text())
    written = [p for p in (result.csv, result.table, result.plot) if p is not None]
    print(f"softhand experiment: {len(result.rows)} trials in {time.perf_counter() - start:.0f} s; wrote "
          + ", ".join(str(p) for p in written))  # fmt: skip


def make_parser() -> argparse.ArgumentParser:
    import math

    from softhand import __version__
    from softhand.io.render import DEFAULT_AZIMUTH, DEFAULT_ELEVATION
    from softhand.tracking.recordings import TRACKING_FORMATS

    parser = OneLineParser(prog="softhand", description="Soft-hand simulation on NVIDIA Warp.", formatter_class=HelpFormatter)
    parser.add_argument("--version", action="version", version=f"softhand {__version__}")
    parser.add_argument("--verbose", action="store_true", help="let Warp print its banner, module loads and CUDA notes")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, **kwargs) -> argparse.ArgumentParser:
        return sub.add_parser(name, formatter_class=HelpFormatter, **kwargs)

    info = command("info", help="summary of a hand (default: the shipped one)")
    info.add_argument("--hand", metavar="NPZ", help="a hand .npz written by build-hand or Hand.save (default: the shipped hand)")
    info.add_argument("--picture", metavar="PNG", help="also write a rendered picture of the hand")
    info.set_defaults(func=_cmd_info)

    build = command("build-hand", help="build a hand of any size and save it as .npz")
    build.add_argument("--length", type=float, default=0.214, help="hand length, wrist crease to middle fingertip, m")
    build.add_argument("--side", choices=SIDES, default="right", help="which hand")
    build.add_argument("--resolution", choices=tuple(RESOLUTIONS), default="default", help="tet mesh resolution")
    build.add_argument("--out", required=True, metavar="NPZ", help="output .npz")
    build.set_defaults(func=_cmd_build_hand)

    many = command("replay-many", help="a folder of recordings, in batches of worlds (optionally on Ray) -> USD or .npz each + summary CSV")
    many.add_argument("recordings", metavar="DIR_OR_GLOB", help="a folder of recordings, or a glob (quote it)")
    many.add_argument("--format", required=True, choices=TRACKING_FORMATS, help="the trackers' file format")
    many.add_argument("--worlds", type=int, default=16, help="recordings simulated at once, one world each")
    many.add_argument("--out-dir", required=True, help="where each recording's output and summary.csv go")
    many.add_argument("--states", action="store_true", help="write a compact .npz per recording (bone transforms, fingertips, contact figures per frame) instead of USD")
    many.add_argument("--strategy", choices=("ours", "naive"), default="ours", help="retargeting strategy")
    many.add_argument("--hand", metavar="NPZ", help="a hand .npz from build-hand (default: the shipped hand)")
    many.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    many.add_argument("--dt", type=float, default=1.0 / 90.0, help="simulation time step, s")
    many.add_argument("--frames", type=int, help="replay only the first N frames of each recording")
    many.add_argument("--ray", nargs="?", const="", metavar="ADDRESS", help="run the batches as Ray tasks: on the cluster at ADDRESS, or without one on a Ray started here")
    many.set_defaults(func=_cmd_replay_many)

    replay = command("replay", help="a tracking recording -> retarget -> simulate -> USD")
    replay.add_argument("recording", help="the recording file (e.g. assets/example_pinch_openxr.json)")
    replay.add_argument("--format", required=True, choices=TRACKING_FORMATS, help="the tracker's file format (auto: detected from the content)")
    replay.add_argument("--strategy", choices=("ours", "naive"), default="ours", help="retargeting: ours (the constrained fit to the fingertips) or naive (the joint-angle copy baseline)")
    replay.add_argument("--hand", metavar="NPZ", help="a hand .npz from build-hand (default: the shipped hand)")
    replay.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    replay.add_argument("--frames", type=int, help="replay only the first N simulated frames")
    replay.add_argument("--fps", type=float, help="the recording's frame rate, for recordings without timestamps, Hz")
    replay.add_argument("--dt", type=float, default=1.0 / 90.0, help="simulation time step, s (default 1/90); the recording is resampled to it")
    replay.add_argument("--out", default="softhand_replay.usda", help="output .usda or .usdc (its frames go to OUT.frames/)")
    replay.add_argument("--tetmesh", action="store_true", help="also write the tetrahedral mesh")
    replay.add_argument("--plot", metavar="PNG", help="also plot fingertip error and thumb-index distance over time (matplotlib)")
    replay.add_argument("--video", metavar="MP4", help="also render the recording to a .mp4 or .gif")
    replay.set_defaults(func=_cmd_replay)

    render = command(
        "render",
        help="a shaded PNG of one frame, or a video of frames A:B, of a USD recording (no display needed)",
        description="Ray cast a USD recording written by softhand (replay, demo or UsdRecorder): the skin, the "
        "objects and the floor, seen low from the fingertip and thumb side (where a pinch is) with the light behind the camera; one frame to a .png, or frames A:B to a .mp4/.gif.",
    )
    render.add_argument("file", help="a .usda or .usdc recording")
    render.add_argument("--out", required=True, metavar="PNG|MP4|GIF", help="output .png (one frame) or .mp4/.gif (a video)")
    render.add_argument("--frame", type=float, help="the frame (time code) of a .png (default: the last one)")
    render.add_argument("--frames", type=frame_range, metavar="A:B", help="the frames of a video, either end may be left out (default: all)")
    render.add_argument("--width", type=int, default=640, help="image width, pixels")
    render.add_argument("--height", type=int, default=480, help="image height, pixels")
    render.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    render.add_argument("--elevation", type=float, default=round(math.degrees(DEFAULT_ELEVATION), 6), help="camera angle above the horizontal, degrees")
    render.add_argument("--azimuth", type=float, default=round(math.degrees(DEFAULT_AZIMUTH), 6), help="camera turn about +Y from the front (+Z) toward +X, degrees")
    render.set_defaults(func=_cmd_render)

    bench = command("bench", help="frame time of the simulator, without and with contact")
    bench.add_argument("--resolution", choices=tuple(RESOLUTIONS), default="default", help="which shipped hand")
    bench.add_argument("--hand", metavar="NPZ", help="a hand .npz instead of a shipped one")
    bench.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    bench.add_argument("--frames", type=int, default=90, help="frames of the fist cycle")
    bench.add_argument("--no-contact", action="store_true", help="skip the 1 cm pinch and the 6 cm grasp")
    bench.set_defaults(func=_cmd_bench)

    demo = command(
        "demo",
        help="the main job: a tracked user of another hand size pinches, carries and drops a cube -> USD",
        description="A synthetic tracked user (their own hand size and skeleton) reaches, pinches a cube, "
        "lifts, carries and drops it; the tracked hand is retargeted onto the simulated hand, simulated "
        "with contact and recorded to USD.",
    )
    _add_demo_arguments(demo)
    demo.set_defaults(func=_cmd_demo)

    experiment = command(
        "experiment",
        help="the paper's study in simulation: fine vs gross pick-and-drop, ours vs naive, across hand sizes",
        description="Synthetic users of many hand sizes pick a 1 cm (fine) or 6 cm (gross) cube, carry and drop it, "
        "with each retargeting strategy on the same motion and tracker noise; writes results.csv, results.md and "
        "results.png (--quick: a few minutes on a CPU).",
    )
    _add_experiment_arguments(experiment)
    experiment.set_defaults(func=_cmd_experiment)
    return parser


def _one_line(error: BaseException) -> str:
    """An exception as one line: system errors as 'reason: file', ours as their message."""
    if isinstance(error, OSError) and error.strerror:
        text = f"{error.strerror}: {error.filename}" if error.filename else error.strerror
    else:
        text = str(error)
    return " ".join(text.split())


def _kept(args: argparse.Namespace | None) -> str:
    """Where the frames recorded before an interruption are, if the command records to USD."""
    from softhand.io.usd import SUFFIXES

    out = getattr(args, "out", None)
    return f"; the frames recorded so far are in {out}" if isinstance(out, str) and Path(out).suffix in SUFFIXES and Path(out).is_file() else ""


def main(argv: list[str] | None = None) -> int:
    """Run the CLI. A user's mistake or a failed write prints one line on stderr and returns 2; Ctrl-C
    and SIGTERM close what is being recorded and return 130 and 143."""
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    args = None
    try:
        from softhand.warp_runtime import init_warp

        args = make_parser().parse_args(argv)
        init_warp(verbose=args.verbose)
        args.func(args)
    except KeyboardInterrupt:
        print(f"softhand {getattr(args, 'command', '')}: interrupted (Ctrl-C){_kept(args)}".replace("  ", " "), file=sys.stderr)
        return 130
    except Terminated:
        print(f"softhand {getattr(args, 'command', '')}: terminated (SIGTERM){_kept(args)}".replace("  ", " "), file=sys.stderr)
        return 143
    except (ValueError, OSError) as e:
        print(f"softhand {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except ImportError as e:  # an optional extra: matplotlib for the plots, pytetwild for build-hand
        hint = str(e) if "pip install" in str(e) else f"{e.name} is not installed (pip install 'softhand[plot]')" if e.name else str(e)
        print(f"softhand {args.command}: error: {hint}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0


if __name__ == "__main__":
    sys.exit(main())

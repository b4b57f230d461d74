"""The ``softhand`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .hand import RESOLUTIONS, SIDES, Hand, build_hand, load_hand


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


def _cmd_info(args: argparse.Namespace) -> None:
    hand = load_hand(args.hand)
    _print_summary(hand, args.hand or "shipped default")
    if args.picture:
        from .preview import save_hand_picture

        save_hand_picture(hand, args.picture)
        print(f"  picture         {args.picture}")


def _cmd_build_hand(args: argparse.Namespace) -> None:
    out = Path(args.out)
    if not out.parent.is_dir():
        raise FileNotFoundError(f"--out: directory {str(out.parent)!r} does not exist")
    hand = build_hand(length=args.length, side=args.side, resolution=args.resolution)
    hand.save(out)
    _print_summary(hand, str(out))


def _cmd_replay(args: argparse.Namespace) -> None:
    import numpy as np

    from .checks import number
    from .replay import replay_recording
    from .tracking import read_tracking

    if args.frames is not None and args.frames < 1:
        raise ValueError(f"--frames must be a positive number of frames, got {args.frames}")
    dt = number("--dt", args.dt, positive=True)
    if args.plot:
        from .preview import check_png_path

        check_png_path(args.plot, "--plot")
    recorded = read_tracking(args.recording, format=args.format, fps=args.fps)
    if not any(f.valid for f in recorded):
        raise ValueError(f"{args.recording}: the recording has no frame with a tracked hand")
    hand = load_hand(args.hand)
    r = replay_recording(recorded, hand, args.out, strategy=args.strategy, dt=dt, device=args.device,
                         tetmesh=args.tetmesh, frames=args.frames, progress=True, pinch=bool(args.plot))  # fmt: skip
    if args.plot:
        from .preview import save_replay_plot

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
    print(f"  output          {args.out}  (open with usdview, Omniverse or Blender)")
    if args.plot:
        print(f"  plot            {args.plot}")


def _cmd_render(args: argparse.Namespace) -> None:
    import time

    from .render import render_to_png

    start = time.perf_counter()
    import numpy as np

    if not -90.0 < args.elevation < 90.0:
        raise ValueError(f"--elevation must be between -90 and 90 degrees, got {args.elevation:g}")
    frame = render_to_png(
        args.file, args.out, frame=args.frame, width=args.width, height=args.height, device=args.device,
        elevation=np.radians(args.elevation), azimuth=np.radians(args.azimuth),
    )  # fmt: skip
    seconds = time.perf_counter() - start
    print(f"softhand render: {args.file} frame {frame:g} -> {args.out} ({args.width}x{args.height}, {seconds:.2f} s)")


def _cmd_bench(args: argparse.Namespace) -> None:
    from .bench import GRASP_TASKS, grasp_summary, run_grasp_task, time_fist_cycle
    from .checks import warp_device

    if args.frames < 1:
        raise ValueError(f"--frames must be a positive number of frames, got {args.frames}")
    warp_device("device", args.device)  # before the header line
    hand = load_hand(args.hand) if args.hand else load_hand(resolution=args.resolution)
    print(f"softhand bench: {hand.n_tets} tets, device {args.device} (ms per frame: median / p95 / mean)")
    rows = [("fist cycle", time_fist_cycle(hand, args.device, args.frames), "")]
    if not args.no_contact:
        for task in GRASP_TASKS:
            plan, result = run_grasp_task(hand, task, args.device)
            g = grasp_summary(plan, result)
            rows.append((task, g, f"  lift {g['lift_mm']:.1f} mm, slip {g['slip_mm']:.2f} mm, penetration {g['penetration_mm']:.2f} mm"))
    for name, r, extra in rows:
        print(f"  {name:12s} {r['median_ms']:6.1f} / {r['p95_ms']:6.1f} / {r['mean_ms']:6.1f}  Newton {r['newton']:.1f}  CG {r['cg']:.0f}{extra}")


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="softhand", description="Soft-hand simulation on NVIDIA Warp.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    info = sub.add_parser("info", help="summary of a hand (default: the shipped one)")
    info.add_argument("--hand", metavar="PATH", help="a hand .npz written by build-hand or Hand.save")
    info.add_argument("--picture", metavar="PNG", help="also write a rendered picture of the hand")
    info.set_defaults(func=_cmd_info)

    build = sub.add_parser("build-hand", help="build a hand of any size and save it as .npz")
    build.add_argument("--length", type=float, default=0.214, help="hand length in metres (default 0.214)")
    build.add_argument("--side", choices=SIDES, default="right")
    build.add_argument("--resolution", choices=tuple(RESOLUTIONS), default="default")
    build.add_argument("--out", required=True, metavar="PATH", help="output .npz")
    build.set_defaults(func=_cmd_build_hand)

    replay = sub.add_parser("replay", help="a tracking recording -> retarget -> simulate -> USD")
    replay.add_argument("recording", help="the recording file (e.g. ../shared/data/leap/pinch-57fps.json)")
    replay.add_argument("--format", required=True, choices=("leap", "openxr", "mediapipe"))
    replay.add_argument("--strategy", choices=("ours", "naive"), default="ours")
    replay.add_argument("--hand", metavar="PATH", help="a hand .npz (default: the shipped one)")
    replay.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    replay.add_argument("--frames", type=int, help="replay only the first N simulated frames")
    replay.add_argument("--fps", type=float, help="the recording's frame rate, for recordings without timestamps (Hz)")
    replay.add_argument("--dt", type=float, default=1.0 / 90.0, help="simulation time step, s (default 1/90); "
                        "the recording is resampled to it")  # fmt: skip
    replay.add_argument("--out", default="softhand_replay.usda", help="output .usda or .usdc")
    replay.add_argument("--tetmesh", action="store_true", help="also write the tetrahedral mesh")
    replay.add_argument("--plot", metavar="PNG", help="also plot fingertip error and thumb-index distance over time (matplotlib)")
    replay.set_defaults(func=_cmd_replay)

    render = sub.add_parser(
        "render",
        help="a shaded PNG of one frame of a USD recording (no display needed)",
        description="Ray cast one frame of a USD recording written by softhand (replay or UsdRecorder): "
        "the skin, the objects and the floor, by default seen from the front and above.",
    )
    render.add_argument("file", help="a .usda or .usdc recording")
    render.add_argument("--frame", type=float, help="the frame (time code) to render (default: the last one)")
    render.add_argument("--out", required=True, metavar="PNG", help="output .png")
    render.add_argument("--width", type=int, default=640, help="image width in pixels (default 640)")
    render.add_argument("--height", type=int, default=480, help="image height in pixels (default 480)")
    render.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    render.add_argument("--elevation", type=float, default=35.0, help="camera angle above the horizontal, degrees (default 35)")
    render.add_argument("--azimuth", type=float, default=30.0, help="camera turn about +Y from the front (+Z) toward +X, degrees (default 30)")
    render.set_defaults(func=_cmd_render)

    bench = sub.add_parser("bench", help="frame time of the simulator, without and with contact")
    bench.add_argument("--resolution", choices=tuple(RESOLUTIONS), default="default", help="which shipped hand")
    bench.add_argument("--hand", metavar="PATH", help="a hand .npz instead of a shipped one")
    bench.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    bench.add_argument("--frames", type=int, default=90, help="frames of the fist cycle (default 90)")
    bench.add_argument("--no-contact", action="store_true", help="skip the 1 cm pinch and the 6 cm grasp")
    bench.set_defaults(func=_cmd_bench)

    from .demo import add_demo_arguments, demo_main
    from .experiment import add_experiment_arguments, experiment_main

    demo = sub.add_parser(
        "demo",
        help="the main job: a tracked user of another hand size pinches, carries and drops a cube -> USD",
        description="A synthetic tracked user (their own hand size and skeleton) reaches, pinches a cube, "
        "lifts, carries and drops it; the tracked hand is retargeted onto the simulated hand, simulated "
        "with contact and recorded to USD.",
    )
    add_demo_arguments(demo)
    demo.set_defaults(func=demo_main)

    experiment = sub.add_parser(
        "experiment",
        help="the paper's study in simulation: fine vs gross pick-and-drop, ours vs naive, across hand sizes",
    )
    add_experiment_arguments(experiment)
    experiment.set_defaults(func=experiment_main)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; user mistakes print one line on stderr and return 2."""
    args = make_parser().parse_args(argv)
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING  # no banner or per-module load lines between the CLI's own output
    try:
        args.func(args)
    except (ValueError, FileNotFoundError, PermissionError) as e:
        print(f"softhand {args.command}: error: {e}", file=sys.stderr)
        return 2
    except ImportError as e:  # an optional extra, e.g. matplotlib for the plots
        hint = f"{e.name} is not installed (pip install 'softhand[plot]')" if e.name else str(e)
        print(f"softhand {args.command}: error: {hint}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

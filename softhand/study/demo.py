"""``softhand demo``: one pick-and-drop trial of a synthetic user recorded to USD (the main job)."""

from __future__ import annotations

import numpy as np

from softhand.hand.model import Hand, load_hand
from softhand.retarget.retargeter import STRATEGIES
from softhand.study.scenario import TASKS, make_task, make_user
from softhand.study.trial import TRIAL_DT, TrialResult, run_trial


def run_demo(
    out: str = "softhand_demo.usda",
    length: float = 0.17,
    task: str = "fine",
    strategy: str = "ours",
    device: str = "cpu",
    seed: int = 0,
    hand: Hand | None = None,
    object_size: float | None = None,
    frames: int | None = None,
    progress: bool = False,
) -> TrialResult:
    """One trial recorded to USD: a synthetic user (``length`` m, their own proportions and skeleton)
    reaches, pinches the cube of ``task``, lifts, carries and drops it (one attempt) with the simulated
    ``hand`` (default: the shipped one). ``object_size`` (m) changes the cube's edge (its mass stays the
    task's); ``frames`` cuts the trial short; ``progress`` shows a bar of the frames on stderr."""
    user = make_user(length, seed)
    rng = np.random.default_rng([int(seed), round(float(length) * 1e4)])
    chosen = make_task(task) if object_size is None else make_task(task, cube_size=object_size)
    return run_trial(load_hand() if hand is None else hand, user, chosen, strategy, device=device,
                     recorder_path=out, rng=rng, max_attempts=1, max_frames=frames, progress=progress)  # fmt: skip


def add_demo_arguments(parser) -> None:
    """The options of ``softhand demo`` (for :func:`demo_main`), on an ``argparse`` parser."""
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


def demo_main(args) -> None:
    """``softhand demo``: :func:`run_demo` with the options of :func:`add_demo_arguments`; prints the trial."""
    from softhand.checks import warp_device
    from softhand.cli import hand_option, naming, report_video
    from softhand.files import check_output_path
    from softhand.io.render import VIDEO_SUFFIXES
    from softhand.io.usd import check_recording_path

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

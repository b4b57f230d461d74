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
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; user mistakes print one line on stderr and return 2."""
    args = make_parser().parse_args(argv)
    try:
        args.func(args)
    except (ValueError, FileNotFoundError, PermissionError) as e:
        print(f"softhand {args.command}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

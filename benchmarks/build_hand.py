"""Build time, tet count and tet quality of each hand resolution, and the load time of the shipped hand.

    python benchmarks/build_hand.py [--length 0.214] [--repeats 1] [--resolutions coarse default fine]

Prints a markdown table. fTetWild's output varies between runs, so with --repeats > 1 each figure is
reported as the median with the range.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import softhand as sh
from softhand.hand.tetmesh import mean_ratio_quality


def _fmt(values: list[float], digits: int) -> str:
    med = float(np.median(values))
    if len(values) == 1:
        return f"{med:.{digits}f}"
    return f"{med:.{digits}f} ({min(values):.{digits}f}–{max(values):.{digits}f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("--length", type=float, default=0.214)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--resolutions", nargs="+", default=list(sh.RESOLUTIONS))
    args = parser.parse_args()

    print(f"# build_hand: length {args.length} m, {platform.processor() or platform.machine()}, {os.cpu_count()} cores\n")
    print("| resolution | build s | tets | nodes | quality min | quality median | volume cm^3 | vs designed skin |")
    print("|---|---|---|---|---|---|---|---|")
    for res in args.resolutions:
        rows: dict[str, list[float]] = {k: [] for k in ("s", "tets", "nodes", "qmin", "qmed", "vol", "err")}
        for _ in range(args.repeats):
            start = time.perf_counter()
            hand = sh.build_hand(args.length, "right", res)
            rows["s"].append(time.perf_counter() - start)
            q = mean_ratio_quality(hand.rest_vertices, hand.tets)
            rows["tets"].append(hand.n_tets)
            rows["nodes"].append(hand.n_vertices)
            rows["qmin"].append(float(q.min()))
            rows["qmed"].append(float(np.median(q)))
            rows["vol"].append(hand.volume() * 1e6)
            rows["err"].append((hand.volume() / hand.design_volume - 1.0) * 100.0)
        print(
            f"| {res} | {_fmt(rows['s'], 1)} | {_fmt(rows['tets'], 0)} | {_fmt(rows['nodes'], 0)} | "
            f"{_fmt(rows['qmin'], 2)} | {_fmt(rows['qmed'], 2)} | {_fmt(rows['vol'], 1)} | {_fmt(rows['err'], 2)} % |",
            flush=True,
        )

    times = []
    for _ in range(5):
        start = time.perf_counter()
        sh.load_hand()
        times.append(time.perf_counter() - start)
    print(f"\nload_hand() of the shipped hand: median {np.median(times) * 1e3:.1f} ms over 5 loads")


if __name__ == "__main__":
    main()

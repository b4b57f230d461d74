"""The paper's user study (§4) with synthetic users: fine vs gross pick-and-drop, ours vs naive, by hand size.

Every (user, trial, task, strategy) is one :func:`softhand.study.trial.run_trial`, simulated with full
contact. Users are :func:`softhand.study.scenario.make_user` hands at lengths spanning the paper's
participants (0.159–0.205 m; the simulated hand is 0.214 m). The two strategies of a (user, task,
trial) see the same user motion, tracker noise and jitter (one seed), so they are compared pairwise.

Writes ``results.csv`` (one row per trial, :data:`CSV_COLUMNS` then :data:`EXTRA_COLUMNS`),
``results.md`` (success rate and time per condition, success by hand size) and ``results.png``
(success and time by condition and by hand size, after the paper's Fig. 5 and 7; needs matplotlib,
the ``plot`` extra).
"""

from __future__ import annotations

import csv
import io
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softhand.files import write_atomically
from softhand.hand.model import Hand, load_hand
from softhand.retarget.retargeter import STRATEGIES
from softhand.study.scenario import TASKS, make_task, make_user, user_grip, virtual_grip
from softhand.study.trial import TrialResult, run_trial

FULL_LENGTHS = tuple(float(x) for x in np.round(np.linspace(0.159, 0.205, 10), 4))
"""Users' hand lengths of the full study, m: 10 spanning the paper's participants."""
QUICK_LENGTHS = (0.159, 0.182, 0.205)
"""Users' hand lengths of ``quick``, m."""
FULL_TRIALS, QUICK_TRIALS = 3, 1
CSV_COLUMNS = ("strategy", "task", "hand_length", "trial", "success", "time_s", "grasp_gap_mm", "max_penetration_mm")
EXTRA_COLUMNS = ("drops", "slips", "attempts", "outcomes", "max_lift_mm", "max_grip_turn_deg", "pad_opposition_deg",
                 "final_distance_mm", "scale", "wall_seconds")  # fmt: skip
FILES = ("results.csv", "results.md", "results.png")


@dataclass
class ExperimentResult:
    """The rows written to ``results.csv`` (dicts of :data:`CSV_COLUMNS` + :data:`EXTRA_COLUMNS`), the
    per-condition summary of the markdown table, and the paths written (``plot`` None without one)."""

    rows: list[dict]
    summary: list[dict]
    csv: Path
    table: Path
    plot: Path | None


def trial_row(result: TrialResult, trial: int) -> dict:
    """One ``results.csv`` row of a trial (success as 0/1, lengths in m, the rest as named)."""
    return {
        "strategy": result.strategy,
        "task": result.task,
        "hand_length": round(result.hand_length, 4),
        "trial": trial,
        "success": int(result.success),
        "time_s": round(result.time_s, 3),
        "grasp_gap_mm": round(result.grasp_gap_mm, 2),
        "max_penetration_mm": round(result.max_penetration_mm, 3),
        "drops": result.drops,
        "slips": result.slips,
        "attempts": result.attempts,
        "outcomes": "+".join(result.outcomes),
        "max_lift_mm": round(result.max_lift_mm, 1),
        "max_grip_turn_deg": round(result.max_grip_turn_deg, 1),
        "pad_opposition_deg": round(result.pad_opposition_deg, 1),
        "final_distance_mm": round(result.final_distance_mm, 1),
        "scale": round(result.scale, 4),
        "wall_seconds": round(result.wall_seconds, 1),
    }


def trial_rng(seed: int, length: float, task: str, trial: int) -> np.random.Generator:
    """The random generator of one trial of the study: its user's timing, tracker noise and jitter."""
    return np.random.default_rng([seed, round(length * 1e4), tuple(TASKS).index(task), trial])


def _check_choices(name: str, values: Sequence[str], allowed: Sequence[str]) -> tuple[str, ...]:
    values = (values,) if isinstance(values, str) else tuple(values)
    bad = [v for v in values if v not in allowed]
    if not values or bad:
        raise ValueError(f"{name} must be a non-empty selection of {', '.join(map(repr, allowed))}, got {values!r}")
    return values


def _require_matplotlib() -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ModuleNotFoundError(
            "the results plot needs matplotlib: pip install 'softhand[plot]' (or pass plot=False / --no-plot)"
        ) from None


def run_experiment(
    lengths: Sequence[float] | None = None,
    trials: int | None = None,
    tasks: Sequence[str] = ("fine", "gross"),
    strategies: Sequence[str] = STRATEGIES,
    device: str = "cpu",
    quick: bool = False,
    out_dir: str | Path = ".",
    *,
    seed: int = 0,
    max_attempts: int = 2,
    hand: Hand | None = None,
    plot: bool = True,
    progress: bool = True,
) -> ExperimentResult:
    """Run the synthetic study and write ``results.csv``, ``results.md`` and ``results.png`` in ``out_dir``.

    Args:
        lengths: users' hand lengths, m (default :data:`FULL_LENGTHS`, or :data:`QUICK_LENGTHS` with
            ``quick``).
        trials: trials per user and condition (default 3, or 1 with ``quick``).
        tasks: of ``"fine"`` (1 cm cube) and ``"gross"`` (6 cm cube).
        strategies: of ``"ours"`` and ``"naive"``.
        device: Warp device of the simulation and the retargeting.
        quick: the small default configuration (3 hand sizes, 1 trial each: 12 trials, a few minutes
            on a CPU).
        out_dir: existing folder for the outputs.
        seed: seeds the users' proportions and every trial's motion, noise and jitter.
        max_attempts: attempts per trial (the user retries after a failed attempt).
        hand: the simulated hand (default: the shipped 0.214 m hand).
        plot: write ``results.png`` (needs matplotlib; checked before any trial runs).
        progress: show a progress bar of the trials (tqdm, on stderr).
    """
    lengths = (QUICK_LENGTHS if quick else FULL_LENGTHS) if lengths is None else tuple(lengths)
    trials = (QUICK_TRIALS if quick else FULL_TRIALS) if trials is None else trials
    try:
        lengths = tuple(float(x) for x in lengths)
    except (TypeError, ValueError):
        raise ValueError(f"lengths must be hand lengths in metres, got {lengths!r}") from None
    if not lengths or not all(0.1 <= x <= 0.3 for x in lengths):
        raise ValueError(f"lengths must be hand lengths in metres between 0.1 and 0.3, got {lengths!r}")
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials < 1:
        raise ValueError(f"trials must be a positive whole number, got {trials!r}")
    if isinstance(max_attempts, bool) or not isinstance(max_attempts, (int, np.integer)) or max_attempts < 1:
        raise ValueError(f"max_attempts must be a positive whole number, got {max_attempts!r}")
    tasks = _check_choices("tasks", tasks, tuple(TASKS))
    strategies = _check_choices("strategies", strategies, STRATEGIES)
    out = Path(out_dir)
    if not out.is_dir():
        raise FileNotFoundError(f"out_dir: directory {str(out)!r} does not exist")
    if plot:
        _require_matplotlib()
    hand = load_hand() if hand is None else hand
    users = {length: make_user(length, seed) for length in lengths}
    virtual, grips = {}, {}
    plan = [(length, trial, task, strategy) for length in lengths for trial in range(trials)
            for task in tasks for strategy in strategies]  # fmt: skip
    rows = []
    report = _Progress(len(plan), progress)
    for length, trial, task, strategy in plan:
        user = users[length]
        if (length, task) not in grips:  # one grip per user and task, for every strategy and trial
            if (task, user.squeeze) not in virtual:
                virtual[task, user.squeeze] = virtual_grip(hand, make_task(task), user.squeeze)
            grips[length, task] = user_grip(hand, user, make_task(task), virtual[task, user.squeeze])
        rng = trial_rng(seed, length, task, trial)
        result = run_trial(hand, user, make_task(task), strategy, device=device, rng=rng, max_attempts=max_attempts,
                           grip=grips[length, task])  # fmt: skip
        rows.append(trial_row(result, trial))
        report.trial_done(rows[-1])
    report.close()
    summary = summarise(rows)
    csv_path, table_path = out / FILES[0], out / FILES[1]
    write_csv(rows, csv_path)
    write_atomically(table_path, lambda tmp: tmp.write_text(markdown_tables(rows, summary)))
    plot_path = None
    if plot:
        plot_path = out / FILES[2]
        plot_results(rows, summary, plot_path)
    return ExperimentResult(rows, summary, csv_path, table_path, plot_path)


class _Progress:
    """A tqdm bar over the trials (on stderr), with the last trial's outcome beside it."""

    def __init__(self, total: int, enabled: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="trial", file=sys.stderr, disable=not enabled)

    def trial_done(self, row: dict) -> None:
        text = (f"{row['strategy']} {row['task']} L={row['hand_length']:.3f} m trial {row['trial']}: "
                f"{'success' if row['success'] else 'fail'} ({row['outcomes']}), time {row['time_s']} s, "
                f"gap {row['grasp_gap_mm']} mm, {row['wall_seconds']} s wall")  # fmt: skip
        self.bar.set_postfix_str(text, refresh=False)
        self.bar.update()

    def close(self) -> None:
        self.bar.close()


# --- tables -------------------------------------------------------------------------------------
def write_csv(rows: list[dict], path: str | Path) -> None:
    """``results.csv``: :data:`CSV_COLUMNS` then :data:`EXTRA_COLUMNS`, one row per trial."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=CSV_COLUMNS + EXTRA_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_atomically(path, lambda tmp: tmp.write_text(text.getvalue()))


def _mean_se(values: list[float]) -> tuple[float, float]:
    v = np.array([x for x in values if not math.isnan(x)], dtype=np.float64)
    if len(v) == 0:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan")


def summarise(rows: list[dict]) -> list[dict]:
    """Per condition (strategy, task), in the rows' order: trials, success rate, mean time of the
    successful trials and its standard error (s), median grasp gap (mm), largest penetration (mm),
    drops, slips and how many trials ended in each outcome."""
    conditions = list(dict.fromkeys((r["strategy"], r["task"]) for r in rows))
    summary = []
    for strategy, task in conditions:
        group = [r for r in rows if (r["strategy"], r["task"]) == (strategy, task)]
        mean, se = _mean_se([r["time_s"] for r in group])
        endings = [r["outcomes"].split("+")[-1] for r in group]
        summary.append({
            "strategy": strategy,
            "task": task,
            "trials": len(group),
            "success_rate": float(np.mean([r["success"] for r in group])),
            "time_mean_s": mean,
            "time_se_s": se,
            "grasp_gap_median_mm": float(np.nanmedian([r["grasp_gap_mm"] for r in group])),
            "max_penetration_mm": float(max(r["max_penetration_mm"] for r in group)),
            "drops": sum(r["drops"] for r in group),
            "slips": sum(r["slips"] for r in group),
            "endings": {k: endings.count(k) for k in dict.fromkeys(endings)},
        })  # fmt: skip
    return summary


def _fmt(x: float, digits: int = 2) -> str:
    return "—" if math.isnan(x) else f"{x:.{digits}f}"


def markdown_tables(rows: list[dict], summary: list[dict]) -> str:
    """``results.md``: the per-condition table and success rate by hand size and condition."""
    lines = [
        ("| strategy | task | trials | success | time (s), mean ± SE | grasp gap (mm), median "
         "| max penetration (mm) | drops | slips | how trials ended |"),
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in summary:
        ended = ", ".join(f"{k} {v}" for k, v in s["endings"].items())
        lines.append(
            f"| {s['strategy']} | {s['task']} | {s['trials']} | {s['success_rate']:.0%} "
            f"| {_fmt(s['time_mean_s'])} ± {_fmt(s['time_se_s'])} | {_fmt(s['grasp_gap_median_mm'], 1)} "
            f"| {_fmt(s['max_penetration_mm'])} | {s['drops']} | {s['slips']} | {ended} |"
        )
    conditions = [(s["strategy"], s["task"]) for s in summary]
    lengths = sorted({r["hand_length"] for r in rows})
    lines += ["", "Success rate by the user's hand length:", "",
              "| hand length (m) | " + " | ".join(f"{a} {b}" for a, b in conditions) + " |",
              "| --- |" + " --- |" * len(conditions)]  # fmt: skip
    for length in lengths:
        cells = []
        for condition in conditions:
            group = [r["success"] for r in rows if (r["strategy"], r["task"]) == condition and r["hand_length"] == length]
            cells.append(f"{np.mean(group):.0%} ({len(group)})" if group else "—")
        lines.append(f"| {length:.3f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# --- the plot -----------------------------------------------------------------------------------
def plot_results(rows: list[dict], summary: list[dict], path: str | Path) -> None:
    """``results.png``: success rate and mean time (± SE, successful trials) by condition (Fig. 5) and
    by the user's hand length (Fig. 7). Needs matplotlib (the ``plot`` extra)."""
    _require_matplotlib()
    from matplotlib.figure import Figure

    colours = {"ours": "tab:blue", "naive": "tab:orange"}
    fig = Figure(figsize=(11, 8), layout="constrained")
    (ax_rate, ax_time), (ax_rate_size, ax_time_size) = fig.subplots(2, 2)
    labels = [f"{s['task']}\n{s['strategy']}" for s in summary]
    x = np.arange(len(summary))
    bar_colours = [colours.get(s["strategy"], "grey") for s in summary]
    ax_rate.bar(x, [100 * s["success_rate"] for s in summary], color=bar_colours)
    ax_rate.set(xticks=x, xticklabels=labels, ylabel="success (%)", ylim=(0, 105), title="Success by condition")
    means = np.array([s["time_mean_s"] for s in summary])
    errors = np.nan_to_num([s["time_se_s"] for s in summary])
    ax_time.bar(x, np.nan_to_num(means), yerr=errors, color=bar_colours, capsize=4)
    for k, (m, s) in enumerate(zip(means, summary)):
        successes = round(s["success_rate"] * s["trials"])
        label = "no success" if math.isnan(m) else f"{successes}/{s['trials']}"
        ax_time.text(k, 0.05 if math.isnan(m) else m + errors[k], label, ha="center", va="bottom", fontsize=8)
    ax_time.set(xticks=x, xticklabels=labels, ylabel="time to complete (s)", title="Time by condition (mean ± SE of the successes)")
    lengths = sorted({r["hand_length"] for r in rows})
    for k, s in enumerate(summary):
        shift = 0.06 * (k - 0.5 * (len(summary) - 1))  # cm: keeps equal curves apart
        group = [r for r in rows if (r["strategy"], r["task"]) == (s["strategy"], s["task"])]
        rate = [100 * np.mean([r["success"] for r in group if r["hand_length"] == L]) for L in lengths]
        timing = [_mean_se([r["time_s"] for r in group if r["hand_length"] == L]) for L in lengths]
        style = {"color": colours.get(s["strategy"], "grey"), "linestyle": "-" if s["task"] == "fine" else "--",
                 "marker": "o", "label": f"{s['strategy']} {s['task']}"}  # fmt: skip
        ax_rate_size.plot(np.array(lengths) * 100 + shift, rate, **style)
        ax_time_size.errorbar(np.array(lengths) * 100 + shift, [m for m, _ in timing], yerr=np.nan_to_num([e for _, e in timing]),
                              capsize=3, **style)  # fmt: skip
    ax_rate_size.set(xlabel="user's hand length (cm)", ylabel="success (%)", ylim=(-5, 105), title="Success by hand size")
    ax_time_size.set(xlabel="user's hand length (cm)", ylabel="time to complete (s)", title="Time by hand size")
    for ax in (ax_rate_size, ax_time_size):
        ax.legend(fontsize=8)
    fig.suptitle("Synthetic pick-and-drop study (simulated hand 21.4 cm)")
    write_atomically(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))

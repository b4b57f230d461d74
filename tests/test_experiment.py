"""The synthetic study: results.csv columns, the summary table, the plot, bad input, and the quick
configuration end to end (slow: every trial is simulated with full contact)."""

import csv
import math

import numpy as np
import pytest

from softhand.study.experiment import (
    CSV_COLUMNS,
    EXTRA_COLUMNS,
    QUICK_LENGTHS,
    markdown_tables,
    plot_results,
    run_experiment,
    summarise,
    trial_row,
    write_csv,
)
from softhand.study.trial import TrialResult

REQUIRED = ("strategy", "task", "hand_length", "trial", "success", "time_s", "grasp_gap_mm", "max_penetration_mm")


def fake_result(strategy: str, task: str, length: float, success: bool, time_s: float) -> TrialResult:
    frames = 4
    z = np.zeros
    return TrialResult(
        strategy=strategy, task=task, hand_length=length, scale=0.214 / length, success=success,
        time_s=time_s if success else math.nan, grasp_gap_mm=-2.0, max_penetration_mm=0.5, pad_opposition_deg=60.0,
        drops=int(not success),
        slips=1, attempts=1 + int(not success), outcomes=("dropped", "success") if success else ("dropped", "dropped"),
        max_lift_mm=20.0, max_grip_turn_deg=12.0, final_distance_mm=3.0, wall_seconds=10.0,
        time=np.arange(frames) / 90.0, attempt=z(frames, int), phase=np.array(["hover"] * frames),
        cube_position=z((frames, 3)), cube_rotation=np.broadcast_to(np.eye(3), (frames, 3, 3)), grip_centre=z((frames, 3)),
        sim_pads=z((frames, 2, 3)), pad_normals=z((frames, 2, 3)), target_pads=z((frames, 2, 3)),
        sim_tips=z((frames, 2, 3)), virtual_tips=z((frames, 2, 3)),
        palm_rotation=np.broadcast_to(np.eye(3), (frames, 3, 3)), penetration=z(frames), step_seconds=z(frames),
        converged=np.ones(frames, dtype=bool),
    )  # fmt: skip


def fake_rows() -> list[dict]:
    rows = []
    for length in (0.16, 0.2):
        for trial in range(2):
            for task in ("fine", "gross"):
                for strategy in ("ours", "naive"):
                    ok = strategy == "ours" or task == "gross" or trial == 0
                    rows.append(trial_row(fake_result(strategy, task, length, ok, 2.5 + trial + length), trial))
    return rows


def test_csv_has_the_issue_columns_first(tmp_path):
    rows = fake_rows()
    write_csv(rows, tmp_path / "results.csv")
    with open(tmp_path / "results.csv", newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames[: len(REQUIRED)]) == REQUIRED == CSV_COLUMNS
        assert tuple(reader.fieldnames[len(REQUIRED) :]) == EXTRA_COLUMNS
        back = list(reader)
    assert len(back) == len(rows)
    assert {r["task"] for r in back} == {"fine", "gross"} and {r["strategy"] for r in back} == {"ours", "naive"}
    first = back[0]
    assert first["success"] == "1" and float(first["time_s"]) == pytest.approx(2.66)
    assert float(first["hand_length"]) == 0.16 and first["outcomes"] == "dropped+success"
    failed = next(r for r in back if r["success"] == "0")
    assert math.isnan(float(failed["time_s"]))


def test_summary_and_tables_per_condition():
    rows = fake_rows()
    summary = summarise(rows)
    assert [(s["strategy"], s["task"]) for s in summary] == [("ours", "fine"), ("naive", "fine"), ("ours", "gross"),
                                                              ("naive", "gross")]  # fmt: skip
    naive_fine = summary[1]
    assert naive_fine["trials"] == 4 and naive_fine["success_rate"] == 0.5
    assert naive_fine["time_mean_s"] == pytest.approx(np.mean([2.5 + 0.16, 2.5 + 0.2]))
    assert naive_fine["endings"] == {"success": 2, "dropped": 2} and naive_fine["drops"] == 2
    text = markdown_tables(rows, summary)
    table = [line for line in text.splitlines() if line.startswith("| ") and not line.startswith("| ---")]
    assert len(table) == 1 + 4 + 1 + 2  # header and 4 conditions; header and 2 hand lengths
    assert "| naive | fine | 4 | 50% |" in text


def test_plot_is_written(tmp_path):
    pytest.importorskip("matplotlib")
    rows = fake_rows()
    plot_results(rows, summarise(rows), tmp_path / "results.png")
    assert (tmp_path / "results.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_raises_naming_the_argument(tmp_path):
    with pytest.raises(ValueError, match="trials"):
        run_experiment(trials=0, out_dir=tmp_path)
    with pytest.raises(ValueError, match="lengths"):
        run_experiment(lengths=(0.5,), out_dir=tmp_path)
    with pytest.raises(ValueError, match="lengths"):
        run_experiment(lengths=("big",), out_dir=tmp_path)
    with pytest.raises(ValueError, match="max_attempts"):
        run_experiment(max_attempts=0, out_dir=tmp_path)
    with pytest.raises(ValueError, match="tasks"):
        run_experiment(tasks=("huge",), out_dir=tmp_path)
    with pytest.raises(ValueError, match="strategies"):
        run_experiment(strategies=(), out_dir=tmp_path)
    with pytest.raises(FileNotFoundError, match="out_dir"):
        run_experiment(out_dir=tmp_path / "missing")


@pytest.mark.slow
def test_quick_experiment_table_shape_and_ours_succeeds_in_every_trial(tmp_path):
    """The issue's acceptance check (a few minutes on the CPU: 12 trials with full contact): ours
    succeeds in all six of its trials. Before every plan turned the hand to its grip (52a54af), two
    failed: the 0.205 m user's fine trial (pads closing 0.5 mm into the cube, not gripped) and the
    0.182 m user's gross one (the cube pinched between the thumb and the curled middle finger after
    the release, carried off). benchmarks/robustness.py --scenes study perturbs these trials."""
    result = run_experiment(quick=True, out_dir=tmp_path, progress=False)
    assert len(QUICK_LENGTHS) >= 3
    with open(result.csv, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(QUICK_LENGTHS) * 1 * 2 * 2
    assert tuple(rows[0])[: len(REQUIRED)] == REQUIRED
    assert {(r["strategy"], r["task"]) for r in rows} == {(s, t) for s in ("ours", "naive") for t in ("fine", "gross")}
    assert {float(r["hand_length"]) for r in rows} == set(QUICK_LENGTHS)
    assert len(result.summary) == 4 and result.plot is not None and result.plot.is_file()
    outcomes = [(r["task"], r["hand_length"], r["outcomes"]) for r in rows if r["strategy"] == "ours"]
    assert all(r["success"] == "1" for r in rows if r["strategy"] == "ours"), outcomes

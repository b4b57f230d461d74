"""``softhand demo``: one pick-and-drop trial of a synthetic user recorded to USD (the main job)."""

from __future__ import annotations

import numpy as np

from softhand.hand.model import Hand, load_hand
from softhand.study.scenario import make_task, make_user
from softhand.study.trial import TrialResult, run_trial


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

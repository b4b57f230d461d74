"""Write ``assets/example_pinch_openxr.json``: a small tracking recording that the README's examples read.

    python benchmarks/make_example_recording.py [--out assets/example_pinch_openxr.json] [--fps 30]

The project's own synthetic user (``softhand.study.make_user(0.17, seed=0)``: a 17 cm right hand with its own
proportions and skeleton, as in ``softhand demo``) holds the hand flat and open for 0.4 s (the pose to
calibrate the retargeter on, ``frames[0]``), shapes it into an open grip in 0.4 s, then makes one attempt
of the fine pick-and-drop task (``softhand.study.scenario.plan_attempt``): hover above a 1 cm cube lying at
(-0.06, 0.005, 0) m, reach, pinch it between thumb and index, lift, carry it 12 cm, lower and release
it, retreat (4 s in all). The user's 26 OpenXR joint positions are sampled at
``fps`` Hz with the user's tracker noise (0.3 mm per coordinate) and frame jitter (3 ms), rounded to
10 um, and written as an OpenXR JSON recording, ``{"hand": "right", "fps": F, "frames": [26 x 3 per
frame]}``, which ``softhand.read_tracking(path, format="auto")`` reads as OpenXR. The seed is fixed, so
the file is the same on every run on one machine (the user's grip is a numerical fit: another CPU or
numpy may move the last digits).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import softhand as sh
from softhand.study.scenario import make_task, make_user, plan_attempt, user_grip

OUT = Path(__file__).resolve().parents[1] / "assets" / "example_pinch_openxr.json"
SEED = 0
LENGTH = 0.17  # m, the demo's user
CALIBRATION = 0.4  # s of the flat open hand first (what Retargeter.calibrate wants to see)
SHAPING = 0.4  # s to shape it into the open grip above the cube


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--fps", type=float, default=30.0)
    args = parser.parse_args()
    hand = sh.load_hand()
    user = make_user(LENGTH, SEED)
    task = make_task("fine")
    rng = np.random.default_rng([SEED, round(LENGTH * 1e4)])
    grip = user_grip(hand, user, task)
    plan = plan_attempt(user, grip, task, task.cube_centre_start, np.eye(3), rng)
    start = plan.pose(0.0)
    flat = user.hand.open_pose()
    flat[:6] = start[:6]  # the open palm to calibrate on, where the attempt starts

    def pose(t: float) -> np.ndarray:
        """The user's pose at ``t`` s: the open palm, a turn into the open grip, then the attempt."""
        if t < CALIBRATION:
            return flat
        if t < CALIBRATION + SHAPING:
            u = (t - CALIBRATION) / SHAPING
            return flat + u**3 * (10.0 - 15.0 * u + 6.0 * u**2) * (start - flat)  # minimum jerk
        return plan.pose(t - CALIBRATION - SHAPING)

    duration = CALIBRATION + SHAPING + plan.duration
    dt = 1.0 / args.fps
    frames = []
    for t in np.arange(0.0, duration, dt):  # as softhand.study.scenario.tracked_frames, keeping all 26 joints
        sample = float(np.clip(t + user.frame_jitter * rng.standard_normal(), 0.0, duration))
        joints = user.hand.positions(pose(sample))
        joints = joints + user.tracker_noise * rng.standard_normal(joints.shape)
        frames.append(np.round(joints, 5).tolist())
    recording = {"hand": user.hand.side, "fps": args.fps, "frames": frames}
    text = json.dumps(recording, separators=(",", ":"))
    args.out.write_text(text + "\n", encoding="utf-8")
    back = sh.read_tracking(args.out, format="auto")
    print(f"{args.out}: {len(frames)} frames at {args.fps:g} Hz ({duration:.2f} s), {len(text) / 1e3:.1f} kB; "
          f"read back as {len(back)} frames, {sum(f.valid for f in back)} valid, hand {back[0].length * 100:.1f} cm")  # fmt: skip


if __name__ == "__main__":
    main()

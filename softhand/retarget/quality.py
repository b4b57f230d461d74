"""How closely retargeted poses follow a tracked recording, and whether they look like the user's hand.

:func:`assess` replays a recording through a :class:`~softhand.retarget.retargeter.Retargeter` and measures,
per frame: fingertip error, thumb–index gap error, how far the simulated wrist and palm sit from the
tracked ones, how far the interphalangeal angles are from the tracked hand's own
(:func:`~softhand.retarget.retargeter.tracked_joint_angles`), joints parked at a limit the tracked joint is not
near, solution-branch switches, and how far a warm-started solve is from a cold one of the same frame.
Used by ``benchmarks/retarget.py`` and the tests.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from softhand.hand.kinematics import exp_so3, log_so3
from softhand.hand.skeleton import N_ROOT_DOFS
from softhand.retarget.retargeter import DISTAL_FLEXIONS, Retargeter, tracked_joint_angles
from softhand.tracking.tracked_hand import TrackedHand

FIRST_RELEASE_WEIGHTS = dict(pinch_weight=0.0, pose_prior=0.0, shape_prior=0.0, limit_weight=0.0, temporal=1e-4,
                             root_translation=1e-2, root_rotation=1e-4, reach_tolerance=1e3, wrist_margin=1e3,
                             palm_margin=1e3)  # fmt: skip
"""``Retargeter`` arguments that give the first release's objective (the comparison of issue #16): no
pose prior, limit or root margins, pinch term or robust tip loss, the root loosely tied. Its
abduction-to-zero term is gone, and its cold frames start from the tracked pose."""
PINCH_GAP = 0.03
"""m: the tracked thumb–index distances (scaled) below which the gap error is measured."""
LIMIT_MARGIN = np.radians(10.0)
"""A joint at a limit is *parked* there when the tracked joint is farther than this from it."""
SWITCH_JUMP, SWITCH_CALM = np.radians(15.0), np.radians(5.0)
"""A branch switch: a joint moves more than SWITCH_JUMP in one frame while the tracked one moves
less than SWITCH_CALM."""


@dataclass
class FitQuality:
    """Per-frame figures of one replay (valid frames only; metres, radians, seconds)."""

    tip_error: np.ndarray  # (F, 5)
    gap_error: np.ndarray  # (G,) over frames whose scaled tracked gap < PINCH_GAP
    wrist_offset: np.ndarray  # (F,) simulated root to tracked wrist
    palm_angle: np.ndarray  # (F,) between the simulated and the tracked palm frames
    flexion_error: np.ndarray  # (F, k) PIP, DIP and thumb IP against the tracked angles
    parked: np.ndarray  # (F,) joints parked at a limit
    switches: int  # frames with a branch switch
    cold_warm: np.ndarray  # (F,) largest joint-angle difference of a warm and a cold solve
    out_of_reach: np.ndarray  # (F,) tips reported out of reach
    seconds: np.ndarray  # (F,) retarget() wall time

    def summary(self, within_reach: bool = True) -> dict:
        """Means and extremes in mm and degrees (the benchmark's and the README's columns); with
        ``within_reach`` the wrist and palm figures are over the frames whose tips were all within
        reach (a fit may move the root to reach the others), else over all frames."""
        deg = np.degrees
        reach = (self.out_of_reach == 0) | (not within_reach)
        wrist, palm = (self.wrist_offset[reach], self.palm_angle[reach]) if reach.any() else (np.full(1, np.nan),) * 2
        return {
            "tip_mm": 1e3 * self.tip_error.mean(),
            "gap_mm": 1e3 * self.gap_error.mean() if len(self.gap_error) else np.nan,
            "gap_max_mm": 1e3 * self.gap_error.max() if len(self.gap_error) else np.nan,
            "wrist_mm": 1e3 * wrist.mean(),
            "wrist_max_mm": 1e3 * wrist.max(),
            "palm_deg": deg(palm.mean()),
            "palm_max_deg": deg(palm.max()),
            "flexion_deg": deg(self.flexion_error.mean()),
            "parked_frames": int(np.count_nonzero(self.parked)),
            "switches": self.switches,
            "cold_warm_max_deg": deg(self.cold_warm.max()),
            "cold_warm_over_5": int(np.count_nonzero(self.cold_warm > np.radians(5.0))),
            "out_of_reach_frames": int(np.count_nonzero(self.out_of_reach)),
            "ms_mean": 1e3 * self.seconds.mean(),
            "ms_p95": 1e3 * np.quantile(self.seconds, 0.95),
        }


def assess(rt: Retargeter, frames: list[TrackedHand], cold: Retargeter | None = None) -> FitQuality:
    """Replay ``frames`` through ``rt`` (warm-started frame to frame) and measure the fit.

    ``cold``, a second retargeter of the same settings and scale, solves every frame from scratch
    (reset before each) for the cold/warm comparison; None skips it (zeros).
    """
    hand = rt.hand
    names = hand.dof_names
    flexion = np.array([i for i, n in enumerate(names) if n.endswith(DISTAL_FLEXIONS)])
    lo, hi = hand.dof_limits.T
    rest_frame = TrackedHand.from_pose(hand, hand.zero_pose()).palm_frame()[0]
    tips, gaps, wrist, palm, flex, parked, reach, seconds, cold_warm = [], [], [], [], [], [], [], [], []
    previous = None
    switches = 0
    for f in frames:
        start = time.perf_counter()
        q = rt.retarget(f)
        elapsed = time.perf_counter() - start
        st = rt.last_stats
        if st["held"]:
            continue
        seconds.append(elapsed)
        tracked = f if f.side == hand.side else f.mirrored()
        w = tracked.wrist
        scaled = tracked.scaled(rt.scale)
        frame, _ = scaled.palm_frame()
        want = tracked_joint_angles(hand, scaled, frame @ rest_frame.T)
        tips.append(st["fingertip_error"])
        gap = np.linalg.norm(scaled.fingertips[0] - scaled.fingertips[1])
        if gap < PINCH_GAP:
            sim_tips = hand.fingertips(q)
            gaps.append(abs(np.linalg.norm(sim_tips[0] - sim_tips[1]) - gap))
        wrist.append(np.linalg.norm(q[:3] - w))
        sim_frame = TrackedHand.from_pose(hand, q).palm_frame()[0]
        palm.append(np.linalg.norm(log_so3(sim_frame.T @ frame)))
        flex.append(np.abs(q[flexion] - want[flexion]))
        joints = slice(N_ROOT_DOFS, None)
        at_lo = (q[joints] <= lo[joints] + 1e-9) & (want[joints] > lo[joints] + LIMIT_MARGIN)
        at_hi = (q[joints] >= hi[joints] - 1e-9) & (want[joints] < hi[joints] - LIMIT_MARGIN)
        parked.append(int(np.count_nonzero(at_lo | at_hi)))
        reach.append(len(st["out_of_reach"]))
        if previous is not None:
            q_prev, want_prev = previous
            jump = np.abs(q[joints] - q_prev[joints]) > SWITCH_JUMP
            calm = np.abs(want[joints] - want_prev[joints]) < SWITCH_CALM
            switches += bool(np.any(jump & calm))
        previous = (q, want)
        if cold is not None:
            cold.reset()
            q_cold = cold.retarget(f)
            turn = np.linalg.norm(log_so3(exp_so3(q[3:6]).T @ exp_so3(q_cold[3:6])))
            cold_warm.append(max(np.abs(q[joints] - q_cold[joints]).max(), turn))
        else:
            cold_warm.append(0.0)
    return FitQuality(
        tip_error=np.array(tips),
        gap_error=np.array(gaps),
        wrist_offset=np.array(wrist),
        palm_angle=np.array(palm),
        flexion_error=np.array(flex),
        parked=np.array(parked),
        switches=switches,
        cold_warm=np.array(cold_warm),
        out_of_reach=np.array(reach),
        seconds=np.array(seconds),
    )

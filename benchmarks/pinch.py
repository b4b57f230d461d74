"""A thumb-index pinch of a 1 cm, 5 g cube: approach, close, lift 5 cm, hold 1 s, open.

    python benchmarks/pinch.py [--device cpu] [--squeeze 0.0035]

The pinch pose is solved by damped least squares on the hand's own fingertip Jacobian (fingertips of
thumb and index ``--squeeze`` metres from the cube's centre along the pinch axis). Prints the cube's
height over time, the highest lift, frame time and iterations with contact. This is the grasping
issue's acceptance scenario; today the cube slips out early in the lift (see the README).
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp

import softhand as sh

CUBE_HALF = 0.005
CUBE_CENTRE = np.array([0.0, CUBE_HALF, -0.12])
LIFT = 0.05


def pinch_ik(hand: sh.Hand, q: np.ndarray, thumb: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Move root translation, thumb and index DOFs (within limits) until the two tips reach the targets."""
    lo, hi = hand.dof_limits.T
    free = np.array([n.startswith(("root_t", "thumb", "index")) for n in hand.dof_names])
    q = q.copy()
    for _ in range(300):
        tips = hand.fingertips(q)
        r = np.concatenate([tips[0] - thumb, tips[1] - index])
        if np.abs(r).max() < 1e-5:
            break
        J = hand.fingertip_jacobian(q)
        A = np.vstack([J[0:3], J[3:6]])[:, free]
        q[free] = np.clip(q[free] + 0.5 * A.T @ np.linalg.solve(A @ A.T + 1e-5 * np.eye(6), -r), lo[free], hi[free])
    return q


def poses(hand: sh.Hand, squeeze: float) -> tuple[np.ndarray, np.ndarray]:
    """(open, pinched) poses around the cube: index half-curled, other fingers curled out of the way."""
    q = hand.zero_pose()
    names = hand.dof_names
    for name, deg in (("index_mcp_flexion", 40), ("index_pip_flexion", 45), ("index_dip_flexion", 20), ("thumb_cmc_flexion", 20)):
        q[names.index(name)] = np.radians(deg)
    for finger in ("middle", "ring", "pinky"):
        for joint, deg in (("mcp", 60), ("pip", 80), ("dip", 50)):
            q[names.index(f"{finger}_{joint}_flexion")] = np.radians(deg)
    tips = hand.fingertips(q)
    q[0:3] += CUBE_CENTRE - 0.5 * (tips[0] + tips[1])
    tips = hand.fingertips(q)
    axis = tips[1] - tips[0]
    axis[1] = 0.0
    axis /= np.linalg.norm(axis)
    pinched = pinch_ik(hand, q, CUBE_CENTRE - squeeze * axis, CUBE_CENTRE + squeeze * axis)
    opened = pinch_ik(hand, pinched, CUBE_CENTRE - 0.012 * axis, CUBE_CENTRE + 0.012 * axis)
    return opened, pinched


def target(t: float, opened: np.ndarray, pinched: np.ndarray) -> np.ndarray:
    """Hold 8 cm above (0-0.4 s), descend (-0.8 s), close (-1.1 s), lift (-1.6 s), hold (-2.6 s), open."""
    def raised(q, dy):
        q = q.copy()
        q[1] += dy
        return q

    if t < 0.4:
        return raised(opened, 0.08)
    if t < 0.8:
        return raised(opened, 0.08 * (1.0 - (t - 0.4) / 0.4))
    if t < 1.1:
        return opened + (pinched - opened) * (t - 0.8) / 0.3
    if t < 1.6:
        return raised(pinched, LIFT * (t - 1.1) / 0.5)
    if t < 2.6:
        return raised(pinched, LIFT)
    s = min(1.0, (t - 2.6) / 0.2)
    return raised(pinched + (opened - pinched) * s, LIFT)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--squeeze", type=float, default=0.0035, help="m from the cube centre to each fingertip target")
    args = parser.parse_args()
    wp.config.quiet = True
    hand = sh.load_hand()
    opened, pinched = poses(hand, args.squeeze)
    cube = sh.Box(half_extents=(CUBE_HALF,) * 3, mass=0.005, position=CUBE_CENTRE, friction=0.8)
    sim = sh.Simulator(hand, objects=[cube], device=args.device)
    start = opened.copy()  # high above, flat: the fingers curl before they come near the cube
    start[1] += 0.08
    start[6:] = 0.0
    sim.reset(start)
    heights, ms, newton_its, cg_its = [], [], [], []
    frames = int(3.3 / sim.dt)
    for f in range(frames):
        t = f * sim.dt
        sim.set_target(target(t, opened, pinched))
        sim.step()
        heights.append(sim.object_transforms()[0, 1, 3])
        if 0.8 <= t < 2.6:
            ms.append(sim.stats["seconds"] * 1e3)
            newton_its.append(sim.stats["newton_iterations"])
            cg_its.append(sim.stats["linear_iterations"])
        if f % 15 == 0:
            print(f"t {t:4.2f} s  cube height {heights[-1] * 1e3:6.1f} mm  penetration {sim.stats['max_penetration'] * 1e3:.2f} mm")
    lifted = max(heights) - CUBE_HALF
    print(f"\nhighest lift {lifted * 1e3:.1f} mm of {LIFT * 1e3:.0f} mm; final height {heights[-1] * 1e3:.1f} mm")
    print(f"with contact (0.8-2.6 s): median {np.median(ms):.1f} ms per frame, p95 {np.percentile(ms, 95):.1f} ms, "
          f"Newton {np.mean(newton_its):.1f}, CG {np.mean(cg_its):.0f} per frame")


if __name__ == "__main__":
    main()

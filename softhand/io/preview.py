"""A headless picture of a hand (matplotlib, no display needed): shaded skin, bones and fingertips."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from softhand.files import check_output_path, write_atomically
from softhand.hand.model import Hand


def check_png_path(path: str | os.PathLike, name: str) -> Path:
    """``path`` as a Path, if a PNG can be written there; errors name the argument ``name``."""
    return check_output_path(path, name, (".png",))


_LIGHT = np.array([0.35, 0.85, 0.4]) / np.linalg.norm([0.35, 0.85, 0.4])


def save_hand_picture(hand: Hand, path: str | os.PathLike, q: np.ndarray | None = None) -> None:
    """Write a PNG of ``hand`` at pose ``q`` (rest pose if None): a top view and a three-quarter view.

    The skin is drawn from the rest surface carried rigidly by the nearest bone, which is enough to
    show the shape and the skeleton; it is not the simulated skin.
    """
    path = check_png_path(path, "path")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
    except ImportError:
        raise ImportError("pictures need matplotlib: pip install 'softhand[plot]'") from None

    q = hand.zero_pose() if q is None else np.asarray(q, dtype=np.float64)
    transforms = hand.bone_transforms(q)
    verts = _rigidly_skinned(hand, transforms)
    tri = verts[hand.surface_faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    shade = 0.25 + 0.75 * np.clip(normals @ _LIGHT, 0.0, 1.0)
    colors = np.clip(np.outer(shade, [0.93, 0.72, 0.6]), 0.0, 1.0)
    joints = transforms[:, :3, 3]
    bones = np.array([[joints[p], joints[b]] for b, p in enumerate(hand.parents) if p >= 0])
    tips = hand.fingertips(q)

    # matplotlib's 3-D axes are Z-up: draw softhand's (x, y, z) as (x, -z, y).
    def view(a: np.ndarray) -> np.ndarray:
        return a[..., [0, 2, 1]] * np.array([1.0, -1.0, 1.0])

    lo, hi = verts.min(axis=0), verts.max(axis=0)
    centre, half = (lo + hi) / 2.0, (hi - lo).max() / 2.0
    fig = plt.figure(figsize=(11, 5.5))
    for i, (title, elev, azim) in enumerate([("back of the hand", 90, -90), ("three-quarter view", 25, -125)]):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        ax.add_collection3d(Poly3DCollection(view(tri), facecolors=colors, edgecolor=(0.4, 0.3, 0.25, 0.15), linewidths=0.2))
        if i == 1:
            ax.add_collection3d(Line3DCollection(view(bones), colors="navy", linewidths=2))
        ax.scatter(*view(tips).T, color="crimson", s=12, depthshade=False)
        c = view(centre)
        ax.set_xlim(c[0] - half, c[0] + half)
        ax.set_ylim(c[1] - half, c[1] + half)
        ax.set_zlim(c[2] - half, c[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_axis_off()
        ax.set_title(title)
    s = hand.summary()
    fig.suptitle(
        f"softhand {s['side']} hand, {s['length_m'] * 100:.1f} cm, {s['tets']} tets, "
        f"{s['volume_m3'] * 1e6:.0f} cm$^3$ (red: fingertips)"
    )
    fig.tight_layout()
    try:
        write_atomically(path, lambda tmp: fig.savefig(tmp, dpi=90, format="png"))
    finally:
        plt.close(fig)


def _rigidly_skinned(hand: Hand, transforms: np.ndarray) -> np.ndarray:
    """Rest vertices moved with the bone whose axis is nearest (a preview, not a simulation)."""
    rest = hand.rest_vertices
    starts = hand.joint_positions
    ends = hand.bone_ends
    seg = ends - starts
    t = np.clip(np.einsum("bj,nbj->nb", seg, rest[:, None, :] - starts[None]) / np.einsum("bj,bj->b", seg, seg), 0.0, 1.0)
    closest = starts[None] + t[..., None] * seg[None]
    owner = np.argmin(np.linalg.norm(rest[:, None, :] - closest, axis=2), axis=1)
    local = rest - starts[owner]
    return np.einsum("nij,nj->ni", transforms[owner, :3, :3], local) + transforms[owner, :3, 3]


def save_replay_plot(
    path: str | os.PathLike,
    times: np.ndarray,
    fingertip_error: np.ndarray,
    pinch_tracked: np.ndarray,
    pinch_target: np.ndarray,
    pinch_simulated: np.ndarray,
) -> None:
    """Write a PNG of a replay over time (s): the retargeting's fingertip error per tip (m; (F, 5),
    thumb..pinky) and the thumb–index tip distance (m; (F,) each) of the scaled tracked hand, of the
    target pose and of the simulated hand."""
    path = check_png_path(path, "path")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError("plots need matplotlib: pip install 'softhand[plot]'") from None
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k, name in enumerate(("thumb", "index", "middle", "ring", "pinky")):
        top.plot(times, np.asarray(fingertip_error)[:, k] * 1e3, label=name, lw=1)
    top.set_ylabel("fingertip error (mm)")
    top.set_title("retargeting: simulated target tip to scaled tracked tip")
    top.legend(ncol=5, fontsize=8)
    for values, label in ((pinch_tracked, "tracked (scaled)"), (pinch_target, "target pose"), (pinch_simulated, "simulated hand")):
        bottom.plot(times, np.asarray(values) * 1e3, label=label, lw=1)
    bottom.set_ylabel("thumb–index distance (mm)")
    bottom.set_xlabel("time (s)")
    bottom.legend(fontsize=8)
    fig.tight_layout()
    try:
        write_atomically(path, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    finally:
        plt.close(fig)

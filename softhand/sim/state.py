"""``State``: a host copy of everything a simulation carries from one frame to the next.

The device state (:class:`~softhand.sim.step_state.StepState`: node and body positions and velocities,
this frame's and the last's, the contacts' lagged data and the last frame's contact figures, which
decide how the next frame starts) and the control in force (the bone targets of
:meth:`~softhand.sim.simulator.Simulator.set_target`), with the frame count and the last target's root.
``Simulator.set_state(sim.get_state())`` on a simulator of the same hand, objects and settings continues
bit for bit where the copy was taken.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from softhand.checks import file_path
from softhand.files import check_output_path, write_atomically

STATE_FORMAT_VERSION = 2
"""2: the state of a step that reads one state and writes another (no previous-frame copies, no spring targets)."""


@dataclass
class State:
    """A simulation's dynamic state on the host (numpy), from :meth:`Simulator.get_state`.

    Args:
        frame: the frames stepped when it was taken.
        arrays: name -> values of every array the step carries over (m, m/s, N, as the solver holds them).
        target_root: (3,) m, the root of the last target (decides when a jumped target re-places the hand).
        replace_at: (4, 4) a pending re-placement of the hand's root frame, or None.
    """

    frame: int
    arrays: dict[str, np.ndarray]
    target_root: np.ndarray
    replace_at: np.ndarray | None = field(default=None)

    def copy(self) -> "State":
        """A deep copy."""
        return State(self.frame, {k: v.copy() for k, v in self.arrays.items()}, self.target_root.copy(),
                     None if self.replace_at is None else self.replace_at.copy())  # fmt: skip

    def save(self, path: str | os.PathLike) -> None:
        """Write the state to ``path`` (``.npz``) atomically."""
        path = check_output_path(path, "path", (".npz",))
        content = {f"array/{k}": v for k, v in self.arrays.items()}
        content.update(format_version=np.int64(STATE_FORMAT_VERSION), frame=np.int64(self.frame), target_root=self.target_root)
        if self.replace_at is not None:
            content["replace_at"] = self.replace_at
        write_atomically(path, lambda tmp: np.savez(tmp, **content))

    @classmethod
    def load(cls, path: str | os.PathLike) -> "State":
        """Read a state written by :meth:`save`; a file that is not one is a ``ValueError`` naming it."""
        p = file_path("path", path)
        if not p.is_file():
            raise FileNotFoundError(f"path: no state file at {str(p)!r}")
        try:
            with np.load(p, allow_pickle=False) as data:
                content = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError) as e:
            raise ValueError(f"path: {str(p)!r} is not a softhand state file ({' '.join(str(e).split())[:120]})") from None
        if int(content.get("format_version", -1)) != STATE_FORMAT_VERSION or "frame" not in content or "target_root" not in content:
            raise ValueError(f"path: {str(p)!r} is not a softhand state file of format version {STATE_FORMAT_VERSION}")
        arrays = {k.split("/", 1)[1]: v for k, v in content.items() if k.startswith("array/")}
        return cls(int(content["frame"]), arrays, content["target_root"], content.get("replace_at"))

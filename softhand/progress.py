"""Progress of the long jobs that are not loops over frames: a tqdm bar over named stages (on stderr)."""

from __future__ import annotations

import sys

from tqdm import tqdm


class StageBar:
    """A context manager and callable: ``bar("meshing the skin")`` closes the stage before it and
    names the next one; the bar shows the stages done, the current one and the time taken.

    Args:
        name: the job, shown before the stage.
        stages: how many stages the job reports (the bar's total), or None if unknown.
        enabled: False for no output at all.
    """

    def __init__(self, name: str, stages: int | None = None, enabled: bool = True) -> None:
        self._bar = tqdm(total=stages, desc=name, unit="stage", file=sys.stderr, disable=not enabled,
                         bar_format="{desc}: {n_fmt}/{total_fmt} stages [{elapsed}]{postfix}")  # fmt: skip
        self._started = False

    def __call__(self, stage: str) -> None:
        if self._started:
            self._bar.update()
        self._started = True
        self._bar.set_postfix_str(stage)

    def __enter__(self) -> "StageBar":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._started and exc_type is None:
            self._bar.update()
        self._bar.close()

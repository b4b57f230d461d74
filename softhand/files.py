"""Output files: checking where one can be written, and writing it atomically."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

from .checks import file_path


def check_output_path(path: str | os.PathLike, name: str, suffixes: Sequence[str]) -> Path:
    """``path`` as a Path if a file ending in one of ``suffixes`` can be written there; the errors
    name the argument ``name``."""
    p = file_path(name, path)
    if p.suffix.lower() not in suffixes:
        raise ValueError(f"{name} must end in {' or '.join(suffixes)}, got {str(p)!r}")
    if p.is_dir():
        raise ValueError(f"{name} {str(p)!r} is a directory")
    if not p.parent.is_dir():
        raise FileNotFoundError(f"{name}: directory {str(p.parent)!r} does not exist")
    if not os.access(p.parent, os.W_OK):
        raise PermissionError(f"{name}: directory {str(p.parent)!r} is not writable")
    return p


def write_atomically(path: str | os.PathLike, write: Callable[[Path], object]) -> None:
    """``write(temporary)`` to a file beside ``path`` (same suffix, so writers that go by it still
    work), then rename it to ``path``: a failure leaves neither a half-written file nor the temporary."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise

"""Output files: checking where one can be written, and writing it atomically."""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from softhand.checks import file_path


def check_output_path(path: str | os.PathLike, name: str, suffixes: Sequence[str], needed_bytes: int = 0) -> Path:
    """``path`` as a Path if a file ending in one of ``suffixes`` can be written there (tried: a file
    is created in its folder and removed, which catches read-only and virtual file systems that
    permissions alone don't show) with ``needed_bytes`` free; the errors name the argument ``name``."""
    p = file_path(name, path)
    if p.suffix.lower() not in suffixes:
        raise ValueError(f"{name} must end in {' or '.join(suffixes)}, got {str(p)!r}")
    if p.is_dir():
        raise ValueError(f"{name} {str(p)!r} is a directory")
    if not p.parent.is_dir():
        raise FileNotFoundError(f"{name}: directory {str(p.parent)!r} does not exist")
    if not os.access(p.parent, os.W_OK):
        raise PermissionError(f"{name}: directory {str(p.parent)!r} is not writable")
    try:
        fd, probe = tempfile.mkstemp(dir=p.parent, prefix=".softhand-check-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise PermissionError(f"{name}: cannot write in {str(p.parent)!r} ({e.strerror})") from None
    require_free_space(p.parent, needed_bytes, name)
    return p


def require_free_space(folder: Path, needed_bytes: int, what: str, then: str = "") -> None:
    """An ``OSError`` (ENOSPC) ``<what>: X MB free in <folder>, Y MB needed<then>`` unless ``folder``'s
    file system has ``needed_bytes`` free."""
    free = shutil.disk_usage(folder).free
    if free < needed_bytes:
        raise OSError(errno.ENOSPC, f"{what}: {free / 1e6:.1f} MB free in {str(folder)!r}, {needed_bytes / 1e6:.1f} MB needed{then}")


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

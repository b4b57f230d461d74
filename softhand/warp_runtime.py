"""Starting Warp without the noise: its banner and module-load lines, and its note that a machine has no
CUDA driver (printed by Warp's native library, not through Python's logging)."""

from __future__ import annotations

import os
import sys
import tempfile

NO_DRIVER_NOTE = "Could not find or load the NVIDIA CUDA driver"


def init_warp(verbose: bool = False) -> None:
    """Initialise Warp; unless ``verbose``, at log level WARNING and without the no-CUDA-driver note
    (anything else Warp's native code prints while starting still reaches stderr)."""
    import warp as wp

    if verbose:
        wp.config.log_level = wp.LOG_INFO
        wp.init()
        return
    wp.config.log_level = wp.LOG_WARNING
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as captured:
        os.dup2(captured.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        lines = captured.read().decode(errors="replace").splitlines()
    for line in lines:
        if NO_DRIVER_NOTE not in line:
            print(line, file=sys.stderr)

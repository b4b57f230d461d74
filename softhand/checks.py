"""Argument checks shared by the public constructors: each returns the value in its canonical type or
raises a ``ValueError`` that names the argument."""

from __future__ import annotations

import numbers
import os
from pathlib import Path

import numpy as np
import warp as wp


def number(name: str, value, *, minimum: float | None = None, positive: bool = False) -> float:
    """``value`` as a finite float; ``positive`` asks for > 0, ``minimum`` for >= minimum. Booleans,
    strings, None and sequences are refused (``True`` is not a 1 s time step)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if positive and v <= 0.0:
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be at least {minimum:g}, got {value!r}")
    return v


def integer(name: str, value, *, minimum: int = 1) -> int:
    """``value`` as an int >= ``minimum``; refuses booleans and non-integral numbers (2.7, inf)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be at least {minimum}, got {value!r}")
    return int(value)


def float_array(name: str, value, shape: tuple[int, ...] | None = None, *, finite: bool = True) -> np.ndarray:
    """``value`` as a new float64 array of ``shape`` (any shape if None), with finite entries unless
    ``finite`` is False (tracked joints use NaN for tracking loss). Boolean and complex arrays are
    refused."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise ValueError(f"{name} must be an array of numbers, got {type(value).__name__}")
    kind = np.asarray(value).dtype.kind if not isinstance(value, np.ndarray) else value.dtype.kind
    if kind in "bc":  # numpy would turn True into 1.0 and drop an imaginary part with a warning
        raise ValueError(f"{name} must be an array of real numbers, got a {'boolean' if kind == 'b' else 'complex'} array")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {value!r}") from None
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (it contains NaN or inf)")
    return arr


def vector3(name: str, value, *, positive: bool = False) -> np.ndarray:
    """``value`` as a (3,) float64 array of finite numbers (all > 0 if ``positive``)."""
    try:
        arr = float_array(name, value).reshape(-1)
    except ValueError:
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}") from None
    if arr.shape != (3,):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    if positive and np.any(arr <= 0.0):
        raise ValueError(f"{name} must be positive, got {value!r}")
    return arr


def file_path(name: str, value) -> Path:
    """``value`` (a str or os.PathLike) as a Path."""
    if not isinstance(value, (str, os.PathLike)):
        raise ValueError(f"{name} must be a file path (str or os.PathLike), got {type(value).__name__}")
    return Path(value)


def warp_device(name: str, value) -> wp.context.Device:
    """``value`` (``"cpu"``, ``"cuda"``, ``"cuda:1"`` or a Warp device) as a Warp device; a device this
    machine lacks is a ``ValueError`` naming the argument (Warp raises a RuntimeError for ``"cuda"``
    without a driver; asking Warp for CUDA there also prints CUDA errors, so that case is checked first)."""
    if isinstance(value, str) and value.startswith("cuda") and not wp.is_cuda_available():
        raise ValueError(f"{name} {value!r} is not available here (this machine has no CUDA driver or GPU)")
    try:
        return wp.get_device(value)
    except (RuntimeError, ValueError) as e:
        raise ValueError(f"{name} {value!r} is not available here ({e})") from None

"""Argument checks shared by the direction-set modules (one-line :class:`InputError` messages)."""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError

__all__ = ["check_choice", "frozen", "index_rows", "unit_rows"]


def check_choice(value, choices: tuple, what: str) -> None:
    """Raise :class:`InputError` unless ``value`` is one of ``choices`` (``what`` names it)."""
    if value not in choices:
        raise InputError(f"unknown {what} {value!r}; use one of {', '.join(choices)}")


def unit_rows(v, what: str) -> np.ndarray:
    """``v`` as an (N, 3) float64 array of unit vectors, or :class:`InputError` naming ``what``."""
    v = np.asarray(v, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"{what} must have shape (N, 3), got {v.shape}")
    if not np.all(np.abs(np.linalg.norm(v, axis=1) - 1.0) < 1e-9):
        raise InputError(f"{what} must be finite unit vectors")
    return v


def index_rows(f, n: int, what: str) -> np.ndarray:
    """``f`` as an (F, 3) int32 array of indices in [0, n), or :class:`InputError` naming ``what``."""
    f = np.asarray(f)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise InputError(f"{what} must be an (F, 3) integer array, got {f.dtype} {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= n):
        raise InputError(f"{what} index out of range [0, {n})")
    return f.astype(np.int32)


def frozen(a: np.ndarray) -> np.ndarray:
    """A read-only copy of ``a`` (same dtype and shape)."""
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a

"""Weave patterns (thesis 3.2): 0/1 interlacing matrices, 1 = warp over weft.

Row r of a pattern is the weft at index r along y, column c the warp at
index c along x; one pattern is exactly one repeat of the weave.
"""

from __future__ import annotations

import math
import re
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.schema import Rule, coerce, describe, did_you_mean, is_int


def validate_pattern(pattern) -> np.ndarray:
    """Check an interlacing matrix.

    Parameters
    ----------
    pattern : array_like
        Rectangular, non-empty matrix of 0/1 (nested lists or an array).

    Returns
    -------
    numpy.ndarray
        ``(R, C)`` int8; ``R`` wefts along y, ``C`` warps along x.

    Raises
    ------
    InputError
        Not 2-D, empty, ragged, or an entry other than 0/1.
    """
    value, problems = coerce(Rule("matrix01"), pattern)
    if problems:
        raise InputError("; ".join(f"weave pattern{sub}: {msg}" for sub, msg in problems))
    return np.array(value, dtype=np.int8)


def _positive_int(name: str, v, low: int = 1) -> int:
    if not is_int(v) or int(v) < low:
        raise InputError(f"{name} must be an integer >= {low}, got {describe(v)}")
    return int(v)


def plain() -> np.ndarray:
    """Plain (tabby) weave: ``[[1, 0], [0, 1]]``, int8 ``(2, 2)``."""
    return np.array([[1, 0], [0, 1]], dtype=np.int8)


def twill(n: int, m: int) -> np.ndarray:
    """An n/m twill: each warp goes over ``n`` wefts, then under ``m``.

    Each row is the previous one shifted by one warp towards +x
    (``P[r + 1] == np.roll(P[r], 1)``), which draws the twill diagonal.

    Returns
    -------
    numpy.ndarray
        int8 ``(n + m, n + m)``.
    """
    n, m = _positive_int("twill n", n), _positive_int("twill m", m)
    k = n + m
    r, c = np.indices((k, k))
    return ((c - r) % k < n).astype(np.int8)


def _satin_step(n: int) -> Optional[int]:
    for s in range(2, n - 1):
        if math.gcd(s, n) == 1:
            return s
    return None


def satin(n: int, step: Optional[int] = None, *, warp_faced: bool = False) -> np.ndarray:
    """A regular n-end satin.

    Weft-faced by default (long weft floats, thesis 3.2): in each row exactly
    one warp passes over the weft (``P[r, (r * step) % n] == 1``), so every
    row and every column holds a single 1 and no two are adjacent diagonally.

    Parameters
    ----------
    n : int
        Ends per repeat, >= 5 (no regular satin exists for 4 or 6).
    step : int, optional
        The move number: 2 <= step <= n - 2, coprime with ``n``; default the
        smallest such.
    warp_faced : bool
        Invert the matrix (long warp floats).

    Returns
    -------
    numpy.ndarray
        int8 ``(n, n)``.
    """
    n = _positive_int("satin n", n, 5)
    if step is None:
        step = _satin_step(n)
        if step is None:
            raise InputError(f"there is no regular satin with {n} ends (try 5, 7 or 8)")
    step = _positive_int("satin step", step, 2)
    if step > n - 2 or math.gcd(step, n) != 1:
        raise InputError(f"satin step must be in 2..{n - 2} and coprime with {n}, got {step}")
    p = np.zeros((n, n), dtype=np.int8)
    rows = np.arange(n)
    p[rows, (rows * step) % n] = 1
    return (1 - p).astype(np.int8) if warp_faced else p


def basket(n: int) -> np.ndarray:
    """Basket weave: plain weave of groups of ``n`` yarns, int8 ``(2n, 2n)``; ``basket(1) == plain()``."""
    n = _positive_int("basket n", n)
    r, c = np.indices((2 * n, 2 * n))
    return ((r // n + c // n) % 2 == 0).astype(np.int8)


_SPEC = re.compile(r"^\s*([a-z]+)\s*(?:(\d+)\s*(?:/\s*(\d+))?)?\s*$", re.IGNORECASE)
_SPEC_HELP = "'plain', 'twill N/M', 'satin N' or 'satin N/STEP', 'basket N'"


def pattern_from_spec(spec: str) -> np.ndarray:
    """A pattern matrix from a name: ``"plain"``, ``"twill 2/2"``, ``"satin 5"``, ``"satin 8/3"``, ``"basket 2"``.

    ``"twill N"`` means ``N/N``.

    Returns
    -------
    numpy.ndarray
        int8 ``(R, C)``.

    Raises
    ------
    InputError
        An unknown name or bad numbers.
    """
    m = _SPEC.match(spec) if isinstance(spec, str) else None
    if not m:
        raise InputError(f"unknown weave pattern {spec!r}; expected a 0/1 matrix or {_SPEC_HELP}")
    kind, a, b = m.group(1).lower(), m.group(2), m.group(3)
    a = int(a) if a is not None else None
    b = int(b) if b is not None else None
    if kind == "plain" and a is None:
        return plain()
    if kind == "twill" and a is not None:
        return twill(a, a if b is None else b)
    if kind == "satin" and a is not None:
        return satin(a, b)
    if kind == "basket" and a is not None and b is None:
        return basket(a)
    hint = did_you_mean(kind, ("plain", "twill", "satin", "basket"))
    raise InputError(f"unknown weave pattern {spec!r}{hint}; expected a 0/1 matrix or {_SPEC_HELP}")

"""Mip-level groups of sampling points (thesis 8.4.1).

Level k groups 2^k × 2^k neighbouring points of the R×R grid: 32² points
give levels of 32², 16², 8², 4², 2² and 1² entries, 1365 in all. A group is
fitted from all the radiance samples of its points with the group's
averaged normal. In the group's one frame every member's sample of a
(view, light) pair has the same l′ and v′, so the least-squares cost over
all member samples is

    Σ_p (r_p − m)² = Σ_p (r_p − r̄)² + n·(r̄ − m)²,

n times the cost against the group mean r̄ plus a constant: fitting the
box-filtered samples with weight n *is* fitting all of them, at the cost of
one point, and the constant (the spread inside the group) enters the level's
RMSE against the acquired samples exactly (:func:`within_group`). So the work
per level shrinks with the entries instead of staying equal, as it did for
the thesis.
"""

from __future__ import annotations

import numpy as np

from .model import level_count


def group(values: np.ndarray, *, reduce: str = "mean") -> np.ndarray:
    """2×2 groups of the two leading (row, column) axes: the next coarser level.

    Parameters
    ----------
    values : (R,R,...) array
        R even.
    reduce : {"mean", "sum"}

    Returns
    -------
    (R/2,R/2,...) array of the same dtype (float64 sums for ``"sum"``)
    """
    v = np.asarray(values)
    r = v.shape[0]
    blocks = v.reshape((r // 2, 2, r // 2, 2) + v.shape[2:])
    if reduce == "sum":
        return blocks.sum(axis=(1, 3), dtype=np.float64)
    return blocks.mean(axis=(1, 3), dtype=np.float64).astype(v.dtype)


def pyramid(values: np.ndarray, *, reduce: str = "mean"):
    """Every level of ``values`` from R×R down to 1×1 (R a power of two).

    Yields
    ------
    (R_k,R_k,...) array, k = 0, 1, … log2 R
    """
    v = np.asarray(values)
    for k in range(level_count(v.shape[0])):
        yield v
        if v.shape[0] > 1:
            v = group(v, reduce=reduce)


def within_group(sum_sq: float, level_values: np.ndarray, members: int) -> float:
    """Σ over the level-0 samples of (r − group mean)²: the part of a level's error no fit can remove.

    Parameters
    ----------
    sum_sq : float
        Σ r² over every level-0 sample.
    level_values : (R_k,R_k,...) float
        The group means of level k (same samples per entry).
    members : int
        Points per group, 4^k.

    Returns
    -------
    float, ≥ 0
    """
    g = float(np.sum(np.square(level_values, dtype=np.float64)))
    return max(0.0, float(sum_sq) - members * g)

"""A limited-memory BFGS minimiser in numpy (no scipy: Blender ships numpy only).

The energy may be infinite (touching yarns): the backtracking line search
only accepts finite energies that satisfy the Armijo condition, so every
accepted iterate has a lower energy than the one before and no yarn ever
passes through another. A step is also capped so that no node moves more
than ``max_step``; the caller's neighbour list stays valid that way.
Reductions use ``np.einsum`` and ``np.sum`` (numpy's own loops, no BLAS
threads), so a run gives the same bytes every time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from ...core.progress import report

__all__ = ["Minimum", "lbfgs"]

_MEMORY = 16
_ARMIJO = 1e-4
_BACKTRACK = 0.5
_MAX_BACKTRACKS = 40


@dataclass(frozen=True, eq=False)
class Minimum:
    """What :func:`lbfgs` found.

    Attributes
    ----------
    x : ndarray
        Last accepted iterate (the shape of ``x0``).
    energies : (K+1,) float64
        Energy at the start and after every accepted iteration (strictly
        decreasing, or equal at a stall).
    force : float
        Largest node force ``max |∇E|`` at ``x``.
    converged : bool
        Whether the force fell below the tolerance.
    iterations : int
    """

    x: np.ndarray
    energies: np.ndarray
    force: float
    converged: bool
    iterations: int


def _dot(a, b) -> float:
    return float(np.einsum("ij,ij->", a, b))


def _row_moves(d) -> float:
    return float(np.max(np.sqrt(np.sum(d * d, axis=1))))


def lbfgs(fun: Callable, x0, *, tolerance: float, max_iterations: int, max_step: float,
          on_step: Optional[Callable] = None, progress=None, move: Callable = _row_moves) -> Minimum:
    """Minimise ``fun`` from ``x0``.

    Parameters
    ----------
    fun : callable
        ``fun(x, gradient=True) -> (energy, gradient)``; the energy may be
        ``inf`` (then the gradient is ignored).
    x0 : (N,3) float64
        Start; must have a finite energy (any array shape ``move`` understands).
    tolerance : float
        Stop when ``max |∇E| <= tolerance``.
    max_iterations : int
    max_step : float
        Largest move of a node in one iteration.
    on_step : callable or None
        ``on_step(x)`` after every accepted iteration (e.g. to rebuild a
        neighbour list); it must not change ``fun``'s values.
    progress : callable or None
        ``(fraction, message)``.
    move : callable
        ``move(d)``: how far a step ``d`` moves (default: the largest row norm).

    Returns
    -------
    Minimum
    """
    x = np.array(x0, dtype=np.float64)
    f, g = fun(x)
    if not np.isfinite(f):
        raise ValueError("lbfgs: the start has an infinite energy")
    energies = [f]
    S, Y = [], []
    converged = False
    it = 0
    for it in range(1, max_iterations + 1):
        gmax = float(np.max(np.abs(g)))
        if gmax <= tolerance:
            converged = True
            it -= 1
            break
        # Two-loop recursion.
        q = g.copy()
        alphas = []
        for s, y in zip(reversed(S), reversed(Y)):
            rho = 1.0 / _dot(y, s)
            alpha = rho * _dot(s, q)
            q -= alpha * y
            alphas.append((rho, alpha))
        if S:
            q *= _dot(S[-1], Y[-1]) / _dot(Y[-1], Y[-1])
        else:
            q *= max_step / max(gmax, 1e-300)
        for (s, y), (rho, alpha) in zip(zip(S, Y), reversed(alphas)):
            beta = rho * _dot(y, q)
            q += (alpha - beta) * s
        d = -q
        slope = _dot(g, d)
        if slope >= 0:  # not a descent direction: restart from steepest descent
            S, Y = [], []
            d = -g * (max_step / max(gmax, 1e-300))
            slope = _dot(g, d)
        t = min(1.0, max_step / max(move(d), 1e-300))
        accepted = False
        for _ in range(_MAX_BACKTRACKS):
            xn = x + t * d
            fn, gn = fun(xn)
            if np.isfinite(fn) and fn <= f + _ARMIJO * t * slope:
                accepted = True
                break
            t *= _BACKTRACK
        if not accepted:
            break
        s, y = xn - x, gn - g
        if _dot(s, y) > 1e-12 * _dot(s, s) * max(1.0, gmax):
            S.append(s)
            Y.append(y)
            if len(S) > _MEMORY:
                S.pop(0)
                Y.pop(0)
        stalled = f - fn <= 1e-15 * abs(f)
        x, f, g = xn, fn, gn
        energies.append(f)
        if on_step is not None:
            on_step(x)
        if progress is not None and it % 10 == 0:
            report(progress, it / max_iterations, f"relax: iteration {it}, energy {f:.6g}")
        if stalled:
            break
    gmax = float(np.max(np.abs(g)))
    return Minimum(x, np.array(energies), gmax, converged or gmax <= tolerance, it)

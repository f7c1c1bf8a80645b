"""Batched, projected Levenberg–Marquardt fit of the Lafortune lobes (thesis 8.4, [Press92]).

All points of a level and their three colour channels are solved together:
the residuals, Jacobians and normal equations of every (point, channel)
problem are numpy arrays with the problems on the leading axes, and one
``np.linalg.solve`` takes a step for all of them. Each problem has its own
damping λ (Marquardt's scaling by the diagonal of JᵀJ), accepts or rejects
its own step, and stops on its own (relative decrease of the cost below
``tol``, or λ past its cap); points whose three channels have stopped leave
the working set, so late iterations cost only what is still moving. After
every step the constraints are restored (:func:`~precompute.fitting.lafortune.project`:
ρ ≥ 0, 1 ≤ N, bounded C; the lobe base is clamped at 0 inside the model,
so the BRDF is never negative). Points are processed in chunks sized to a
memory budget for the Jacobians; the chunk loop is the only Python loop.

The model fitted is T(v) · l′_z · (ρ + Σ lobes) with T fixed (the table
step, :mod:`precompute.fitting.table`, alternates with this one).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import lafortune

#: Bytes the Jacobians of one chunk of points may take.
CHUNK_BYTES = 64 * 2 ** 20
#: Damping at the start, its factors on an accepted / rejected step, and the cap that stops a problem.
LAMBDA_START, LAMBDA_DOWN, LAMBDA_UP, LAMBDA_MAX = 1e-2, 0.3, 6.0, 1e8


@dataclass(frozen=True)
class LMResult:
    """What :func:`fit_lobes` returns.

    Attributes
    ----------
    theta : (P,C,K) float32
        Fitted parameters.
    iterations : (P,) int64
        Steps taken per point (the most of its channels).
    cost : (P,C) float64
        Final sum of squared residuals per problem.
    """

    theta: np.ndarray
    iterations: np.ndarray
    cost: np.ndarray


def fit_lobes(theta: np.ndarray, table: np.ndarray, a: np.ndarray, lz: np.ndarray, data: np.ndarray, *,
              max_iter: int = 60, tol: float = 1e-7, chunk_bytes: int = CHUNK_BYTES,
              threads: Optional[int] = None) -> LMResult:
    """Fit the lobe parameters of every (point, channel) problem with T fixed.

    Parameters
    ----------
    theta : (P,C,K) float
        Starting parameters (:func:`~precompute.fitting.lafortune.initial`).
    table : (P,C,S) float
        T(v) of each sample's view, per channel.
    a : (P,S,3) float32
        Products l′⊙v′ per sample (:func:`~precompute.fitting.lafortune.lobe_inputs`).
    lz : (P,S) float32
        Clamped cosines l′_z.
    data : (P,C,S) float
        Radiance samples for a light of irradiance 1.
    max_iter : int
        Steps per problem at most.
    tol : float
        Relative decrease of the cost below which an accepted step ends a problem.
    chunk_bytes : int
        Memory budget of the Jacobians of one chunk.
    threads : int, optional
        Chunks solved at the same time (numpy releases the GIL in its
        array loops); default: the machine's cores, at most 4.

    Returns
    -------
    LMResult
    """
    th = np.array(theta, np.float32, copy=True)
    p, c, k = th.shape
    s = a.shape[1]
    iters = np.zeros(p, np.int64)
    cost = np.zeros((p, c), np.float64)
    n_th = max(1, int(threads or min(4, os.cpu_count() or 1)))
    step = max(1, int(chunk_bytes // max(1, c * k * s * 4 * n_th)))
    step = max(1, min(step, -(-p // n_th)))

    def run(lo):
        sl = slice(lo, min(p, lo + step))
        lzt = np.asarray(table[sl], np.float32) * np.asarray(lz[sl], np.float32)[:, None, :]
        th[sl], iters[sl], cost[sl] = _fit_chunk(th[sl], lzt, a[sl], np.asarray(data[sl], np.float32),
                                                 max_iter, tol)

    starts = range(0, p, step)
    if n_th == 1 or len(starts) == 1:
        for lo in starts:
            run(lo)
    else:
        with ThreadPoolExecutor(max_workers=n_th) as pool:
            list(pool.map(run, starts))
    return LMResult(th, iters, cost)


def _normal_equations(th, lzt, a, d):
    """JᵀJ (n,C,K,K) and Jᵀr (n,C,K) in float64, and the cost (n,C), at θ (the Jacobian is not kept)."""
    val, jac = lafortune.value_and_jacobian(th, a, lzt)
    val -= d
    n, c, k, s = jac.shape
    flat = jac.reshape(n * c, k, s)
    hess = np.matmul(flat, flat.transpose(0, 2, 1)).reshape(n, c, k, k).astype(np.float64)
    grad = np.matmul(flat, val.reshape(n * c, s, 1)).reshape(n, c, k).astype(np.float64)
    return hess, grad, np.einsum("pcs,pcs->pc", val, val, dtype=np.float64)


def _fit_chunk(th, lzt, a, d, max_iter, tol):
    p, c, k = th.shape
    iters = np.zeros(p, np.int64)
    idx = np.arange(p)  # points still in the working set, and their arrays below
    active = np.ones((p, c), bool)
    lam = np.full((p, c), LAMBDA_START)
    cur = th.copy()
    hess, grad, cost = _normal_equations(cur, lzt, a, d)
    final_cost = cost.copy()
    eye = np.eye(k, dtype=np.float64)
    for _ in range(int(max_iter)):
        if not len(idx):
            break
        dg = np.diagonal(hess, axis1=-2, axis2=-1)
        floor = 1e-9 * dg.max(axis=-1, keepdims=True) + 1e-30
        damp = lam[..., None] * (dg + floor)
        delta = -np.linalg.solve(hess + damp[..., None] * eye, grad[..., None])[..., 0]
        trial = lafortune.project(cur + delta.astype(np.float32))
        # A rejected step leaves θ, JᵀJ and Jᵀr as they were: only its damping changes.
        h_n, g_n, cost_n = _normal_equations(trial, lzt, a, d)
        ok = (cost_n < cost) & active & np.isfinite(cost_n)
        gain = (cost - cost_n) / np.maximum(cost, 1e-300)
        hess = np.where(ok[..., None, None], h_n, hess)
        grad = np.where(ok[..., None], g_n, grad)
        cur = np.where(ok[..., None], trial, cur)
        cost = np.where(ok, cost_n, cost)
        lam = np.where(ok, lam * LAMBDA_DOWN, lam * LAMBDA_UP)
        iters[idx] += np.any(active, axis=1)
        active &= ~((ok & (gain < tol)) | (lam > LAMBDA_MAX) | (cost <= 1e-30))
        th[idx] = cur
        final_cost[idx] = cost
        keep = np.any(active, axis=1)
        if not np.all(keep):
            idx, hess, grad, cost, cur, lam, active = (x[keep] for x in (idx, hess, grad, cost, cur, lam, active))
            lzt, a, d = lzt[keep], a[keep], d[keep]
    return th, iters, final_cost

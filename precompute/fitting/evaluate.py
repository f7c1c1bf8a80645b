"""Reading a fitted SVBRDF back: the same quantity as :func:`precompute.measure.btf.sample`.

``evaluate(svbrdf, uv, light, view, level)`` gives, per query, the
premultiplied RGB in 1/sr without cos θ_l and the coverage alpha, so

    RGB = T_rgb(v) · l′_z · (ρ + Σ lobes) / l_z,    A = T_a(v),

with T(v) interpolated barycentrically between the three stored views
around v (as a renderer interpolates the table, continuous in v: no
popping) and l′, v′ in the entry's frame. A fractional ``level`` blends
the two nearest fitted levels linearly (what a renderer's level of detail
does); ``interpolation="linear"`` blends the models of the four entries
around ``uv`` (periodic), ``"closest"`` reads the entry whose cell holds it.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from ..core.texels import bilinear_taps
from . import lafortune
from .model import SVBRDF, SVBRDFLevel

#: Ways to read the entries around a tile coordinate.
INTERPOLATIONS = ("closest", "linear")


def evaluate(svbrdf: SVBRDF, uv, light, view, level=0, *, interpolation: str = "closest") -> np.ndarray:
    """Premultiplied RGB (1/sr, without cos θ_l) and alpha of the SVBRDF at tile coordinates.

    Parameters
    ----------
    svbrdf : SVBRDF
    uv : (...,2) float
        Tile coordinates (u, v), wrapped periodically.
    light, view : (3,) or (...,3) float
        Directions toward the light and the viewer in the tile frame
        (normalized here); ``uv``, ``light``, ``view`` and ``level``
        broadcast against each other.
    level : float or (...,) float
        Mip level, 0 the finest; fractions blend the two nearest levels,
        clamped to the stored ones.
    interpolation : {"closest", "linear"}

    Returns
    -------
    (...,4) float32
        The broadcast shape; RGB premultiplied by alpha, A = coverage; 0 for a light or a view
        below the tile (z ≤ 0).
    """
    if interpolation not in INTERPOLATIONS:
        raise InputError(f"unknown interpolation {interpolation!r}; use {' or '.join(INTERPOLATIONS)}")
    uv = np.asarray(uv, dtype=np.float64)
    if uv.ndim == 0 or uv.shape[-1] != 2 or not np.all(np.isfinite(uv)):
        raise InputError("SVBRDF uv must be finite (..., 2) coordinates")
    light = np.asarray(light, dtype=np.float64)
    view = np.asarray(view, dtype=np.float64)
    level = np.asarray(level, dtype=np.float64)
    if light.shape[-1:] != (3,) or view.shape[-1:] != (3,):
        raise InputError("SVBRDF light and view must be (..., 3) directions")
    lead = np.broadcast_shapes(uv.shape[:-1], light.shape[:-1], view.shape[:-1], level.shape)
    uv = np.broadcast_to(uv, lead + (2,))
    lq = _unit(np.broadcast_to(light, lead + (3,)).reshape(-1, 3), "light")
    vq = _unit(np.broadcast_to(view, lead + (3,)).reshape(-1, 3), "view")
    lv = np.broadcast_to(level, lead).reshape(-1)
    if not np.all(np.isfinite(lv)):
        raise InputError("SVBRDF level must be finite")
    lv = np.clip(lv, 0.0, len(svbrdf.levels) - 1)
    vi, vw = svbrdf.view_weights(vq)
    flat_uv = np.mod(uv.reshape(-1, 2), 1.0)
    out = np.zeros((len(flat_uv), 4), np.float64)
    lo = np.floor(lv).astype(np.int64)
    frac = lv - lo
    for k in np.unique(np.concatenate([lo, np.minimum(lo + 1, len(svbrdf.levels) - 1)])):
        w = np.where(lo == k, 1.0 - frac, 0.0) + np.where((lo + 1 == k), frac, 0.0)
        sel = np.nonzero(w > 0)[0]
        if len(sel):
            res = _level(svbrdf.levels[k], flat_uv[sel], lq[sel], vq[sel], vi[sel], vw[sel], interpolation)
            out[sel] += w[sel, None] * res
    bad = (lq[:, 2] <= 0) | (vq[:, 2] <= 0)
    out[bad] = 0.0
    return out.reshape(lead + (4,)).astype(np.float32)


def entry_values(level: SVBRDFLevel, entries: np.ndarray, light: np.ndarray, view: np.ndarray,
                 view_index: np.ndarray, view_weight: np.ndarray) -> np.ndarray:
    """RGBA of given entries of one level for one light and view each.

    Parameters
    ----------
    level : SVBRDFLevel
    entries : (Q,) int
        Flat entry index i·R_k + j.
    light, view : (Q,3) float
        Unit directions in the tile frame.
    view_index, view_weight : (Q,3)
        The stored views around each view and their weights (:meth:`SVBRDF.view_weights`).

    Returns
    -------
    (Q,4) float64
        Premultiplied RGB in 1/sr without cos θ_l, and alpha.
    """
    r = level.resolution
    frames = level.frames.reshape(r * r, 3, 3)[entries]  # (Q,3,3)
    lp = np.einsum("qab,qb->qa", frames, light)
    vp = np.einsum("qab,qb->qa", frames, view)
    a = (lp * vp)[:, None, :]
    lz = np.clip(lp[:, 2], 0.0, None)[:, None]
    theta = _theta(level).reshape(r * r, 3, -1)[entries]  # (Q,3,K)
    f = lafortune.evaluate(theta, a, lz)[:, :, 0].astype(np.float64)  # (Q,3)
    table = level.table.reshape(r * r, -1, 4)
    t = np.einsum("qk,qkc->qc", view_weight, table[entries[:, None], view_index])  # (Q,4)
    rgb = t[:, :3] * f / np.maximum(light[:, 2:3], 1e-12)
    return np.concatenate([rgb, t[:, 3:4]], axis=1)


def _level(level: SVBRDFLevel, uv, light, view, vi, vw, interpolation: str) -> np.ndarray:
    r = level.resolution
    if interpolation == "closest":
        ij = np.minimum((uv[:, ::-1] * r).astype(np.int64), r - 1)  # (row from v, column from u)
        return entry_values(level, ij[:, 0] * r + ij[:, 1], light, view, vi, vw)
    taps, tw = bilinear_taps(uv, r, r, periodic=True)  # (Q,4) flat indices, weights
    out = np.zeros((len(uv), 4), np.float64)
    for k in range(taps.shape[1]):
        out += tw[:, k:k + 1] * entry_values(level, taps[:, k], light, view, vi, vw)
    return out


def _theta(level: SVBRDFLevel) -> np.ndarray:
    """(R,R,3,K) parameters (ρ, then C_x, C_y, C_z, N per lobe) of a level."""
    lobes = level.lobes.transpose(1, 2, 3, 0, 4).reshape(level.resolution, level.resolution, 3, -1)
    return np.concatenate([level.rho[..., None], lobes], axis=-1)


def _unit(d: np.ndarray, what: str) -> np.ndarray:
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    if not np.all(np.isfinite(d)) or np.any(n < 1e-12):
        raise InputError(f"SVBRDF {what} directions must be finite and non-zero")
    return d / n

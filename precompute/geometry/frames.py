"""Rotation-minimizing frames along polylines (the sweeps of :mod:`.yarn` and the tubes of :mod:`.tube`).

Every sweep level offsets points in the normal plane of the curve below it,
using a rotation-minimizing frame (discrete parallel transport by the double
reflection method). For a periodic curve (``shift`` not None) the frame is
transported once more over the closing edge; the angle by which it comes
back rotated (the holonomy) is taken out linearly in arc length, so the frame
at the end equals the frame at the start and every sweep closes up exactly.

Flattened yarn sections (:mod:`.sections`) are oriented by the *flat frame*
of :func:`flat_frames` instead: the width axis lies in the fabric plane,
perpendicular to the tangent, the height axis towards +z. It depends on the
tangent only, so it is periodic wherever the tangents are.
"""

from __future__ import annotations

import numpy as np

from ..core.vectors import unit_rows

__all__ = ["frames", "flat_frames"]

_EPS = 1e-12


def _tangents(pts, shift):
    """(K,P,3) unit tangents; shift (K,3) or None (open)."""
    if shift is not None:
        nxt = np.concatenate([pts[:, 1:], pts[:, :1] + shift[:, None]], axis=1)
        prv = np.concatenate([pts[:, -1:] - shift[:, None], pts[:, :-1]], axis=1)
        e_next = unit_rows(nxt - pts)
        e_prev = unit_rows(pts - prv)
    else:
        e = unit_rows(np.diff(pts, axis=1))
        e_next = np.concatenate([e, e[:, -1:]], axis=1)
        e_prev = np.concatenate([e[:, :1], e], axis=1)
    return unit_rows(e_next + e_prev)


def _perpendicular(t):
    """(K,3) unit vectors perpendicular to unit vectors t (K,3)."""
    axis = np.zeros_like(t)
    axis[np.arange(len(t)), np.argmin(np.abs(t), axis=1)] = 1.0
    return unit_rows(np.cross(t, axis))


def frames(pts, shift=None):
    """Rotation-minimizing frames along polylines, closed up on periodic ones.

    Parameters
    ----------
    pts : (K,P,3) float64
        K polylines of P points each.
    shift : (K,3) float64 or None
        Periodic continuation of each polyline (``pts[:, P] == pts[:, 0] + shift``);
        None: open polylines.

    Returns
    -------
    t, n, b : (K,P,3) float64
        Unit tangent, normal and binormal (``b = t × n``, so ``n × b = t``).
        For periodic polylines the normal transported over the closing edge
        comes back to ``n[:, 0]``.
    length : (K,) float64
        Total length (including the closing edge when periodic).
    s : (K,P) float64
        Arc length at each point.
    """
    pts = np.asarray(pts, dtype=np.float64)
    K, P, _ = pts.shape
    t = _tangents(pts, shift)
    n = np.empty_like(pts)
    n[:, 0] = _perpendicular(t[:, 0])
    if shift is not None:
        x_next = np.concatenate([pts[:, 1:], pts[:, :1] + shift[:, None]], axis=1)
    else:
        x_next = pts[:, 1:]
    v1_all = x_next - pts[:, : x_next.shape[1]]
    c1_all = np.einsum("kpi,kpi->kp", v1_all, v1_all)
    steps = x_next.shape[1]
    r = n[:, 0]
    for i in range(steps):
        v1 = v1_all[:, i]
        c1 = np.maximum(c1_all[:, i], _EPS)[:, None]
        ti = t[:, i]
        rl = r - (2.0 / c1) * np.sum(v1 * r, axis=1, keepdims=True) * v1
        tl = ti - (2.0 / c1) * np.sum(v1 * ti, axis=1, keepdims=True) * v1
        tn = t[:, (i + 1) % P]
        v2 = tn - tl
        c2 = np.sum(v2 * v2, axis=1, keepdims=True)
        ok = c2 > _EPS
        r = np.where(ok, rl - (2.0 / np.where(ok, c2, 1.0)) * np.sum(v2 * rl, axis=1, keepdims=True) * v2, rl)
        # Re-orthogonalize against round-off.
        r = unit_rows(r - np.sum(r * tn, axis=1, keepdims=True) * tn)
        if i + 1 < P:
            n[:, i + 1] = r
    seg = np.sqrt(c1_all)
    s = np.zeros((K, P))
    s[:, 1:] = np.cumsum(seg[:, : P - 1], axis=1)
    length = s[:, -1] + (seg[:, -1] if shift is not None else 0.0)
    if shift is not None:
        # r is the start normal transported once around; rotate the frames
        # about t by a share of the closing angle growing with arc length.
        t0, n0 = t[:, 0], n[:, 0]
        ang = np.arctan2(np.sum(np.cross(r, n0) * t0, axis=1), np.sum(r * n0, axis=1))
        beta = ang[:, None] * s / np.maximum(length[:, None], _EPS)
        bn = np.cross(t, n)
        n = np.cos(beta)[..., None] * n + np.sin(beta)[..., None] * bn
    b = np.cross(t, n)
    return t, n, b, length, s


def flat_frames(t, n):
    """Width and height axes of flattened sections along polylines.

    Parameters
    ----------
    t : (..., 3) float64
        Unit tangents.
    n : (..., 3) float64
        Unit normals of another frame (the rotation-minimizing one), used
        where the tangent is (almost) vertical and ``ẑ × t`` has no
        direction.

    Returns
    -------
    w, u : (..., 3) float64
        ``w = (ẑ × t) / |ẑ × t|`` (horizontal, perpendicular to t) and
        ``u = t × w`` (so ``(w, u, t)`` is right-handed like ``(n, b, t)``).
    """
    t = np.asarray(t, dtype=np.float64)
    zt = np.stack([-t[..., 1], t[..., 0], np.zeros_like(t[..., 0])], axis=-1)  # ẑ × t
    size = np.linalg.norm(zt, axis=-1, keepdims=True)
    w = np.where(size > 1e-6, zt / np.maximum(size, _EPS), n)
    w = unit_rows(w - np.sum(w * t, axis=-1, keepdims=True) * t)
    return w, np.cross(t, w)

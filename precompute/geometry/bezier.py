"""Cubic Bézier yarn centrelines: evaluation, sampling, curvature, curves through polylines.

A :class:`~precompute.geometry.tile.YarnCurve` holds ``(S, 4, 3)`` control
points, one cubic segment per row; a periodic curve (``shift`` not None)
continues with ``control + shift``.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .tile import YarnCurve

__all__ = ["bezier_eval", "bezier_points", "min_curvature_radius", "polyline_curve"]


def bezier_eval(control, t):
    """Points and first derivatives of cubic Bézier segments.

    Parameters
    ----------
    control : (S,4,3) array_like of float
    t : (n,) array_like of float
        Parameters in [0, 1], the same for every segment.

    Returns
    -------
    points : (S,n,3) float64
    derivatives : (S,n,3) float64
        d point / d t.
    """
    c = np.asarray(control, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[None, :, None]
    u = 1.0 - t
    p0, p1, p2, p3 = (c[:, k, None, :] for k in range(4))
    pts = u * u * u * p0 + 3 * u * u * t * p1 + 3 * u * t * t * p2 + t * t * t * p3
    der = 3 * u * u * (p1 - p0) + 6 * u * t * (p2 - p1) + 3 * t * t * (p3 - p2)
    return pts, der


def bezier_points(curve: YarnCurve, samples_per_segment: int = 16, *, with_end: bool = True) -> np.ndarray:
    """Evaluate a yarn centreline at equal parameter steps.

    Parameters
    ----------
    curve : YarnCurve
    samples_per_segment : int
        Points per segment, at ``t = k / n``, ``k = 0 .. n-1``.
    with_end : bool
        Append an open curve's end point (False: ``S·n`` points for every
        curve, ``n`` per segment, as the clearance checks want them).

    Returns
    -------
    (P,3) float64
        ``P = S·n`` for a periodic curve (the end point, the start shifted,
        is not repeated) and ``S·n + 1`` for an open one (its end point
        appended, unless ``with_end`` is False).
    """
    n = int(samples_per_segment)
    if n < 1:
        raise InputError(f"samples_per_segment must be >= 1, got {samples_per_segment!r}")
    pts, _ = bezier_eval(curve.control, np.arange(n) / n)
    pts = pts.reshape(-1, 3)
    if curve.shift is None and with_end:
        pts = np.concatenate([pts, curve.control[-1:, 3]])
    return pts


def min_curvature_radius(curve: YarnCurve, n: int) -> float:
    """Smallest radius of curvature of a centreline.

    Parameters
    ----------
    curve : YarnCurve
    n : int
        Samples per segment, at the midpoints ``t = (k + 0.5) / n``.

    Returns
    -------
    float
        Scene units; about 1e300 for a straight curve.
    """
    c = curve.control
    u = (np.arange(n) + 0.5) / n
    d1 = 3 * np.einsum("nk,skc->snc", np.stack([(1 - u) ** 2, 2 * u * (1 - u), u * u], 1), c[:, 1:] - c[:, :-1])
    dd = c[:, 2:] - 2 * c[:, 1:-1] + c[:, :-2]
    d2 = 6 * np.einsum("nk,skc->snc", np.stack([1 - u, u], 1), dd)
    cr = np.linalg.norm(np.cross(d1, d2), axis=-1)
    sp = np.linalg.norm(d1, axis=-1)
    kappa = cr / np.maximum(sp ** 3, 1e-300)
    return float(1.0 / max(kappa.max(), 1e-300))


def polyline_curve(points, radius, yarn, materials=0, shift=None, *, smooth: bool = False) -> YarnCurve:
    """A :class:`YarnCurve` through polyline points.

    Parameters
    ----------
    points : (P,3) array_like of float
        For a periodic curve (``shift`` given) the points of one period, the
        last not repeated: the curve closes from ``points[-1]`` to
        ``points[0] + shift`` (P segments). Open: P - 1 segments.
    radius : float
    yarn : int
    materials : int or (S,) array_like of int
        One id for all segments, or one per segment.
    shift : (3,) array_like of float or None
    smooth : bool
        False: straight edges (inner control points on the thirds);
        True: a C1 Catmull-Rom curve through the points.

    Returns
    -------
    YarnCurve
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise InputError(f"polyline of yarn {yarn}: expected (P, 3) points with P >= 2, got {p.shape}")
    if shift is not None:
        sh = np.asarray(shift, dtype=np.float64).reshape(3)
        ext = np.concatenate([p[-1:] - sh, p, p[:2] + sh])  # one before, P, closing, one after
        a, b = ext[1:-2], ext[2:-1]  # P segments
        prev, nxt = ext[:-3], ext[3:]
    else:
        a, b = p[:-1], p[1:]
        prev = np.concatenate([p[:1], p[:-2]])
        nxt = np.concatenate([p[2:], p[-1:]])
    if smooth:
        c1 = a + (b - prev) / 6.0
        c2 = b - (nxt - a) / 6.0
    else:
        c1 = a + (b - a) / 3.0
        c2 = a + 2.0 * (b - a) / 3.0
    control = np.stack([a, c1, c2, b], axis=1)
    m = np.broadcast_to(np.asarray(materials, dtype=np.int64), (len(control),)) \
        if np.ndim(materials) == 0 else np.asarray(materials)
    return YarnCurve(control, radius, yarn, m, shift)

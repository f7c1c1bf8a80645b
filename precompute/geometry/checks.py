"""Geometric checks of modelled tiles: periodic seams, watertightness, yarn interpenetration.

Pure numpy (no KD-tree): nearest points by chunked brute force with
bounding-box pruning, which is plenty for the few thousand points of a tile.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .tile import ClothTile, MeshTile, YarnCurve
from .bezier import bezier_points
from .neighbours import NodeSet, near_pairs
from .sections import oriented_support, unit_half_axes

__all__ = ["periodicity_error", "is_watertight_modulo_period", "weld_modulo_period", "boundary_edges",
           "yarn_separation", "section_separation", "require_relaxed_apart", "min_distance"]

_CHUNK = 2048


def _wrap_delta(d, period):
    """Minimal-image difference: x/y reduced to [-p/2, p/2]."""
    if period is None:
        return d
    d = d.copy()
    p = np.asarray(period, dtype=np.float64)
    d[..., :2] -= p * np.round(d[..., :2] / p)
    return d


def _edges(faces):
    """(3F,2) directed edges of the triangles."""
    f = np.asarray(faces)
    return np.stack([f, np.roll(f, -1, axis=1)], axis=-1).reshape(-1, 2)


def boundary_edges(faces) -> np.ndarray:
    """Undirected edges used by exactly one triangle, ``(B,2)`` int64 (sorted pairs)."""
    e = np.sort(_edges(faces), axis=1)
    n = int(e.max()) + 1 if len(e) else 1
    uniq, count = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    u = uniq[count == 1]
    return np.stack([u // n, u % n], axis=1)


def _pairs_within(pts, period, tol):
    """All pairs (i, j), i != j, of points within ``tol`` modulo the period (sweep along x)."""
    w = pts.copy()
    if period is not None:
        w[:, :2] = np.mod(w[:, :2], period)
    ids = np.arange(len(w))
    if period is not None:
        # Points near the x = 0 seam also appear one period on.
        for ax in (0, 1):
            near = w[:, ax] < tol
            extra = w[near].copy()
            extra[:, ax] += period[ax]
            w = np.concatenate([w, extra])
            ids = np.concatenate([ids, ids[near]])
    order = np.argsort(w[:, 0], kind="stable")
    xs = w[order, 0]
    hi = np.searchsorted(xs, xs + tol, side="right")
    start = np.arange(len(xs)) + 1
    cnt = np.maximum(hi - start, 0)
    a = np.repeat(np.arange(len(xs)), cnt)
    if len(a) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    b = np.arange(len(a)) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(start, cnt)
    d = _wrap_delta(w[order[a]] - w[order[b]], period)
    ok = np.linalg.norm(d, axis=1) <= tol
    i, j = ids[order[a[ok]]], ids[order[b[ok]]]
    keep = i != j
    return i[keep], j[keep]


def weld_modulo_period(mesh: MeshTile, tol=None):
    """Map each boundary vertex onto its copy across the tile border.

    Parameters
    ----------
    mesh : MeshTile
    tol : float, optional
        Match distance; default ``1e-6 · max(period)`` (or of the mesh size).

    Returns
    -------
    remap : (V,) int64
        Welded vertex index (the smallest index of each matched group).
    error : float
        Largest distance of a boundary vertex, modulo the period, to its
        nearest *other* boundary vertex: 0 when there is no boundary, at
        most ``tol`` when every boundary vertex found its copy.
    """
    v = mesh.vertices
    remap = np.arange(len(v))
    be = boundary_edges(mesh.faces)
    if len(be) == 0:
        return remap, 0.0
    scale = float(np.max(mesh.period)) if mesh.period is not None else float(np.ptp(v, axis=0).max() or 1.0)
    tol = 1e-6 * scale if tol is None else float(tol)
    bv = np.unique(be)
    pts = v[bv]
    i, j = _pairs_within(pts, mesh.period, tol)
    # Union of matched groups by repeated min-propagation (groups are tiny).
    lab = np.arange(len(bv))
    for _ in range(64):
        new = lab.copy()
        np.minimum.at(new, i, lab[j])
        np.minimum.at(new, j, lab[i])
        if np.array_equal(new, lab):
            break
        lab = new
    remap[bv] = bv[lab]
    matched = np.zeros(len(bv), bool)
    matched[i] = True
    matched[j] = True
    err = 0.0
    if len(i):
        err = float(np.linalg.norm(_wrap_delta(pts[i] - pts[j], mesh.period), axis=1).max())
    lone = np.flatnonzero(~matched)
    for s in range(0, len(lone), 256):
        k = lone[s:s + 256]
        d = np.linalg.norm(_wrap_delta(pts[k, None] - pts[None], mesh.period), axis=2)
        d[np.arange(len(k)), k] = np.inf
        err = max(err, float(d.min(axis=1).max()) if d.shape[1] > 1 else np.inf)
    return remap, err


def is_watertight_modulo_period(mesh: MeshTile, tol=None) -> bool:
    """Whether the mesh, welded modulo its period, is a closed oriented 2-manifold.

    Boundary vertices are welded to their copies across the tile border
    (:func:`weld_modulo_period`); then every undirected edge must be shared
    by exactly two triangles that use it in opposite directions.
    """
    remap, _ = weld_modulo_period(mesh, tol)
    f = remap[mesh.faces]
    if np.any((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])):
        return False
    e = _edges(f)
    n = int(len(mesh.vertices))
    und = np.sort(e, axis=1)
    _, count = np.unique(und[:, 0] * n + und[:, 1], return_counts=True)
    if np.any(count != 2):
        return False
    _, dcount = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    return bool(np.all(dcount == 1))


def periodicity_error(obj, tol=None) -> float:
    """How far geometry fails to continue across opposite tile edges.

    Parameters
    ----------
    obj : ClothTile, YarnCurve or MeshTile
        ClothTile / YarnCurve: the largest ``|control[-1, 3] - (control[0, 0] + shift)|``
        over periodic yarns, and for the tangents the same of the end
        handles (``control[-1, 3] - control[-1, 2]`` vs
        ``control[0, 1] - control[0, 0]``, so a kink at the seam counts).
        MeshTile: the largest distance, modulo the period, of a boundary
        vertex to its nearest other boundary vertex (0 for a closed mesh).
    tol : float, optional
        Weld tolerance for meshes (unused for curves).

    Returns
    -------
    float
        Scene units.
    """
    if isinstance(obj, MeshTile):
        return weld_modulo_period(obj, tol)[1]
    curves = [obj] if isinstance(obj, YarnCurve) else list(obj.yarns) if isinstance(obj, ClothTile) else None
    if curves is None:
        raise InputError(f"periodicity_error needs a ClothTile, YarnCurve or MeshTile, got {type(obj).__name__}")
    err = 0.0
    for c in curves:
        if c.shift is None:
            continue
        ctl = c.control
        err = max(err, float(np.linalg.norm(ctl[-1, 3] - (ctl[0, 0] + c.shift))))
        err = max(err, float(np.linalg.norm((ctl[-1, 3] - ctl[-1, 2]) - (ctl[0, 1] - ctl[0, 0]))))
    return err


def min_distance(a, b) -> float:
    """Smallest distance between point sets ``a (N,3)`` and ``b (M,3)`` (chunked brute force)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    best = np.inf
    bb = np.sum(b * b, axis=1)
    for s in range(0, len(a), _CHUNK):
        x = a[s:s + _CHUNK]
        d2 = np.sum(x * x, axis=1)[:, None] + bb[None] - 2.0 * (x @ b.T)
        best = min(best, float(d2.min()))
    return float(np.sqrt(max(best, 0.0)))


def yarn_separation(tile: ClothTile, samples: int = 32) -> float:
    """Smallest surface gap between different yarns: centreline distance - r_a - r_b.

    Each centreline is sampled at ``samples`` points per Bézier segment
    (:func:`bezier_points`; the minimum over samples overestimates the true
    one by at most about the sampling step squared over the curvature
    radius). Pairs are all yarns against all yarns and all their periodic
    copies in the 3×3 neighbourhood of periods, except a yarn against copies
    of itself along its own shift (which are the same yarn).

    A tile with flattened sections, or a relaxed one (``params["relax"]``,
    whose many short segments make the brute force slow), is measured by
    :func:`section_separation` instead.

    Parameters
    ----------
    tile : ClothTile
    samples : int

    Returns
    -------
    float
        Negative where yarns interpenetrate; ``inf`` with a single yarn and
        no distinct copies.
    """
    if not isinstance(tile, ClothTile):
        raise InputError(f"yarn_separation needs a ClothTile, got {type(tile).__name__}")
    if any(c.section is not None for c in tile.yarns) or "relax" in tile.params:
        return section_separation(tile)
    px, py = (float(x) for x in tile.period)
    pts = [bezier_points(c, samples) for c in tile.yarns]
    if any(c.shift is not None for c in tile.yarns):
        # Close periodic curves with their shifted start so the seam is covered.
        pts = [np.concatenate([p, p[:1] + c.shift]) if c.shift is not None else p
               for p, c in zip(pts, tile.yarns)]
    lo = [p.min(axis=0) for p in pts]
    hi = [p.max(axis=0) for p in pts]
    rad = [c.radius for c in tile.yarns]
    best = np.inf
    shifts = [(i * px, j * py) for i in (-1, 0, 1) for j in (-1, 0, 1)]
    for a in range(len(pts)):
        for b in range(a, len(pts)):
            for sx, sy in shifts:
                off = np.array([sx, sy, 0.0])
                if a == b:
                    sh = tile.yarns[a].shift
                    if sx == 0 and sy == 0:
                        continue
                    if sh is not None:
                        # A copy along its own shift (k · shift) is the same yarn.
                        cr = sh[0] * off[1] - sh[1] * off[0]
                        if abs(cr) <= 1e-9 * (px * py) and abs(sh[2]) < 1e-12:
                            continue
                margin = rad[a] + rad[b] + (best if np.isfinite(best) else np.inf)
                if np.isfinite(margin):
                    if np.any(lo[b] + off - margin > hi[a]) or np.any(hi[b] + off + margin < lo[a]):
                        continue
                q = pts[b] + off
                d = min_distance(pts[a], q)
                if d - rad[a] - rad[b] < best + 1e-6 * max(px, py):
                    # Refine near the candidate without the expanded form's round-off.
                    near = np.linalg.norm(pts[a][:, None] - q[None], axis=2) if len(pts[a]) * len(q) < 4e6 else None
                    if near is not None:
                        d = float(near.min())
                best = min(best, d - rad[a] - rad[b])
    return float(best)


def section_separation(tile: ClothTile, spacing: float = 0.25) -> float:
    """Smallest gap between yarns with flattened sections (separating-axis test at sampled points).

    Every periodic yarn is sampled about ``spacing`` equivalent radii apart;
    for two samples i, j (different yarns, periodic copies, or the same yarn
    more than ``π`` section half-widths apart along it) the gap is
    ``|D| - h_i - h_j``, ``h`` the support function of each section along
    the centre-to-centre vector D, the section lying in the plane normal to
    the local tangent with its width horizontal
    (:func:`~precompute.geometry.sections.oriented_support`). A positive gap
    is a separating axis, so the two sections do not overlap; the minimum
    over samples approaches the true clearance as the sampling gets finer.

    Parameters
    ----------
    tile : ClothTile
        Periodic yarns (open yarns are not measured).
    spacing : float
        Sample spacing in equivalent radii of the thinnest yarn.

    Returns
    -------
    float
        Scene units; negative where yarns interpenetrate, ``inf`` when no
        samples are near each other.
    """
    curves = [c for c in tile.yarns if c.shift is not None]
    if not curves:
        return float("inf")
    rmin = min(c.radius for c in curves)
    pts, yarn, arc, length, shifts, a, b, chord = [], [], [], [], [], [], [], []
    for k, c in enumerate(curves):
        ctl_len = float(np.max(np.linalg.norm(np.diff(c.control, axis=1), axis=2).sum(axis=1)))
        n = max(4, int(np.ceil(ctl_len / (spacing * rmin))))
        p = bezier_points(c, n)
        nxt = np.concatenate([p[1:], p[:1] + c.shift])
        prv = np.concatenate([p[-1:] - c.shift, p[:-1]])
        step = np.linalg.norm(nxt - p, axis=1)
        pts.append(p)
        yarn.append(np.full(len(p), k))
        arc.append(np.concatenate([[0.0], np.cumsum(step)[:-1]]))
        length.append(step.sum())
        shifts.append(np.asarray(c.shift, dtype=np.float64))
        if c.section is None:
            ha = hb = np.full(len(p), c.radius)
        else:  # the section's aspect at every sample (knot parameter k / n)
            ha, hb, _, _ = unit_half_axes(c.section.shape, c.section.aspect_at(np.arange(len(p)) / n))
            ha, hb = ha * c.radius, hb * c.radius
        a.append(ha)
        b.append(hb)
        chord.append(nxt - prv)
    p, a, b, chord = np.concatenate(pts), np.concatenate(a), np.concatenate(b), np.concatenate(chord)
    nodes = NodeSet(np.concatenate(yarn), np.concatenate(arc), np.array(length), np.stack(shifts),
                    np.asarray(tile.period, dtype=np.float64))
    wide = np.maximum(a, b)
    i, j, off = near_pairs(p, nodes, 2.0 * float(wide.max()) * 1.05, np.pi * wide)
    if len(i) == 0:
        return float("inf")
    D = p[j] + off - p[i]
    dist = np.linalg.norm(D, axis=1)
    d = D / np.maximum(dist, 1e-300)[:, None]
    hi = oriented_support(a[i], b[i], d, chord[i])[0]
    hj = oriented_support(a[j], b[j], d, chord[j])[0]
    return float(np.min(dist - hi - hj))


def require_relaxed_apart(kind: str, period, curves) -> None:
    """Refuse relaxed yarns that touch between their nodes.

    The relaxation keeps the yarns apart at its nodes (its barrier); the
    Bézier curves through them may sag closer in a tightly compressed
    tile. This checks the curves themselves (:func:`section_separation`).

    Raises
    ------
    InputError
        When the relaxed yarns touch or interpenetrate.
    """
    gap = section_separation(ClothTile(kind, period, tuple(curves), ()))
    if gap <= 0.0:
        r = min(c.radius for c in curves)
        raise InputError(f"relax: the relaxed yarns touch between their nodes (gap {gap / r:.3g} yarn radii); "
                         f"lower pressing or flattening, or raise bending")

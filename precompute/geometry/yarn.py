"""Yarn sweeps (thesis 3.1 and 9.2.1): plies and fibres twisted around a centreline, tube meshes.

A yarn is a :class:`~precompute.geometry.tile.YarnCurve` (cubic Bézier
centreline). :func:`sweep` turns it into :class:`~precompute.geometry.tile.Strand`
polylines by the iterated sweep of thesis 9.2.1: the plies are swept around
the yarn centreline and twisted along it, then the fibres are swept around
each ply centreline and twisted along *that*; optional fly-away fibres leave
the yarn surface. :func:`tube_mesh` turns strands into a triangle mesh.

Frames
------
Every sweep level offsets points in the normal plane of the curve below it,
using a rotation-minimizing frame (discrete parallel transport by the double
reflection method). For a periodic curve (``shift`` not None) the frame is
transported once more over the closing edge; the angle by which it comes
back rotated (the holonomy) is taken out linearly in arc length, so the frame
at the end equals the frame at the start and every sweep closes up exactly.

Twist
-----
``ply_twist`` and ``fibre_twist`` are turns per scene unit of length of the
curve they wind around (the sign is the twist direction, S or Z). On a
periodic curve the number of turns per period, ``twist · L`` (L the arc
length of one period), is rounded to the nearest whole number, and to at
least one turn when the asked twist is non-zero, so every strand closes up
onto itself shifted by the period. Open curves use the twist as given.

Materials
---------
A strand has one material id. The yarn curve carries one id per Bézier
segment; the sweep samples every segment boundary where the id changes, and
splits each fibre (ply, yarn) there into open strands, one per run of equal
material, which share their end points. A periodic yarn of one material gives
periodic strands; a yarn whose material changes (a knit's legs and loop)
gives open pieces that together cover one period, pieces crossing the
period's end continuing with ``+ shift``. Open pieces are capped by
:func:`tube_mesh`, so each piece's tube is closed.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.schema import Record, param, record_problems
from .tile import ClothTile, MeshTile, Strand, YarnCurve

__all__ = [
    "YarnSpec",
    "bezier_points",
    "bezier_eval",
    "polyline_curve",
    "sweep",
    "sweep_all",
    "tube_mesh",
    "cloth_mesh",
    "ply_radius",
    "fibre_offsets",
]

_EPS = 1e-12
#: Dense samples per Bézier segment for arc-length tables.
_DENSE = 48


class OptionalRecord(Record):
    """A :class:`Record` whose fields with default None may stay None (not checked then)."""

    def __post_init__(self):
        values = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None and f.default is None:
                continue
            values[f.name] = v
        out, problems = record_problems(type(self), values)
        if problems:
            raise InputError(f"{self._label}: " + "; ".join(problems))
        for name, v in out.items():
            object.__setattr__(self, name, v)


@dataclass(frozen=True)
class YarnSpec(OptionalRecord):
    """How a yarn is built from plies and fibres (thesis 3.1, 9.2.1).

    Attributes
    ----------
    plies : int
        Plies twisted together, >= 1; 1 means no plies (the yarn is one ply).
        ``n`` plies of radius ``r_p = R sin(π/n) / (1 + sin(π/n))`` sit
        touching each other and the yarn surface (centres at ``R - r_p``).
    fibres_per_ply : int
        Fibres per ply, >= 0; 0 means each ply is one solid strand. With
        layout ``"bitmap"`` it must be 0 or the number of set bits.
    fibre_layout : str
        ``"rings"``: concentric rings filling the ply disk (one fibre at the
        centre, ring k holding about ``2πk``, fibres shared out in proportion
        to the ring capacities); ``"bitmap"``: one fibre per set bit of
        ``cross_section``.
    cross_section : tuple of tuple of int or None
        0/1 bitmap (thesis 9.2.1) laid over the square ``[-ρ, ρ]²`` of the
        ply's normal plane, ``ρ = r_p - r_f``; row 0 at +B (the frame's
        binormal), column 0 at -N. Needed for layout ``"bitmap"``.
    ply_twist, fibre_twist : float
        Turns per scene unit of the yarn (resp. ply) centreline's length;
        sign = direction. Rounded to whole turns per period on periodic
        yarns (see the module notes).
    fibre_radius : float
        Fibre radius as a fraction of the ply radius, in (0, 1].
    flyaways : float
        Fly-away fibres per scene unit of yarn length, >= 0 (their count per
        yarn is ``round(flyaways · L)``).
    flyaway_length : float
        Length of a fly-away fibre in yarn radii, > 0 (each one is drawn
        between 0.5 and 1 times this).
    seed : int
        Seed of the fly-aways (same seed, same bytes).
    samples_per_radius : float
        Polyline points per yarn radius of centreline length, > 0.
    samples_per_turn : int
        At least this many points per twist turn, >= 3.
    """

    _label = "yarn"
    plies: int = param(1, kind="integer", lo=1, doc="plies twisted together (1 = no plies)")
    fibres_per_ply: int = param(0, kind="integer", lo=0, doc="fibres per ply (0 = solid ply)")
    fibre_layout: str = param("rings", kind="choice", choices=("rings", "bitmap"),
                              doc="fibre cross-section: concentric rings or a bitmap")
    cross_section: Optional[tuple] = param(None, kind="matrix01", doc="0/1 cross-section bitmap (layout 'bitmap')")
    ply_twist: float = param(0.0, kind="number", doc="ply turns per unit yarn length")
    fibre_twist: float = param(0.0, kind="number", doc="fibre turns per unit ply length")
    fibre_radius: float = param(0.15, kind="number", lo=0.0, hi=1.0, lo_open=True, doc="fibre radius / ply radius")
    flyaways: float = param(0.0, kind="number", lo=0.0, doc="fly-away fibres per unit yarn length")
    flyaway_length: float = param(3.0, kind="number", lo=0.0, lo_open=True, doc="fly-away length in yarn radii")
    seed: int = param(0, kind="integer", doc="random seed of the fly-aways")
    samples_per_radius: float = param(1.0, kind="number", lo=0.0, lo_open=True,
                                      doc="polyline points per yarn radius of length")
    samples_per_turn: int = param(12, kind="integer", lo=3, doc="polyline points per twist turn, at least")

    @staticmethod
    def _cross_problems(v):
        out = []
        if v.get("fibre_layout") == "bitmap":
            cs = v.get("cross_section")
            if cs is None:
                out.append(("cross_section", "is required with fibre_layout 'bitmap'"))
            else:
                bits = int(np.sum(cs))
                if bits == 0:
                    out.append(("cross_section", "has no set bit, so no fibre"))
                elif v.get("fibres_per_ply", 0) not in (0, bits):
                    out.append(("fibres_per_ply", f"must be 0 or the {bits} set bits of cross_section "
                                                  f"with fibre_layout 'bitmap', got {v['fibres_per_ply']}"))
        return out

    @property
    def n_fibres(self) -> int:
        """Fibres per ply the sweep makes (0: solid plies)."""
        if self.fibre_layout == "bitmap" and self.cross_section is not None:
            return int(np.sum(self.cross_section))
        return int(self.fibres_per_ply)


# --------------------------------------------------------------------------
# Bézier curves
# --------------------------------------------------------------------------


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


def bezier_points(curve: YarnCurve, samples_per_segment: int = 16) -> np.ndarray:
    """Evaluate a yarn centreline at equal parameter steps.

    Parameters
    ----------
    curve : YarnCurve
    samples_per_segment : int
        Points per segment, at ``t = k / n``, ``k = 0 .. n-1``.

    Returns
    -------
    (P,3) float64
        ``P = S·n`` for a periodic curve (the end point, the start shifted,
        is not repeated) and ``S·n + 1`` for an open one (its end point
        appended).
    """
    n = int(samples_per_segment)
    if n < 1:
        raise InputError(f"samples_per_segment must be >= 1, got {samples_per_segment!r}")
    pts, _ = bezier_eval(curve.control, np.arange(n) / n)
    pts = pts.reshape(-1, 3)
    if curve.shift is None:
        pts = np.concatenate([pts, curve.control[-1:, 3]])
    return pts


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


def _sample_curve(curve: YarnCurve, step: float, extra_turns: float):
    """Resample a centreline at near-uniform arc length, with points at every material change.

    Returns
    -------
    s : (P,) float64 arc length of each point
    pts : (P,3) float64
    edge_mat : (E,) int32 material of each edge (E = P periodic, P - 1 open)
    length : float
        Arc length of one period (periodic) or of the curve (open).
    """
    S = curve.n_segments
    dense, _ = bezier_eval(curve.control, np.linspace(0.0, 1.0, _DENSE + 1))  # (S, D+1, 3)
    seg_len = np.linalg.norm(np.diff(dense, axis=1), axis=2)  # (S, D)
    cum = np.concatenate([[0.0], np.cumsum(seg_len.reshape(-1))])
    length = float(cum[-1])
    if length <= _EPS:
        raise InputError(f"yarn {curve.yarn}: centreline has zero length")
    flat = np.concatenate([dense[:, :-1].reshape(-1, 3), dense[-1:, -1]])  # (S·D + 1, 3)
    seg_start = cum[::_DENSE]  # (S+1,) arc length at each segment start, and the end
    periodic = curve.shift is not None
    n = max(int(np.ceil(length / step)), 4 if periodic else 2, int(np.ceil(extra_turns)))
    if periodic:
        s = np.arange(n) * (length / n)
    else:
        s = np.linspace(0.0, length, n + 1)
    mats = curve.materials
    change = np.flatnonzero(mats[1:] != mats[:-1]) + 1  # segment starts where the id changes
    breaks = list(seg_start[change])
    if periodic and S > 1 and mats[0] != mats[-1]:
        breaks.append(0.0)
    if breaks:
        s = np.unique(np.concatenate([s, breaks]))
        # Drop points that came too close to an inserted break.
        keep = np.concatenate([[True], np.diff(s) > 1e-6 * length])
        s = s[keep]
        if periodic:
            s = s[s < length * (1 - 1e-9)]
        else:
            s[-1] = length
    pts = np.stack([np.interp(s, cum, flat[:, k]) for k in range(3)], axis=1)
    if not periodic:
        pts[-1] = curve.control[-1, 3]
    ends = np.concatenate([s[1:], [length]]) if periodic else s[1:]
    mid = 0.5 * (s[: len(ends)] + ends)
    seg = np.clip(np.searchsorted(seg_start, mid, side="right") - 1, 0, S - 1)
    return s, pts, mats[seg].astype(np.int32), length


# --------------------------------------------------------------------------
# Rotation-minimizing frames
# --------------------------------------------------------------------------


def _normalize(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, _EPS)


def _tangents(pts, shift):
    """(K,P,3) unit tangents; shift (K,3) or None (open)."""
    if shift is not None:
        nxt = np.concatenate([pts[:, 1:], pts[:, :1] + shift[:, None]], axis=1)
        prv = np.concatenate([pts[:, -1:] - shift[:, None], pts[:, :-1]], axis=1)
        e_next = _normalize(nxt - pts)
        e_prev = _normalize(pts - prv)
    else:
        e = _normalize(np.diff(pts, axis=1))
        e_next = np.concatenate([e, e[:, -1:]], axis=1)
        e_prev = np.concatenate([e[:, :1], e], axis=1)
    return _normalize(e_next + e_prev)


def _perpendicular(t):
    """(K,3) unit vectors perpendicular to unit vectors t (K,3)."""
    axis = np.zeros_like(t)
    axis[np.arange(len(t)), np.argmin(np.abs(t), axis=1)] = 1.0
    return _normalize(np.cross(t, axis))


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
        r = _normalize(r - np.sum(r * tn, axis=1, keepdims=True) * tn)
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


# --------------------------------------------------------------------------
# Sweep
# --------------------------------------------------------------------------


def ply_radius(yarn_radius: float, plies: int) -> float:
    """Radius of each of ``plies`` touching plies inscribed in a yarn of ``yarn_radius``."""
    if plies <= 1:
        return float(yarn_radius)
    sn = np.sin(np.pi / plies)
    return float(yarn_radius * sn / (1.0 + sn))


def fibre_offsets(spec: YarnSpec, ply_r: float):
    """Fibre positions in a ply's normal plane.

    Returns
    -------
    (F,2) float64
        ``(a, c)`` offsets along the frame's normal and binormal at the start
        of the ply, in scene units (F = :attr:`YarnSpec.n_fibres`).
    fibre_r : float
        Absolute fibre radius.
    """
    rf = spec.fibre_radius * ply_r
    rho = max(ply_r - rf, 0.0)
    nf = spec.n_fibres
    if nf == 0:
        return np.zeros((0, 2)), ply_r
    if spec.fibre_layout == "bitmap":
        bm = np.asarray(spec.cross_section, dtype=np.int8)
        h, w = bm.shape
        i, j = np.nonzero(bm)
        a = ((j + 0.5) / w * 2.0 - 1.0) * rho
        c = (1.0 - (i + 0.5) / h * 2.0) * rho
        return np.stack([a, c], axis=1).astype(np.float64), rf
    if nf == 1:
        return np.zeros((1, 2)), rf
    # Rings: capacity 1 at the centre, floor(2πk) on ring k.
    caps = [1]
    while sum(caps) < nf:
        k = len(caps)
        caps.append(int(np.floor(2 * np.pi * k)))
    caps = np.array(caps, dtype=np.float64)
    share = nf * caps / caps.sum()
    counts = np.floor(share).astype(int)
    rest = nf - counts.sum()
    order = np.argsort(-(share - counts), kind="stable")
    counts[order[:rest]] += 1
    K = len(caps) - 1
    out = []
    for k, cnt in enumerate(counts):
        if cnt == 0:
            continue
        radius = rho * k / K
        ang = 2 * np.pi * (np.arange(cnt) + 0.5 * (k % 2)) / cnt
        out.append(np.stack([radius * np.cos(ang), radius * np.sin(ang)], axis=1))
    return np.concatenate(out), rf


def _whole_turns(twist: float, length: float) -> float:
    """Twist rate giving a whole (non-zero if asked) number of turns over ``length``."""
    if twist == 0.0:
        return 0.0
    turns = np.round(twist * length)
    if turns == 0:
        turns = np.sign(twist)
    return float(turns / length)


def _split(points, edge_mat, shift):
    """Split one polyline at material changes.

    Parameters
    ----------
    points : (P,3)
    edge_mat : (E,) int (E = P periodic, P - 1 open)
    shift : (3,) or None

    Returns
    -------
    list of (points, material, shift)
    """
    if np.all(edge_mat == edge_mat[0]):
        return [(points, int(edge_mat[0]), shift)]
    P = len(points)
    if shift is None:
        cuts = np.concatenate([[0], np.flatnonzero(edge_mat[1:] != edge_mat[:-1]) + 1, [len(edge_mat)]])
        return [(points[a:b + 1], int(edge_mat[a]), None) for a, b in zip(cuts[:-1], cuts[1:])]
    ext = np.concatenate([points, points + shift, points[:1] + 2 * shift])  # 2P + 1 points
    em = np.concatenate([edge_mat, edge_mat])
    starts = np.flatnonzero(edge_mat != np.roll(edge_mat, 1))
    b0 = int(starts[0])
    cuts = np.concatenate([starts, [b0 + P]])
    return [(ext[a:b + 1], int(em[a]), None) for a, b in zip(cuts[:-1], cuts[1:])]


def _sweep_points(curve: YarnCurve, spec: YarnSpec):
    """The swept polylines of one yarn.

    Returns
    -------
    lines : (M,P,3) float64
    radius : float
    s, pts, t, n, b, length, edge_mat : centreline samples and frame
    """
    R = curve.radius
    periodic = curve.shift is not None
    nf = spec.n_fibres
    rp = ply_radius(R, spec.plies)
    twists = [abs(spec.ply_twist) if spec.plies > 1 else 0.0, abs(spec.fibre_twist) if nf > 0 else 0.0]
    step = R / spec.samples_per_radius
    tw = max(twists)
    if tw > 0:
        step = min(step, 1.0 / (tw * spec.samples_per_turn))
    s, pts, edge_mat, length = _sample_curve(curve, step, 0)
    sh = None if not periodic else np.asarray(curve.shift)[None]
    t, n, b, L, s_f = frames(pts[None], sh)
    t, n, b = t[0], n[0], b[0]
    if spec.plies > 1:
        rate = _whole_turns(spec.ply_twist, float(L[0])) if periodic else spec.ply_twist
        d = R - rp
        phase = 2 * np.pi * (np.arange(spec.plies)[:, None] / spec.plies + rate * s_f[0][None, :])  # (n,P)
        plies = pts[None] + d * (np.cos(phase)[..., None] * n[None] + np.sin(phase)[..., None] * b[None])
    else:
        plies = pts[None]
    if nf == 0:
        return plies, rp, (s, pts, t, n, b, length, edge_mat)
    offs, rf = fibre_offsets(spec, rp)
    nply = len(plies)
    shp = None if not periodic else np.repeat(sh, nply, axis=0)
    if spec.plies > 1:
        _, n2, b2, L2, s2 = frames(plies, shp)
    else:
        n2, b2, L2, s2 = n[None], b[None], L, s_f
    rho = np.hypot(offs[:, 0], offs[:, 1])  # (F,)
    th0 = np.arctan2(offs[:, 1], offs[:, 0])
    if periodic:
        rates = np.array([_whole_turns(spec.fibre_twist, float(x)) for x in L2])
    else:
        rates = np.full(nply, spec.fibre_twist)
    ph = th0[None, :, None] + 2 * np.pi * rates[:, None, None] * s2[:, None, :]  # (nply, F, P)
    fib = (plies[:, None] + rho[None, :, None, None] *
           (np.cos(ph)[..., None] * n2[:, None] + np.sin(ph)[..., None] * b2[:, None]))
    return fib.reshape(-1, len(s), 3), rf, (s, pts, t, n, b, length, edge_mat)


def _flyaways(curve: YarnCurve, spec: YarnSpec, fibre_r: float, centre):
    s, pts, t, n, b, length, edge_mat = centre
    count = int(round(spec.flyaways * length))
    if count == 0:
        return []
    rng = np.random.default_rng([int(spec.seed) & 0xFFFFFFFF, curve.yarn])
    R = curve.radius
    at = rng.uniform(0.0, length, count)
    phi = rng.uniform(0.0, 2 * np.pi, count)
    elev = rng.uniform(np.radians(15), np.radians(60), count)
    sign = rng.choice([-1.0, 1.0], count)
    lens = spec.flyaway_length * R * rng.uniform(0.5, 1.0, count)
    curl = rng.normal(0.0, 0.3, (count, 3))
    # Nearest centreline sample (frames are smooth at the sampling rate).
    idx = np.clip(np.searchsorted(s, at) - 1, 0, len(s) - 1)
    radial = np.cos(phi)[:, None] * n[idx] + np.sin(phi)[:, None] * b[idx]
    start = pts[idx] + (R - fibre_r) * radial
    d = _normalize(np.cos(elev)[:, None] * radial + (sign * np.sin(elev))[:, None] * t[idx])
    q = np.linspace(0.0, 1.0, 6)
    bend = _normalize(curl - np.sum(curl * d, axis=1, keepdims=True) * d)
    path = (start[:, None] + lens[:, None, None] * q[None, :, None] * d[:, None] +
            0.3 * lens[:, None, None] * (q * q)[None, :, None] * bend[:, None])
    mats = edge_mat[np.minimum(idx, len(edge_mat) - 1)]
    return [Strand(path[k], fibre_r, int(mats[k]), curve.yarn, None) for k in range(count)]


def sweep(curve: YarnCurve, spec: Optional[YarnSpec] = None) -> list:
    """The iterated sweep of one yarn: its strands.

    Parameters
    ----------
    curve : YarnCurve
    spec : YarnSpec or None
        None (or one ply and no fibres): one strand, the centreline with the
        yarn radius.

    Returns
    -------
    list of Strand
        ``plies · fibres`` strands (plies when there are no fibres, the yarn
        itself when neither), each split at material changes (see the
        module notes), then the fly-aways (open, capped strands of fibre
        radius). Strand order: ply-major, then fibre, then piece.
    """
    if spec is None:
        spec = YarnSpec()
    if not isinstance(spec, YarnSpec):
        raise InputError(f"yarn spec must be a YarnSpec, got {type(spec).__name__}")
    lines, radius, centre = _sweep_points(curve, spec)
    edge_mat = centre[6]
    shift = None if curve.shift is None else np.asarray(curve.shift)
    out = []
    for line in lines:
        for pts, mat, sh in _split(line, edge_mat, shift):
            out.append(Strand(pts, radius, mat, curve.yarn, sh))
    fr = spec.fibre_radius * ply_radius(curve.radius, spec.plies)
    out += _flyaways(curve, spec, fr, centre)
    return out


def sweep_all(curves, spec: Optional[YarnSpec] = None) -> list:
    """:func:`sweep` of every curve, concatenated."""
    out = []
    for c in curves:
        out += sweep(c, spec)
    return out


# --------------------------------------------------------------------------
# Tube meshes
# --------------------------------------------------------------------------


def tube_mesh(strands, *, sides: int = 8, period=None, material_names=(), name: str = "tile") -> MeshTile:
    """Triangle mesh of tubes around strands.

    Each strand of P points becomes rings of ``sides`` vertices (radius the
    strand's, oriented by its rotation-minimizing frame), joined by quads
    split into two triangles, counter-clockwise seen from outside.

    * Open strands (``shift`` None) are closed by a fan cap at each end
      around a centre vertex: each tube is a closed 2-manifold.
    * Periodic strands get one more ring, the first ring plus ``shift``
      (bit for bit), and no caps: the tube is open at its ends, but welding
      vertices modulo the period (see
      :func:`~precompute.geometry.checks.is_watertight_modulo_period`) closes
      it into a 2-manifold (a torus in the periodic tile).

    Parameters
    ----------
    strands : sequence of Strand
    sides : int
        Vertices per ring, >= 3.
    period : (2,) float or None
        Stored on the mesh.
    material_names : tuple of str
    name : str

    Returns
    -------
    MeshTile
        Vertices strand by strand; smooth normals (radial on the tube, ∓t at
        the cap centres); per-corner UVs: u = arc length / strand length
        (0..1 along the tube), v = ring angle / 2π in [0, 1] (the seam corner
        gets v = 1, no duplicated vertices); caps use a disk map
        ``(0.5 + 0.5 cos θ, 0.5 + 0.5 sin θ)``. ``face_material`` is each
        strand's material.
    """
    strands = list(strands)
    S = int(sides)
    if S < 3:
        raise InputError(f"tube sides must be >= 3, got {sides!r}")
    if not strands:
        raise InputError("tube mesh needs at least one strand")
    for st in strands:
        if not isinstance(st, Strand):
            raise InputError(f"tube mesh: expected Strand objects, got {type(st).__name__}")
    npts = np.array([len(st.points) for st in strands])
    periodic = np.array([st.shift is not None for st in strands])
    rings = npts + periodic  # periodic strands carry the closing ring
    nv = rings * S + 2 * (~periodic)
    nfaces = (rings - 1) * S * 2 + 2 * S * (~periodic)
    voff = np.concatenate([[0], np.cumsum(nv)])
    foff = np.concatenate([[0], np.cumsum(nfaces)])
    V = np.empty((voff[-1], 3))
    NR = np.empty((voff[-1], 3))
    F = np.empty((foff[-1], 3), dtype=np.int64)
    UV = np.empty((foff[-1], 3, 2), dtype=np.float32)
    FM = np.empty(foff[-1], dtype=np.int32)
    theta = 2 * np.pi * np.arange(S) / S
    cs, sn = np.cos(theta), np.sin(theta)
    kk = np.arange(S)
    k1 = (kk + 1) % S
    for P in np.unique(npts):
        for per in (False, True):
            idx = np.flatnonzero((npts == P) & (periodic == per))
            if len(idx) == 0:
                continue
            K = len(idx)
            pts = np.stack([strands[i].points for i in idx])
            rad = np.array([strands[i].radius for i in idx])
            sh = np.stack([strands[i].shift for i in idx]) if per else None
            t, n, b, length, s = frames(pts, sh)
            radial = cs[None, None, :, None] * n[:, :, None] + sn[None, None, :, None] * b[:, :, None]
            ring = pts[:, :, None] + rad[:, None, None, None] * radial  # (K,P,S,3)
            if per:
                ring = np.concatenate([ring, ring[:, :1] + sh[:, None, None]], axis=1)
                radial = np.concatenate([radial, radial[:, :1]], axis=1)
                u = np.concatenate([s, length[:, None]], axis=1) / np.maximum(length[:, None], _EPS)
            else:
                u = s / np.maximum(s[:, -1:], _EPS)
            Pr = ring.shape[1]
            verts = ring.reshape(K, Pr * S, 3)
            norms = radial.reshape(K, Pr * S, 3)
            # Tube quads: ring i, corner k -> vertex i*S + k.
            i = np.arange(Pr - 1)[:, None]
            a = i * S + kk
            bq = i * S + k1
            c = (i + 1) * S + k1
            d = (i + 1) * S + kk
            tri = np.stack([np.stack([a, c, d], -1), np.stack([a, bq, c], -1)], axis=2).reshape(-1, 3)
            ui, ui1 = u[:, :-1, None], u[:, 1:, None]  # (K,Pr-1,1)
            v0 = np.broadcast_to(kk / S, (K, Pr - 1, S))
            v1 = np.broadcast_to((kk + 1) / S, (K, Pr - 1, S))
            U0 = np.broadcast_to(ui, (K, Pr - 1, S))
            U1 = np.broadcast_to(ui1, (K, Pr - 1, S))
            uv_a, uv_b = np.stack([U0, v0], -1), np.stack([U0, v1], -1)
            uv_c, uv_d = np.stack([U1, v1], -1), np.stack([U1, v0], -1)
            uvt = np.stack([np.stack([uv_a, uv_c, uv_d], -2), np.stack([uv_a, uv_b, uv_c], -2)], axis=3)
            uvt = uvt.reshape(K, -1, 3, 2)
            if not per:
                c0, c1 = Pr * S, Pr * S + 1
                last = (Pr - 1) * S
                cap0 = np.stack([np.full(S, c0), k1, kk], -1)
                cap1 = np.stack([np.full(S, c1), last + kk, last + k1], -1)
                tri = np.concatenate([tri, cap0, cap1])
                verts = np.concatenate([verts, pts[:, :1], pts[:, -1:]], axis=1)
                norms = np.concatenate([norms, -t[:, :1], t[:, -1:]], axis=1)
                disk = np.stack([0.5 + 0.5 * cs, 0.5 + 0.5 * sn], -1)  # (S,2)
                centre = np.full((S, 2), 0.5)
                cuv0 = np.stack([centre, disk[k1], disk[kk]], 1)
                cuv1 = np.stack([centre, disk[kk], disk[k1]], 1)
                caps = np.broadcast_to(np.concatenate([cuv0, cuv1])[None], (K, 2 * S, 3, 2))
                uvt = np.concatenate([uvt, caps], axis=1)
            nvg, nfg = verts.shape[1], len(tri)
            vrow = voff[idx][:, None] + np.arange(nvg)[None]
            frow = foff[idx][:, None] + np.arange(nfg)[None]
            V[vrow] = verts
            NR[vrow] = norms
            F[frow] = tri[None] + voff[idx][:, None, None]
            UV[frow] = uvt
            FM[frow] = np.array([strands[j].material for j in idx])[:, None]
    return MeshTile(V, F, period, FM, NR.astype(np.float32), UV, tuple(material_names), name)


def cloth_mesh(tile: ClothTile, sides: int = 8) -> MeshTile:
    """:func:`tube_mesh` of a cloth tile's strands, with its period, material names and name."""
    if not isinstance(tile, ClothTile):
        raise InputError(f"cloth_mesh needs a ClothTile, got {type(tile).__name__}")
    return tube_mesh(tile.strands, sides=sides, period=tile.period, material_names=tile.material_names,
                     name=tile.name)

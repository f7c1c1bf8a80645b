"""Yarn sweeps (thesis 3.1 and 9.2.1): plies and fibres twisted around a centreline.

A yarn is a :class:`~precompute.geometry.tile.YarnCurve` (cubic Bézier
centreline). :func:`sweep` turns it into :class:`~precompute.geometry.tile.Strand`
polylines by the iterated sweep of thesis 9.2.1: the plies are swept around
the yarn centreline and twisted along it, then the fibres are swept around
each ply centreline and twisted along *that*; optional fly-away fibres leave
the yarn surface. :func:`~precompute.geometry.tube.tube_mesh` turns strands
into a triangle mesh. Every sweep level offsets points in the
rotation-minimizing frame of the curve below it
(:func:`~precompute.geometry.frames.frames`), closed up on periodic curves.

Twist
-----
``ply_twist`` and ``fibre_twist`` are turns per scene unit of length of the
curve they wind around (the sign is the twist direction, S or Z). On a
periodic curve the number of turns per period, ``twist · L`` (L the arc
length of one period), is rounded to the nearest whole number, and to at
least one turn when the asked twist is non-zero, so every strand closes up
onto itself shifted by the period. Open curves use the twist as given.

Flattened sections
------------------
A yarn curve with a :class:`~precompute.geometry.sections.YarnSection`
(``curve.section``) is swept as a round one, then every ply and fibre point
is moved into the flattened section by
:meth:`~precompute.geometry.sections.YarnSection.map_disk`, in the flat frame
of the yarn centreline (:func:`~precompute.geometry.frames.flat_frames`):
the plies and fibres keep their order and their share of the section, and
an elliptical section keeps their density exactly (the map has determinant
1). Solid yarns and solid plies become strands with the section (elliptical
or lenticular tubes); fibres stay round.

Materials
---------
A strand has one material id. The yarn curve carries one id per Bézier
segment; the sweep samples every segment boundary where the id changes, and
splits each fibre (ply, yarn) there into open strands, one per run of equal
material, which share their end points. A periodic yarn of one material gives
periodic strands; a yarn whose material changes (a knit's legs and loop)
gives open pieces that together cover one period, pieces crossing the
period's end continuing with ``+ shift``. Open pieces are capped by
:func:`~precompute.geometry.tube.tube_mesh`, so each piece's tube is closed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.limits import MAX_STRAND_POINTS
from ..core.schema import OptionalRecord, param
from ..core.vectors import unit_rows
from .bezier import bezier_eval
from .frames import flat_frames, frames
from .sections import YarnSection
from .tile import Strand, YarnCurve

__all__ = [
    "YarnSpec",
    "sweep",
    "sweep_all",
    "ply_radius",
    "fibre_offsets",
]

_EPS = 1e-12
#: Dense samples per Bézier segment for arc-length tables.
_DENSE = 48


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
    plies: int = param(1, kind="integer", lo=1, hi=64, doc="plies twisted together (1 = no plies)")
    fibres_per_ply: int = param(0, kind="integer", lo=0, hi=4096, doc="fibres per ply (0 = solid ply)")
    fibre_layout: str = param("rings", kind="choice", choices=("rings", "bitmap"),
                              doc="fibre cross-section: concentric rings or a bitmap")
    cross_section: Optional[tuple] = param(None, kind="matrix01", doc="0/1 cross-section bitmap (layout 'bitmap')")
    ply_twist: float = param(0.0, kind="number", lo=-1e4, hi=1e4, doc="ply turns per unit yarn length")
    fibre_twist: float = param(0.0, kind="number", lo=-1e4, hi=1e4, doc="fibre turns per unit ply length")
    fibre_radius: float = param(0.15, kind="number", lo=0.0, hi=1.0, lo_open=True, doc="fibre radius / ply radius")
    flyaways: float = param(0.0, kind="number", lo=0.0, hi=1e4, doc="fly-away fibres per unit yarn length")
    flyaway_length: float = param(3.0, kind="number", lo=0.0, lo_open=True, doc="fly-away length in yarn radii")
    seed: int = param(0, kind="integer", doc="random seed of the fly-aways")
    samples_per_radius: float = param(1.0, kind="number", lo=0.0, lo_open=True, hi=1024,
                                      doc="polyline points per yarn radius of length")
    samples_per_turn: int = param(12, kind="integer", lo=3, hi=1024, doc="polyline points per twist turn, at least")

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


def _check_points(curve: YarnCurve, count: int) -> None:
    """Refuse a sweep of more than :data:`~precompute.core.limits.MAX_STRAND_POINTS` points, before it is built."""
    if count > MAX_STRAND_POINTS:
        raise InputError(f"yarn {curve.yarn}: the [yarn] settings (plies, fibres_per_ply, twists, samples_per_*, "
                         f"flyaways) ask for {count:.3g} strand points, more than the limit of {MAX_STRAND_POINTS}")


def _sample_curve(curve: YarnCurve, step: float, extra_turns: float, copies: int = 1):
    """Resample a centreline at near-uniform arc length, with points at every material change.

    Returns
    -------
    s : (P,) float64 arc length of each point
    pts : (P,3) float64
    edge_mat : (E,) int32 material of each edge (E = P periodic, P - 1 open)
    length : float
        Arc length of one period (periodic) or of the curve (open).
    u : (P,) float64
        Knot parameter of each point (segment index + Bézier parameter; a
        profiled section's :meth:`~precompute.geometry.sections.YarnSection.aspect_at`).

    ``copies`` polylines of P points each will be swept from it (plies ×
    fibres): :func:`_check_points` refuses too many before anything is built.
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
    _check_points(curve, n * copies)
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
    knot = np.concatenate([np.arange(S * _DENSE) / _DENSE, [float(S)]])
    return s, pts, mats[seg].astype(np.int32), length, np.interp(s, cum, knot)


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
    s, pts, edge_mat, length, u = _sample_curve(curve, step, 0, copies=spec.plies * max(nf, 1))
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
        return _flatten(curve, plies, pts, t, n, u), rp, (s, pts, t, n, b, length, edge_mat, u)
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
    return _flatten(curve, fib.reshape(-1, len(s), 3), pts, t, n, u), rf, (s, pts, t, n, b, length, edge_mat, u)


def _flatten(curve: YarnCurve, lines, pts, t, n, knot):
    """Move swept points ``lines (M,P,3)`` around centreline ``pts (P,3)`` at knot parameters ``knot (P,)``
    into the curve's section (its aspect there)."""
    if curve.section is None:
        return lines
    w, u = flat_frames(t, n)
    v = lines - pts[None]
    e = curve.section.aspect_at(knot)[None] if curve.section.profile else None
    x, y = curve.section.map_disk(np.sum(v * w[None], -1), np.sum(v * u[None], -1), curve.radius, e)
    along = np.sum(v * t[None], -1)
    return pts[None] + x[..., None] * w[None] + y[..., None] * u[None] + along[..., None] * t[None]


def _flyaways(curve: YarnCurve, spec: YarnSpec, fibre_r: float, centre):
    s, pts, t, n, b, length, edge_mat, knot = centre
    count = int(round(spec.flyaways * length))
    _check_points(curve, 6 * count)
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
    start = _flatten(curve, (pts[idx] + (R - fibre_r) * radial)[None], pts[idx], t[idx], n[idx], knot[idx])[0]
    d = unit_rows(np.cos(elev)[:, None] * radial + (sign * np.sin(elev))[:, None] * t[idx])
    q = np.linspace(0.0, 1.0, 6)
    bend = unit_rows(curl - np.sum(curl * d, axis=1, keepdims=True) * d)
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
    section = curve.section if spec.n_fibres == 0 else None  # solid yarns and plies keep the section
    out = []
    if section is not None and section.profile:
        # The strand's section follows the yarn's aspect at its points: split the aspect with the points.
        e = section.aspect_at(centre[7])
        sh4 = None if shift is None else np.append(shift, 0.0)
        for line in lines:
            for pe, mat, sh in _split(np.column_stack([line, e]), edge_mat, sh4):
                out.append(Strand(pe[:, :3], radius, mat, curve.yarn, None if sh is None else sh[:3],
                                  YarnSection.along(section.shape, pe[:, 3])))
    else:
        for line in lines:
            for pts, mat, sh in _split(line, edge_mat, shift):
                out.append(Strand(pts, radius, mat, curve.yarn, sh, section))
    fr = spec.fibre_radius * ply_radius(curve.radius, spec.plies)
    out += _flyaways(curve, spec, fr, centre)
    return out


def sweep_all(curves, spec: Optional[YarnSpec] = None) -> list:
    """:func:`sweep` of every curve, concatenated."""
    out = []
    for c in curves:
        out += sweep(c, spec)
    return out

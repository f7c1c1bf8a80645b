"""Weft-knit stitch skeletons as periodic cubic Bézier yarn curves (thesis 3.3, 8.3, 9.2.1).

A tile holds ``stitches`` wales × ``rows`` courses. Every course is its own
yarn (``yarn`` id = row index): in a periodic tile a course never ends, it
continues into the next stitch of the same row, so its curve is periodic in
x with ``shift = (px, 0, 0)``. In real weft knitting the course does go on
into the next row (at the fabric edge for flat knitting, as a helix for
circular knitting), but that happens outside any repeat, so inside the repeat
each course is a closed periodic curve. The rows repeat in y by the period
``py = rows * stitch_height``: the course above the tile is the copy of row 0
shifted by ``(0, py, 0)``.

The loop of one stitch (a "needle loop") follows, for ``t`` in ``[0, 2π)``
per stitch (``w`` stitch width, ``h`` stitch height = course spacing)::

    x(t) = w t / 2π + a sin 2t          (a = 0.24 w: the head bulges, the neck narrows)
    y(t) = y_r - 0.9 h cos t             (y_r = (r + 1/2) h; the loop is 1.8 h tall)
    z(t) = c0 + c1 cos t + c2 cos 2t     (per stitch type, see below)

``t = 0`` is the sinker loop between two stitches (bottom), ``t = π/2`` and
``3π/2`` are the legs at their neck, ``t = π`` is the head (top). A loop is
almost two course spacings tall, so the head of row r lies just below the
neck of row r + 1, where it passes between the legs of that loop and the
fabric plane, and the sinker of row r + 1 passes behind (knit) the legs of
row r just above its neck: this is the interlocking. In x, the lower half of
each leg bulges towards the wale's centre and the upper half away from it
(the ``a sin 2t`` term), so the legs of row r + 1 run inside the head of
row r, as in a real loop. The constants (0.24, 0.9) maximize the thickest
yarn that fits: about ``0.12 w`` for jersey (``loop_depth >= 0.2 w``). The z profile decides from which side each loop is
drawn through the one below (3.3.1):

* knit (jersey, back to front): legs in front, head and sinker behind
  (``z = -d cos 2t``); the face shows the legs (the V's), the back the bumps.
* purl (front to back): the same stitch mirrored in z (``z = +d cos 2t``).
* rib: knit and purl wales side by side in one course; the sinker between a
  knit and a purl wale crosses the fabric plane (the z coefficients blend with
  a smoothstep over ``|t| < π/8`` around the stitch border, where the sinker
  passes between the two wales' legs).
* garter: knit row, purl row. The crossings of rows r and r + 1 are decided
  by the stitch type of row r + 1, so the profiles differ from jersey:
  knit rows ``z = -d cos t`` (sinker behind, legs in the plane, head in
  front), purl rows ``z = +d cos t``.

Each stitch is written as 8 cubic Bézier segments (knots every π/4), made
from the analytic curve's values and derivatives at the knots (cubic Hermite
interpolation), so the curve is C1 at every join, across stitches and across
the period. Segment roles (9.2.1): segments 1, 2, 5, 6 of a stitch are the
legs (``leg_material``), 3, 4 the head and 7, 0 the sinker loop
(``loop_material``); with ``row_materials`` every part of row r takes the
colour ``row_materials[r % n]``: the head of row r keeps row r's colour even
where it lies among the legs of row r + 1, which is the point of 9.2.1's
separate loop and leg ids.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
import numpy as np

from ..core.errors import InputError
from ..core.limits import MAX_COORDINATE, MIN_EXTENT
from ..core.schema import Record, param, record_problems
from .bezier import bezier_points, min_curvature_radius
from .checks import require_relaxed_apart
from .relax import RelaxFields, relax_yarns
from .tile import ClothTile, YarnCurve
from .yarn import sweep

__all__ = [
    "KnitSpec",
    "STITCHES",
    "SEGMENTS_PER_STITCH",
    "stitch_layout",
    "stitch_skeleton",
    "build_knit",
    "knit_clearance",
    "segment_role",
]

STITCHES = ("jersey", "purl", "rib1x1", "rib2x2", "garter")
SEGMENTS_PER_STITCH = 8
_HEAD_BULGE = 0.24  # a / w
_LOOP_HALF = 0.9  # loop half-height / course spacing
_RIB_BLEND = math.pi / 8  # half-width in t of the knit↔purl transition at a stitch border
_LEG_SEGMENTS = (1, 2, 5, 6)
# (stitches, rows) of the smallest repeat of each pattern
_REPEAT = {"jersey": (1, 1), "purl": (1, 1), "rib1x1": (2, 1), "rib2x2": (4, 1), "garter": (1, 2)}
_MAX_STITCHES = 16
_MAX_ROWS = 16
_CLEARANCE_MARGIN = 0.02  # validator demands centreline gap >= (2 + margin) r


def _row_materials_problems(value):
    """(canonical tuple, [messages]) for ``row_materials``."""
    if value is None:
        return (), []
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        return None, [f"expected an array of material ids (integers >= 0), got {type(value).__name__}"]
    out, problems = [], []
    for k, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or int(v) < 0:
            problems.append(f"[{k}]: expected a material id (an integer >= 0), got {v!r}")
        else:
            out.append(int(v))
    return (None, problems) if problems else (tuple(out), [])


@dataclass(frozen=True)
class KnitSpec(RelaxFields, Record):
    """Parameters of a weft-knit tile (:func:`build_knit`).

    Attributes
    ----------
    stitch : str
        ``"jersey"`` (plain knit), ``"purl"`` (jersey drawn back to front: the
        face shows purl bumps), ``"rib1x1"``, ``"rib2x2"`` (knit and purl
        wales alternating), ``"garter"`` (knit row, purl row).
    stitch_width : float
        Wale spacing (x), scene units.
    stitch_height : float
        Course spacing (y), scene units; one loop is 1.8 course spacings tall.
    loop_depth : float
        z amplitude ``d`` of the yarn centreline: the yarn stays in
        ``[-d, d]``.
    yarn_radius : float
        Yarn radius; must leave room for the loops to interlock (checked).
    stitches : int
        Tile width in stitches; a multiple of the pattern's repeat (jersey,
        purl, garter 1; rib1x1 2; rib2x2 4); 0 = one repeat.
    rows : int
        Tile height in rows; a multiple of the pattern's repeat (garter 2,
        others 1) and of ``len(row_materials)``; 0 = the smallest such.
    leg_material, loop_material : int
        Material ids of the legs and of the loop (head and sinker), 9.2.1.
    row_materials : tuple of int
        Optional material ids cycled per row; when given, every segment of
        row r has id ``row_materials[r % n]`` (and ``leg_material`` /
        ``loop_material`` are not used). Empty = off. This field is checked
        by :meth:`problems` (the schema has no integer-list kind).
    loop_length : float
        Yarn length of one stitch (scene units) a relaxed tile keeps: the
        knitting machine fixes it, so the relaxation pulls the skeleton's
        loops (usually longer) tight until they jam, and the legs incline
        into the V; 0 keeps the skeleton's own loop length. Only used with
        ``relax``; left out of :meth:`to_dict` at 0.
    relax, section, bending, flattening, stretch, relax_tolerance, relax_iterations
        Yarn section and relaxation (:class:`~precompute.geometry.relax.RelaxFields`);
        left out of :meth:`to_dict` at their defaults.
    """

    _label = "knit"
    stitch: str = param("jersey", kind="choice", choices=STITCHES, doc="stitch pattern")
    stitch_width: float = param(1.0, kind="number", lo=MIN_EXTENT, hi=MAX_COORDINATE,
                                doc="wale spacing (x), scene units")
    stitch_height: float = param(0.8, kind="number", lo=MIN_EXTENT, hi=MAX_COORDINATE,
                                 doc="course spacing (y), scene units")
    loop_depth: float = param(0.3, kind="number", lo=MIN_EXTENT, hi=MAX_COORDINATE,
                              doc="z amplitude of the yarn centreline")
    yarn_radius: float = param(0.1, kind="number", lo=MIN_EXTENT, hi=MAX_COORDINATE, doc="yarn radius, scene units")
    stitches: int = param(0, kind="integer", lo=0, hi=_MAX_STITCHES,
                          doc="tile width in stitches (multiple of the repeat; 0 = one repeat)")
    rows: int = param(0, kind="integer", lo=0, hi=_MAX_ROWS,
                      doc="tile height in rows (multiple of the repeat; 0 = smallest)")
    leg_material: int = param(0, kind="integer", lo=0, doc="material id of the legs")
    loop_material: int = param(1, kind="integer", lo=0, doc="material id of the loop (head and sinker)")
    row_materials: tuple = field(default=(), metadata={"doc": "material ids cycled per row (optional)"})
    loop_length: float = param(0.0, kind="number", lo=0.0, hi=MAX_COORDINATE,
                               doc="yarn length per stitch a relaxed tile keeps (0: the skeleton's)")
    _omit_at_default = ("loop_length",)

    @classmethod
    def problems(cls, values, where: str = "") -> list:
        """Every problem of a mapping of knit parameters (preset validation).

        Use this instead of :func:`~precompute.core.schema.record_problems` for
        knit tables: it does the same (unknown keys, types, ranges,
        :meth:`_cross_problems`) and also checks ``row_materials``, which
        the schema has no kind for. Returns one-line messages.
        """
        return cls.check(values, where)[1]

    @classmethod
    def check(cls, values, where: str = "") -> tuple:
        """(canonical values, problems) of a mapping of knit parameters, ``row_materials`` included."""
        at = (lambda k: f"{where}.{k}" if where else k)
        values = dict(values)
        rm = values.pop("row_materials", ())
        out, problems = record_problems(cls, values, where)
        canon, ps = _row_materials_problems(rm)
        problems += [f"{at('row_materials')}{p if p.startswith('[') else ': ' + p}" for p in ps]
        if canon and out.get("stitch") in _REPEAT and out.get("rows"):
            need = _lcm(_REPEAT[out["stitch"]][1], len(canon))
            if out["rows"] % need:
                problems.append(f"{at('rows')}: row_materials cycles every {len(canon)} rows; "
                                f"use a multiple of {need} (or 0)")
        out["row_materials"] = canon
        return out, problems

    @staticmethod
    def _cross_problems(v):
        """[(key, message)] for rules across fields (repeat sizes, yarn too thick)."""
        out = []
        stitch = v.get("stitch")
        if stitch is None:
            return out
        sx, sy = _REPEAT[stitch]
        if "stitches" in v and v["stitches"] % sx:
            out.append(("stitches", f"{stitch} repeats every {sx} stitches; use a multiple of {sx} (or 0)"))
        if "rows" in v and v["rows"] % sy:
            out.append(("rows", f"{stitch} repeats every {sy} rows; use a multiple of {sy} (or 0)"))
        keys = ("stitch_width", "stitch_height", "loop_depth", "yarn_radius")
        if all(k in v for k in keys):
            w, h, d, r = (float(v[k]) for k in keys)
            curves, period = _skeleton(stitch, w, h, d, r, sx, sy, None)
            gap, where, curv = knit_clearance(curves, period, samples=16)
            need = _CLEARANCE_MARGIN * r
            if gap < need or curv < r:
                msg = (f"yarn too thick for the stitch: yarns would intersect "
                       f"(closest centrelines {2 * r + gap:.4g} apart, {where}, need >= {2 * r * (1 + _CLEARANCE_MARGIN / 2):.4g})"
                       if gap < need else
                       f"yarn too thick for the stitch: the loops bend tighter (radius {curv:.4g}) than the yarn radius")
                out.append(("yarn_radius", msg + "; use a thinner yarn, a deeper loop_depth or larger stitches"))
        return out


def _lcm(a: int, b: int) -> int:
    return a * b // math.gcd(a, b)


def stitch_layout(spec: KnitSpec) -> tuple:
    """The tile's stitch types.

    Returns
    -------
    tuple of tuple of str
        ``layout[r][k]`` is ``"knit"`` or ``"purl"`` for stitch k of row r
        (shape rows × stitches), the loop drawn back to front or front to back.
    """
    nx, ny = _tile_size(spec)
    return tuple(tuple(_stitch_type(spec.stitch, k, r) for k in range(nx)) for r in range(ny))


def _tile_size(spec: KnitSpec) -> tuple:
    sx, sy = _REPEAT[spec.stitch]
    nx = spec.stitches or sx
    ny = spec.rows or _lcm(sy, len(spec.row_materials) or 1)
    return nx, ny


def _stitch_type(stitch: str, k: int, r: int) -> str:
    if stitch == "jersey":
        return "knit"
    if stitch == "purl":
        return "purl"
    if stitch == "rib1x1":
        return "knit" if k % 2 == 0 else "purl"
    if stitch == "rib2x2":
        return "knit" if k % 4 < 2 else "purl"
    return "knit" if r % 2 == 0 else "purl"  # garter


def _z_coefficients(stitch: str, kind: str, d: float) -> np.ndarray:
    """(c0, c1, c2) of ``z = c0 + c1 cos t + c2 cos 2t`` for one stitch."""
    s = 1.0 if kind == "knit" else -1.0
    if stitch == "garter":
        return np.array([0.0, -s * d, 0.0])
    return np.array([0.0, 0.0, -s * d])


def _course(coefs: np.ndarray, w: float, h: float, y_row: float, t: np.ndarray):
    """Analytic course curve and its derivative at parameters ``t``.

    Parameters
    ----------
    coefs : (S,3) float64
        z coefficients per stitch of the course.
    t : (N,) float64
        Parameters in ``[0, 2π S]``.

    Returns
    -------
    p, dp : (N,3) float64
        Points and derivatives d/dt.
    """
    n = len(coefs)
    a = _HEAD_BULGE * w
    x = w * t / (2 * math.pi) + a * np.sin(2 * t)
    dx = w / (2 * math.pi) + 2 * a * np.cos(2 * t)
    hl = _LOOP_HALF * h
    y = y_row - hl * np.cos(t)
    dy = hl * np.sin(t)
    # per-stitch coefficients, blended by a smoothstep over |t - 2πk| < _RIB_BLEND at stitch borders
    border = np.rint(t / (2 * math.pi))
    u = np.clip((t - 2 * math.pi * border + _RIB_BLEND) / (2 * _RIB_BLEND), 0.0, 1.0)
    beta = u * u * (3 - 2 * u)
    dbeta = np.where((u > 0) & (u < 1), 6 * u * (1 - u) / (2 * _RIB_BLEND), 0.0)
    prev = coefs[(border.astype(np.int64) - 1) % n]
    cur = coefs[border.astype(np.int64) % n]
    c = prev + (cur - prev) * beta[:, None]
    dc = (cur - prev) * dbeta[:, None]
    cos1, sin1, cos2, sin2 = np.cos(t), np.sin(t), np.cos(2 * t), np.sin(2 * t)
    z = c[:, 0] + c[:, 1] * cos1 + c[:, 2] * cos2
    dz = dc[:, 0] + dc[:, 1] * cos1 + dc[:, 2] * cos2 - c[:, 1] * sin1 - 2 * c[:, 2] * sin2
    return np.stack([x, y, z], axis=1), np.stack([dx, dy, dz], axis=1)


def _skeleton(stitch, w, h, d, r, nx, ny, mats):
    """Yarn curves and period of an ``nx`` × ``ny`` tile; ``mats(row, seg) -> id`` or None (zeros)."""
    period = np.array([nx * w, ny * h])
    dt = 2 * math.pi / SEGMENTS_PER_STITCH
    n_seg = nx * SEGMENTS_PER_STITCH
    t = np.arange(n_seg + 1) * dt
    shift = np.array([nx * w, 0.0, 0.0])
    curves = []
    for row in range(ny):
        coefs = np.stack([_z_coefficients(stitch, _stitch_type(stitch, k, row), d) for k in range(nx)])
        p, dp = _course(coefs, w, h, (row + 0.5) * h, t)
        p[-1] = p[0] + shift  # exactly periodic
        dp[-1] = dp[0]
        ctrl = np.empty((n_seg, 4, 3))
        ctrl[:, 0] = p[:-1]
        ctrl[:, 1] = p[:-1] + dp[:-1] * (dt / 3)
        ctrl[:, 2] = p[1:] - dp[1:] * (dt / 3)
        ctrl[:, 3] = p[1:]
        m = np.zeros(n_seg, np.int32) if mats is None else np.array(
            [mats(row, s % SEGMENTS_PER_STITCH) for s in range(n_seg)], np.int32)
        curves.append(YarnCurve(control=ctrl, radius=r, yarn=row, materials=m, shift=shift))
    return tuple(curves), period


def segment_role(seg: int) -> str:
    """``"leg"`` or ``"loop"`` for segment ``seg`` (0..7) of a stitch (9.2.1)."""
    return "leg" if seg % SEGMENTS_PER_STITCH in _LEG_SEGMENTS else "loop"


def stitch_skeleton(spec: KnitSpec) -> tuple:
    """The yarn centrelines of a knit tile.

    Parameters
    ----------
    spec : KnitSpec

    Returns
    -------
    curves : tuple of YarnCurve
        One periodic curve per row (``yarn`` = row index), ``8 * stitches``
        cubic segments each, ``shift = (px, 0, 0)``.
    period : (2,) float64
        ``(stitches * stitch_width, rows * stitch_height)``.
    """
    if not isinstance(spec, KnitSpec):
        raise InputError(f"knit: expected a KnitSpec, got {type(spec).__name__}")
    nx, ny = _tile_size(spec)
    rm = spec.row_materials

    def mats(row, seg):
        if rm:
            return rm[row % len(rm)]
        return spec.leg_material if segment_role(seg) == "leg" else spec.loop_material

    return _skeleton(spec.stitch, spec.stitch_width, spec.stitch_height, spec.loop_depth,
                     spec.yarn_radius, nx, ny, mats)


def _material_names(spec: KnitSpec) -> tuple:
    if spec.row_materials:
        n = max(spec.row_materials) + 1
        return tuple(f"row colour {k}" if k in spec.row_materials else f"material {k}" for k in range(n))
    n = max(spec.leg_material, spec.loop_material) + 1
    names = [f"material {k}" for k in range(n)]
    names[spec.loop_material] = "loop"
    names[spec.leg_material] = "legs" if spec.leg_material != spec.loop_material else "yarn"
    return tuple(names)


def _continuation(c: YarnCurve, period, i: int):
    """How many curve lengths on the copy of ``c`` shifted by ``i`` periods in x lies, or None."""
    if i == 0:
        return 0
    if c.shift is None or abs(c.shift[1]) > 1e-9 * period[1] or abs(c.shift[2]) > 1e-9:
        return None
    m = c.shift[0] / period[0]
    if abs(m - round(m)) > 1e-9 or round(m) == 0 or i % round(m):
        return None
    return i // round(m)


def knit_clearance(curves, period, *, samples: int = 24) -> tuple:
    """Smallest surface gap between yarn tubes, periodic images included.

    The gap of two centreline points is their distance minus both radii.
    Pairs on different yarns (or different periodic copies of a row in y)
    always count; pairs on the same course count when they are more than
    ``π r`` apart along the curve (closer ones are neighbours along the
    tube, and a tube whose radius of curvature is at least ``r`` never
    touches itself there).

    Parameters
    ----------
    curves : sequence of YarnCurve
    period : (2,) float
    samples : int
        Points per Bézier segment.

    Returns
    -------
    gap : float
        Smallest gap (negative: the tubes interpenetrate).
    where : str
        Which pair gave it, for messages.
    bend : float
        Smallest radius of curvature of any centreline.
    """
    period = np.asarray(period, float)
    curves = list(curves)
    seg_pts, seg_arc, lengths = [], [], []
    for c in curves:
        p = bezier_points(c, samples, with_end=False)
        nxt = np.vstack([p[1:], p[:1] + (c.shift if c.shift is not None else 0.0)])
        step = np.linalg.norm(nxt - p, axis=1)
        if c.shift is None:
            step[-1] = 0.0
        arc = np.concatenate([[0.0], np.cumsum(step)[:-1]])
        seg_pts.append(p.reshape(c.n_segments, samples, 3))
        seg_arc.append(arc.reshape(c.n_segments, samples))
        lengths.append(step.sum())
    rmax = max(c.radius for c in curves)
    lo = np.min([p.reshape(-1, 3).min(0) for p in seg_pts], axis=0)
    hi = np.max([p.reshape(-1, 3).max(0) for p in seg_pts], axis=0)
    reach = hi - lo + 4 * rmax
    ni = int(math.ceil(reach[0] / period[0]))
    nj = int(math.ceil(reach[1] / period[1]))
    # base segments A and their periodic images B
    A = np.concatenate(seg_pts)
    A_arc = np.concatenate(seg_arc)
    A_curve = np.concatenate([np.full(c.n_segments, k) for k, c in enumerate(curves)])
    B, B_arc, B_curve, B_ij = [], [], [], []
    for k, c in enumerate(curves):
        for i in range(-ni, ni + 1):
            for j in range(-nj, nj + 1):
                off = np.array([i * period[0], j * period[1], 0.0])
                turns = _continuation(c, period, i) if j == 0 else None
                B.append(seg_pts[k] + off)
                # arc parameter along the same curve; NaN marks a different physical yarn
                B_arc.append(seg_arc[k] + turns * lengths[k] if turns is not None else np.full_like(seg_arc[k], np.nan))
                B_curve.append(np.full(c.n_segments, k))
                B_ij.append(np.tile([i, j], (c.n_segments, 1)))
    B, B_arc, B_curve, B_ij = np.concatenate(B), np.concatenate(B_arc), np.concatenate(B_curve), np.concatenate(B_ij)
    radius = np.array([c.radius for c in curves])
    a_lo, a_hi, b_lo, b_hi = A.min(1), A.max(1), B.min(1), B.max(1)
    box = np.maximum(0.0, np.maximum(a_lo[:, None] - b_hi[None], b_lo[None] - a_hi[:, None]))
    box = np.linalg.norm(box, axis=-1)  # (NA, NB) lower bound of the segment pair's distance
    ia, ib = np.nonzero(box < radius[A_curve][:, None] + radius[B_curve][None] + 2 * rmax)
    best, where = math.inf, "no yarns near each other"
    if len(ia):
        dist = np.linalg.norm(A[ia][:, :, None, :] - B[ib][:, None, :, :], axis=-1)  # (K, n, n)
        same = A_curve[ia] == B_curve[ib]
        s = A_arc[ia][:, :, None] - B_arc[ib][:, None, :]
        near = same[:, None, None] & (np.abs(s) < math.pi * radius[A_curve[ia]][:, None, None])  # NaN -> False
        dist = np.where(near, np.inf, dist)
        gap = dist.min(axis=(1, 2)) - radius[A_curve[ia]] - radius[B_curve[ib]]
        m = int(np.argmin(gap))
        best = float(gap[m])
        ca, cb = curves[A_curve[ia[m]]], curves[B_curve[ib[m]]]
        i, j = (int(v) for v in B_ij[ib[m]])
        where = (f"yarn {ca.yarn} with itself" if ca is cb and not np.isnan(B_arc[ib[m], 0]) else
                 f"yarn {ca.yarn} and yarn {cb.yarn}" + (f" shifted ({i}, {j}) periods" if (i or j) else ""))
    bend = min(min_curvature_radius(c, samples) for c in curves)
    return best, where, bend


def build_knit(spec: KnitSpec, yarn=None, *, name: str = "knit", progress=None) -> ClothTile:
    """A periodic weft-knit tile.

    Parameters
    ----------
    spec : KnitSpec
    yarn : YarnSpec or None
        Yarn structure (plies, fibres) swept along each course with
        :func:`.yarn.sweep`; None: the course centrelines with
        ``yarn_radius`` (as ``sweep`` does, split where the material id
        changes, so legs and loop keep their ids).
    name : str
    progress : callable or None
        ``(fraction, message)`` of the relaxation (``spec.relax``).

    Returns
    -------
    ClothTile
        ``kind="knit"``; ``params`` holds the spec (``to_dict()``), the
        stitch layout and the role (``"leg"``/``"loop"``) of every segment
        of a stitch (a relaxed course has ``m`` segments per skeleton
        segment, ``8 m`` per stitch, each with its skeleton segment's role),
        and with ``spec.relax`` the minimisation's figures (``"relax"``).
    """
    curves, period = stitch_skeleton(spec)
    per = 1
    relaxed = None
    if spec.relax:
        length = None if spec.loop_length <= 0 else np.full(len(curves), _tile_size(spec)[0] * spec.loop_length)
        relaxed = relax_yarns(curves, period, spec, None, progress, length=length)
        per = relaxed.curves[0].n_segments // curves[0].n_segments
        curves = relaxed.curves
        require_relaxed_apart("knit", period, curves)
    strands = [s for c in curves for s in sweep(c, yarn)]
    roles = tuple(segment_role(s // per) for s in range(SEGMENTS_PER_STITCH * per))
    params = {"knit": spec.to_dict(), "layout": stitch_layout(spec), "segment_roles": roles}
    if relaxed is not None:
        params["relax"] = relaxed.summary()
    return ClothTile(kind="knit", period=period, yarns=curves, strands=tuple(strands),
                     material_names=_material_names(spec), name=name, params=params)

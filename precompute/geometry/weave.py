"""Woven cloth tiles (thesis 3.2): warp and weft yarn centrelines following a weave pattern.

One tile is exactly one repeat of the pattern. Pattern row ``r`` is the weft
at ``y = (r + 0.5) · weft_spacing``, running along x; column ``c`` the warp at
``x = (c + 0.5) · warp_spacing``, running along y; ``1`` means the warp passes
over the weft at that crossing (the convention of
:mod:`~precompute.geometry.patterns` and the heightfield weave).

Crimp
-----
At every crossing the warp and weft centrelines are one above the other,
``D = (r_warp + r_weft)(1 + clearance)`` apart, so the yarn surfaces touch
(or keep the clearance) without interpenetrating. ``crimp`` shares ``D``
between the two: the warp's z swings between ``±crimp·D`` and the weft's
between ``±(1 - crimp)·D``. crimp 0.5 bends both alike, 0 keeps the warps
straight, 1 the wefts. Between two crossings a yarn is one cubic Bézier
segment with horizontal tangents at both crossings (inner control points
half-way), so over → under transitions are smooth (C1) and floats are flat.
A yarn too thick for its spacing, or a crimp that makes a yarn bend around
its neighbour more tightly than the yarns' radii allow, is rejected.

Flattened and relaxed
---------------------
With ``section = "ellipse"`` or ``"lenticular"`` the yarns carry flattened
sections of their round area (:mod:`.sections`); the crossings are then the
sections' half-heights apart, and yarns too thick for the round skeleton
start from the least flattened (and, if needed, a looser) skeleton that
keeps them apart. With ``relax = true`` the skeleton is relaxed by
:func:`~precompute.geometry.relax.relax_yarns` under the warp and weft
tensions; ``relax = false`` keeps this module's parametric yarns.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InputError
from ..core.limits import MAX_COORDINATE, MIN_EXTENT
from ..core.schema import Record, describe, is_int, param, record_problems
from .checks import require_relaxed_apart, yarn_separation
from .patterns import pattern_from_spec, validate_pattern
from .relax import RelaxFields, relax_yarns, skeleton_gap
from .sections import YarnSection
from .tile import ClothTile, YarnCurve
from .yarn import YarnSpec, sweep_all

__all__ = ["WeaveSpec", "build_weave", "weave_curves", "weave_skeleton"]

_LISTS = ("warp_materials", "weft_materials")


def _ids(name, value):
    """(tuple of int, problems) for a non-empty list of material ids >= 0."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if is_int(value):
        value = (value,)
    if not isinstance(value, (list, tuple)) or len(value) == 0:
        return None, [(name, f"expected a non-empty array of material ids, got {describe(value)}")]
    bad = [k for k, v in enumerate(value) if not is_int(v) or int(v) < 0]
    if bad:
        return None, [(f"{name}[{bad[0]}]", f"must be an integer >= 0, got {describe(value[bad[0]])}")]
    return tuple(int(v) for v in value), []


#: Starting aspect ratios tried for a flattened weave's skeleton when the round one does not fit.
_START_ASPECTS = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0)
#: Factors on the crossing separation tried with them (a steeper, looser start the relaxation tightens).
_START_LIFTS = (1.0, 1.5, 2.0, 3.0)


@dataclass(frozen=True)
class WeaveSpec(RelaxFields, Record):
    """A woven tile (thesis 3.2).

    Attributes
    ----------
    pattern : tuple of tuple of int
        0/1 interlacing matrix ``(R, C)`` or a name (``"plain"``,
        ``"twill 2/2"``, ``"satin 5"``, ``"basket 2"``); row = weft, column =
        warp, 1 = warp over weft.
    warp_spacing, weft_spacing : float
        Distance between neighbouring warps (along x) and wefts (along y),
        scene units.
    warp_radius, weft_radius : float
        Yarn radii, scene units; ``2 · radius <= spacing``.
    crimp : float
        Share of the crossing separation taken by the warp's swing, [0, 1]
        (see the module notes).
    clearance : float
        Extra separation at the crossings, a fraction of
        ``r_warp + r_weft``, >= 0.
    warp_materials, weft_materials : tuple of int
        Material ids cycled over the warps (resp. wefts): ``(0, 0, 2)``
        makes every third warp a stripe of material 2. Not schema-checked
        fields (the schema has no integer-list kind): checked in
        ``__post_init__`` and by :meth:`problems`.
    warp_tension, weft_tension : float
        Relative yarn tensions of a relaxed weave (``relax = true``): the
        tighter family straightens, the other crimps around it.
    relax, section, bending, flattening, stretch, relax_tolerance, relax_iterations
        Yarn section and relaxation (:class:`~precompute.geometry.relax.RelaxFields`);
        left out of :meth:`to_dict` at their defaults.
    """

    _label = "weave"
    pattern: tuple = param("plain", kind="pattern", parse=pattern_from_spec,
                           doc="0/1 interlacing matrix or name ('plain', 'twill 2/2')")
    warp_spacing: float = param(1.0, kind="number", lo=MIN_EXTENT, hi=MAX_COORDINATE, doc="distance between warps (x)")
    weft_spacing: float = param(1.0, kind="number", lo=MIN_EXTENT, hi=MAX_COORDINATE, doc="distance between wefts (y)")
    warp_radius: float = param(0.25, kind="number", lo=MIN_EXTENT, hi=MAX_COORDINATE, doc="warp yarn radius")
    weft_radius: float = param(0.25, kind="number", lo=MIN_EXTENT, hi=MAX_COORDINATE, doc="weft yarn radius")
    crimp: float = param(0.5, kind="number", lo=0.0, hi=1.0, doc="share of the crossing separation the warp swings")
    clearance: float = param(0.01, kind="number", lo=0.0, hi=100.0,
                             doc="extra separation at crossings / (r_warp + r_weft)")
    warp_materials: tuple = field(default=(0,))
    weft_materials: tuple = field(default=(1,))
    warp_tension: float = param(1.0, kind="number", lo=0.0, lo_open=True, hi=1e3,
                                doc="relative warp tension (relaxed weaves)")
    weft_tension: float = param(1.0, kind="number", lo=0.0, lo_open=True, hi=1e3,
                                doc="relative weft tension (relaxed weaves)")
    _omit_at_default = ("warp_tension", "weft_tension")

    @classmethod
    def check(cls, values, where: str = "") -> tuple:
        """(canonical values, problems) of a mapping of weave parameters, the material id lists included."""
        plain = {k: v for k, v in values.items() if k not in _LISTS}
        out, problems = record_problems(cls, plain, where)
        for name in _LISTS:
            if name in values:
                v, ps = _ids(name, values[name])
                problems += [f"{where}.{k}: {m}" if where else f"{k}: {m}" for k, m in ps]
                if not ps:
                    out[name] = v
            else:
                out[name] = (0,) if name == "warp_materials" else (1,)
        return out, problems

    @classmethod
    def problems(cls, values, where: str = "weave"):
        """Every problem of a parameter table (for preset validation), like :func:`record_problems`.

        Returns
        -------
        values : dict
        problems : list of str
        """
        return cls.check(values, where)

    @staticmethod
    def _cross_problems(v):
        out = []
        for fam in ("warp", "weft"):
            r, s = v.get(f"{fam}_radius"), v.get(f"{fam}_spacing")
            if r is not None and s is not None and 2 * r > s:
                out.append((f"{fam}_radius", f"{fam} yarns of radius {r:.6g} (diameter {2 * r:.6g}) do not fit "
                                             f"their spacing {s:.6g}; use radius <= {s / 2:.6g}"))
        return out


def weave_curves(spec: WeaveSpec, aspect=(1.0, 1.0), lift: float = 1.0):
    """Centrelines of one repeat.

    Parameters
    ----------
    spec : WeaveSpec
    aspect : (float, float)
        Aspect ratios of the warps' and the wefts' starting sections
        (``spec.section``, not round): the crossings are then
        ``(b_warp + b_weft)(1 + clearance)`` apart for the sections'
        half-heights b, and the curves carry the sections. Ignored for
        round sections.
    lift : float
        Factor >= 1 on the crossing separation (a looser start for a
        relaxation).

    Returns
    -------
    yarns : list of YarnCurve
        Warps first (yarn ids ``0 .. C-1``, along y, shift ``(0, py, 0)``),
        then wefts (``C .. C+R-1``, along x, shift ``(px, 0, 0)``).
    period : (2,) float
        ``(C · warp_spacing, R · weft_spacing)``.
    """
    pat = validate_pattern(spec.pattern)
    R, C = pat.shape
    sx, sy = spec.warp_spacing, spec.weft_spacing
    px, py = C * sx, R * sy
    sec_w, sec_f = (None, None) if spec.section == "round" else (YarnSection(spec.section, e) for e in aspect)
    hw = spec.warp_radius if sec_w is None else sec_w.half_axes(spec.warp_radius)[1]
    hf = spec.weft_radius if sec_f is None else sec_f.half_axes(spec.weft_radius)[1]
    D = (hw + hf) * (1.0 + spec.clearance) * lift
    aw, af = spec.crimp * D, (1.0 - spec.crimp) * D
    yarns = []

    def curve(along, across_pos, z, spacing, radius, yid, mat, shift, section):
        # along: 0 = x, 1 = y; crossings at (k + 0.5) * spacing, k = 0..n-1, closing at n.
        n = len(z)
        zz = np.concatenate([z, z[:1]])
        pos = (np.arange(n + 1) + 0.5) * spacing
        ctrl = np.zeros((n, 4, 3))
        t = np.array([0.0, 0.5, 0.5, 1.0])
        ctrl[:, :, along] = pos[:-1, None] + t[None] * spacing
        ctrl[:, :, 1 - along] = across_pos
        ctrl[:, :2, 2] = zz[:-1, None]
        ctrl[:, 2:, 2] = zz[1:, None]
        return YarnCurve(ctrl, radius, yid, np.full(n, mat), shift, section)

    for c in range(C):
        z = np.where(pat[:, c] == 1, aw, -aw).astype(np.float64)
        m = spec.warp_materials[c % len(spec.warp_materials)]
        yarns.append(curve(1, (c + 0.5) * sx, z, sy, spec.warp_radius, c, m, (0.0, py, 0.0), sec_w))
    for r in range(R):
        z = np.where(pat[r, :] == 1, -af, af).astype(np.float64)
        m = spec.weft_materials[r % len(spec.weft_materials)]
        yarns.append(curve(0, (r + 0.5) * sy, z, sx, spec.weft_radius, C + r, m, (px, 0.0, 0.0), sec_f))
    return yarns, np.array([px, py])


def build_weave(spec: WeaveSpec, yarn: YarnSpec | None = None, *, name: str = "weave", progress=None) -> ClothTile:
    """A woven :class:`ClothTile`: one pattern repeat, periodic yarns, their swept strands.

    Parameters
    ----------
    spec : WeaveSpec
    yarn : YarnSpec or None
        Ply/fibre structure of every yarn; None: solid yarns (one strand each).
    name : str
    progress : callable or None
        ``(fraction, message)`` of the relaxation (``spec.relax``).

    Returns
    -------
    ClothTile
        ``kind="weave"``, ``period = (C·warp_spacing, R·weft_spacing)``;
        with ``spec.relax`` the relaxed yarns (and ``params["relax"]``, the
        minimisation's figures), else the parametric ones.

    Raises
    ------
    InputError
        When the yarns interpenetrate (a yarn thick against its spacing with
        a strong crimp): centreline separation below ``r_a + r_b``.
    """
    if not isinstance(spec, WeaveSpec):
        raise InputError(f"build_weave needs a WeaveSpec, got {type(spec).__name__}")
    yarns, period = weave_skeleton(spec)
    relaxed = None
    if spec.relax:
        C = validate_pattern(spec.pattern).shape[1]
        tension = [spec.warp_tension if k < C else spec.weft_tension for k in range(len(yarns))]
        relaxed = relax_yarns(yarns, period, spec, tension, progress)
        yarns = list(relaxed.curves)
        require_relaxed_apart("weave", period, yarns)
    strands = sweep_all(yarns, yarn)
    ids = sorted(set(spec.warp_materials) | set(spec.weft_materials))
    if spec.warp_materials == (0,) and spec.weft_materials == (1,):
        names = ("warp", "weft")
    else:
        names = tuple(f"material {k}" for k in range(max(ids) + 1))
    params = {"weave": spec.to_dict(), "yarn": None if yarn is None else yarn.to_dict()}
    if relaxed is not None:
        params["relax"] = relaxed.summary()
    return ClothTile("weave", period, yarns, strands, names, name, params)


def weave_skeleton(spec: WeaveSpec):
    """The parametric yarns and period (the start of a relaxation), or :class:`InputError` when they interpenetrate.

    Cheap: what a preset validator checks (no relaxation).

    Round sections: the curves of :func:`weave_curves`, checked by
    :func:`~precompute.geometry.checks.yarn_separation`. Flattened sections
    (``section`` not round): the first starting aspect ratio of
    ``_START_ASPECTS`` (at the smallest crossing lift of ``_START_LIFTS``) whose skeleton keeps the sections apart
    (:func:`~precompute.geometry.relax.skeleton_gap`) — yarns too thick to
    cross round start flattened, as real dense weaves are.
    """
    if spec.section != "round":
        # Each family at most as wide as its spacing; the least flattened pair that fits.
        room = [(spec.warp_spacing / (2 * spec.warp_radius)) ** 2, (spec.weft_spacing / (2 * spec.weft_radius)) ** 2]
        pairs = sorted(((ew, ef) for ew in _START_ASPECTS for ef in _START_ASPECTS
                        if YarnSection(spec.section, ew).half_axes(1.0)[0] < 0.98 * np.sqrt(room[0]) and
                        YarnSection(spec.section, ef).half_axes(1.0)[0] < 0.98 * np.sqrt(room[1])),
                       key=lambda p: (max(p), sum(p)))
        for lift in _START_LIFTS:
            for aspect in pairs:
                yarns, period = weave_curves(spec, aspect, lift)
                if skeleton_gap(yarns, period, spec.section) > 0:
                    return yarns, period
        raise InputError(f"weave: the yarns (radii {spec.warp_radius:.4g}/{spec.weft_radius:.4g}) do not fit their "
                         f"spacings {spec.warp_spacing:.4g}/{spec.weft_spacing:.4g} even flattened to aspect "
                         f"{_START_ASPECTS[-1]:g}; use thinner yarns or wider spacings")
    yarns, period = weave_curves(spec)
    gap = yarn_separation(ClothTile("weave", period, yarns, ()))
    if gap < -1e-9 * float(period.max()):
        raise InputError(
            f"weave: warp and weft interpenetrate by {-gap:.4g} (radii {spec.warp_radius:.4g}/{spec.weft_radius:.4g}, "
            f"spacings {spec.warp_spacing:.4g}/{spec.weft_spacing:.4g}, crimp {spec.crimp:.3g}); "
            f"use thinner yarns, wider spacing or a crimp nearer 0.5")
    return yarns, period

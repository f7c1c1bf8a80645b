"""Presets in textile units: thread counts, yarn counts and fibres → the weave's and knit's lengths in metres.

The textile keys (:class:`~precompute.geometry.textile.YarnCount` in
``[yarn]``, :class:`~precompute.geometry.textile.WeaveCount` in ``[weave]``,
:class:`~precompute.geometry.textile.KnitCount` in ``[knit]``) are taken out
of their tables before the geometry records see them; :func:`split` turns
them into the geometric keys they stand for (``warp_spacing``,
``weft_spacing``, ``warp_radius``, ``weft_radius``; ``stitch_width``,
``stitch_height``, ``yarn_radius`` and a default ``loop_depth``), rounded
to 6 significant digits (a decimal Blender's single-precision properties
give back unchanged; the rounding is below 10⁻⁶ relative). A preset
that uses them is in metres throughout (its ``loop_depth``, ``ply_twist``
per metre, ``flyaways`` per metre…): :attr:`TextileSpec.units` is ``"m"``.
A preset without them keeps its old meaning (tile units the add-on reads as
millimetres).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Optional

from ..core.schema import record_problems
from ..geometry.textile import UNITS, KnitCount, WeaveCount, YarnCount, spacing

__all__ = ["TextileSpec", "YARN_KEYS", "WEAVE_KEYS", "KNIT_KEYS", "LOOP_DEPTH_RATIO", "split"]

YARN_KEYS = tuple(f.name for f in fields(YarnCount))
WEAVE_KEYS = tuple(f.name for f in fields(WeaveCount))
KNIT_KEYS = tuple(f.name for f in fields(KnitCount))
#: ``loop_depth / stitch_width`` of a knit in textile units that gives no loop_depth (the shipped jersey's).
LOOP_DEPTH_RATIO = 0.3
_REPLACES = {"weave": ("warp_spacing", "weft_spacing", "warp_radius", "weft_radius"),
             "knit": ("stitch_width", "stitch_height", "yarn_radius")}


@dataclass(frozen=True)
class TextileSpec:
    """The textile keys of a preset, as given.

    Attributes
    ----------
    yarn : YarnCount
        Count, fibre and packing of every yarn.
    weave : WeaveCount or None
        Thread counts and per-family counts of a weave preset.
    knit : KnitCount or None
        Wale/course counts or loop length of a knit preset.
    """

    yarn: YarnCount
    weave: Optional[WeaveCount] = None
    knit: Optional[KnitCount] = None

    @property
    def units(self) -> str:
        """``"m"``: the tile's lengths are metres."""
        return UNITS

    def family_tex(self, family: str) -> Optional[float]:
        """Count in tex of the ``"warp"`` or ``"weft"`` yarns (a knit's yarn: any family), or None."""
        own = self.weave.family_tex(family) if self.weave is not None else None
        return own if own is not None else self.yarn.tex_value

    def tex_by_yarn(self, tile) -> dict:
        """``{yarn id: tex}`` of a built tile (weaves: warps then wefts, as :func:`build_weave` numbers them)."""
        if self.weave is None:
            return {y.yarn: self.yarn.tex_value for y in tile.yarns}
        cols = len(tile.params["weave"]["pattern"][0])
        return {y.yarn: self.family_tex("warp" if y.yarn < cols else "weft") for y in tile.yarns}

    def replaces(self) -> tuple:
        """The geometric keys this spec stands for (left out of :meth:`~precompute.presets.Preset.to_dict`)."""
        return _REPLACES["weave" if self.weave is not None else "knit"]

    def tables(self) -> dict:
        """``{"yarn": {...}, "weave" | "knit": {...}}``: the keys as given, None left out."""
        out = {"yarn": _given(self.yarn)}
        for kind in ("weave", "knit"):
            rec = getattr(self, kind)
            if rec is not None:
                out[kind] = _given(rec)
        return out


def _given(record) -> dict:
    return {k: v for k, v in record.to_dict().items() if v is not None}


def _pop(table, keys) -> tuple:
    """(the keys of ``keys`` in ``table``, the rest), both dicts."""
    mine = {k: v for k, v in table.items() if k in keys}
    return mine, {k: v for k, v in table.items() if k not in keys}


def split(kind: str, geometry: dict, yarn: Optional[dict]):
    """Take the textile keys out of a weave/knit preset's tables and derive the geometric keys.

    Parameters
    ----------
    kind : {"weave", "knit"}
    geometry : dict
        The ``[weave]`` or ``[knit]`` table.
    yarn : dict or None
        The ``[yarn]`` table.

    Returns
    -------
    spec : TextileSpec or None
        None when the preset uses no textile keys (or they have problems).
    geometry : dict
        The table without its textile keys, the derived keys added.
    yarn : dict or None
        ``[yarn]`` without its textile keys.
    problems : list of str
    """
    counts_cls, keys = (WeaveCount, WEAVE_KEYS) if kind == "weave" else (KnitCount, KNIT_KEYS)
    own, geometry = _pop(geometry, keys)
    ycounts, yarn_rest = _pop(yarn or {}, YARN_KEYS)
    yarn_rest = yarn_rest if yarn is not None else None
    if not own and not ycounts:
        return None, geometry, yarn_rest, []
    problems = []
    yvalues, ps = record_problems(YarnCount, ycounts, "yarn")
    problems += ps
    cvalues, ps = record_problems(counts_cls, own, kind)
    problems += ps
    if problems:
        return None, geometry, yarn_rest, problems
    spec = TextileSpec(YarnCount(**yvalues), **{kind: counts_cls(**cvalues)})
    derived, ps = (_weave_keys if kind == "weave" else _knit_keys)(spec)
    problems += ps
    for key in spec.replaces():
        if key in geometry:
            problems.append(f"{kind}.{key}: a preset in textile units derives it from the counts; leave it out")
    if problems:
        return None, geometry, yarn_rest, problems
    if kind == "knit" and "loop_depth" not in geometry:
        derived["loop_depth"] = LOOP_DEPTH_RATIO * derived["stitch_width"]
    return spec, {**geometry, **{k: _decimal(v) for k, v in derived.items()}}, yarn_rest, []


def _decimal(v: float) -> float:
    """``v`` to 6 significant digits: far below a micrometre at any textile size, and a decimal that survives
    Blender's single-precision properties (the add-on's redo panel) unchanged."""
    return float(f"{v:.6g}")


def _weave_keys(spec: TextileSpec):
    c, problems, out = spec.weave, [], {}
    for key, per in (("ends_per_cm", "warp_spacing"), ("picks_per_cm", "weft_spacing")):
        v = getattr(c, key)
        if v is None:
            problems.append(f"weave.{key}: missing; a weave in textile units gives ends_per_cm and picks_per_cm")
        else:
            out[per] = spacing(v)
    for fam in ("warp", "weft"):
        tex = spec.family_tex(fam)
        if tex is None:
            problems.append(f"weave.{fam}_tex: no {fam} yarn count; give [yarn] tex (or ne, denier) "
                            f"or [weave] {fam}_tex")
        else:
            out[f"{fam}_radius"] = spec.yarn.diameter(tex) / 2.0
    return out, problems


def _knit_keys(spec: TextileSpec):
    problems, out = [], {}
    wales, courses = spec.knit.counts()
    for key, v, per in (("wales_per_cm", wales, "stitch_width"), ("courses_per_cm", courses, "stitch_height")):
        if v is None:
            problems.append(f"knit.{key}: missing; a knit in textile units gives wales_per_cm and courses_per_cm "
                            f"or loop_length_mm")
        else:
            out[per] = spacing(v)
    tex = spec.yarn.tex_value
    if tex is None:
        problems.append("yarn.tex: no yarn count; a knit in textile units gives [yarn] tex (or ne, denier)")
    else:
        out["yarn_radius"] = spec.yarn.diameter(tex) / 2.0
    return out, problems

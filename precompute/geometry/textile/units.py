"""Textile units: yarn counts, fibre densities, thread counts → the tile's lengths in metres.

The textile trade specifies cloth by counts, not by lengths:

* **yarn linear density** — ``tex`` (grams per 1000 m), ``denier`` (grams per
  9000 m, ``tex = denier / 9``) or the English cotton count ``ne`` (840-yard
  hanks per pound, ``tex = 590.54 / ne``);
* **fibre density** ρ (g/cm³; :data:`FIBRE_DENSITY`) and the yarn's
  **packing fraction** φ (fibre volume / yarn volume, 0.5–0.65 for staple
  yarns);
* **thread counts** — ends (warps) and picks (wefts) per cm of a weave,
  wales and courses per cm of a knit, or a knit's stitch (loop) length.

The yarn's solid cross-section is ``A = λ / (ρ φ)`` for a linear density λ
(kg/m), so a round yarn has diameter ``d = √(4A/π)``; with λ = tex·10⁻⁶ kg/m
and ρ in kg/m³: ``d = √(4 · tex · 10⁻⁶ / (π · 1000 ρ φ))`` metres. A 70 tex
cotton yarn (ρ = 1.52, φ = 0.6) is 0.31 mm thick. Spacings are ``0.01 / count``
metres. Every length this module returns is in **metres** (Blender's scene
unit), recorded as ``units = "m"`` in the tile and the bundle.

Knits given a loop length ``l`` only take their wale and course counts from
Munden's dry-relaxed constants for plain knit: ``courses/cm = k_c / l`` and
``wales/cm = k_w / l`` (``l`` in cm, :data:`MUNDEN_KC`, :data:`MUNDEN_KW`).
The tightness factor of a knit is ``√tex / l`` (``l`` in mm), 1.2–1.7 for
ordinary jerseys.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from ...core.errors import InputError
from ...core.schema import OptionalRecord, param

__all__ = [
    "UNITS",
    "FIBRE_DENSITY",
    "DEFAULT_PACKING",
    "MUNDEN_KC",
    "MUNDEN_KW",
    "NE_TEX",
    "tex_from",
    "yarn_diameter",
    "spacing",
    "munden_counts",
    "tightness_factor",
    "YarnCount",
    "WeaveCount",
    "KnitCount",
]

#: The unit of every length of a tile specified in textile units.
UNITS = "m"
#: Fibre densities in g/cm³ (Morton & Hearle, *Physical Properties of Textile Fibres*).
FIBRE_DENSITY = {"cotton": 1.52, "wool": 1.31, "polyester": 1.38, "silk": 1.34, "linen": 1.50,
                 "viscose": 1.52, "nylon": 1.14, "acrylic": 1.18}
#: Packing fraction of a staple yarn when a preset gives none.
DEFAULT_PACKING = 0.6
#: Munden's dry-relaxed constants of plain knit: courses/cm = k_c / l, wales/cm = k_w / l (l in cm).
MUNDEN_KC, MUNDEN_KW = 5.0, 3.8
#: tex · Ne (840 yd per lb: 453.59237 g / 768.096 m · 1000).
NE_TEX = 453.59237 / (840 * 0.9144) * 1000.0
_MAX_TEX = 1e5  # 100 kg/km: a rope


def tex_from(tex: Optional[float] = None, ne: Optional[float] = None, denier: Optional[float] = None,
             where: str = "yarn") -> Optional[float]:
    """Linear density in tex from exactly one of ``tex``, ``ne`` (cotton count) or ``denier``.

    Returns
    -------
    float or None
        None when none is given.

    Raises
    ------
    InputError
        More than one given.
    """
    given = [(k, v) for k, v in (("tex", tex), ("ne", ne), ("denier", denier)) if v is not None]
    if len(given) > 1:
        raise InputError(f"{where}: give one yarn count, got {' and '.join(k for k, _ in given)}")
    if not given:
        return None
    k, v = given[0]
    return float(v) if k == "tex" else (NE_TEX / float(v) if k == "ne" else float(v) / 9.0)


def yarn_diameter(tex: float, density: float, packing: float = DEFAULT_PACKING) -> float:
    """Diameter in metres of a round yarn of ``tex`` from fibres of ``density`` g/cm³ packed to ``packing``.

    ``d = √(4 λ / (π ρ φ))`` with λ = tex · 10⁻⁶ kg/m and ρ = 1000 · density kg/m³.
    """
    if not (tex > 0 and density > 0 and 0 < packing <= 1):
        raise InputError(f"yarn diameter needs tex > 0, density > 0 and packing in (0, 1], got "
                         f"{tex!r}, {density!r}, {packing!r}")
    return math.sqrt(4.0 * tex * 1e-6 / (math.pi * 1000.0 * density * packing))


def spacing(per_cm: float) -> float:
    """Distance in metres between neighbouring yarns at ``per_cm`` yarns per centimetre."""
    return 0.01 / float(per_cm)


def munden_counts(loop_length_mm: float) -> tuple:
    """(wales per cm, courses per cm) of a dry-relaxed plain knit of loop length ``loop_length_mm`` (Munden)."""
    l_cm = float(loop_length_mm) / 10.0
    return MUNDEN_KW / l_cm, MUNDEN_KC / l_cm


def tightness_factor(tex: float, loop_length_mm: float) -> float:
    """Knit tightness factor ``√tex / l`` (``l`` the loop length in mm)."""
    return math.sqrt(float(tex)) / float(loop_length_mm)


@dataclass(frozen=True)
class YarnCount(OptionalRecord):
    """The textile keys of ``[yarn]``: the count and fibre of every yarn of the tile.

    Attributes
    ----------
    tex, ne, denier : float or None
        Linear density; at most one (tex = g/km, ne = cotton count, denier = g/9 km).
    fibre : str
        A key of :data:`FIBRE_DENSITY`.
    fibre_density : float or None
        g/cm³; overrides the fibre's.
    packing : float
        Fibre volume fraction of the yarn, (0, 1].
    """

    _label = "yarn"
    tex: Optional[float] = param(None, kind="number", lo=0.0, lo_open=True, hi=_MAX_TEX,
                                 doc="linear density, g per 1000 m")
    ne: Optional[float] = param(None, kind="number", lo=NE_TEX / _MAX_TEX, hi=1e4, doc="English cotton count")
    denier: Optional[float] = param(None, kind="number", lo=0.0, lo_open=True, hi=9 * _MAX_TEX,
                                    doc="linear density, g per 9000 m")
    fibre: str = param("cotton", kind="choice", choices=tuple(FIBRE_DENSITY), doc="fibre (sets the density)")
    fibre_density: Optional[float] = param(None, kind="number", lo=0.1, hi=25.0, doc="fibre density, g/cm³")
    packing: float = param(DEFAULT_PACKING, kind="number", lo=0.05, hi=1.0, doc="fibre volume fraction")

    @staticmethod
    def _cross_problems(v):
        given = [k for k in ("tex", "ne", "denier") if v.get(k) is not None]
        return [(given[1], f"give one yarn count of tex, ne, denier; got {' and '.join(given)}")] \
            if len(given) > 1 else []

    @property
    def density(self) -> float:
        """Fibre density, g/cm³."""
        return float(self.fibre_density) if self.fibre_density is not None else FIBRE_DENSITY[self.fibre]

    @property
    def tex_value(self) -> Optional[float]:
        """The count in tex, or None."""
        return tex_from(self.tex, self.ne, self.denier)

    def diameter(self, tex: float) -> float:
        """Round-yarn diameter (m) of ``tex`` with this fibre and packing."""
        return yarn_diameter(tex, self.density, self.packing)


def _count_field(doc):
    return param(None, kind="number", lo=0.01, hi=1e4, doc=doc)


@dataclass(frozen=True)
class WeaveCount(OptionalRecord):
    """The textile keys of ``[weave]``: thread counts and per-family yarn counts.

    Attributes
    ----------
    ends_per_cm, picks_per_cm : float or None
        Warps and wefts per centimetre (→ ``warp_spacing``, ``weft_spacing``).
    warp_tex, warp_ne, warp_denier, weft_tex, weft_ne, weft_denier : float or None
        Count of the warp (weft) yarn, overriding ``[yarn]``'s; at most one per family.
    """

    _label = "weave"
    ends_per_cm: Optional[float] = _count_field("warps per cm")
    picks_per_cm: Optional[float] = _count_field("wefts per cm")
    warp_tex: Optional[float] = param(None, kind="number", lo=0.0, lo_open=True, hi=_MAX_TEX, doc="warp tex")
    warp_ne: Optional[float] = param(None, kind="number", lo=NE_TEX / _MAX_TEX, hi=1e4, doc="warp cotton count")
    warp_denier: Optional[float] = param(None, kind="number", lo=0.0, lo_open=True, hi=9 * _MAX_TEX,
                                         doc="warp denier")
    weft_tex: Optional[float] = param(None, kind="number", lo=0.0, lo_open=True, hi=_MAX_TEX, doc="weft tex")
    weft_ne: Optional[float] = param(None, kind="number", lo=NE_TEX / _MAX_TEX, hi=1e4, doc="weft cotton count")
    weft_denier: Optional[float] = param(None, kind="number", lo=0.0, lo_open=True, hi=9 * _MAX_TEX,
                                         doc="weft denier")

    @staticmethod
    def _cross_problems(v):
        out = []
        for fam in ("warp", "weft"):
            given = [f"{fam}_{k}" for k in ("tex", "ne", "denier") if v.get(f"{fam}_{k}") is not None]
            if len(given) > 1:
                out.append((given[1], f"give one {fam} count; got {' and '.join(given)}"))
        return out

    def family_tex(self, family: str) -> Optional[float]:
        """The ``"warp"`` or ``"weft"`` count in tex given here, or None."""
        return tex_from(*(getattr(self, f"{family}_{k}") for k in ("tex", "ne", "denier")), where=family)


@dataclass(frozen=True)
class KnitCount(OptionalRecord):
    """The textile keys of ``[knit]``: wale and course counts or the stitch (loop) length.

    Attributes
    ----------
    wales_per_cm, courses_per_cm : float or None
        Stitch columns and rows per centimetre (→ ``stitch_width``, ``stitch_height``).
    loop_length_mm : float or None
        Yarn length of one stitch in mm: fills in missing counts by Munden's
        constants and gives the nominal tightness factor.
    """

    _label = "knit"
    wales_per_cm: Optional[float] = _count_field("stitch columns per cm")
    courses_per_cm: Optional[float] = _count_field("stitch rows per cm")
    loop_length_mm: Optional[float] = param(None, kind="number", lo=0.01, hi=1e4, doc="stitch (loop) length, mm")

    def counts(self) -> tuple:
        """(wales per cm, courses per cm), missing ones from the loop length (Munden), or None."""
        w, c = self.wales_per_cm, self.courses_per_cm
        if (w is None or c is None) and self.loop_length_mm is not None:
            mw, mc = munden_counts(self.loop_length_mm)
            w = mw if w is None else w
            c = mc if c is None else c
        return w, c

"""The relaxation keys of a ``[weave]`` or ``[knit]`` table: :class:`RelaxFields`.

Every key is dimensionless (stiffnesses relative to the yarn tension and
radius), so a tile relaxes to the same shape in any length unit.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from ...core.schema import param
from ..sections import SHAPES

__all__ = ["RelaxFields", "RELAX_KEYS"]


@dataclass(frozen=True)
class RelaxFields:
    """Yarn section and relaxation parameters shared by :class:`~precompute.geometry.weave.WeaveSpec`
    and :class:`~precompute.geometry.knit.KnitSpec` (a mixin of :func:`param` fields).

    Attributes
    ----------
    relax : bool
        Relax the yarn centrelines by minimising the yarn-level energy
        (:mod:`precompute.geometry.relax`); false keeps the parametric
        skeleton (the thesis's figures).
    section : str
        ``"round"``, ``"ellipse"`` or ``"lenticular"``: the yarn
        cross-section; a flattened one takes its aspect ratio from the
        contact pressure (see ``flattening``), keeping the yarn's area.
    bending : float
        Bending stiffness ``B / (T r²)`` (T the yarn tension, r the yarn
        radius), >= 0.
    flattening : float
        Transverse compliance: the aspect ratio is ``1 + flattening · q r / T``
        for a contact force q per unit yarn length, bounded by the room the
        neighbouring yarns leave; 0 keeps round sections.
    section_smoothing : float
        Resistance of the section to changing its width along the yarn,
        ``G / (T r²)`` for the energy ``½ G ∫ (de/ds)² ds`` of the aspect
        ratio e along the arc length s, >= 0: small values let a yarn
        narrow where a crossing yarn passes between it and its neighbour
        and stay wide elsewhere; large ones give one aspect per yarn.
    pressing : float
        A light pressure on the fabric, as when cloth lies flat or is
        measured between plates: every node is pulled towards the tile's
        mid-plane by ``½ P λ z²`` with ``P = pressing · T / r²``, >= 0 (0:
        none). It compacts the fabric in thickness, so crossing yarns press
        on each other and flatten.
    stretch : float
        Allowed relative change of a yarn's length, (0, 0.2]: the yarn is
        pre-strained by half of it (its tension) and its stretching
        stiffness is ``T / (stretch / 2)``.
    relax_tolerance : float
        Convergence tolerance: the largest node force relative to the
        largest yarn tension, in (0, 0.1].
    relax_iterations : int
        Most minimiser iterations per stage (sections are updated between
        stages).
    """

    relax: bool = param(False, kind="boolean", doc="relax the yarn centrelines (yarn-level energy)")
    section: str = param("round", kind="choice", choices=SHAPES,
                         doc="yarn cross-section: round, ellipse or lenticular (flattened by contact)")
    bending: float = param(1.0, kind="number", lo=0.0, hi=1e4, doc="bending stiffness B / (T r^2)")
    flattening: float = param(2.0, kind="number", lo=0.0, hi=100.0,
                              doc="transverse compliance: aspect = 1 + flattening * q r / T")
    section_smoothing: float = param(10.0, kind="number", lo=0.0, hi=1e6,
                                     doc="resistance to width changes along the yarn: G / (T r^2)")
    pressing: float = param(0.0, kind="number", lo=0.0, hi=1e4,
                            doc="pressure towards the mid-plane: P / (T / r^2)")
    stretch: float = param(0.02, kind="number", lo=0.0, lo_open=True, hi=0.2,
                           doc="allowed relative change of yarn length")
    relax_tolerance: float = param(1e-2, kind="number", lo=0.0, lo_open=True, hi=0.1,
                                   doc="largest node force / yarn tension at convergence")
    relax_iterations: int = param(400, kind="integer", lo=1, hi=100000, doc="most minimiser iterations per stage")

    #: Further keys of the spec left out of :meth:`to_dict` at their defaults.
    _omit_at_default = ()

    def to_dict(self) -> dict:
        """The spec's fields as plain TOML/JSON types, the relaxation keys only where not at their defaults
        (so presets without them keep their digests)."""
        out = super().to_dict()
        for k in RELAX_KEYS + tuple(self._omit_at_default):
            if out.get(k) == self.__dataclass_fields__[k].default:
                del out[k]
        return out


#: Names of the relaxation keys (left out of a spec's ``to_dict`` at their defaults).
RELAX_KEYS = tuple(f.name for f in fields(RelaxFields))

"""Parameter records of the heightfield generators (defaults live here; the generator functions reuse them).

Each record checks itself on construction and raises
:class:`~precompute.core.errors.InputError`;
:func:`~precompute.core.schema.record_problems` gives the same checks as a
list, so the preset validator can collect every problem before reporting.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..patterns import pattern_from_spec
from ...core.limits import MAX_COORDINATE, MAX_RESOLUTION
from ...core.schema import Record, param

__all__ = ["WeaveParams", "CorduroyParams", "PlaidParams", "VGrooveParams", "SineParams", "FlatParams", "ImageParams"]


@dataclass(frozen=True)
class WeaveParams(Record):
    """Parameters of :func:`~precompute.geometry.heightfields.weave`.

    Attributes
    ----------
    pattern : tuple of tuple of int
        Interlacing matrix ``(R, C)``, 1 = warp over weft; one repeat per tile.
        Given as a matrix or a name (:func:`~precompute.geometry.patterns.pattern_from_spec`).
    yarn_width : float
        Yarn width as a fraction of its spacing, in (0, 1]; below 1 leaves gaps
        down to the floor.
    yarn_height : float
        Crown height of a yarn lying on top at a crossing, as a fraction of the
        mean yarn spacing ``(X/C + Y/R) / 2``.
    crimp : float
        How far a yarn dips where it passes under: its crown there is
        ``yarn_height * (1 - crimp)``; in [0, 1).
    """

    _label = "weave"
    pattern: tuple = param(kind="pattern", parse=pattern_from_spec,
                           doc="0/1 interlacing matrix or name ('plain', 'twill 2/2', 'satin 5', 'basket 2')")
    yarn_width: float = param(0.8, kind="number", lo=0.0, hi=1.0, lo_open=True, doc="yarn width / yarn spacing")
    yarn_height: float = param(0.25, kind="number", lo=0.0, lo_open=True, hi=MAX_COORDINATE,
                               doc="top crown height / mean yarn spacing")
    crimp: float = param(0.5, kind="number", lo=0.0, hi=1.0, hi_open=True,
                         doc="relative dip of a yarn where it passes under")


@dataclass(frozen=True)
class CorduroyParams(Record):
    """Parameters of :func:`~precompute.geometry.heightfields.corduroy`.

    Attributes
    ----------
    ridges : int
        Wales across the tile (along x), >= 1; the thesis uses one bump.
    depth : float
        Wale height as a fraction of the wale spacing ``X / ridges``, > 0.
    flat_fraction : float
        Fraction of each wale spacing that is flat groove floor, in [0, 1).
    """

    _label = "corduroy"
    ridges: int = param(1, kind="integer", lo=1, hi=MAX_RESOLUTION, doc="wales across the tile")
    depth: float = param(0.3, kind="number", lo=0.0, lo_open=True, hi=MAX_COORDINATE, doc="wale height / wale spacing")
    flat_fraction: float = param(0.2, kind="number", lo=0.0, hi=1.0, hi_open=True, doc="flat groove / wale spacing")


@dataclass(frozen=True)
class PlaidParams(Record):
    """Parameters of :func:`~precompute.geometry.heightfields.plaid` (the pleated sweater knit of thesis Fig. 6.17).

    Attributes
    ----------
    pleats : int
        Pleats (rounded ribs running along y) across the tile, >= 1.
    pleat_depth : float
        Pleat height as a fraction of the pleat spacing ``X / pleats``, >= 0.
    stitches : tuple of int
        ``(nx, ny)`` knit stitches across the tile along x and y, each >= 1,
        multiples of the ``colours`` matrix size.
    knit_depth : float
        Stitch relief as a fraction of the stitch width ``X / nx``, >= 0.
    colours : tuple of tuple of int
        0/1 material matrix ``(rows along y, columns along x)`` repeated over
        the stitches: material id per stitch.
    """

    _label = "plaid"
    pleats: int = param(2, kind="integer", lo=1, hi=MAX_RESOLUTION, doc="pleats across the tile")
    pleat_depth: float = param(0.15, kind="number", lo=0.0, hi=MAX_COORDINATE, doc="pleat height / pleat spacing")
    stitches: tuple = param((16, 8), kind="integer2", lo=1, hi=MAX_RESOLUTION, doc="[nx, ny] stitches across the tile")
    knit_depth: float = param(0.3, kind="number", lo=0.0, hi=MAX_COORDINATE, doc="stitch relief / stitch width")
    colours: tuple = param(
        ((1, 1, 1, 1), (1, 0, 0, 0), (1, 0, 0, 0), (1, 0, 0, 0)),
        kind="matrix01",
        doc="0/1 material per stitch, repeated (rows along y)",
    )

    @staticmethod
    def _cross_problems(v):
        if "stitches" in v and "colours" in v:
            (nx, ny), rows, cols = v["stitches"], len(v["colours"]), len(v["colours"][0])
            if nx % cols or ny % rows:
                return [("stitches", f"must be multiples of the colours matrix size ({cols} columns, {rows} rows) "
                         f"so the tile repeats exactly, got [{nx}, {ny}]")]
        return []


@dataclass(frozen=True)
class VGrooveParams(Record):
    """Parameters of :func:`~precompute.geometry.heightfields.vgroove`: ``slope`` (dz/dx of the faces, >= 0)."""

    _label = "vgroove"
    slope: float = param(kind="number", lo=0.0, hi=MAX_COORDINATE, doc="dz/dx of both faces")


@dataclass(frozen=True)
class SineParams(Record):
    """Parameters of :func:`~precompute.geometry.heightfields.sine`.

    Attributes
    ----------
    amplitude : float
        Peak height in scene units (any sign).
    periods : tuple of int
        ``(px, py)`` whole periods across the tile, each >= 0; 0 makes the
        surface constant along that axis.
    """

    _label = "sine"
    amplitude: float = param(kind="number", lo=-MAX_COORDINATE, hi=MAX_COORDINATE, doc="peak height, scene units")
    periods: tuple = param((1, 1), kind="integer2", lo=0, hi=MAX_RESOLUTION,
                          doc="[px, py] whole periods across the tile")


@dataclass(frozen=True)
class FlatParams(Record):
    """Parameters of :func:`~precompute.geometry.heightfields.flat`: ``height`` in scene units."""

    _label = "flat"
    height: float = param(0.0, kind="number", lo=-MAX_COORDINATE, hi=MAX_COORDINATE, doc="constant height, scene units")


@dataclass(frozen=True)
class ImageParams(Record):
    """Parameters of :func:`~precompute.geometry.heightfields.from_image`.

    Attributes
    ----------
    file : str
        Image path (EXR, PNG, TIFF, anything OpenImageIO reads).
    height_scale : float
        Scene units per image unit (> 0); integer images are first normalized to [0, 1].
    channel : int
        Channel to read, >= 0.
    """

    _label = "image"
    file: str = param(kind="path", doc="image file (EXR/PNG/TIFF)")
    height_scale: float = param(1.0, kind="number", lo=0.0, lo_open=True, hi=MAX_COORDINATE,
                                 doc="scene units per image unit")
    channel: int = param(0, kind="integer", lo=0, hi=1023, doc="channel to read")

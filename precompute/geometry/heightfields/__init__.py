"""Heightfield tiles: procedural periodic cloth surfaces and image heightfields.

A :class:`HeightfieldTile` is one repeat of a surface ``z = h(x, y)`` over the
rectangle ``[0, X) × [0, Y)`` of the tile plane, z along the macro normal, all
in scene units (thesis chapter 6 works on such tiles: corduroy, a pleated knit
and a weave, Table 6.1).

Texel convention (fixed project-wide)
-------------------------------------
``height`` has shape ``(H, W)``; texel ``(i, j)`` sits at::

    x = (j + 0.5) / W * X        y = (i + 0.5) / H * Y

so row ``i`` runs along y (row 0 is the smallest y) and column ``j`` along x.
:func:`texel_centres` returns exactly these coordinates.

Every procedural generator is an analytic function of ``(x, y)``
(:func:`evaluate`) sampled at the texel centres. The textile ones (weave,
corduroy, plaid) are exactly periodic with the tile: evaluated one period away
they give the same height and material, so the tile continues across its
opposite edges without a seam. Their shape parameters are fractions of the
feature spacing (yarn, wale, pleat, stitch), so a tile keeps its shape when its
extent changes; the test surfaces (vgroove, sine, flat) and images take heights
in scene units.

Materials are small integer ids per texel (``int16``, ``0 .. M-1``), e.g. warp
0 / weft 1; :func:`material_count` gives ``M`` for each generator, which a
preset must cover with ``[[materials]]`` entries.

Generator parameters are frozen records (:class:`WeaveParams`, ...) that check
themselves on construction and raise :class:`~precompute.core.errors.InputError`;
:func:`~precompute.core.schema.record_problems` gives the same checks as a list,
so the preset validator can collect every problem before reporting.

Modules: :mod:`.params` (the parameter records), :mod:`.tile` (the tile record
and the texel convention), :mod:`.analytic` (the analytic surfaces and the
:data:`GENERATORS` registry), :mod:`.generators` (tiles by generator),
:mod:`.image` (tiles from image files). The weave patterns live in
:mod:`precompute.geometry.patterns`.
"""

from .analytic import GENERATORS, Generator, evaluate, find_generator, generator_params, material_count
from .generators import corduroy, flat, plaid, sine, tile_from_generator, vgroove, weave
from .image import from_image, image_info
from .params import CorduroyParams, FlatParams, ImageParams, PlaidParams, SineParams, VGrooveParams, WeaveParams
from .tile import HeightfieldTile, check_resolution, texel_centres, validate_extent, validate_height

__all__ = [
    "HeightfieldTile",
    "WeaveParams",
    "CorduroyParams",
    "PlaidParams",
    "VGrooveParams",
    "SineParams",
    "FlatParams",
    "ImageParams",
    "Generator",
    "GENERATORS",
    "find_generator",
    "generator_params",
    "weave",
    "corduroy",
    "plaid",
    "vgroove",
    "sine",
    "flat",
    "from_image",
    "image_info",
    "evaluate",
    "texel_centres",
    "check_resolution",
    "validate_height",
    "validate_extent",
    "material_count",
    "tile_from_generator",
]

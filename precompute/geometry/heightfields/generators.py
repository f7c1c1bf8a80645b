"""Heightfield tiles from the procedural generators: one function per generator, and by name (presets).

Every generator samples its analytic surface
(:func:`~.analytic.evaluate`) at the texel centres (:func:`~.tile.texel_centres`).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ...core.errors import InputError
from .analytic import GENERATORS, Generator, find_generator, generator_params
from .image import from_image
from .params import CorduroyParams, FlatParams, PlaidParams, SineParams, VGrooveParams, WeaveParams
from .tile import HeightfieldTile, check_resolution, texel_centres, validate_extent

__all__ = ["weave", "corduroy", "plaid", "vgroove", "sine", "flat", "tile_from_generator"]


_CHUNK_TEXELS = 1 << 20  # rows are evaluated in blocks to bound the temporaries of large tiles


def _sample(gen: Generator, p, resolution, extent, *, periodic: bool = True, name: Optional[str] = None):
    h, w = check_resolution(resolution)
    ext = validate_extent(extent)
    xs, ys = texel_centres((h, w), ext)
    height = np.empty((h, w), dtype=np.float64)
    material = np.empty((h, w), dtype=np.int16)
    step = max(1, _CHUNK_TEXELS // w)
    for i0 in range(0, h, step):
        yb = ys[i0:i0 + step, None]
        xb = xs[None, :]
        hh, mm = gen.evaluate(p, ext, *np.broadcast_arrays(xb, yb))
        height[i0:i0 + step] = hh
        material[i0:i0 + step] = mm
    return HeightfieldTile(height, material, ext, periodic, name or gen.name)


# --------------------------------------------------------------------------
# Generators
# --------------------------------------------------------------------------


def weave(pattern, resolution, extent, *, yarn_width=WeaveParams.yarn_width,
          yarn_height=WeaveParams.yarn_height, crimp=WeaveParams.crimp) -> HeightfieldTile:
    """Top surface of a woven cloth, one pattern repeat per tile (thesis 3.2).

    Warp yarns run along y (warp ``c`` centred at ``x = (c + 0.5) X / C``),
    weft yarns along x (weft ``r`` at ``y = (r + 0.5) Y / R``). Each yarn has
    an elliptic cross-section standing on the floor ``z = 0``; its crown is
    ``yarn_height · s`` (``s = (X/C + Y/R) / 2``) where it lies on top of a
    crossing and ``(1 - crimp)`` of that where it passes under, blended with a
    cosine in between, so yarns dip under each other and stay level along
    floats. Gaps between yarns (``yarn_width < 1``) go down to the floor.

    Parameters
    ----------
    pattern : array_like or str
        ``(R, C)`` 0/1 interlacing matrix, 1 = warp over weft at crossing
        ``(r, c)``; or a name for :func:`~precompute.geometry.patterns.pattern_from_spec`.
    resolution : sequence of 2 int
        ``(H, W)`` texels, each >= 2.
    extent : sequence of 2 float
        ``(X, Y)`` scene units.
    yarn_width, yarn_height, crimp : float
        See :class:`~.params.WeaveParams`.

    Returns
    -------
    HeightfieldTile
        Heights in ``[0, yarn_height · s]``; material 0 where the warp is on
        top, 1 where the weft is (floor texels take the nearer yarn's id).
    """
    p = WeaveParams(pattern=pattern, yarn_width=yarn_width, yarn_height=yarn_height, crimp=crimp)
    return _sample(GENERATORS["weave"], p, resolution, extent)


def corduroy(resolution, extent, *, ridges=CorduroyParams.ridges, depth=CorduroyParams.depth,
             flat_fraction=CorduroyParams.flat_fraction) -> HeightfieldTile:
    """Corduroy: parallel rounded wales running along y (thesis Fig. 6.17: one bump per tile).

    With wale spacing ``P = X / ridges`` and phase ``u = (x / P) mod 1``, each
    wale is a half ellipse centred at ``u = 0.5``, ``(1 - flat_fraction) P``
    wide and ``depth · P`` high; the rest is flat groove at z = 0.

    Parameters
    ----------
    resolution, extent
        ``(H, W)`` texels and ``(X, Y)`` scene units, as for :func:`weave`.
    ridges, depth, flat_fraction
        See :class:`~.params.CorduroyParams`.

    Returns
    -------
    HeightfieldTile
        Constant along y; one material (id 0).
    """
    p = CorduroyParams(ridges=ridges, depth=depth, flat_fraction=flat_fraction)
    return _sample(GENERATORS["corduroy"], p, resolution, extent)


def plaid(resolution, extent, *, pleats=PlaidParams.pleats, pleat_depth=PlaidParams.pleat_depth,
          stitches=PlaidParams.stitches, knit_depth=PlaidParams.knit_depth,
          colours=PlaidParams.colours) -> HeightfieldTile:
    """Pleated knit with a two-colour pattern (the "plaid" sweater of thesis Table 6.1 / Fig. 6.17).

    The surface is pleats plus stitches: ``pleats`` rounded ribs (half
    ellipses ``pleat_depth · X/pleats`` high, running along y) carry a grid of
    ``nx × ny`` jersey stitches, each two yarn legs forming a V (elliptic
    ridges fading out at the stitch's top and bottom), ``knit_depth · X/nx``
    high. The material id of each stitch comes from ``colours`` repeated over
    the stitch grid (row 0 = the bottom stitch row).

    Parameters
    ----------
    resolution : sequence of 2 int
        ``(H, W)`` texels; the thesis tile is 64 × 128.
    extent : sequence of 2 float
        ``(X, Y)`` scene units.
    pleats, pleat_depth, stitches, knit_depth, colours
        See :class:`~.params.PlaidParams`.

    Returns
    -------
    HeightfieldTile
        Materials 0 and 1.
    """
    p = PlaidParams(pleats=pleats, pleat_depth=pleat_depth, stitches=stitches, knit_depth=knit_depth, colours=colours)
    return _sample(GENERATORS["plaid"], p, resolution, extent)


def vgroove(resolution, extent, *, slope) -> HeightfieldTile:
    """V-grooves (thesis Fig. 6.14): ``h(x) = slope · |x − X/2|`` on ``[0, X]``, constant along y.

    Ridges at the tile edges, the valley in the middle; sampled exactly at the
    texel centres, so tests can compare against analytic shadows.

    Parameters
    ----------
    resolution, extent
        ``(H, W)`` texels and ``(X, Y)`` scene units, as for :func:`weave`.
    slope : float
        dz/dx of both faces, >= 0.

    Returns
    -------
    HeightfieldTile
        Material 0 on the left face (``x < X/2``, normal leaning to +x),
        1 on the right face.
    """
    p = VGrooveParams(slope=slope)
    return _sample(GENERATORS["vgroove"], p, resolution, extent)


def sine(resolution, extent, *, amplitude, periods=SineParams.periods) -> HeightfieldTile:
    """``h = amplitude · sin(2π px x / X) · sin(2π py y / Y)``; a zero period count drops that factor.

    Parameters
    ----------
    resolution, extent
        ``(H, W)`` texels and ``(X, Y)`` scene units, as for :func:`weave`.
    amplitude : float
        Peak height, scene units.
    periods : sequence of 2 int
        ``(px, py)`` whole periods across the tile, >= 0.

    Returns
    -------
    HeightfieldTile
        One material (id 0).
    """
    p = SineParams(amplitude=amplitude, periods=periods)
    return _sample(GENERATORS["sine"], p, resolution, extent)


def flat(resolution, extent, height=FlatParams.height) -> HeightfieldTile:
    """A flat tile at ``height`` (scene units), one material (id 0)."""
    p = FlatParams(height=height)
    return _sample(GENERATORS["flat"], p, resolution, extent)


def tile_from_generator(name: str, params, resolution, extent, periodic, *,
                        tile_name: Optional[str] = None) -> HeightfieldTile:
    """Build a tile by generator name (used by presets).

    Parameters
    ----------
    name : str
        A key of :data:`GENERATORS`.
    params : record or Mapping
        The generator's parameter record or a mapping of its keys (defaults
        fill omitted ones).
    resolution : sequence of 2 int or None
        ``(H, W)``; for ``"image"`` None takes the image's size, otherwise it
        must equal it.
    extent : sequence of 2 float
        ``(X, Y)`` scene units.
    periodic : bool
        Stored on the tile.
    tile_name : str, optional
        Name for the tile (default: the generator, or the image's stem).

    Returns
    -------
    HeightfieldTile

    Raises
    ------
    InputError
        Unknown generator, bad parameters, resolution or extent.
    """
    gen = find_generator(name)
    p = generator_params(gen, params)
    if gen.evaluate is not None:
        return _sample(gen, p, resolution, extent, periodic=periodic, name=tile_name)
    tile = from_image(p.file, extent, height_scale=p.height_scale, periodic=periodic, channel=p.channel)
    if resolution is not None and tuple(resolution) != tile.resolution:
        raise InputError(f"{p.file}: the image is {tile.resolution[0]}×{tile.resolution[1]} (H×W), "
                         f"the resolution asked for is {resolution[0]}×{resolution[1]}")
    if tile_name is not None:
        tile = HeightfieldTile(tile.height, tile.material, tile.extent, tile.periodic, tile_name)
    return tile

"""Building a knit volume from a tile (thesis 9.2.1 and 9.3): voxelize, mips, shadows, scattering (:mod:`.parts`)."""

from __future__ import annotations

import time

import numpy as np

from ..core.errors import InputError
from ..core.progress import scaled
from .mips import coarser_shape
from .model import Chart, Volume
from .parts import (SLAB_ROWS, assemble, grid_of, lit, scatter_block, scatter_spans, shadow_block, shadow_spans,
                    slab_spans, spans, stack_slabs, strands_of, voxel_slab)
from .settings import VolumeSettings
from .shadows import shadow_directions

__all__ = ["build", "check_chart", "volume_levels", "level_shapes", "estimate_volume_memory"]


def level_shapes(shape) -> list:
    """(Z, Y, X) of every level, level 0 first, down to (1, 1, 1)."""
    out = [tuple(int(n) for n in shape)]
    while max(out[-1]) > 1:
        out.append(coarser_shape(out[-1]))
    return out


def estimate_volume_memory(settings: VolumeSettings, n_materials: int = 1) -> int:
    """Rough peak bytes of :func:`build`: level 0's sums, its traced transmittances and every level's fractions.

    Parameters
    ----------
    settings : VolumeSettings
    n_materials : int

    Returns
    -------
    int
    """
    z, y, x = settings.shape
    n = x * y * z
    total = sum(int(np.prod(s)) for s in level_shapes(settings.shape))
    sums = n * 8 * (10 + n_materials) * 2  # the sums and one coarser level's
    traced = n * settings.shadow_rays * 4
    stored = total * (settings.shadow_directions * 4 * (2 if settings.scatter else 1) + 4 * 6)
    scatter = n * settings.shadow_directions * 8 * 3 if settings.scatter else 0
    return int(sums + traced + stored + scatter + (64 << 20))


def volume_levels(tile, shape, progress=None) -> tuple:
    """Voxelize a tile's strands into a grid of ``shape`` (Z,Y,X) and build every mip level (no shadows yet).

    The slabs of :func:`~.parts.slab_spans`, stacked (:func:`~.parts.grid_of`).

    Returns
    -------
    segments : Segments
    bounds : (2,3) float64
    sums : VoxelSums
        Level 0's sums.
    levels : tuple of VolumeLevel
    """
    strands = strands_of(tile)
    runs = spans(int(shape[1]), SLAB_ROWS)
    slabs = [voxel_slab(strands, shape, r, scaled(progress, 0.75 * i / len(runs), 0.75 * (i + 1) / len(runs)))
             for i, r in enumerate(runs)]
    grid = grid_of(strands, shape, slabs, progress=scaled(progress, 0.75, 1.0))
    return strands.segments, strands.bounds, stack_slabs(slabs), grid.levels


def build(tile, settings: VolumeSettings = None, *, chart: Chart = None, albedo: float = 0.5,
          seed: int = 0, progress=None) -> Volume:
    """The knit volume of a weave or knit tile, every mip level with its shadow fractions.

    The build runs the parts of :mod:`.parts` one after the other — voxel
    slabs, the grid and its mips, shadow blocks, the lit grid, the layer
    blocks of each scattering order — exactly as a batch bake runs them as
    tasks.

    Parameters
    ----------
    tile : ClothTile
        Its strands are voxelized (:func:`~.voxelize.segments_of`).
    settings : VolumeSettings, optional
        Grid, shadow directions and rays, scattering (defaults: 128×128×8, 32 from 128).
    chart : Chart, optional
        Stored with the volume (knit tiles only).
    albedo : float
        Mean diffuse reflectance k̄_d of the scattering pass.
    seed : int
        Seed of the scattering pass's Monte-Carlo directions.
    progress : callable, optional
        ``(fraction, message)``.

    Returns
    -------
    Volume

    Raises
    ------
    InputError
        A tile without strands, a chart for a tile that is not a knit.
    """
    settings = settings or VolumeSettings()
    check_chart(tile, chart)
    shape = settings.shape
    times = {}
    t0 = time.perf_counter()
    strands = strands_of(tile)
    runs = slab_spans(settings)
    slabs = [voxel_slab(strands, shape, r, scaled(progress, 0.15 * i / len(runs), 0.15 * (i + 1) / len(runs)))
             for i, r in enumerate(runs)]
    grid = grid_of(strands, shape, slabs, progress=scaled(progress, 0.15, 0.2))
    times["voxelize"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    top = 0.6 if settings.scatter else 1.0
    runs = shadow_spans(settings)
    blocks = [shadow_block(grid, settings.shadow_rays, r,
                           scaled(progress, 0.2 + (top - 0.2) * i / len(runs), 0.2 + (top - 0.2) * (i + 1) / len(runs)))
              for i, r in enumerate(runs)]
    directions = shadow_directions(settings.shadow_directions)
    grid = lit(grid, directions, settings.shadow_rays, blocks)
    times["shadows"] = time.perf_counter() - t1
    orders = []
    if settings.scatter:
        t2 = time.perf_counter()
        runs = scatter_spans(settings)
        steps = settings.scatter_bounces * len(runs)
        for b in range(settings.scatter_bounces):
            previous = orders[-1] if orders else ()
            orders.append([scatter_block(grid, settings, directions, b, r, previous, albedo=albedo, seed=seed,
                                         progress=scaled(progress, top + (1 - top) * (b * len(runs) + i) / steps,
                                                         top + (1 - top) * (b * len(runs) + i + 1) / steps))
                           for i, r in enumerate(runs)])
        times["scatter"] = time.perf_counter() - t2
    vol = assemble(tile, settings, grid, directions, scatter=orders, chart=chart, albedo=albedo, seed=seed,
                   timings=times)
    if progress is not None:
        z_n, y_n, x_n = shape
        progress(1.0, f"volume {x_n}×{y_n}×{z_n}, {len(vol.levels)} levels")
    return vol


def check_chart(tile, chart) -> None:
    """Refuse a stitch chart for a tile that is not a knit.

    Raises
    ------
    InputError
    """
    if chart is not None and tile.kind != "knit":
        raise InputError(f"a stitch chart needs a knit tile; {tile.name!r} is a {tile.kind}")

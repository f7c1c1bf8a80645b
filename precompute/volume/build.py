"""Building a knit volume from a tile (thesis 9.2.1 and 9.3): voxelize, mip levels, shadows, scattering."""

from __future__ import annotations

import time

import numpy as np

from ..core.errors import InputError
from ..core.progress import scaled
from .mips import coarser_shape, mip_levels
from .model import Chart, Volume
from .scatter import scatter_factors
from .settings import VolumeSettings
from .shadows import shadow_directions, shadow_fractions
from .voxelize import grid_bounds, segments_of, sums_to_level, voxelize

__all__ = ["build", "volume_levels", "level_shapes", "estimate_volume_memory"]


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

    The opacity of a level-0 voxel is that of one step of its z size through
    a medium of extinction σ = Σ (π/2) r ℓ / V (the mean projected fibre
    area per volume): ``1 − exp(−σ dz)``.

    Returns
    -------
    segments : Segments
    bounds : (2,3) float64
    sums : VoxelSums
        Level 0's sums.
    levels : tuple of VolumeLevel
    """
    seg = segments_of(tile)
    bounds = grid_bounds(seg, tile.period)
    n_mat = max(len(tile.material_names), int(seg.material.max()) + 1)
    sums = voxelize(seg, bounds, shape, n_materials=n_mat, progress=scaled(progress, 0.0, 0.75))
    size = bounds[1] - bounds[0]
    z_n, y_n, x_n = shape
    cell = size / np.array([x_n, y_n, z_n], dtype=np.float64)
    sigma = sums.area / float(np.prod(cell))
    level0 = sums_to_level(sums, -np.expm1(-sigma * cell[2]), cell[2])
    return seg, bounds, sums, mip_levels(level0, sums, float(size[2]), progress=scaled(progress, 0.75, 1.0))


def build(tile, settings: VolumeSettings = None, *, chart: Chart = None, albedo: float = 0.5,
          seed: int = 0, progress=None) -> Volume:
    """The knit volume of a weave or knit tile, every mip level with its shadow fractions.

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
    if chart is not None and tile.kind != "knit":
        raise InputError(f"a stitch chart needs a knit tile; {tile.name!r} is a {tile.kind}")
    times = {}
    t0 = time.perf_counter()
    shapes = level_shapes(settings.shape)
    seg, bounds, sums, levels = volume_levels(tile, settings.shape, progress=scaled(progress, 0.0, 0.2))
    z_n, y_n, x_n = settings.shape
    times["voxelize"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    directions = shadow_directions(settings.shadow_directions)
    work = np.array([np.prod(s) for s in shapes], dtype=np.float64)
    share = np.concatenate([[0.0], np.cumsum(work) / work.sum()])
    top = 0.6 if settings.scatter else 1.0
    with_shadows = []
    for k, lv in enumerate(levels):
        p = scaled(progress, 0.2 + (top - 0.2) * share[k], 0.2 + (top - 0.2) * share[k + 1])
        with_shadows.append(lv.with_(shadow=shadow_fractions(lv, bounds, directions, settings.shadow_rays, p)))
    times["shadows"] = time.perf_counter() - t1
    levels = tuple(with_shadows)
    if settings.scatter:
        t2 = time.perf_counter()
        out = []
        for k, lv in enumerate(levels):
            p = scaled(progress, top + (1 - top) * share[k], top + (1 - top) * share[k + 1])
            out.append(lv.with_(scatter=scatter_factors(lv, bounds, directions, albedo=albedo,
                                                        rays=settings.scatter_rays, bounces=settings.scatter_bounces,
                                                        diffuse=settings.diffuse, seed=seed + k, progress=p)))
        levels = tuple(out)
        times["scatter"] = time.perf_counter() - t2
    total_length = float(sums.length.sum())
    radius = float(np.sum(seg.radius * seg.lengths) / max(np.sum(seg.lengths), 1e-300))
    stitches = (1, 1)
    layout = tile.params.get("layout") if tile.kind == "knit" else None
    if layout:
        stitches = (len(layout[0]), len(layout))
    params = {"size": [x_n, y_n, z_n], "shadow_directions": settings.shadow_directions,
              "shadow_rays": settings.shadow_rays, "scatter": bool(settings.scatter),
              "scatter_rays": settings.scatter_rays if settings.scatter else 0,
              "scatter_bounces": settings.scatter_bounces if settings.scatter else 0,
              "diffuse": settings.diffuse, "albedo": float(albedo), "seed": int(seed),
              "fibre_length": total_length, "segments": int(len(seg.start)), "tile_kind": tile.kind,
              "timings": {k: round(v, 4) for k, v in times.items()}}
    if progress is not None:
        progress(1.0, f"volume {x_n}×{y_n}×{z_n}, {len(levels)} levels")
    return Volume(levels=levels, bounds=bounds, directions=directions, fibre_radius=radius,
                  material_names=tile.material_names, chart=chart, stitches=stitches, parameters=params)

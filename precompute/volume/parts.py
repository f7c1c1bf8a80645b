"""A knit volume build cut into parts: voxel slabs, blocks of traced shadow directions, blocks of scattering columns.

One engine, several callers: :func:`~.build.build` runs these parts one
after the other, a batch bake (:mod:`precompute.batch`) runs each as a task
on a farm and merges them with the same functions, so both give the same
volume bit for bit. The parts, in order:

1. :func:`strands_of` — the tile's straight segments and the grid's box;
2. :func:`voxel_slab` — the level-0 sums of a **slab of grid rows**
   ``[lo, hi)`` (a y range, :func:`slab_spans`); a slab takes the strands
   that reach into its rows, from across the periodic border too
   (:func:`~.voxelize.voxelize` ``rows=``);
3. :func:`grid_of` — the slabs stacked along y into level 0, its opacity
   and every **mip level**, built from the merged level 0 (a mip voxel's
   children can lie in two slabs);
4. :func:`shadow_block` — the transmittances of a **block of the traced
   shadow directions** (:func:`shadow_spans`) through every level: a
   direction's rays depend on that direction alone;
5. :func:`lit` — every level's shadow fractions, the weighted means of all
   traced directions' transmittances (thesis 9.3.1);
6. :func:`scatter_block` — one scattering order (9.3.3) of a **block of
   layers** (:func:`scatter_spans`: layers of level 0, and the same share
   of every coarser level's layers): the light arriving in a layer comes
   from every layer's source, but its rays and sums are the layer's own,
   so a block needs the whole previous order and nothing else. (Blocks of
   stored directions would be exact too, ``scatter_factors(columns=)``,
   but each would repeat the per-path transmittances: 4 blocks of 8 took
   2.7× as long as one of 32);
7. :func:`assemble` — the :class:`~.model.Volume`, every level's light
   factor the shadow fractions plus each order's layers stacked.

Blocks are cut at :data:`SLAB_ROWS`, :data:`SHADOW_BLOCK` and
:data:`SCATTER_LAYERS`; every part's result is independent of how the
parts are cut (``tests/precompute/test_volume_parts.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..core.errors import InputError
from ..core.progress import scaled
from .mips import mip_levels
from .model import Chart, Volume
from .scatter import scatter_order
from .settings import VolumeSettings
from .shadows import fractions_from_rows, shadow_directions, transmittance_rows
from .voxelize import Segments, VoxelSums, grid_bounds, segments_of, sums_to_level, voxelize

__all__ = ["SLAB_ROWS", "SHADOW_BLOCK", "SCATTER_LAYERS", "spans", "level_layers", "slab_spans", "shadow_spans",
           "scatter_spans", "Strands", "Grid", "strands_of", "voxel_slab", "stack_slabs", "grid_of", "shadow_block",
           "lit", "scatter_block", "stack_layers", "assemble", "level_work"]

#: Grid rows (y) of level 0 per voxel slab.
SLAB_ROWS = 32
#: Traced shadow directions per shadow block.
SHADOW_BLOCK = 16
#: Layers of level 0 per scattering block.
SCATTER_LAYERS = 2


def spans(count: int, size: int) -> list:
    """``[(lo, hi), …]`` covering ``range(count)`` in consecutive runs of ``size`` (the last may be shorter).

    Raises
    ------
    InputError
        ``count`` or ``size`` below 1.
    """
    if count < 1 or size < 1:
        raise InputError(f"cannot split {count} items into blocks of {size}")
    return [(lo, min(count, lo + size)) for lo in range(0, count, size)]


def slab_spans(settings: VolumeSettings) -> list:
    """The voxel slabs of a build: ``(lo, hi)`` runs of :data:`SLAB_ROWS` grid rows."""
    return spans(int(settings.shape[1]), SLAB_ROWS)


def shadow_spans(settings: VolumeSettings) -> list:
    """The shadow blocks of a build: ``(lo, hi)`` runs of :data:`SHADOW_BLOCK` traced directions."""
    return spans(int(settings.shadow_rays), SHADOW_BLOCK)


def scatter_spans(settings: VolumeSettings) -> list:
    """The scattering blocks of each order: runs of :data:`SCATTER_LAYERS` layers of level 0 (none without scatter)."""
    return spans(int(settings.layers), SCATTER_LAYERS) if settings.scatter else []


def level_layers(layers: int, top: int, block) -> tuple:
    """The layers of a level of ``layers`` layers that the block ``(lo, hi)`` of level 0's ``top`` layers takes.

    ``(lo · layers // top, hi · layers // top)``: the blocks of level 0 cut
    every level into consecutive runs (empty ones for a level with fewer
    layers than blocks; the last block ends at ``layers``).
    """
    lo, hi = (int(v) for v in block)
    return lo * int(layers) // int(top), hi * int(layers) // int(top)


@dataclass(frozen=True, eq=False)
class Strands:
    """What every voxel slab reads: the tile's segments and the grid's box.

    Attributes
    ----------
    segments : Segments
    bounds : (2,3) float64
        x, y one period from 0; z the strands' range padded by their radius.
    n_materials : int
        M of the material sums.
    """

    segments: Segments
    bounds: np.ndarray
    n_materials: int


@dataclass(frozen=True, eq=False)
class Grid:
    """The volume's levels before (or after) :func:`lit`, with what :func:`assemble` reports of the strands.

    Attributes
    ----------
    levels : tuple of VolumeLevel
        Level 0 first, down to 1×1×1 (``shadow`` None before :func:`lit`).
    bounds : (2,3) float64
    fibre_length : float
        Σ ℓ of level 0.
    radius : float
        Length-weighted mean fibre radius.
    segments : int
        Straight segments voxelized.
    """

    levels: tuple
    bounds: np.ndarray
    fibre_length: float
    radius: float
    segments: int


def strands_of(tile) -> Strands:
    """The segments of a tile's strands (:func:`~.voxelize.segments_of`) and the grid's box.

    Raises
    ------
    InputError
        A tile without strands.
    """
    seg = segments_of(tile)
    n_mat = max(len(tile.material_names), int(seg.material.max()) + 1)
    return Strands(seg, grid_bounds(seg, tile.period), n_mat)


def voxel_slab(strands: Strands, shape, rows, progress=None) -> VoxelSums:
    """Level 0's sums of the grid rows ``rows`` = (lo, hi) of a grid of ``shape`` (Z, Y, X).

    Returns
    -------
    VoxelSums
        (Z, hi − lo, X): the whole grid's sums of those rows, bit for bit.
    """
    return voxelize(strands.segments, strands.bounds, shape, n_materials=strands.n_materials, rows=rows,
                    progress=progress)


def stack_slabs(slabs) -> VoxelSums:
    """The sums of the whole grid from its slabs, in row order.

    Raises
    ------
    InputError
        Slabs of different depths, widths or materials.
    """
    slabs = list(slabs)
    if not slabs:
        raise InputError("a grid needs at least one voxel slab")
    if len({(s.shape[0], s.shape[2], s.material_length.shape[-1]) for s in slabs}) != 1:
        raise InputError("voxel slabs of one grid must share its depth, width and materials")
    if len(slabs) == 1:
        return slabs[0]
    return VoxelSums(**{k: np.concatenate([getattr(s, k) for s in slabs], axis=1)
                        for k in ("tensor", "length", "area", "material_length", "role_length")})


def grid_of(strands: Strands, shape, slabs, progress=None) -> Grid:
    """Level 0 from its slabs and every mip level from level 0 (no shadows yet).

    The opacity of a level-0 voxel is that of one step of its z size through
    a medium of extinction σ = Σ (π/2) r ℓ / V (the mean projected fibre
    area per volume): ``1 − exp(−σ dz)``.

    Parameters
    ----------
    strands : Strands
    shape : (int, int, int)
        (Z, Y, X) of level 0.
    slabs : sequence of VoxelSums
        :func:`voxel_slab` of :func:`slab_spans`, in order.
    progress : callable, optional

    Raises
    ------
    InputError
        Slabs that do not cover the grid's rows.
    """
    sums = stack_slabs(slabs)
    z_n, y_n, x_n = (int(n) for n in shape)
    if sums.shape != (z_n, y_n, x_n):
        raise InputError(f"voxel slabs make a {sums.shape} grid, the volume is {(z_n, y_n, x_n)}")
    b = strands.bounds
    size = b[1] - b[0]
    cell = size / np.array([x_n, y_n, z_n], dtype=np.float64)
    sigma = sums.area / float(np.prod(cell))
    level0 = sums_to_level(sums, -np.expm1(-sigma * cell[2]), cell[2])
    seg = strands.segments
    radius = float(np.sum(seg.radius * seg.lengths) / max(np.sum(seg.lengths), 1e-300))
    return Grid(levels=mip_levels(level0, sums, float(size[2]), progress=progress), bounds=b,
                fibre_length=float(sums.length.sum()), radius=radius, segments=int(len(seg.start)))


def level_work(grid: Grid) -> np.ndarray:
    """(L+1,) float64 cumulative shares of the voxels of each level (for progress over the levels)."""
    work = np.array([math.prod(lv.shape) for lv in grid.levels], dtype=np.float64)
    return np.concatenate([[0.0], np.cumsum(work) / work.sum()])


def shadow_block(grid: Grid, rays: int, block, progress=None) -> tuple:
    """The transmittances of the traced directions ``block`` = (lo, hi) of ``rays`` through every level.

    Returns
    -------
    tuple of (hi − lo, Z, Y, X) float32
        One per level (:func:`~.shadows.transmittance_rows`).
    """
    lo, hi = (int(v) for v in block)
    traced = shadow_directions(rays)[lo:hi]
    share = level_work(grid)
    return tuple(transmittance_rows(lv, grid.bounds, traced, scaled(progress, share[k], share[k + 1]))
                 for k, lv in enumerate(grid.levels))


def lit(grid: Grid, directions, rays: int, blocks) -> Grid:
    """Every level with its shadow fractions, from the shadow blocks of all ``rays`` traced directions.

    Parameters
    ----------
    grid : Grid
    directions : (S,3) float
        The stored shadow directions.
    rays : int
        R traced directions (:func:`~.shadows.shadow_directions`).
    blocks : sequence of tuple
        :func:`shadow_block` of :func:`shadow_spans`, in order.

    Raises
    ------
    InputError
        Blocks that do not cover the traced directions.
    """
    blocks = list(blocks)
    if sum(len(b[0]) for b in blocks) != rays:
        raise InputError(f"shadow blocks hold {sum(len(b[0]) for b in blocks)} traced directions, not {rays}")
    traced = shadow_directions(rays)
    levels = []
    for k, lv in enumerate(grid.levels):
        rows = blocks[0][k] if len(blocks) == 1 else np.concatenate([b[k] for b in blocks])
        levels.append(lv.with_(shadow=fractions_from_rows(rows, directions, traced)))
    return replace(grid, levels=tuple(levels))


def scatter_block(grid: Grid, settings: VolumeSettings, directions, order: int, block, previous=(), *,
                  albedo: float, seed: int, progress=None) -> tuple:
    """Scattering order ``order + 1`` in the layers ``block`` (of level 0, :func:`level_layers`) of every level.

    Parameters
    ----------
    grid : Grid
        Lit (:func:`lit`).
    settings : VolumeSettings
    directions : (S,3) float
    order : int
        b: 0 reads the shadow fractions, b > 0 the blocks of order b − 1.
    block : (int, int)
        Layers of level 0.
    previous : sequence of tuple
        Order b − 1's blocks (:func:`scatter_spans`, in order); unused for b = 0.
    albedo : float
    seed : int
        Level k is seeded ``seed + k``.
    progress : callable, optional

    Returns
    -------
    tuple of (h − l, Y, X, S) float32
        One per level: E^{b+1} in that level's layers ``(l, h)``.
    """
    top = grid.levels[0].shape[0]
    share = level_work(grid)
    out = []
    for k, lv in enumerate(grid.levels):
        light = lv.shadow if order == 0 else stack_layers([p[k] for p in previous])
        out.append(scatter_order(lv, grid.bounds, directions, light, order, albedo=albedo, rays=settings.scatter_rays,
                                 diffuse=settings.diffuse, seed=seed + k,
                                 layers=level_layers(lv.shape[0], top, block)))
        if progress is not None:
            progress(share[k + 1], f"scattering order {order + 1}: level {k}")
    return tuple(out)


def stack_layers(blocks) -> np.ndarray:
    """One level's light from its layer blocks, in order (a single block is returned as it is)."""
    blocks = list(blocks)
    if not blocks:
        raise InputError("a scattering order after the first needs the blocks of the order before")
    return blocks[0] if len(blocks) == 1 else np.concatenate(blocks, axis=0)


def assemble(tile, settings: VolumeSettings, grid: Grid, directions, *, scatter=(), chart: Chart = None,
             albedo: float = 0.5, seed: int = 0, timings: dict = None) -> Volume:
    """The volume of a lit grid, with its scattering orders when the settings ask for them.

    Parameters
    ----------
    scatter : sequence of sequence of tuple
        Per order, its :func:`scatter_block` results in block order
        (``settings.scatter_bounces`` orders).

    Raises
    ------
    InputError
        Scattering orders that are missing or do not cover the layers.
    """
    levels = grid.levels
    if settings.scatter:
        orders = [list(o) for o in scatter]
        if len(orders) != settings.scatter_bounces:
            raise InputError(f"{len(orders)} scattering orders, the settings ask for {settings.scatter_bounces}")
        out = []
        for k, lv in enumerate(levels):
            total = lv.shadow.astype(np.float32)  # E⁰ + E¹ + …, added in order as scatter_factors adds them
            for blocks in orders:
                e = stack_layers([b[k] for b in blocks]) if blocks else None
                if e is None or e.shape != total.shape:
                    raise InputError(f"scattering blocks do not cover the layers of level {k}")
                total += e
            out.append(lv.with_(scatter=total))
        levels = tuple(out)
    z_n, y_n, x_n = settings.shape
    stitches = (1, 1)
    layout = tile.params.get("layout") if tile.kind == "knit" else None
    if layout:
        stitches = (len(layout[0]), len(layout))
    params = {"size": [x_n, y_n, z_n], "shadow_directions": settings.shadow_directions,
              "shadow_rays": settings.shadow_rays, "scatter": bool(settings.scatter),
              "scatter_rays": settings.scatter_rays if settings.scatter else 0,
              "scatter_bounces": settings.scatter_bounces if settings.scatter else 0,
              "diffuse": settings.diffuse, "albedo": float(albedo), "seed": int(seed),
              "fibre_length": grid.fibre_length, "segments": grid.segments, "tile_kind": tile.kind,
              "timings": {k: round(v, 4) for k, v in (timings or {}).items()}}
    return Volume(levels=levels, bounds=grid.bounds, directions=directions, fibre_radius=grid.radius,
                  material_names=tile.material_names, chart=chart, stitches=stitches, parameters=params)

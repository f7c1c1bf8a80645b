"""The prepared BTF atlas: pre-filtered levels of every grid image, packed for Closest reads.

The "BTF Cloth" node group reads a grid-resampled BTF
(:class:`~precompute.shading.btf_cloth.BTFCloth`) from one image. Blender's
*Linear* image sampling cannot be used for it: it picks the mip level from
screen derivatives of the texture coordinate, which jump at every tile
border (``fract``) and wherever a grid tap moves to another atlas cell, so
those pixels get the atlas's coarsest levels (streaks, sparkle), and the
atlas's own mip levels average neighbouring cells. Instead:

* every image is **box-filtered at bake time** to levels of R_k =
  ⌈R / 2^k⌉ texels (k = 0 … L − 1, the last one the tile mean; an exact
  periodic area filter, :func:`prefilter`);
* each level is stored with a one-texel periodic border (its **gutter**),
  level 0 at the cell's corner, level 1 to its right, the smaller ones
  under level 1 (:class:`AtlasLayout`);
* the node group reads the texel containing the tile coordinate with
  *Closest* (no derivatives, no mip, no anisotropic probes) on one of the
  two levels around the pixel's footprint (:func:`footprint_lod`,
  :func:`level_weights`): the coarser one where its weight w exceeds a
  dither threshold of the coarser level's texel (:func:`dithered_levels`),
  so a region reads level k₀ + 1 on a fraction w of its texels — the blend
  on average at half the taps of blending both levels in every pixel.

Shapes: levels are ``(G_v², G_l² + 1, R_k, R_k, 4)`` float32 (RGB
premultiplied, A = coverage, as ``BTFCloth.tiles``); the atlas is
``(rows·C_h, cols·C_w, 4)``, row 0 at the bottom (Blender's order), with
cell (view node j, column i) at x = i·C_w, y = j·C_h.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError

#: Steps of the R2 low-discrepancy sequence: texel (i, j) of a level has the dither threshold
#: fract(i·a₁ + j·a₂) (:func:`dither_threshold`); neighbouring texels get well-spread thresholds.
DITHER_STEPS = (0.7548776662466927, 0.5698402909980532)

#: Smallest |cos θ_v| the footprint divides by (grazing views get the level of ~84°, not an infinite one).
FOOTPRINT_COS_FLOOR = 0.1


def level_sizes(resolution: int) -> tuple:
    """R_k = ⌈R / 2^k⌉ for k = 0 … until 1: the texels per side of each pre-filtered level."""
    r = int(resolution)
    if r < 1:
        raise InputError(f"BTF images need at least 1 pixel per side, got {r}")
    sizes = [r]
    while sizes[-1] > 1:
        sizes.append(max(1, math.ceil(sizes[-1] / 2)))
    return tuple(sizes)


@dataclass(frozen=True)
class AtlasLayout:
    """Where each level of each grid image lies in the atlas (all sizes in texels).

    Attributes
    ----------
    grid_lights, grid_views : int
        G_l, G_v: the atlas has G_l² + 1 columns of cells (the last one the
        ambient response and coverage) and G_v² rows.
    resolution : int
        R, texels per side of level 0.
    levels : int
        L, how many pre-filtered levels are stored (1: level 0 only).
    """

    grid_lights: int
    grid_views: int
    resolution: int
    levels: int

    def __post_init__(self):
        if self.grid_lights < 2 or self.grid_views < 2:
            raise InputError(f"BTF grids need at least 2 nodes per side, got {self.grid_lights} and "
                             f"{self.grid_views}")
        if not 1 <= self.levels <= len(level_sizes(self.resolution)):
            raise InputError(f"a {self.resolution}² BTF image has 1 to {len(level_sizes(self.resolution))} "
                             f"levels, not {self.levels}")

    @classmethod
    def full(cls, grid_lights: int, grid_views: int, resolution: int) -> "AtlasLayout":
        """Every level down to the 1×1 tile mean."""
        return cls(int(grid_lights), int(grid_views), int(resolution), len(level_sizes(resolution)))

    @property
    def sizes(self) -> tuple:
        """R_k of the stored levels."""
        return level_sizes(self.resolution)[: self.levels]

    @property
    def origins(self) -> tuple:
        """(x, y) of each level's slot inside a cell (the slot is S_k = R_k + 2 wide: a one-texel border around).

        Level 0 at (0, 0); level 1 at (S_0, 0); level 2 at (S_0, S_1); levels
        3 … L − 1 stacked at x = S_0 + S_2 from y = S_1 (beside level 2).
        """
        s = [r + 2 for r in self.sizes] + [0, 0]  # (padding: fewer than 3 levels)
        out = [(0, 0), (s[0], 0), (s[0], s[1])][: self.levels]
        y = s[1]
        for k in range(3, self.levels):
            out.append((s[0] + s[2], y))
            y += s[k]
        return tuple(out)

    @property
    def cell(self) -> tuple:
        """(C_w, C_h): the cell of one grid image with all its levels (the bounding box of the slots)."""
        s = [r + 2 for r in self.sizes]
        slots = list(zip(self.origins, s))
        return max(x + w for (x, _), w in slots), max(y + w for (_, y), w in slots)

    @property
    def columns(self) -> int:
        return self.grid_lights ** 2 + 1

    @property
    def rows(self) -> int:
        return self.grid_views ** 2

    @property
    def shape(self) -> tuple:
        """(height, width) of the atlas in texels."""
        cw, ch = self.cell
        return self.rows * ch, self.columns * cw


def box_matrix(size: int, target: int) -> np.ndarray:
    """(target, size) float64 M: periodic area filter from ``size`` texels to ``target`` (rows sum to 1).

    Output texel i covers [i, i+1)·size/target of the input; M[i, j] is the
    part of input texel j inside it, over the output texel's width. For
    size = 2^k·target it is the mean of 2^k neighbours.
    """
    edges = np.arange(target + 1) * (size / target)
    lo = np.maximum(edges[:-1, None], np.arange(size)[None, :])
    hi = np.minimum(edges[1:, None], np.arange(size)[None, :] + 1.0)
    return np.clip(hi - lo, 0.0, None) / (size / target)


def prefilter(tiles, levels: int | None = None) -> tuple:
    """The pre-filtered levels of ``tiles`` (..., R, R, C): a tuple of (..., R_k, R_k, C) float32, level 0 first.

    Each level is the exact box filter of level 0 (:func:`box_matrix` along
    both axes, periodic tiles), so every level's mean is level 0's mean.
    """
    t = np.asarray(tiles, dtype=np.float32)
    sizes = level_sizes(t.shape[-2])[: (levels or len(level_sizes(t.shape[-2])))]
    out = [t]
    for rk in sizes[1:]:
        m = box_matrix(t.shape[-2], rk)
        out.append(np.einsum("iy,...yxc,jx->...ijc", m, t, m, optimize=True).astype(np.float32))
    return tuple(out)


def pack(levels, layout: AtlasLayout) -> np.ndarray:
    """The atlas of ``levels`` (from :func:`prefilter`) in ``layout``: (H, W, 4) float32, bottom-up, zeros between."""
    h, w = layout.shape
    cw, ch = layout.cell
    atlas = np.zeros((h, w, 4), np.float32)
    nv, nl = layout.rows, layout.columns
    for lev, (ox, oy), rk in zip(levels, layout.origins, layout.sizes):
        if lev.shape != (nv, nl, rk, rk, 4):
            raise InputError(f"BTF level of {rk}² must be {(nv, nl, rk, rk, 4)}, got {lev.shape}")
        padded = np.pad(lev, ((0, 0), (0, 0), (1, 1), (1, 1), (0, 0)), mode="wrap")  # (nv,nl,S,S,4)
        s = rk + 2
        view = atlas.reshape(nv, ch, nl, cw, 4)
        view[:, oy:oy + s, :, ox:ox + s] = padded.transpose(0, 2, 1, 3, 4)
    return atlas


def unpack(atlas, layout: AtlasLayout) -> tuple:
    """The levels stored in an atlas of ``layout`` (the inverse of :func:`pack`).

    Returns
    -------
    tuple of (G_v², G_l²+1, R_k, R_k, 4) float32
    """
    a = np.asarray(atlas, dtype=np.float32)
    if a.shape[:2] != layout.shape or a.shape[2] != 4:
        raise InputError(f"BTF atlas must be {layout.shape + (4,)}, got {a.shape}")
    cw, ch = layout.cell
    nv, nl = layout.rows, layout.columns
    view = a.reshape(nv, ch, nl, cw, 4)
    out = []
    for (ox, oy), rk in zip(layout.origins, layout.sizes):
        block = view[:, oy + 1:oy + 1 + rk, :, ox + 1:ox + 1 + rk]
        out.append(np.ascontiguousarray(block.transpose(0, 2, 1, 3, 4)))
    return tuple(out)


def footprint_lod(resolution: int, distance, cos_view, density, *, pixel_size: float = 0.0,
                  pixel_angle: float = 0.0, bias: float = 0.0) -> np.ndarray:
    """λ, the level a pixel reads (before clamping): log2 of its footprint in level-0 texels.

    The footprint of a pixel on the garment is ``(pixel_size + pixel_angle ·
    distance) / max(|cos θ_v|, FOOTPRINT_COS_FLOOR)`` world units along its
    longer axis (an orthographic camera has ``pixel_size`` = ortho scale /
    pixels, a perspective one ``pixel_angle`` = sensor / (focal length ·
    pixels)); ``density`` is the tiles per world unit (Tiling / UV scale,
    the larger axis) and R texels per tile. The same formula as the node
    group's (``addon/nodes/btf_cloth.py``).

    Parameters
    ----------
    resolution : int
    distance, cos_view, density : float or (...) arrays
        Distance to the camera, v·n, tiles per world unit.

    Returns
    -------
    (...) float64
    """
    c = np.maximum(np.abs(np.asarray(cos_view, dtype=np.float64)), FOOTPRINT_COS_FLOOR)
    world = (float(pixel_size) + float(pixel_angle) * np.asarray(distance, dtype=np.float64)) / c
    texels = np.maximum(world * np.asarray(density, dtype=np.float64) * int(resolution), 1e-30)
    return np.log2(texels) + float(bias)


def level_weights(lod, levels: int):
    """The two levels a pixel blends and the weight of the coarser: (k0 (...) int64, w (...) float64).

    λ is clamped to [0, L − 1]; k0 = min(⌊λ⌋, L − 2) and w = λ − k0, so the
    blend (1 − w)·level k0 + w·level k0+1 is continuous in λ and exactly
    one level at integers. With L = 1: k0 = 0, w = 0.
    """
    lam = np.clip(np.asarray(lod, dtype=np.float64), 0.0, levels - 1)
    if levels == 1:
        return np.zeros(lam.shape, np.int64), np.zeros(lam.shape)
    k0 = np.minimum(np.floor(lam), levels - 2)
    return k0.astype(np.int64), lam - k0


def dither_threshold(t, size, size_y=None) -> np.ndarray:
    """h (...) float64 in [0, 1): the dither threshold of the texel of a level containing t (...,2).

    ``fract(i·a₁ + j·a₂)`` of the texel (i, j) = ⌊t·(size, size_y)⌋
    (wrapped, as a *Closest* read), a₁, a₂ = :data:`DITHER_STEPS`; the
    level is size × size_y texels (size² by default); either may be an
    (...) int array (one level per pixel).
    """
    t = np.asarray(t, dtype=np.float64)
    size = np.asarray(size)
    size_y = size if size_y is None else np.asarray(size_y)
    i = np.mod(np.floor(t[..., 0] * size), size)
    j = np.mod(np.floor(t[..., 1] * size_y), size_y)
    return np.mod(i * DITHER_STEPS[0] + j * DITHER_STEPS[1], 1.0)


def dithered_levels(lod, t, sizes) -> np.ndarray:
    """The one level a pixel reads: (...) int64, k₀ + [w > h] (:func:`level_weights`, :func:`dither_threshold`).

    ``h`` is the threshold of the texel of level k₀ + 1 containing the tile
    coordinate t (...,2), so over a region the texels of level k₀ + 1 are a
    fraction w of all, evenly spread (an ordered dither of the level blend);
    exactly one level at integer λ, like the blend. ``sizes`` are the
    levels' R_k (:func:`level_sizes`).
    """
    sizes = np.asarray(sizes, dtype=np.int64)
    levels = len(sizes)
    t = np.asarray(t, dtype=np.float64)
    k0, w = level_weights(np.broadcast_to(lod, t.shape[:-1]), levels)
    if levels == 1:
        return k0
    h = dither_threshold(t, sizes[k0 + 1])
    return k0 + (w > h).astype(np.int64)

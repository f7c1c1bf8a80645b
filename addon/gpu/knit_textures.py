"""The knitwear model's data on the GPU: a knit volume's fields at every mip level, shadows, chart, parameters.

Laid out for ``shaders/slicing/knit.frag.glsl`` from the same per-voxel
fields the CPU twin interpolates (``precompute.volume.shade.level_fields``):
three RGBA 3D textures (direction + opacity, k_d + k_s, N + loop weight),
the S shadow fractions as ⌈S/4⌉ RGBA groups (one sampler for all of them),
a parameter strip (irradiance, ambient, diffuse power, stitches, chart
size, the shadow directions, the level table) and the chart's T_a / T_b
colours per stitch.

**Levels packed into one texture** (:func:`pack_levels`): a sampler per
level and field would pass the sampler limit, so each field's levels lie
side by side along x in one 3D texture, level k in a box of
(X_k + 2) × (Y_k + 2) × Z_k texels: the voxels with a one-texel gutter on
each side in x and y holding the opposite edge's voxels (periodic), so a
trilinear read at ``1 + fract(u)·X_k`` wraps the way the repeating volume
does and never reaches the next level's box; in z the read is clamped half
a voxel inside the level's own Z_k slices (as the volume's top and bottom
are). Groups of a field (the shadow blocks) are stacked along z, Z_0 slices
apart (the shortest axis: the texture stays far below the 3D size limits). The texture's filter is linear with *clamp*
extension: the wrap is done by hand inside each box.
"""

from __future__ import annotations

from dataclasses import dataclass

import gpu
import numpy as np

from ...precompute.volume.model import ROLE_LEG, ROLE_LOOP
from ...precompute.volume.shade import DIFFUSE_MODES, ambient_factor, level_fields

__all__ = ["KnitLook", "KnitTextures", "knit_textures", "params_strip", "chart_image", "pack_levels",
           "packed_coordinates"]


@dataclass(frozen=True)
class KnitLook:
    """Light and look of the knitwear model.

    Attributes
    ----------
    irradiance : (float, float, float)
        Light irradiance E on a surface facing it (linear RGB).
    ambient : float
        Uniform world radiance A.
    diffuse : str
        'banks' ((1 − c²)^2.4) or 'squared' (the thesis's (1 − c²)²).
    """

    irradiance: tuple = (1.0, 1.0, 1.0)
    ambient: float = 0.0
    diffuse: str = "banks"


@dataclass
class KnitTextures:
    """The uploaded textures, by sampler name of the knit fragment program.

    Attributes
    ----------
    samplers : dict
        Sampler name → GPUTexture.
    levels : int
        Mip levels packed (level 0 … levels − 1).
    """

    samplers: dict
    levels: int = 1


def _tex(size, array, *, filtered: bool):
    flat = np.ascontiguousarray(array, dtype=np.float32).ravel()
    tex = gpu.types.GPUTexture(size, format='RGBA32F' if not filtered else 'RGBA16F',
                               data=gpu.types.Buffer('FLOAT', flat.size, flat))
    tex.filter_mode(filtered)
    tex.extend_mode('EXTEND')  # packed levels wrap by hand inside their boxes; the strips are fetched
    return tex


def pack_levels(levels, groups: int = 1):
    """Pack a field's mip levels into one 3D texture array (layout in the module notes).

    Parameters
    ----------
    levels : sequence of ndarray, each (Z_k, Y_k, X_k, 4·groups) float
        Level 0 first; level k's extents at most level 0's.
    groups : int
        RGBA groups per voxel, stacked along z in the texture.

    Returns
    -------
    packed : ndarray, shape (groups·Z_0, Y_0 + 2, Σ_k (X_k + 2), 4), float32
        Texels outside every box are zero.
    table : ndarray, shape (L, 4), float32
        Per level (x offset of its box, X_k, Y_k, Z_k).
    """
    z0, y0 = levels[0].shape[:2]
    widths = [lv.shape[2] + 2 for lv in levels]
    packed = np.zeros((groups * z0, y0 + 2, sum(widths), 4), dtype=np.float32)
    table = np.zeros((len(levels), 4), dtype=np.float32)
    offset = 0
    for k, lv in enumerate(levels):
        z, y, x, c = lv.shape
        if c != 4 * groups or z > z0 or y > y0:
            raise ValueError(f"level {k} of shape {lv.shape} does not fit level 0's {levels[0].shape}")
        wrapped = np.pad(np.asarray(lv, dtype=np.float32), ((0, 0), (1, 1), (1, 1), (0, 0)), mode="wrap")
        for g in range(groups):
            packed[g * z0:g * z0 + z, :y + 2, offset:offset + x + 2] = wrapped[..., 4 * g:4 * g + 4]
        table[k] = (offset, x, y, z)
        offset += widths[k]
    return packed, table


def packed_coordinates(uvw, box, pitch: float, group: int, shape) -> np.ndarray:
    """Normalised texture coordinates of volume coordinates ``uvw`` in level ``box`` of a packed texture.

    What ``packed_read`` in knit.frag.glsl computes (kept here so the layout can be checked on the CPU).

    Parameters
    ----------
    uvw : ndarray, shape (..., 3), float
        u, v repeat; w in [0, 1] (clamped half a voxel inside the level).
    box : (float, float, float, float)
        The level's row of :func:`pack_levels`'s table.
    pitch : float
        Z_0, the slices of one group.
    group : int
    shape : (int, int, int)
        The packed texture's (Z, Y, X).

    Returns
    -------
    ndarray, shape (..., 3), float64
        (x, y, z) over the texture's (X, Y, Z).
    """
    c = np.asarray(uvw, dtype=np.float64)
    offset, x_n, y_n, z_n = (float(b) for b in box)
    x = offset + 1.0 + (c[..., 0] - np.floor(c[..., 0])) * x_n
    y = 1.0 + (c[..., 1] - np.floor(c[..., 1])) * y_n
    z = group * pitch + np.clip(c[..., 2] * z_n, 0.5, z_n - 0.5)
    return np.stack([x / shape[2], y / shape[1], z / shape[0]], axis=-1)


def chart_image(chart) -> np.ndarray:
    """(2H, W, 4) float32: T_a (the loop: its own row's colour) over T_b (the legs: the next row's) per stitch."""
    h, w = chart.indices.shape
    row, col = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    t_a = chart.stitch_colours(row, col, np.full(row.shape, ROLE_LOOP))
    t_b = chart.stitch_colours(row, col, np.full(row.shape, ROLE_LEG))
    rgb = np.concatenate([t_a, t_b], axis=0)
    return np.concatenate([rgb, np.ones(rgb.shape[:2] + (1,))], axis=-1).astype(np.float32)


def params_strip(volume, look: KnitLook, chart, table=None) -> np.ndarray:
    """(1, 3 + S + L, 4) float32 parameter texels of the knit program (layout in knit.frag.glsl).

    ``table`` (L, 4) is :func:`pack_levels`'s level table (default: one level, the volume's level 0 at x 0).
    """
    s = len(volume.directions)
    if table is None:
        table = np.array([[0.0, *volume.shape[::-1]]], dtype=np.float32)
    strip = np.zeros((1, 3 + s + len(table), 4), dtype=np.float32)
    strip[0, 0] = (*np.broadcast_to(np.asarray(look.irradiance, dtype=np.float64), (3,)), look.ambient)
    strip[0, 1] = (DIFFUSE_MODES[look.diffuse], *volume.stitches, 1.0 if chart is not None else 0.0)
    h, w = chart.indices.shape if chart is not None else (1, 1)
    strip[0, 2] = (w, h, s, 4.0 * ambient_factor(look.diffuse))
    strip[0, 3:3 + s, :3] = volume.directions
    strip[0, 3 + s:] = table
    return strip


def knit_textures(volume, materials, look: KnitLook = KnitLook(), chart=None) -> KnitTextures:
    """Upload a knit volume's levels (all of them, packed by :func:`pack_levels`) for the knit fragment program.

    Parameters
    ----------
    volume : precompute.volume.Volume
    materials : precompute.volume.shade.KnitMaterials
    look : KnitLook
    chart : precompute.volume.model.Chart, optional
        Default: the volume's own chart.
    """
    chart = chart if chart is not None else volume.chart
    fields = level_fields(volume, materials)                    # per level (Z_k, Y_k, X_k, 4Q)
    blocks = -(-len(volume.directions) // 4)
    samplers = {}
    for name, lo, groups in (("knit_a", 0, 1), ("knit_b", 4, 1), ("knit_c", 8, 1), ("knit_shadow", 12, blocks)):
        packed, table = pack_levels([f[..., lo:lo + 4 * groups] for f in fields], groups)
        samplers[name] = _tex(packed.shape[2::-1], packed, filtered=True)
    strip = params_strip(volume, look, chart, table)
    samplers["knit_params"] = _tex((strip.shape[1], 1), strip, filtered=False)
    image = chart_image(chart) if chart is not None else np.ones((2, 1, 4), dtype=np.float32)
    samplers["knit_chart"] = _tex((image.shape[1], image.shape[0]), image, filtered=False)
    return KnitTextures(samplers, len(fields))

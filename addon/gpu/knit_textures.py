"""The knitwear model's data on the GPU: a knit volume's level-0 fields, shadows, chart and parameters.

Laid out for ``shaders/slicing/knit.frag.glsl`` from the same per-voxel
fields the CPU twin interpolates (``precompute.volume.shade.level_fields``):
three RGBA 3D textures (direction + opacity, k_d + k_s, N + loop weight),
the S shadow fractions as S/4 RGBA blocks of Z slices stacked along z (one
sampler for all of them), a parameter strip (irradiance, ambient, diffuse
power, stitches, chart size, the shadow directions) and the chart's T_a /
T_b colours per stitch.
"""

from __future__ import annotations

from dataclasses import dataclass

import gpu
import numpy as np

from ...precompute.volume.model import ROLE_LEG, ROLE_LOOP
from ...precompute.volume.shade import DIFFUSE_MODES, ambient_factor, level_fields

__all__ = ["KnitLook", "KnitTextures", "knit_textures", "params_strip", "chart_image"]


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
    """The uploaded textures, by sampler name of the knit fragment program."""

    samplers: dict


def _tex(size, array, *, filtered: bool):
    flat = np.ascontiguousarray(array, dtype=np.float32).ravel()
    tex = gpu.types.GPUTexture(size, format='RGBA32F' if not filtered else 'RGBA16F',
                               data=gpu.types.Buffer('FLOAT', flat.size, flat))
    tex.filter_mode(filtered)
    if filtered:
        tex.extend_mode('REPEAT')
    return tex


def chart_image(chart) -> np.ndarray:
    """(2H, W, 4) float32: T_a (the loop: its own row's colour) over T_b (the legs: the next row's) per stitch."""
    h, w = chart.indices.shape
    row, col = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    t_a = chart.stitch_colours(row, col, np.full(row.shape, ROLE_LOOP))
    t_b = chart.stitch_colours(row, col, np.full(row.shape, ROLE_LEG))
    rgb = np.concatenate([t_a, t_b], axis=0)
    return np.concatenate([rgb, np.ones(rgb.shape[:2] + (1,))], axis=-1).astype(np.float32)


def params_strip(volume, look: KnitLook, chart) -> np.ndarray:
    """(1, 3 + S, 4) float32 parameter texels of the knit program (layout in knit.frag.glsl)."""
    s = len(volume.directions)
    strip = np.zeros((1, 3 + s, 4), dtype=np.float32)
    strip[0, 0] = (*np.broadcast_to(np.asarray(look.irradiance, dtype=np.float64), (3,)), look.ambient)
    strip[0, 1] = (DIFFUSE_MODES[look.diffuse], *volume.stitches, 1.0 if chart is not None else 0.0)
    h, w = chart.indices.shape if chart is not None else (1, 1)
    strip[0, 2] = (w, h, s, 4.0 * ambient_factor(look.diffuse))
    strip[0, 3:, :3] = volume.directions
    return strip


def knit_textures(volume, materials, look: KnitLook = KnitLook(), chart=None) -> KnitTextures:
    """Upload a knit volume's level 0 for the knit fragment program.

    Parameters
    ----------
    volume : precompute.volume.Volume
    materials : precompute.volume.shade.KnitMaterials
    look : KnitLook
    chart : precompute.volume.model.Chart, optional
        Default: the volume's own chart.
    """
    chart = chart if chart is not None else volume.chart
    fields = level_fields(volume, materials)[0]                 # (Z, Y, X, 4Q)
    z, y, x, _ = fields.shape
    s = len(volume.directions)
    blocks = -(-s // 4)
    shadow = fields[..., 12:12 + 4 * blocks].reshape(z, y, x, blocks, 4)
    stacked = np.ascontiguousarray(np.moveaxis(shadow, 3, 0).reshape(blocks * z, y, x, 4))
    samplers = {"knit_a": _tex((x, y, z), fields[..., 0:4], filtered=True),
                "knit_b": _tex((x, y, z), fields[..., 4:8], filtered=True),
                "knit_c": _tex((x, y, z), fields[..., 8:12], filtered=True),
                "knit_shadow": _tex((x, y, blocks * z), stacked, filtered=True)}
    strip = params_strip(volume, look, chart)
    samplers["knit_params"] = _tex((strip.shape[1], 1), strip, filtered=False)
    image = chart_image(chart) if chart is not None else np.ones((2, 1, 4), dtype=np.float32)
    samplers["knit_chart"] = _tex((image.shape[1], image.shape[0]), image, filtered=False)
    return KnitTextures(samplers)

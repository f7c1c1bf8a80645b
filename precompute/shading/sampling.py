"""Texture reads of the node groups, on the CPU: tile coordinates, wrapped and clamped sampling.

Maps are (H,W,C) arrays with row 0 at the bottom (as Blender images);
tile coordinates t = fract(uv · tiling) in [0,1)², (...,2) float64.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError

#: Interpolations of Blender's Image Texture node that the models reproduce.
INTERPOLATIONS = ("closest", "linear")


def texel_closest(t: np.ndarray, size: int) -> np.ndarray:
    """Index of the texel containing coordinate(s) t (...) on ``size`` texels, wrapped: (...) int64 (Closest)."""
    return np.mod(np.floor(t * size).astype(np.int64), size)


def sample(image: np.ndarray, t: np.ndarray, interpolation: str = "closest") -> np.ndarray:
    """Sample an (H,W,C) bottom-up map at tile coordinates t (...,2) with wrap-around → (...,C).

    ``"closest"``: the texel containing t (Blender's Closest); ``"linear"``:
    bilinear between the four texel centres around t, wrapping at the
    borders (Linear with the Repeat extension). InputError for another
    interpolation.
    """
    h, w = image.shape[:2]
    if interpolation == "closest":
        return image[texel_closest(t[..., 1], h), texel_closest(t[..., 0], w)]
    if interpolation != "linear":
        raise InputError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
    x = t[..., 0] * w - 0.5
    y = t[..., 1] * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    xs, ys = np.mod([x0, x0 + 1], w), np.mod([y0, y0 + 1], h)
    a = image[ys[0], xs[0]] * (1 - fx) + image[ys[0], xs[1]] * fx
    b = image[ys[1], xs[0]] * (1 - fx) + image[ys[1], xs[1]] * fx
    return a * (1 - fy) + b * fy


def sample_extend(image: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Bilinear sample of an (H,W,C) map at t (...,2), clamped at the borders (Blender's EXTEND)."""
    h, w = image.shape[:2]
    x = np.clip(t[..., 0] * w - 0.5, 0, w - 1)
    y = np.clip(t[..., 1] * h - 0.5, 0, h - 1)
    x0 = np.minimum(np.floor(x).astype(np.int64), w - 1)
    y0 = np.minimum(np.floor(y).astype(np.int64), h - 1)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    a = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    b = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return a * (1 - fy) + b * fy


def tile_coordinates(uv, tiling=1.0) -> np.ndarray:
    """``fract(uv · tiling)``: (...,2) float64; ``tiling`` one number or (x, y) repeats along U and V."""
    s = np.asarray(uv, dtype=np.float64) * np.asarray(tiling, dtype=np.float64)
    return s - np.floor(s)


def pixel_uvs(width: int, height: int, uv_min=(0.0, 0.0), uv_max=(1.0, 1.0)) -> np.ndarray:
    """UVs of the pixel centres of an image covering [uv_min, uv_max], row 0 at the bottom → (H,W,2)."""
    u = uv_min[0] + (np.arange(width) + 0.5) / width * (uv_max[0] - uv_min[0])
    v = uv_min[1] + (np.arange(height) + 0.5) / height * (uv_max[1] - uv_min[1])
    return np.stack(np.meshgrid(u, v), axis=-1)



def unit(v) -> np.ndarray:
    """One direction (3,) normalized → (3,) float64; InputError for a zero or non-finite vector."""
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    if not n > 0:
        raise InputError("directions must be non-zero vectors")
    return v / n


def units(v) -> np.ndarray:
    """Direction(s) (3,) or (...,3) normalized → float64; InputError for a zero or non-finite vector."""
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if v.shape[-1:] != (3,) or not np.all(n > 0) or not np.all(np.isfinite(n)):
        raise InputError("directions must be non-zero (..., 3) vectors")
    return v / n

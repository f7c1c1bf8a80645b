"""Texel addressing shared by lookups and samplers.

Texel (i, j) of an (H, W) texture has its centre at uv = ((j+0.5)/W, (i+0.5)/H);
row i runs along v (tile y). Periodic textures wrap, others clamp at the border.
"""

from __future__ import annotations

import numpy as np


def _wrap(index: np.ndarray, size: int, periodic: bool) -> np.ndarray:
    return np.mod(index, size) if periodic else np.clip(index, 0, size - 1)


def bilinear_taps(uv: np.ndarray, rows: int, cols: int, periodic: bool = True):
    """Flat texel indices and weights of bilinear interpolation at uv.

    Parameters
    ----------
    uv : (...,2) float
        Tile UV; NaN entries give index 0 with weight 0.
    rows, cols : int
        Texture size (H, W).
    periodic : bool

    Returns
    -------
    index : (...,4) int64
        Flat indices i·W + j of the four texels around uv.
    weight : (...,4) float64
        Bilinear weights summing to 1 (0 for NaN uv).
    """
    uv = np.asarray(uv, dtype=np.float64)
    bad = ~np.all(np.isfinite(uv), axis=-1)
    uvc = np.where(bad[..., None], 0.0, uv)
    x = uvc[..., 0] * cols - 0.5
    y = uvc[..., 1] * rows - 0.5
    j0 = np.floor(x)
    i0 = np.floor(y)
    fx = x - j0
    fy = y - i0
    j0 = j0.astype(np.int64)
    i0 = i0.astype(np.int64)
    ja, jb = _wrap(j0, cols, periodic), _wrap(j0 + 1, cols, periodic)
    ia, ib = _wrap(i0, rows, periodic), _wrap(i0 + 1, rows, periodic)
    index = np.stack([ia * cols + ja, ia * cols + jb, ib * cols + ja, ib * cols + jb], axis=-1)
    weight = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=-1)
    index[bad] = 0
    weight[bad] = 0.0
    return index, weight


def nearest_texel(uv: np.ndarray, rows: int, cols: int, periodic: bool = True) -> np.ndarray:
    """(...,) int64 flat index of the texel containing uv (0 for NaN uv)."""
    uv = np.asarray(uv, dtype=np.float64)
    bad = ~np.all(np.isfinite(uv), axis=-1)
    uvc = np.where(bad[..., None], 0.0, uv)
    i = _wrap(np.floor(uvc[..., 1] * rows).astype(np.int64), rows, periodic)
    j = _wrap(np.floor(uvc[..., 0] * cols).astype(np.int64), cols, periodic)
    return np.where(bad, 0, i * cols + j)


def sample_bilinear(texture: np.ndarray, uv: np.ndarray, periodic: bool = True) -> np.ndarray:
    """Bilinearly sample an (H,W,C) texture at (...,2) uv → (...,C)."""
    rows, cols = texture.shape[:2]
    flat = texture.reshape(rows * cols, -1)
    idx, w = bilinear_taps(uv, rows, cols, periodic)
    return np.einsum("...k,...kc->...c", w, flat[idx])

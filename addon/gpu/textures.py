"""Uploads for the slicing shaders: the prism table (2D float texture) and the volume (3D textures, one per level).

The prism table follows ``shaders/slicing/prism_fetch.glsl``: 16 RGBA texels
per prism (six corners, six volume coordinates, bounding sphere, tangent
frame), 256 prisms to a row, so that a mesh of any size fits the texture
size limits (4096 texels wide). ``gpu.types.GPUTexture`` cannot upload a
texture's own mip levels, so each level of a volume is a texture of its
own (:func:`volume_textures`) and the fragment program picks and mixes them.
"""

from __future__ import annotations

import gpu
import numpy as np

__all__ = ["PRISM_TEXELS", "PRISMS_PER_ROW", "prism_table", "prism_texture", "volume_texture", "volume_textures",
           "depth_texture"]

#: Texels per prism and prisms per texture row (keep equal to prism_fetch.glsl).
PRISM_TEXELS = 16
PRISMS_PER_ROW = 256


def _frames(prisms) -> np.ndarray:
    """Per prism a tangent frame (T, B, N), shape (P, 3, 3): T, B along the volume's u, v; N base to top."""
    base, uvw = prisms.base, prisms.base_uvw
    e1, e2 = base[:, 1] - base[:, 0], base[:, 2] - base[:, 0]
    d1, d2 = uvw[:, 1, :2] - uvw[:, 0, :2], uvw[:, 2, :2] - uvw[:, 0, :2]
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    det = np.where(np.abs(det) > 1e-20, det, 1.0)
    t = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) / det[:, None]
    b = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) / det[:, None]
    n = (prisms.top - prisms.base).mean(axis=1)

    def unit(v):
        length = np.linalg.norm(v, axis=1, keepdims=True)
        return np.where(length > 1e-20, v / np.where(length > 1e-20, length, 1.0), 0.0)

    return np.stack([unit(t), unit(b), unit(n)], axis=1)


def prism_table(prisms) -> np.ndarray:
    """The prism table as float32 RGBA rows, shape (rows, PRISMS_PER_ROW · PRISM_TEXELS, 4)."""
    p = len(prisms)
    table = np.zeros((p, PRISM_TEXELS, 4), dtype=np.float32)
    table[:, 0:6, :3] = prisms.corners
    table[:, 6:12, :3] = np.concatenate([prisms.base_uvw, prisms.top_uvw], axis=1)
    centre, radius = prisms.bounding_spheres()
    table[:, 12, :3], table[:, 12, 3] = centre, radius
    table[:, 13:16, :3] = _frames(prisms)
    rows = -(-p // PRISMS_PER_ROW)
    padded = np.zeros((rows * PRISMS_PER_ROW, PRISM_TEXELS, 4), dtype=np.float32)
    padded[:p] = table
    return padded.reshape(rows, PRISMS_PER_ROW * PRISM_TEXELS, 4)


def _texture(size, fmt: str, array: np.ndarray):
    flat = np.ascontiguousarray(array, dtype=np.float32).ravel()
    return gpu.types.GPUTexture(size, format=fmt, data=gpu.types.Buffer('FLOAT', flat.size, flat))


def prism_texture(prisms):
    """The prism table uploaded as an RGBA32F texture (nearest, fetched with texelFetch)."""
    table = prism_table(prisms)
    return _texture((table.shape[1], table.shape[0]), 'RGBA32F', table)


def volume_texture(rgba: np.ndarray, *, half: bool = True):
    """A volume (Z, Y, X, 4) float RGBA (straight alpha) as a 3D texture, trilinear, repeating in u and v.

    Parameters
    ----------
    rgba : ndarray, shape (Z, Y, X, 4), float
    half : bool
        RGBA16F (half the memory, enough for 8-bit-like colours) or RGBA32F.
    """
    z, y, x, _ = rgba.shape
    tex = _texture((x, y, z), 'RGBA16F' if half else 'RGBA32F', rgba)
    tex.filter_mode(True)
    tex.extend_mode('REPEAT')
    return tex


def volume_textures(levels, *, half: bool = True) -> list:
    """Each mip level (Z_k, Y_k, X_k, 4) of a volume as its own 3D texture (:func:`volume_texture`), level 0 first."""
    return [volume_texture(level, half=half) for level in levels]


def depth_texture(depth: np.ndarray):
    """Window-space depth (H, W) in [0, 1] as an R32F texture for the fragment stage's occlusion test."""
    h, w = depth.shape
    rgba = np.zeros((h, w, 4), dtype=np.float32)
    rgba[..., 0] = depth
    return _texture((w, h), 'RGBA32F', rgba)

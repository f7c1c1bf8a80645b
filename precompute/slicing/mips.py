"""Mip levels of an RGBA volume for the slicer, and the level a pixel reads.

A sliced volume samples its 3D texture at one point per plane and pixel;
far away, a pixel covers many voxels and that point sample aliases. The
slicing fragment program therefore reads prefiltered levels, chosen per
fragment from the pixel's footprint in level-0 voxels (:func:`level_of`),
two levels mixed (hardware trilinear inside each).

Levels of a knit volume come from its bundle (``precompute.volume.mips``
builds them from the strands' sums). Any other RGBA volume (an OpenVDB
grid, a ``.npy`` array) gets them from :func:`rgba_levels`, built the same
way on the voxels themselves: each axis > 1 halved (rounded up, odd axes
by overlap fractions), the opacity matched for rays along w
(``precompute.volume.mips.coarsen_opacity``: a coarse voxel lets through,
on average, what its children let through), the colour the opacity-weighted
mean of the children's colours (the plain mean where they are all clear).
A level's opacity is of one step of *that* level (height / Z_k).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from ..volume.mips import coarsen_opacity, coarser_shape, overlap

__all__ = ["rgba_levels", "level_of", "footprint"]


def _contract(a: np.ndarray, weights) -> np.ndarray:
    """Contract axes 0, 1, 2 of ``a`` (Z,Y,X,...) with overlap matrices (coarse × fine), one axis at a time."""
    for axis, w in enumerate(weights):
        a = np.moveaxis(np.tensordot(w, a, axes=(1, axis)), 0, axis)
    return a


def rgba_levels(rgba: np.ndarray, max_levels: int | None = None) -> tuple:
    """Every mip level of an RGBA volume, from level 0 down to one voxel (or ``max_levels`` levels).

    Parameters
    ----------
    rgba : ndarray, shape (Z, Y, X, 4), float
        Linear colour and opacity of one voxel step (straight alpha), level 0.
    max_levels : int, optional
        Stop after this many levels (≥ 1).

    Returns
    -------
    tuple of ndarray, each (Z_k, Y_k, X_k, 4) float32
        Level k+1 has :func:`precompute.volume.mips.coarser_shape` of level k's shape.
    """
    a = np.asarray(rgba, dtype=np.float64)
    if a.ndim != 4 or a.shape[3] != 4 or min(a.shape[:3]) < 1:
        raise InputError(f"an RGBA volume must be (Z, Y, X, 4), got shape {a.shape}")
    limit = int(max_levels) if max_levels is not None else 10 ** 6
    if limit < 1:
        raise InputError(f"max_levels must be >= 1, got {max_levels!r}")
    levels = [a.astype(np.float32)]
    while max(a.shape[:3]) > 1 and len(levels) < limit:
        shape = coarser_shape(a.shape[:3])
        w = [overlap(n, m) for n, m in zip(a.shape[:3], shape)]
        alpha = np.clip(a[..., 3], 0.0, 1.0)
        weight = _contract(alpha, w)
        colour = _contract(a[..., :3] * alpha[..., None], w)
        plain = _contract(a[..., :3], w) / _contract(np.ones(a.shape[:3]), w)[..., None]
        mean = np.where(weight[..., None] > 1e-12, colour / np.maximum(weight, 1e-300)[..., None], plain)
        a = np.concatenate([mean, coarsen_opacity(alpha, shape)[..., None]], axis=-1)
        levels.append(a.astype(np.float32))
    return tuple(levels)


def footprint(du_dx, du_dy, size) -> np.ndarray:
    """Level-0 voxels a pixel spans: max over the two screen axes of |∂(u, v)/∂screen · (X, Y)|.

    Parameters
    ----------
    du_dx, du_dy : array_like, shape (..., 2)
        Change of the volume coordinates (u, v) from one pixel to the next along screen x and y.
    size : (int, int)
        Level-0 (X, Y).

    Returns
    -------
    ndarray, shape (...), float64

    Notes
    -----
    Only the lateral coordinates count: the planes integrate along the ray
    themselves, so w is not filtered by the footprint (on a face-on view
    ∂w/∂screen is zero anyway; at grazing views it would choose coarse
    levels for a shell that is only a few voxels thick).
    """
    s = np.asarray(size, dtype=np.float64)
    fx = np.linalg.norm(np.asarray(du_dx, dtype=np.float64) * s, axis=-1)
    fy = np.linalg.norm(np.asarray(du_dy, dtype=np.float64) * s, axis=-1)
    return np.maximum(fx, fy)


def level_of(fp, levels: int) -> np.ndarray:
    """λ = clamp(log2(footprint), 0, levels − 1): the (fractional) level a pixel reads.

    Levels ⌊λ⌋ and ⌊λ⌋ + 1 are read and mixed with λ − ⌊λ⌋; returns float64 of ``fp``'s shape.
    """
    f = np.maximum(np.asarray(fp, dtype=np.float64), 1e-30)
    return np.clip(np.log2(f), 0.0, float(levels - 1))

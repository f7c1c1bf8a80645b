"""Mip levels of a knit volume (thesis 9.2.1), built explicitly from each level's children.

Level k+1 has ``ceil(n / 2)`` voxels on each axis of level k with n > 1
(one on an axis already at 1). On an even axis each coarse voxel has two
children; on an odd one the coarse voxels are as wide as 2n/(n+1) fine
ones and share the fine voxel on their border by the fraction of it they
cover. Through the per-axis overlap fractions W (coarse × fine):

* sums (direction tensor, lengths per material and role) are the
  W-weighted sums of the children's, so the coarse direction is the
  principal eigenvector of the children's summed tensors;
* the opacity is matched for rays along z, the direction the shells are
  rendered in: a ray through the coarse voxel's column at fine position
  (i, j) has transmittance Π_k (1 − α_ijk)^W[c,k] over the coarse step, and
  the coarse opacity is one minus the W-weighted mean of those
  transmittances over the column positions — the coarse voxel lets through,
  on average, what its children let through.
"""

from __future__ import annotations

import numpy as np

from .model import VolumeLevel
from .voxelize import VoxelSums, sums_to_level

__all__ = ["overlap", "coarser_shape", "coarsen_sums", "coarsen_opacity", "mip_levels"]


def coarser_shape(shape) -> tuple:
    """(Z, Y, X) of the next level: each axis > 1 halved, rounded up."""
    return tuple(1 if n == 1 else -(-n // 2) for n in shape)


def overlap(n_fine: int, n_coarse: int) -> np.ndarray:
    """(C,F) float64: fraction of fine voxel f that lies in coarse voxel c (both grids span [0, 1]).

    Each column sums to 1; each row to F / C.
    """
    f_edges = np.arange(n_fine + 1) / n_fine
    c_edges = np.arange(n_coarse + 1) / n_coarse
    lo = np.maximum(c_edges[:-1, None], f_edges[None, :-1])
    hi = np.minimum(c_edges[1:, None], f_edges[None, 1:])
    return np.clip(hi - lo, 0.0, None) * n_fine


def _apply(a: np.ndarray, *weights) -> np.ndarray:
    """Contract the leading axes of ``a`` (Z,Y,X,...) with overlap matrices, one axis at a time (None: keep it)."""
    for axis, w in enumerate(weights):
        if w is None or w.shape[0] == w.shape[1]:
            continue  # kept (an axis of one voxel stays one voxel: W = [[1]])
        if w.shape[1] == 2 * w.shape[0]:  # halving: each coarse voxel holds two whole children
            a = a.reshape(a.shape[:axis] + (w.shape[0], 2) + a.shape[axis + 1:]).sum(axis=axis + 1)
        else:
            a = np.moveaxis(np.tensordot(w, a, axes=(1, axis)), 0, axis)
    return a


def coarsen_sums(sums: VoxelSums, shape) -> VoxelSums:
    """The sums of the next level: overlap-weighted sums of the children's."""
    w = [overlap(n, m) for n, m in zip(sums.shape, shape)]
    return VoxelSums(tensor=_apply(sums.tensor, *w), length=_apply(sums.length, *w), area=_apply(sums.area, *w),
                     material_length=_apply(sums.material_length, *w), role_length=_apply(sums.role_length, *w))


def coarsen_opacity(opacity: np.ndarray, shape) -> np.ndarray:
    """Opacity of the next level, matching the mean transmittance of z rays (module notes).

    Parameters
    ----------
    opacity : (Z,Y,X) float
        Fine opacities of one fine step.
    shape : (int, int, int)
        The coarse (Z, Y, X).

    Returns
    -------
    (Z',Y',X') float64
        Opacity of one coarse step.
    """
    w_z, w_y, w_x = (overlap(n, m) for n, m in zip(opacity.shape, shape))
    with np.errstate(divide="ignore"):
        log_t = np.log1p(-np.clip(opacity.astype(np.float64), 0.0, 1.0))  # (Z,Y,X), -inf where opaque
    # Transmittance of each fine column through each coarse z step: exp(Σ_k W[c,k] ln(1 − α)).
    col = np.exp(_apply(np.where(np.isinf(log_t), -1e300, log_t), w_z))
    mean = _apply(col, None, w_y, w_x)
    mean /= w_y.sum(axis=1)[None, :, None] * w_x.sum(axis=1)[None, None, :]
    return np.clip(1.0 - mean, 0.0, 1.0)


def mip_levels(level0: VolumeLevel, sums: VoxelSums, height: float, progress=None) -> tuple:
    """Every level from level 0 down to 1×1×1.

    Parameters
    ----------
    level0 : VolumeLevel
    sums : VoxelSums
        Level 0's sums.
    height : float
        z extent of the volume (each level's ``step`` is height / Z).
    progress : callable, optional

    Returns
    -------
    tuple of VolumeLevel
    """
    levels = [level0]
    opacity = level0.opacity
    count = 1 + int(np.ceil(np.log2(max(sums.shape))))
    while max(sums.shape) > 1:
        shape = coarser_shape(sums.shape)
        sums = coarsen_sums(sums, shape)
        opacity = coarsen_opacity(opacity, shape)
        levels.append(sums_to_level(sums, opacity, height / shape[0]))
        if progress is not None:
            progress(len(levels) / count, f"mip level {len(levels) - 1}: {shape[2]}×{shape[1]}×{shape[0]}")
    return tuple(levels)

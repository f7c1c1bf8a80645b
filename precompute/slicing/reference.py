"""A CPU ray-marched reference for sliced volumes: what the slicing algorithms must approximate.

Rays are marched through the shell of volume texture with small steps and
composited front to back.  The caller says where a world point falls in the
volume (its (u, v, w) or outside), so the reference needs no prisms at all:
for a flat sheet extruded straight up the mapping is exact and closed-form
(:func:`sheet_mapping`), which makes the comparison independent of the
slicer.

Opacity is a per-voxel-step opacity α (the volume's alpha): a path of
length s through it transmits (1 − α)^(s / step), the same convention the
slicing shader uses between planes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sample_trilinear", "sheet_mapping", "march", "march_levels", "over"]


def sample_trilinear(rgba: np.ndarray, uvw: np.ndarray) -> np.ndarray:
    """Sample a volume the way the GPU does: texel centres at (i + ½)/n, repeat in u and v, clamp in w.

    Parameters
    ----------
    rgba : ndarray, shape (Z, Y, X, C), float
    uvw : ndarray, shape (..., 3), float

    Returns
    -------
    ndarray, shape (..., C), float64
    """
    z, y, x, _ = rgba.shape
    shape = uvw.shape[:-1]
    c = uvw.reshape(-1, 3)
    out = np.zeros((len(c), rgba.shape[3]))
    fx, fy, fz = c[:, 0] * x - 0.5, c[:, 1] * y - 0.5, np.clip(c[:, 2] * z - 0.5, 0, z - 1)
    ix, iy, iz = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64), np.floor(fz).astype(np.int64)
    tx, ty, tz = fx - ix, fy - iy, fz - iz
    for dz in (0, 1):
        kz = np.clip(iz + dz, 0, z - 1)
        wz = tz if dz else 1 - tz
        for dy in (0, 1):
            ky = (iy + dy) % y
            wy = ty if dy else 1 - ty
            for dx in (0, 1):
                kx = (ix + dx) % x
                wx = tx if dx else 1 - tx
                out += (wx * wy * wz)[:, None] * rgba[kz, ky, kx]
    return out.reshape(shape + (rgba.shape[3],))


def sheet_mapping(size, thickness, tiling=(1.0, 1.0)):
    """Volume coordinates over the sheet [0, size_x] × [0, size_y] at z = 0, extruded by ``thickness`` along +z.

    Parameters
    ----------
    size : (float, float)
    thickness : float
    tiling : (float, float)
        Volume repetitions per unit of length (the prisms' UVs are x, y times this).

    Returns
    -------
    callable
        ``f(points (N,3)) -> (uvw (N,3), inside (N,) bool)``.
    """
    sx, sy = size

    def mapping(points):
        p = np.asarray(points, dtype=np.float64)
        uvw = np.stack([p[:, 0] * tiling[0], p[:, 1] * tiling[1], p[:, 2] / thickness], axis=1)
        inside = (p[:, 0] >= 0) & (p[:, 0] <= sx) & (p[:, 1] >= 0) & (p[:, 1] <= sy) & (p[:, 2] >= 0) \
            & (p[:, 2] <= thickness)
        return uvw, inside

    return mapping


def march(rgba, mapping, origins, direction, near: float, far: float, steps: int, voxel_step: float) -> np.ndarray:
    """Front-to-back volume rendering along parallel rays.

    Parameters
    ----------
    rgba : ndarray, shape (Z, Y, X, 4)
        Linear colour and per-step opacity (straight alpha).
    mapping : callable
        World points (N, 3) → (uvw (N, 3), inside (N,) bool), e.g. :func:`sheet_mapping`.
    origins : ndarray, shape (R, 3)
        Ray origins (in front of the volume).
    direction : array_like, shape (3,)
        Common unit ray direction (orthographic view).
    near, far : float
        Range of ray parameter marched.
    steps : int
        Samples along each ray (midpoints of equal steps).
    voxel_step : float
        World length the volume's opacity refers to.

    Returns
    -------
    ndarray, shape (R, 4)
        Premultiplied colour and coverage of each ray.
    """
    return march_levels((rgba,), mapping, origins, direction, near, far, steps, voxel_step * rgba.shape[0], 0.0)


def march_levels(levels, mapping, origins, direction, near: float, far: float, steps: int, thickness: float,
                 lam) -> np.ndarray:
    """Front-to-back volume rendering through mip levels, two levels mixed per sample as the slicer does.

    Parameters
    ----------
    levels : sequence of ndarray, each (Z_k, Y_k, X_k, 4)
        Level 0 first (e.g. :func:`precompute.slicing.mips.rgba_levels`); a level's opacity is of one of
        its own steps, ``thickness / Z_k``.
    mapping, origins, direction, near, far, steps
        As :func:`march`.
    thickness : float
        World height of the shell (w from 0 to 1).
    lam : float or ndarray, shape (R,)
        Level λ read by each ray (:func:`precompute.slicing.mips.level_of`): levels ⌊λ⌋ and ⌊λ⌋ + 1 are
        sampled, each sample's premultiplied colour and opacity mixed with λ − ⌊λ⌋.

    Returns
    -------
    ndarray, shape (R, 4)
        Premultiplied colour and coverage of each ray.
    """
    d = np.asarray(direction, dtype=np.float64)
    r = len(origins)
    ds = (far - near) / steps
    lam = np.clip(np.broadcast_to(np.asarray(lam, dtype=np.float64), (r,)), 0.0, len(levels) - 1)
    k0 = np.floor(lam).astype(np.int64)
    k1 = np.minimum(k0 + 1, len(levels) - 1)
    frac = lam - k0
    weights = [np.where(k0 == k, 1.0 - frac, 0.0) + np.where(k1 == k, frac, 0.0) for k in range(len(levels))]
    used = [k for k in range(len(levels)) if weights[k].any()]
    colour = np.zeros((r, 3))
    trans = np.ones(r)
    for i in range(steps):
        p = origins + (near + (i + 0.5) * ds) * d
        uvw, inside = mapping(p)
        rgb, a = np.zeros((r, 3)), np.zeros(r)
        for k in used:
            s = sample_trilinear(levels[k], uvw)
            a_k = 1.0 - np.power(np.clip(1.0 - s[:, 3], 0.0, 1.0), ds * levels[k].shape[0] / thickness)
            rgb += (weights[k] * a_k)[:, None] * s[:, :3]
            a += weights[k] * a_k
        a = np.where(inside, a, 0.0)
        colour += trans[:, None] * np.where(inside[:, None], rgb, 0.0)
        trans *= 1.0 - a
    return np.concatenate([colour, (1.0 - trans)[:, None]], axis=1)


def over(front: np.ndarray, back: np.ndarray) -> np.ndarray:
    """Premultiplied ``front`` over ``back`` (both (..., 4))."""
    return front + (1.0 - front[..., 3:4]) * back

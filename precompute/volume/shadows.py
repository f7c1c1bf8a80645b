"""Self-shadow volumes (thesis 9.3.1): the fraction of light from each of S directions that reaches every voxel.

For each of R traced directions ω the transmittance from every voxel centre
towards the light is exp(−τ), τ the optical depth along the ray: Σ σ ℓ over
the voxels it crosses, with σ the extinction of the voxel's opacity
(:attr:`~.model.VolumeLevel.extinction`) and ℓ the exact length of the ray
inside it (half of its own voxel included). Rays leave through the top or
bottom (open: the light is unattenuated there); through a side they re-enter
on the opposite side (the volume is one period of a repeating fabric). A ray
is followed for at most the path length over which it crosses
``REENTRY_PERIODS`` periods in x plus y (so it re-enters at most
``REENTRY_PERIODS + 2 = 50`` times, the thesis's limit for near-horizontal
rays); what is left of it then counts as unattenuated.

All rays of one direction start at voxel centres, so the voxels a ray from
voxel (k, j, i) crosses, and the lengths inside them, are those of the ray
from (k, 0, 0) shifted by (j, i): the optical depth of every voxel of layer
k is a sum over layers k' of the periodic 2D correlation of σ_k' with one
"ray kernel" per layer offset, computed with FFTs. The kernel comes from one
exact traversal of the grid per direction (every crossing of an x, y or z
voxel face, in order).

The S stored fractions are weighted means of the R traced ones, weights
max(⟨d_s, ω_r⟩, 0)⁴ normalised per s (9.3.1: antialiasing, the weights of
9.3.2).
"""

from __future__ import annotations

import numpy as np

from ..directions import make as make_directions
from .model import VolumeLevel

__all__ = ["REENTRY_PERIODS", "shadow_directions", "shadow_weights", "ray_path", "ray_kernels", "transmittance",
           "transmittance_rows", "fractions_from_rows", "shadow_fractions"]

#: Periods (x plus y) a ray is followed across at most: at most 50 re-entries.
REENTRY_PERIODS = 48
#: Largest optical depth of one full voxel step (opaque voxels: transmittance e^-50 ≈ 2e-22, keeps the FFT finite).
MAX_DEPTH = 50.0


def shadow_directions(count: int) -> np.ndarray:
    """(count,3) float64 Hammersley directions over the sphere (the project's set, :func:`precompute.directions.make`)."""
    return make_directions(int(count), "sphere", "hammersley").vectors.astype(np.float64)


def shadow_weights(directions: np.ndarray, traced: np.ndarray, exponent: float = 4.0) -> np.ndarray:
    """(S,R) float64 weights max(⟨d_s, ω_r⟩, 0)^exponent, each row normalised to sum 1.

    A row without any positive dot product takes its nearest traced direction alone.
    """
    dots = np.asarray(directions, np.float64) @ np.asarray(traced, np.float64).T
    w = np.maximum(dots, 0.0) ** exponent
    empty = w.sum(axis=1) <= 0
    if empty.any():
        w[empty, np.argmax(dots[empty], axis=1)] = 1.0
    return w / w.sum(axis=1, keepdims=True)


def ray_path(omega, shape, cell, period, periods: float = REENTRY_PERIODS):
    """The voxels the ray from voxel (0,0,0)'s centre crosses, in order, and its length in each.

    Parameters
    ----------
    omega : (3,) float
        Unit direction.
    shape : (Z, Y, X)
    cell : (3,) float
        (dx, dy, dz) voxel size.
    period : (2,) float
        (px, py) = (X dx, Y dy).
    periods : float
        Largest number of periods (x plus y) the ray crosses.

    Returns
    -------
    offset : (Q,3) int64
        (dk, dj, di) of each voxel crossed relative to the start, j and i not
        wrapped; dk runs over 0..Z−1 (ω_z > 0) or 0..−(Z−1) (ω_z < 0): the
        path of the longest ray, which a ray from another layer follows
        until it leaves the top or bottom.
    length : (Q,) float64
        Path length in each (exactly between consecutive face crossings).
    """
    z_n = shape[0]
    w = np.asarray(omega, np.float64) / np.asarray(cell, np.float64)  # grid units per unit length
    horizontal = abs(omega[0]) / period[0] + abs(omega[1]) / period[1]
    s_end = np.inf if w[2] == 0 else (z_n - 0.5) / abs(w[2])
    if horizontal > 0:
        s_end = min(s_end, periods / horizontal)
    if not np.isfinite(s_end):  # a zero direction: no path
        return np.zeros((0, 3), np.int64), np.zeros(0)
    cuts = [np.array([0.0, s_end])]
    for ax in range(3):
        if w[ax] == 0:
            continue
        n = int(np.floor(0.5 + abs(w[ax]) * s_end))
        cuts.append((np.arange(1, n + 1) - 0.5) / abs(w[ax]))
    s = np.unique(np.concatenate(cuts))
    s = s[s <= s_end]
    mid = 0.5 * (s[1:] + s[:-1])
    pos = np.floor(0.5 + w[None, :] * mid[:, None]).astype(np.int64)
    pos[:, 2] = np.clip(pos[:, 2], -(z_n - 1), z_n - 1)
    return pos[:, ::-1].copy(), np.diff(s)


def ray_kernels(omega, shape, cell, period) -> np.ndarray:
    """The ray kernels of one direction with ω_z >= 0 (flip the grid for ω_z < 0).

    Parameters
    ----------
    omega, shape, cell, period
        As for :func:`ray_path`.

    Returns
    -------
    (Z,Y,X) float64
        ``K[dk, dj, di]``: the path length in voxel (dk, dj mod Y, di mod X)
        of the ray from voxel (0, 0, 0) (it leaves the top after layer Z−1);
        the ray from layer k uses the slices dk < Z − k.
    """
    z_n, y_n, x_n = shape
    off, ell = ray_path(omega, shape, cell, period)
    flat = (np.clip(off[:, 0], 0, z_n - 1) * y_n + off[:, 1] % y_n) * x_n + off[:, 2] % x_n
    return np.bincount(flat, ell, minlength=z_n * y_n * x_n).reshape(shape)


def _optical_depth_up(sigma_hat: np.ndarray, kernels: np.ndarray, shape) -> np.ndarray:
    """τ of every voxel for B directions with ω_z >= 0, from the FFTs of σ per layer and their ray kernels.

    ``sigma_hat`` (Z,Y,X/2+1) complex, ``kernels`` (B,Z,Y,X); returns (B,Z,Y,X) >= 0.
    """
    z_n, y_n, x_n = shape
    k_hat = np.conj(np.fft.rfft2(kernels.astype(np.float32)))
    tau_hat = np.zeros(k_hat.shape, k_hat.dtype)
    for dk in range(z_n):
        tau_hat[:, :z_n - dk] += sigma_hat[None, dk:] * k_hat[:, dk, None]
    return np.maximum(np.fft.irfft2(tau_hat, s=(y_n, x_n)), 0.0)


#: Voxels × directions transformed at once (bounds the FFT buffers to about 16 MB).
_BATCH_VOXELS = 1 << 19


def transmittance_rows(level: VolumeLevel, bounds, traced, progress=None) -> np.ndarray:
    """(R,Z,Y,X) float32 transmittances, direction-major (see :func:`transmittance`).

    Each direction's rows depend on that direction alone (its own kernels,
    element-wise products of the spectra): a block of the traced set gives
    the rows the whole set gives for it (:mod:`.parts` splits shadows there).
    """
    shape = level.shape
    z_n, y_n, x_n = shape
    b = np.asarray(bounds, np.float64)
    size = b[1] - b[0]
    cell = size / np.array([x_n, y_n, z_n], np.float64)
    sigma = np.minimum(level.extinction, MAX_DEPTH / cell[2])
    traced = np.asarray(traced, np.float64).reshape(-1, 3)
    out = np.empty((len(traced),) + shape, np.float32)
    batch = max(1, _BATCH_VOXELS // (z_n * y_n * x_n))
    done = 0
    for up in (True, False):
        # downward rays: the same kernels in the grid flipped in z
        hat = np.fft.rfft2((sigma if up else sigma[::-1]).astype(np.float32))
        which = np.flatnonzero((traced[:, 2] >= 0) == up)
        flip = np.array([1.0, 1.0, 1.0 if up else -1.0])
        for a in range(0, len(which), batch):
            idx = which[a:a + batch]
            kern = np.stack([ray_kernels(traced[r] * flip, shape, cell, size[:2]) for r in idx])
            tau = _optical_depth_up(hat, kern, shape)
            out[idx] = np.exp(-(tau if up else tau[:, ::-1]))
            done += len(idx)
            if progress is not None:
                progress(done / len(traced), f"shadow rays: direction {done} of {len(traced)}")
    return out


def transmittance(level: VolumeLevel, bounds, traced, progress=None) -> np.ndarray:
    """Transmittance from every voxel centre towards each traced direction.

    Parameters
    ----------
    level : VolumeLevel
    bounds : (2,3) float
        The volume's box (x, y one period).
    traced : (R,3) float
        Unit directions towards the light.
    progress : callable, optional

    Returns
    -------
    (Z,Y,X,R) float32 in [0, 1]
    """
    return np.moveaxis(transmittance_rows(level, bounds, traced, progress), 0, -1)


def shadow_fractions(level: VolumeLevel, bounds, directions, rays: int = 128, progress=None,
                     traced_transmittance=None) -> np.ndarray:
    """Shadow fractions of one level for the S directions, each the weighted mean of ``rays`` traced ones.

    Parameters
    ----------
    level : VolumeLevel
    bounds : (2,3) float
    directions : (S,3) float
        The stored directions d_s.
    rays : int
        R traced Hammersley directions over the sphere.
    progress : callable, optional
    traced_transmittance : (Z,Y,X,R) array, optional
        Precomputed :func:`transmittance` for ``shadow_directions(rays)``.

    Returns
    -------
    (Z,Y,X,S) float32 in [0, 1]
    """
    traced = shadow_directions(rays)
    if traced_transmittance is None:
        rows = transmittance_rows(level, bounds, traced, progress)
    else:
        rows = np.moveaxis(np.asarray(traced_transmittance, np.float32), -1, 0)
    return fractions_from_rows(rows, directions, traced)


def fractions_from_rows(rows: np.ndarray, directions, traced) -> np.ndarray:
    """Shadow fractions from the transmittances of the traced directions (the weighted means of 9.3.1).

    Parameters
    ----------
    rows : (R,Z,Y,X) float32
        :func:`transmittance_rows` of ``traced``.
    directions : (S,3) float
        The stored directions d_s.
    traced : (R,3) float

    Returns
    -------
    (Z,Y,X,S) float32 in [0, 1]
    """
    rows = np.asarray(rows, np.float32)
    shape = rows.shape[1:]
    rows = rows.reshape(len(rows), -1)
    w = shadow_weights(directions, traced)  # (S,R), rows summing to 1
    out = np.empty((rows.shape[1], len(w)), np.float32)
    step = 1 << 14
    for a in range(0, rows.shape[1], step):  # in float64: a fully lit voxel comes out exactly 1
        out[a:a + step] = np.clip(w @ rows[:, a:a + step].astype(np.float64), 0.0, 1.0).T
    return out.reshape(shape + (len(w),))

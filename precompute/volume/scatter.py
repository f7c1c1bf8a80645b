"""View-independent scattering in a knit volume (thesis 9.3.3), a Monte-Carlo pass over the shadow fractions.

For light of unit flux density from shadow direction d_s, the light factor
of voxel v is F_s(v) = E⁰_s(v) + E¹_s(v) + … : E⁰ the direct fraction (the
shadow fractions), E^b the light of scattering order b arriving at v. A
voxel u that receives E intercepts, on a path of length ℓ, the fraction
1 − exp(−σ_u ℓ) of it and re-emits k̄_d · D(g_u, ω) of that uniformly over
all directions — the diffuse term of eq. 9.1, view-independent, with the
mean diffuse reflectance k̄_d standing in for the per-material k_d (9.3.3).
The light arriving at v is then

    E^{b+1}(v) = (1 / R) Σ_r Σ_q T(v → q) (1 − exp(−σ_q ℓ_q)) k̄_d D_b(u_q) E^b(u_q)

over R directions ω_r uniform on the sphere (a Hammersley set turned by a
seeded random rotation) and the voxels q each ray from v's centre crosses,
in order, with the transmittance T up to q (the same exact traversal as the
shadow rays, re-entering through the sides). D_0 = D(g, d_s) (the light's
direction); higher orders arrive from every direction and use D's mean over
the sphere. A ray is followed across at most ``SCATTER_PERIODS`` periods
(or until the transmittance of every ray from its layer is below ``CUTOFF``):
light scattered further away is left out.

The diffuse term is Banks's (√(1 − ⟨g,ω⟩²))^4.8 or the thesis's
approximation (1 − ⟨g,ω⟩²)² (``diffuse="banks"`` / ``"squared"``).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .model import VolumeLevel
from .shadows import MAX_DEPTH, ray_path, shadow_directions

__all__ = ["SCATTER_PERIODS", "CUTOFF", "diffuse_term", "mean_diffuse", "random_rotation", "gather",
           "scatter_factors", "scatter_order"]

#: Periods (x plus y) a scattering ray is followed across at most.
SCATTER_PERIODS = 1.0
#: Transmittance below which the rays of a layer are dropped (all of them darker than this).
CUTOFF = 1e-3
#: Exponent of (1 − ⟨g,ω⟩²) of each diffuse term.
_POWER = {"banks": 2.4, "squared": 2.0}


def diffuse_term(g: np.ndarray, omega: np.ndarray, kind: str = "banks") -> np.ndarray:
    """The diffuse factor of eq. 9.1 without k_d.

    Parameters
    ----------
    g : (...,3) float
        Unit fibre directions (0 where empty: the factor is then 1).
    omega : (3,) or (S,3) float
        Unit light direction(s).
    kind : {"banks", "squared"}

    Returns
    -------
    (...) or (...,S) float64
        (1 − ⟨g,ω⟩²)^2.4 (banks) or (1 − ⟨g,ω⟩²)^2 (squared).
    """
    if kind not in _POWER:
        raise InputError(f"diffuse term must be 'banks' or 'squared', got {kind!r}")
    c = np.asarray(g, np.float64) @ np.asarray(omega, np.float64).T
    return np.clip(1.0 - c * c, 0.0, 1.0) ** _POWER[kind]


def mean_diffuse(kind: str = "banks") -> float:
    """The mean of :func:`diffuse_term` over uniformly distributed directions: ∫₀¹ (1 − c²)^p dc."""
    c = (np.arange(4096) + 0.5) / 4096
    return float(np.mean((1.0 - c * c) ** _POWER[kind]))


def random_rotation(seed: int) -> np.ndarray:
    """(3,3) float64 rotation, uniform over SO(3), from ``seed`` (QR of a Gaussian matrix, signs fixed)."""
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 9303])
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def gather(level: VolumeLevel, bounds, source: np.ndarray, rays: np.ndarray, layers=None) -> np.ndarray:
    """The light arriving at every voxel from ``source`` re-emitted uniformly by the voxels its rays cross.

    Parameters
    ----------
    level : VolumeLevel
    bounds : (2,3) float
    source : (Z,Y,X,S) float
        Re-emitted fraction per voxel (before the interception 1 − exp(−σℓ)).
    rays : (R,3) float
        Unit directions, each weighted 1/R.
    layers : (int, int), optional
        Only the light arriving in layers ``[lo, hi)`` (default: all). A
        layer's rays and their sums do not depend on the other layers'
        (the source is read everywhere), so the layers of a block are the
        whole gather's bit for bit.

    Returns
    -------
    (Z,Y,X,S) float32
        (hi − lo, Y, X, S) with ``layers``.

    Notes
    -----
    All rays of one direction from one layer follow the same path relative
    to their start, so each step of the path reads the layer it reaches
    shifted by a constant (dj, di): a view into a 2×2 tiled copy of that
    layer, no index arithmetic. A layer's rays stop when all of them are
    darker than ``CUTOFF`` or have left through the top or bottom.
    """
    shape = level.shape
    z_n, y_n, x_n = shape
    b = np.asarray(bounds, np.float64)
    size = b[1] - b[0]
    cell = size / np.array([x_n, y_n, z_n], np.float64)
    sigma = np.minimum(level.extinction, MAX_DEPTH / cell[2]).astype(np.float32)
    q = np.asarray(source, np.float32)
    k_lo, k_hi = (0, z_n) if layers is None else (int(layers[0]), int(layers[1]))
    if not 0 <= k_lo <= k_hi <= z_n:
        raise InputError(f"scattering layers {k_lo}..{k_hi} are not inside the level's 0..{z_n}")
    if k_hi == k_lo:  # a block that takes none of this (coarse) level's layers
        return np.zeros((0,) + q.shape[1:], np.float32)
    sig2 = np.tile(sigma, (1, 2, 2))  # (Z, 2Y, 2X): any periodic shift of a layer is a view
    q2 = np.tile(q, (1, 2, 2, 1))
    out = np.zeros((k_hi - k_lo,) + q.shape[1:], np.float32)
    for om in np.asarray(rays, np.float64):
        off, ell = ray_path(om, shape, cell, size[:2], SCATTER_PERIODS)
        ell = ell.astype(np.float32)
        tmp = np.empty(q.shape[1:], np.float32)
        for k in range(k_lo, k_hi):
            t_acc = np.ones((y_n, x_n), np.float32)
            acc = out[k - k_lo]
            for (dk, dj, di), length in zip(off, ell):
                kk = k + dk
                if kk < 0 or kk >= z_n:
                    break  # left through the top or bottom (z only grows or only falls along a ray)
                j, i = dj % y_n, di % x_n
                a = np.exp(-sig2[kk, j:j + y_n, i:i + x_n] * length)
                np.multiply(q2[kk, j:j + y_n, i:i + x_n], (t_acc * (1.0 - a))[..., None], out=tmp)
                acc += tmp
                t_acc *= a
                if t_acc.max() < CUTOFF:
                    break
    return out / max(1, len(rays))


def scatter_factors(level: VolumeLevel, bounds, directions, *, albedo: float = 0.5, rays: int = 16,
                    bounces: int = 2, diffuse: str = "banks", seed: int = 0, columns=None,
                    progress=None) -> np.ndarray:
    """Shadowed and in-scattered light per voxel and shadow direction (module notes).

    Parameters
    ----------
    level : VolumeLevel
        With its ``shadow`` fractions (E⁰).
    bounds : (2,3) float
    directions : (S,3) float
        The shadow directions d_s.
    albedo : float
        k̄_d in [0, 1].
    rays : int
        R Monte-Carlo directions per bounce.
    bounces : int
        Scattering orders added.
    diffuse : {"banks", "squared"}
    seed : int
    columns : (int, int), optional
        Only the shadow directions ``[lo, hi)`` (default: all). The pass is
        linear in each direction's light and its arithmetic element-wise
        across directions, so a block of columns is the whole pass's columns
        bit for bit (:mod:`.parts` splits the scattering there).
    progress : callable, optional

    Returns
    -------
    (Z,Y,X,S) float32, >= the shadow fractions (S = hi − lo with ``columns``)
    """
    if level.shadow is None:
        raise InputError("the scattering pass needs the level's shadow fractions first")
    if not 0.0 <= albedo <= 1.0:
        raise InputError(f"scattering albedo must be in [0, 1], got {albedo!r}")
    lo, hi = (0, level.shadow.shape[-1]) if columns is None else (int(columns[0]), int(columns[1]))
    if not 0 <= lo < hi <= level.shadow.shape[-1]:
        raise InputError(f"scattering columns {lo}..{hi} are not inside the {level.shadow.shape[-1]} directions")
    e = level.shadow[..., lo:hi].astype(np.float32)
    total = e.copy()
    for b in range(bounces):
        e = scatter_order(level, bounds, directions, e, b, albedo=albedo, rays=rays, diffuse=diffuse, seed=seed,
                          columns=(lo, hi))
        total += e
        if progress is not None:
            progress((b + 1) / bounces, f"scattering order {b + 1} of {bounces}")
    return total


def scatter_order(level: VolumeLevel, bounds, directions, light: np.ndarray, order: int, *, albedo: float = 0.5,
                  rays: int = 16, diffuse: str = "banks", seed: int = 0, columns=None, layers=None) -> np.ndarray:
    """E^{b+1}: the light of scattering order ``order + 1`` from E^b = ``light`` (one step of :func:`scatter_factors`).

    Parameters
    ----------
    level : VolumeLevel
    bounds : (2,3) float
    directions : (S,3) float
        All shadow directions d_s.
    light : (Z,Y,X,C) float32
        E^b of the columns ``columns`` (E⁰: the shadow fractions).
    order : int
        b (0: the first order, weighted by D(g, d_s); later ones by D's mean).
    albedo, rays, diffuse, seed
        As for :func:`scatter_factors`.
    columns : (int, int), optional
        The shadow directions ``light`` holds (default: all).
    layers : (int, int), optional
        Only the layers ``[lo, hi)`` of the result (:func:`gather`).

    Returns
    -------
    (Z,Y,X,C) float32
        (hi − lo, Y, X, C) with ``layers``.
    """
    if not 0.0 <= albedo <= 1.0:
        raise InputError(f"scattering albedo must be in [0, 1], got {albedo!r}")
    lo, hi = (0, len(directions)) if columns is None else (int(columns[0]), int(columns[1]))
    if order == 0:  # D of the whole set, then the columns: the same values however they are cut
        weight = diffuse_term(level.direction, np.asarray(directions, np.float64), diffuse)[..., lo:hi]
        weight = weight.astype(np.float32)
    else:
        weight = mean_diffuse(diffuse)
    traced = shadow_directions(rays) @ random_rotation(seed * 131 + order).T
    return gather(level, bounds, albedo * weight * light, traced, layers)

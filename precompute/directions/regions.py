"""Sphere regions: centres, membership and the cosine-power weights between them (thesis 7.2).

The sphere of light directions is partitioned into K regions around
uniformly distributed centres c_i (spherical Fibonacci points, the same
spiral as :func:`precompute.directions.sphere`); each direction belongs to
its nearest centre (Fig. 7.2). A light l is interpolated between regions
with weights w_i ∝ max(0, ⟨l, c_i⟩)^m normalized to sum 1, which avoids
visible region borders.

These are the geometry of the shadow fractions of general micro geometry
(:mod:`precompute.visibility.shadows.fractions`) and of the scattered-light
regions of garments (:mod:`precompute.transport.scatter_regions`); the
Blender materials evaluate the same weights.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .sets import fibonacci_vectors

#: Default number of shadow regions (the thesis uses 32: four passes of 8).
DEFAULT_REGIONS = 32

#: Default cosine power of the region weights. With 32 regions the nearest
#: neighbours of a centre are about 36° away and get weight cos^8 ≈ 0.18
#: of the centre's.
DEFAULT_EXPONENT = 8.0


def region_centres(k: int = DEFAULT_REGIONS, domain: str = "sphere") -> np.ndarray:
    """Uniformly distributed region centres c_i.

    Parameters
    ----------
    k : int
        Number of regions K (≥ 1).
    domain : {"sphere", "hemisphere"}
        Over the whole sphere (default) or the upper hemisphere z > 0.

    Returns
    -------
    (K,3) float64
        Unit vectors (spherical Fibonacci points).
    """
    k = int(k)
    if k < 1:
        raise InputError(f"number of shadow regions must be at least 1, got {k}")
    if domain not in ("sphere", "hemisphere"):
        raise InputError(f"domain must be 'sphere' or 'hemisphere', got {domain!r}")
    return fibonacci_vectors(k, domain == "hemisphere")


def region_weights(light, centres, exponent: float = DEFAULT_EXPONENT) -> np.ndarray:
    """Normalized cosine-power weights of the angle between light directions and centres.

    w_i ∝ max(0, ⟨l, c_i⟩)^exponent, Σ_i w_i = 1. A light further than 90°
    from every centre (sparse hemisphere centres, or a light below the ring
    of scatter regions) gets weight 1 on its nearest centre. The one copy of
    the scheme: shadow fractions and scatter regions both use it.

    Parameters
    ----------
    light : (..., 3) array_like of float
        Directions (normalized here).
    centres : (K, 3) array_like of float
        Unit region centres.
    exponent : float
        Cosine power (> 0); large values select the nearest centre.

    Returns
    -------
    (..., K) float64

    Raises
    ------
    InputError
        For a zero or non-finite light, or an exponent that is not positive.
    """
    l = np.asarray(light, dtype=np.float64)
    if l.ndim == 0 or l.shape[-1] != 3:
        raise InputError(f"light directions must have shape (..., 3), got {l.shape}")
    lead = l.shape[:-1]
    l = l.reshape(-1, 3)
    ln = np.linalg.norm(l, axis=1, keepdims=True)
    if not np.all(np.isfinite(l)) or np.any(ln < 1e-12):
        raise InputError("light directions must be finite, non-zero vectors")
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    if not (np.isfinite(exponent) and exponent > 0):
        raise InputError(f"weight exponent must be positive, got {exponent!r}")
    cos = (l / ln) @ c.T  # (L,K)
    # Relative to the best centre, so large exponents do not underflow.
    best = cos.max(axis=1, keepdims=True)
    pos = np.clip(cos, 0.0, None)
    with np.errstate(divide="ignore"):
        logw = float(exponent) * (np.log(np.where(pos > 0, pos, 1.0)) - np.log(np.where(best > 0, best, 1.0)))
    w = np.where(pos > 0, np.exp(logw), 0.0)
    total = w.sum(axis=1, keepdims=True)
    nearest = np.zeros_like(w)
    nearest[np.arange(len(w)), np.argmax(cos, axis=1)] = 1.0
    w = np.where(total > 0, w / np.where(total > 0, total, 1.0), nearest)
    return w.reshape(lead + (len(c),))


def assign_regions(directions, centres) -> np.ndarray:
    """The region of each direction: its nearest centre (Fig. 7.2).

    Parameters
    ----------
    directions : (N, 3) array_like of float
        Unit directions.
    centres : (K, 3) array_like of float
        Unit region centres.

    Returns
    -------
    (N,) int64
        Index of the nearest centre.
    """
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    return np.argmax(d @ c.T, axis=1).astype(np.int64)

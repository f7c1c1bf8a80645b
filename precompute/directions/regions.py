"""Shadow fractions for general micro geometry (thesis 7.2, Fig. 7.2).

A horizon (ellipse) cannot describe the shadows of non-heightfield geometry,
where the lit light directions of a point can be several disjoint regions.
The sphere of light directions is partitioned into K regions around
uniformly distributed centres c_i; per surface sample and region the
fraction of the visibility directions d_j of the region whose ray escaped is
stored (K channels, four regions per RGBA texture). A light l is shaded
with the weighted sum of the fractions, weights cosine powers of the angle
between l and each c_i (normalized to sum 1), which avoids visible region
borders.

Choices where the thesis leaves a detail open:

* **Centres over the whole sphere** (spherical Fibonacci, the same as
  :func:`precompute.directions.sphere`): light from below the macro surface
  matters for BSDFs and for the underside of a yarn.
* **Each d_j belongs to its nearest centre** (Fig. 7.2).
* **Fractions count only directions above the sample's tangent plane.**
  Fig. 7.2 counts every d_j of the region and those below the tangent plane
  as blocked; but direct light is weighted by ⟨n, l⟩⁺ anyway, so counting
  them would darken a light near the local horizon twice (a flat plane
  would not be fully lit). A region with no direction above the tangent
  plane has no fraction of its own; it takes the value of the nearest
  region that has one (its light is cut by the cosine anyway), so the
  weighted sum stays smooth across the horizon. ``tangent=False`` gives
  the thesis's literal fractions.

:func:`region_centres` and :func:`region_weights` are general (the Blender
materials reuse them to interpolate baked scattering between light
directions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError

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
    i = np.arange(k, dtype=np.float64)
    z = 1.0 - (2.0 * i + 1.0) / k if domain == "sphere" else 1.0 - (i + 0.5) / k
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def region_weights(light, centres, exponent: float = DEFAULT_EXPONENT) -> np.ndarray:
    """Normalized cosine-power weights of the angle between light directions and centres.

    w_i ∝ max(0, ⟨l, c_i⟩)^exponent, Σ_i w_i = 1. A light further than 90°
    from every centre (sparse hemisphere centres) gets weight 1 on its
    nearest centre.

    Parameters
    ----------
    light : (3,) or (L,3) float
        Directions (normalized here).
    centres : (K,3) float
        Unit region centres.
    exponent : float
        Cosine power (> 0); large values select the nearest centre.

    Returns
    -------
    (K,) or (L,K) float64
    """
    l = np.asarray(light, dtype=np.float64)
    one = l.ndim == 1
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
    return w[0] if one else w


def assign_regions(directions, centres) -> np.ndarray:
    """(N,) int64: the nearest centre of each direction."""
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    return np.argmax(d @ c.T, axis=1).astype(np.int64)


@dataclass(frozen=True, eq=False)
class ShadowFractions:
    """Per-sample unblocked fractions of K light regions.

    Attributes
    ----------
    fractions : (T,K) float32
        Fraction in [0, 1] of the visibility rays of region i that escaped,
        per sample.
    centres : (K,3) float64
    exponent : float
        Cosine power of the weights :meth:`evaluate` uses.
    shape : tuple
        Sample shape (T = prod(shape)).
    """

    fractions: np.ndarray
    centres: np.ndarray
    exponent: float = DEFAULT_EXPONENT
    shape: tuple = ()

    @property
    def n_regions(self) -> int:
        return len(self.centres)

    @classmethod
    def fit(cls, vis, centres=None, *, exponent: float = DEFAULT_EXPONENT, tangent: bool = True) -> "ShadowFractions":
        """Fractions from visibility data (Fig. 7.2), vectorized over samples.

        Parameters
        ----------
        vis : SurfaceVisibility or HeightfieldVisibility
            Anything with ``directions`` (N,3), ``escaped`` (N,…) and
            ``normals`` (…,3) (and ``shape``).
        centres : (K,3) float or int, optional
            Region centres, or their number for :func:`region_centres`;
            default 32 over the sphere.
        exponent : float
            Stored for :meth:`evaluate`.
        tangent : bool
            Count only directions above each sample's tangent plane (see the
            module notes); False counts the others as blocked (Fig. 7.2).

        Returns
        -------
        ShadowFractions
        """
        if centres is None:
            centres = region_centres(DEFAULT_REGIONS)
        elif np.ndim(centres) == 0:
            centres = region_centres(int(centres))
        c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(vis.directions, dtype=np.float64)
        n = len(d)
        esc = np.asarray(vis.escaped).reshape(n, -1)
        t = esc.shape[1]
        normals = np.asarray(vis.normals, dtype=np.float64).reshape(t, 3)
        k = len(c)
        region = assign_regions(d, c)
        onehot = np.zeros((k, n), np.float32)
        onehot[region, np.arange(n)] = 1.0
        lit = onehot @ esc.astype(np.float32)  # (K,T)
        if tangent:
            above = (d @ normals.T > 0).astype(np.float32)
            total = onehot @ above
        else:
            total = np.broadcast_to(onehot.sum(axis=1, keepdims=True), (k, t))
        has = total > 0
        frac = np.where(has, lit / np.where(has, total, 1.0), 0.0)
        if not has.all():
            # Regions without a direction above the tangent plane take the
            # value of the nearest region that has one (per sample).
            cc = c @ c.T  # (K,K)
            order = np.argsort(-cc, axis=1)  # nearest first, itself first
            out = frac.copy()
            filled = has.copy()
            for r in range(1, k):
                nb = order[:, r]  # r-th nearest of each region
                take = ~filled & has[nb]
                out = np.where(take, frac[nb], out)
                filled |= take
                if filled.all():
                    break
            frac = out
        shape = tuple(getattr(vis, "shape", (t,)))
        if int(np.prod(shape)) != t:
            shape = (t,)
        return cls(np.clip(frac.T, 0.0, 1.0).astype(np.float32), c, float(exponent), shape)

    def weights(self, light) -> np.ndarray:
        """:func:`region_weights` of this set's centres and exponent."""
        return region_weights(light, self.centres, self.exponent)

    def evaluate(self, light) -> np.ndarray:
        """Shadow factor for light direction(s): (3,) → (T,), (L,3) → (L,T) float32 in [0, 1]."""
        w = self.weights(light)
        out = np.atleast_2d(w).astype(np.float32) @ self.fractions.T  # (L,T)
        out = np.clip(out, 0.0, 1.0)
        return out[0] if np.ndim(w) == 1 else out

    def pack(self, dtype=np.float16) -> np.ndarray:
        """RGBA textures, four regions each: (ceil(K/4), *shape, 4) of ``dtype``.

        Region 4j + c is channel c of texture j; missing channels of the last
        texture are 0.
        """
        k = self.n_regions
        m = -(-k // 4)
        f = np.zeros((self.fractions.shape[0], 4 * m), np.float32)
        f[:, :k] = self.fractions
        out = f.reshape(-1, m, 4).transpose(1, 0, 2).reshape((m,) + tuple(self.shape) + (4,))
        return out.astype(dtype)

    @classmethod
    def unpack(cls, packed: np.ndarray, centres, exponent: float = DEFAULT_EXPONENT) -> "ShadowFractions":
        """Inverse of :meth:`pack` (``centres`` (K,3) or K, as in :meth:`fit`)."""
        if np.ndim(centres) == 0:
            centres = region_centres(int(centres))
        c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
        p = np.asarray(packed, dtype=np.float32)
        if p.ndim < 3 or p.shape[-1] != 4 or p.shape[0] != -(-len(c) // 4):
            raise InputError(f"packed shadow fractions of shape {p.shape} do not hold {len(c)} regions")
        shape = p.shape[1:-1]
        t = int(np.prod(shape))
        f = p.reshape(p.shape[0], t, 4).transpose(1, 0, 2).reshape(t, -1)[:, :len(c)]
        return cls(np.ascontiguousarray(f), c, float(exponent), tuple(shape))

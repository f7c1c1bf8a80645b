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

The region geometry (centres, membership, weights) is
:mod:`precompute.directions.regions`. Choices where the thesis leaves a
detail open:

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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.errors import InputError
from ...directions.regions import DEFAULT_EXPONENT, DEFAULT_REGIONS, assign_regions, region_centres, region_weights

__all__ = ["ShadowFractions"]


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

"""Light-direction-dependent indirect light for shading garments (thesis 6.2, 6.5).

A renderer that puts a heightfield tile on a garment as a bump map (6.5)
knows the light direction only per pixel, so the scattered light inside the
micro geometry cannot be baked for one light. We bake it for a small set of
*direction regions*: K region centres c_k on the upper hemisphere of the tile
frame, and per centre one map I_k (H,W,3) of the light scattered inside the
tile (all bounces, direct light excluded) toward the macro normal, for a
distant light from c_k of irradiance 1 (a sun of strength 1 facing it), with
ray-traced shadows. At render time the map for light l is

    I(l) = max(l_z, 0) · Σ_k w_k(l) I_k / c_k,z,   w_k(l) = max(0, c_k·l)^m / Σ_j max(0, c_j·l)^m

(normalized cosine-power weights, the scheme the shadow fractions of general
micro geometry use). The weights interpolate the maps *per unit irradiance
on the macro surface* (I_k / c_k,z: the light from c_k puts c_k,z on it), and
the light's own macro irradiance ``max(l_z, 0)`` scales the result: the
scattered light falls with the flux that enters the tile, as the cosine
does, and is 0 for a light at or below the horizon (light from below cannot
reach the top of a heightfield) — the weights alone stay non-zero down to
60° below the horizon through the ring centres. At a centre (where the
weights are ~one-hot) I(c_k) = I_k. The view direction is fixed to the macro normal: the
scattered light is mostly diffuse, and a view dependence would multiply the
maps (a known limit, see docs/garment-guide.md).

Stored in bundles by :mod:`precompute.bundle.products.scatter_regions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress, report, scaled
from ..directions.regions import region_weights
from ..visibility.shadows import ellipses as shadows
from .engine import Transport
from .lookup import heightfield_lookup

#: Default number of region centres (zenith + a ring of 8).
DEFAULT_COUNT = 9
#: Default cosine-power exponent of the interpolation weights.
DEFAULT_EXPONENT = 8.0
#: Polar angle (degrees) of the ring(s) of centres.
RING_POLAR = (60.0,)


@dataclass(frozen=True)
class ScatterRegions:
    """Indirect-light maps per direction region.

    Attributes
    ----------
    centres : (K,3) float64
        Unit region centres in the tile frame (z > 0).
    exponent : float
        Cosine-power exponent m of the weights.
    maps : (K,H,W,3) float32
        Scattered radiance toward the macro normal for a light from c_k of irradiance 1.
    """

    centres: np.ndarray
    exponent: float
    maps: np.ndarray

    def weights(self, light) -> np.ndarray:
        """Normalized weights (..., K) for light directions (..., 3): :func:`~precompute.directions.regions.region_weights`."""
        return region_weights(light, self.centres, self.exponent)

    def map_weights(self, light) -> np.ndarray:
        """The factors of the maps in I(l), (..., K): see :func:`map_weights`."""
        return map_weights(light, self.centres, self.exponent)

    def indirect(self, light) -> np.ndarray:
        """I(l) for one light direction: (H,W,3) float32 (zero at and below the horizon)."""
        w = self.map_weights(np.asarray(light, dtype=np.float64))
        return np.einsum("k,khwc->hwc", w, self.maps).astype(np.float32)


def centres(count: int = DEFAULT_COUNT) -> np.ndarray:
    """Region centres: the zenith and ``count - 1`` directions on a ring at 60° → (K,3) float64."""
    if count < 1:
        raise InputError(f"need at least one scatter region, got {count}")
    if count == 1:
        return np.array([[0.0, 0.0, 1.0]])
    polar = np.radians(RING_POLAR[0])
    phi = 2 * np.pi * np.arange(count - 1) / (count - 1)
    ring = np.stack([np.sin(polar) * np.cos(phi), np.sin(polar) * np.sin(phi),
                     np.full_like(phi, np.cos(polar))], axis=-1)
    return np.concatenate([[[0.0, 0.0, 1.0]], ring], axis=0)


def map_weights(light, centres_, exponent: float) -> np.ndarray:
    """Factors of the maps in ``I(l) = Σ_k a_k(l) I_k``: ``a_k = max(l_z, 0) · w_k(l) / c_k,z`` → (..., K).

    Continuous in the light direction, 0 for lights at or below the horizon
    (l_z ≤ 0), proportional to l_z just above it. The weights w_k are
    :func:`~precompute.directions.regions.region_weights` (a light more
    than 90° from every centre lies below the horizon, where l_z cuts it);
    l_z is taken from the light as given (unit vectors expected).
    """
    l = np.asarray(light, dtype=np.float64)
    c = np.asarray(centres_, dtype=np.float64)
    lz = np.maximum(l[..., 2:3], 0.0)
    return region_weights(l, c, exponent) * lz / np.maximum(c[:, 2], 1e-6)


def bake(vis, brdf, scene, *, bounces: int, count: int = DEFAULT_COUNT, exponent: float = DEFAULT_EXPONENT,
         table=None, progress: Progress = None) -> ScatterRegions:
    """Bake the region maps.

    Parameters
    ----------
    vis : HeightfieldVisibility
    brdf : MicroBRDF
    scene : TileScene
        Ray tracing scene of the tile (for the shadows toward each centre).
    bounces : int
        Scattering bounces (0 gives zero maps).
    count : int
    exponent : float
    table : LookupTable, optional
        Reused if given (``heightfield_lookup(vis)``).
    progress : callable, optional

    Returns
    -------
    ScatterRegions
    """
    if not exponent > 0:
        raise InputError(f"the scatter-region exponent must be positive, got {exponent}")
    c = centres(int(count))
    h, w = vis.shape
    maps = np.zeros((len(c), h, w, 3), dtype=np.float32)
    report(progress, 0.0, "scatter regions")
    if bounces > 0:
        tr = Transport(table if table is not None else heightfield_lookup(vis), brdf)
        for k, ck in enumerate(c):
            lv = shadows.ray_traced(vis, ck, scene)
            res = tr.run(ck, (0.0, 0.0, 1.0), bounces=int(bounces), light_visibility=lv,
                         progress=scaled(progress, k / len(c), (k + 1) / len(c)))
            maps[k] = res.indirect
    report(progress, 1.0, f"scatter regions: {len(c)}")
    return ScatterRegions(centres=c, exponent=float(exponent), maps=maps)


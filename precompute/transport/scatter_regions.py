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

Stored as one RGB half atlas (``scatter_regions.exr``, layout of
:func:`precompute.bundle.to_atlas`) plus the centres and the exponent in the
manifest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress, report, scaled

#: Default number of region centres (zenith + a ring of 8).
DEFAULT_COUNT = 9
#: Default cosine-power exponent of the interpolation weights.
DEFAULT_EXPONENT = 8.0
#: Polar angle (degrees) of the ring(s) of centres.
RING_POLAR = (60.0,)
#: File name of the atlas in the bundle.
FILENAME = "scatter_regions.exr"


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
        """Normalized weights (..., K) for light directions (..., 3)."""
        return weights(light, self.centres, self.exponent)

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


def weights(light, centres_, exponent: float) -> np.ndarray:
    """Normalized cosine-power weights w_k(l), (..., K) for lights (..., 3).

    Lights are used as given (unit vectors expected); where no centre has
    a positive cosine all weights are 0.
    """
    l = np.asarray(light, dtype=np.float64)
    c = np.asarray(centres_, dtype=np.float64)
    p = np.maximum(l @ c.T, 0.0) ** float(exponent)
    return p / np.maximum(p.sum(axis=-1, keepdims=True), 1e-12)


def map_weights(light, centres_, exponent: float) -> np.ndarray:
    """Factors of the maps in ``I(l) = Σ_k a_k(l) I_k``: ``a_k = max(l_z, 0) · w_k(l) / c_k,z`` → (..., K).

    Continuous in the light direction, 0 for lights at or below the horizon
    (l_z ≤ 0), proportional to l_z just above it. Lights are used as given
    (unit vectors expected).
    """
    l = np.asarray(light, dtype=np.float64)
    c = np.asarray(centres_, dtype=np.float64)
    lz = np.maximum(l[..., 2:3], 0.0)
    return weights(l, c, exponent) * lz / np.maximum(c[:, 2], 1e-6)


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
    from ..visibility.shadows import ellipses as shadows
    from . import Transport, heightfield_lookup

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


def write(writer, regions: ScatterRegions) -> dict:
    """Write the atlas with ``writer`` (a BundleWriter); return the manifest entry."""
    from ..bundle import to_atlas

    k, h, w, _ = regions.maps.shape
    return {
        "file": writer.image(FILENAME, to_atlas(regions.maps), dtype="half", channels=["R", "G", "B"]),
        "centres": regions.centres.tolist(),
        "exponent": float(regions.exponent),
        "layout": {"tiles": int(k), "tile_size": [int(h), int(w)], "columns": int(np.ceil(np.sqrt(k)))},
        "view": [0.0, 0.0, 1.0],
        "irradiance": 1.0,
        "mean": regions.maps.reshape(k, -1, 3).mean(axis=1).tolist(),
    }


def read(bundle, entry: dict) -> ScatterRegions:
    """The product from a bundle's manifest entry (used by ``Bundle.scatter_regions``)."""
    from ..bundle import from_atlas

    c = np.asarray(entry["centres"], dtype=np.float64)
    rows, cols = bundle.tile["resolution"]
    maps = from_atlas(bundle._read(entry["file"])[..., :3], len(c), (rows, cols))
    return ScatterRegions(centres=c, exponent=float(entry["exponent"]), maps=maps.astype(np.float32))

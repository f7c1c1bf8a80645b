"""Heightfield cloth on the CPU: the model of the heightfield-cloth node group (thesis 6.3, 6.5).

The add-on's node group (``addon/nodes/heightfield_cloth.py``) evaluates
exactly these formulas per pixel; renders are checked against this module
(``tests/addon/test_cloth_gpu.py``), and pipelines can shade without Blender.
Per pixel with garment UV ``uv``:

* tile coordinate ``t = fract(uv · tiling)``; the bundle maps are sampled at
  t (``"closest"`` texel or ``"linear"`` with wrap-around; the region atlas
  is clamped to half a texel inside its tiles);
* tangent frame (T, B, N) of the UV map, N the macro normal; light ``l`` and
  view ``v`` are given in that frame (unit vectors);
* bump normal ``n = normalize(s·n_x, s·n_y, n_z)`` from ``normals.exr``
  (s = Strength);
* micro BRDF (``microbrdf.py``): ``f = [n·v>0]·albedo/π + ks·lobe`` with the
  normalized Phong or Blinn–Phong lobe of the texel, zero unless n·l, n·v > 0;
* ellipse shadow (eqs. 6.1–6.3) of the light projected into the tangent
  plane, with a soft edge of width ``softness`` around the test's zero:
  ``q = 1 − l'_x²/r1² − l'_y²/r2²``, ``σ = h(l_z)·clamp(q/softness + ½, 0, 1)``
  with the horizon factor ``h`` (:func:`horizon`: 0 at and below the
  horizon, ``t(2 − t)`` with ``t = clamp(l_z/HORIZON_WIDTH, 0, 1)`` above;
  light from below cannot reach the top of a heightfield, and near the
  horizon the per-texel ellipses no longer shadow the bump normals that face
  the light, so without h the direct term would jump at the horizon);
* indirect light from the scatter regions (the atlas read with ``"closest"``
  whatever ``interpolation`` is, as the node group does):
  ``I = max(l_z, 0) · Σ_k w_k(l) I_k / c_k,z`` with normalized cosine-power
  weights (``scatter_regions.map_weights``), 0 at and below the horizon;
* radiance ``L = tint · (E · (f · max(n·l, 0) · σ + I) + ambient · albedo)``
  for a distant light of irradiance E (RGB; a Blender sun of strength S and
  colour C has E = S·C; point, spot and area lights:
  :func:`~precompute.shading.lights.local_light`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import BundleError
from ..transport.scatter_regions import map_weights
from .sampling import sample, sample_extend, tile_coordinates, units

#: Default width of the soft edge of the ellipse test (in units of q).
DEFAULT_SOFTNESS = 0.05
#: Width in l_z = cos θ_l (about 8.6°) over which the horizon factor rises from 0 to 1. Chosen so the
#: tile-averaged direct term keeps following the cosine down to the horizon (it is ~0.9 · l_z · albedo/π
#: above 10° on the test weaves; without the factor the ellipses leave half the texels lit at l_z → 0).
HORIZON_WIDTH = 0.15


# ------------------------------------------------------------------ the model
@dataclass(frozen=True)
class HeightfieldCloth:
    """The maps the heightfield-cloth node group samples (see the module docstring).

    Attributes
    ----------
    normals : (H,W,3) float32
    albedo : (H,W,3) float32
    specular, exponent : (H,W) float32
    blinn : (H,W) float32
        1 for Blinn–Phong, 0 for Phong.
    ellipse0, ellipse1 : (H,W,3) float32
        (c_x, c_y, r1), (a_x, a_y, r2).
    centres : (K,3) float64 or None
        Scatter-region centres (None: no indirect light).
    exponent_regions : float
    scatter : (K,H,W,3) float32 or None
    """

    normals: np.ndarray
    albedo: np.ndarray
    specular: np.ndarray
    exponent: np.ndarray
    blinn: np.ndarray
    ellipse0: np.ndarray
    ellipse1: np.ndarray
    centres: Optional[np.ndarray] = None
    exponent_regions: float = 8.0
    scatter: Optional[np.ndarray] = None

    @classmethod
    def from_bundle(cls, b) -> "HeightfieldCloth":
        """The maps of a bundle, read exactly as the add-on loads them (normals not renormalized)."""
        prods = b.products
        for name in ("normals", "material", "shadow_ellipses"):
            if name not in prods:
                raise BundleError(f"{b.path}: bundle has no {name!r} product, needed for heightfield cloth")
        normals = b.read_file(prods["normals"]["file"])[..., :3]
        mat = b.read_file(prods["material"]["file"])
        lobe = b.read_file(prods["material"]["lobe_file"])
        e0 = b.read_file(prods["shadow_ellipses"]["files"][0])[..., :3]
        e1 = b.read_file(prods["shadow_ellipses"]["files"][1])[..., :3]
        centres = scatter = None
        m = 8.0
        if "scatter_regions" in prods:
            sr = b.scatter_regions
            centres, scatter, m = sr.centres, sr.maps, sr.exponent
        return cls(normals=normals, albedo=mat[..., :3], specular=mat[..., 3], exponent=lobe[..., 0],
                   blinn=(lobe[..., 1] > 0.5).astype(np.float32), ellipse0=e0, ellipse1=e1,
                   centres=centres, exponent_regions=float(m), scatter=scatter)

    @property
    def shape(self) -> tuple:
        """(H, W) of the maps."""
        return self.normals.shape[:2]

    def mean_albedo(self) -> np.ndarray:
        """(3,) float32 albedo averaged over the texels."""
        return self.albedo.reshape(-1, 3).mean(axis=0)

    def shade(self, uv, light, view, irradiance=(1.0, 1.0, 1.0), *, tiling: float = 1.0,
              strength: float = 1.0, tint=(1.0, 1.0, 1.0), ambient=(0.0, 0.0, 0.0),
              softness: float = DEFAULT_SOFTNESS, interpolation: str = "closest",
              indirect: bool = True) -> np.ndarray:
        """Linear RGB radiance (...,3) float64 at garment UVs ``uv`` (...,2).

        ``light`` and ``view`` are directions in the tangent frame of the UV
        map (normalized here): (3,) for all pixels or (...,3) per pixel (a
        garment's own frames, ``tests/addon/test_garment_seams.py``);
        ``irradiance`` is E (RGB): (3,) or (...,3).
        """
        l, v = units(light), units(view)
        t = tile_coordinates(uv, tiling)
        pick = lambda img: sample(np.asarray(img, dtype=np.float64), t, interpolation)  # noqa: E731
        nr = pick(self.normals)
        n = np.stack([nr[..., 0] * strength, nr[..., 1] * strength, nr[..., 2]], axis=-1)
        n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-30)
        albedo = pick(self.albedo)
        ks = pick(self.specular[..., None])[..., 0]
        ex = pick(self.exponent[..., None])[..., 0]
        bl = pick(self.blinn[..., None])[..., 0]
        ndl, ndv, ldv = np.sum(n * l, -1), np.sum(n * v, -1), np.sum(l * v, -1)
        f = albedo / np.pi * (ndv > 0)[..., None] + (ks * lobe(ndl, ndv, ldv, ex, bl))[..., None]
        sigma = ellipse_shadow(pick(self.ellipse0), pick(self.ellipse1), l, softness)
        direct = f * (np.maximum(ndl, 0.0) * sigma)[..., None]
        total = direct
        if indirect and self.scatter is not None:
            total = total + self.indirect(t, l, "closest")  # the node group reads the atlas with Closest
        e = np.asarray(irradiance, dtype=np.float64)
        return np.asarray(tint, dtype=np.float64) * (e * total + np.asarray(ambient, dtype=np.float64) * albedo)

    def indirect(self, t: np.ndarray, light: np.ndarray, interpolation: str = "closest") -> np.ndarray:
        """``max(l_z, 0) · Σ_k w_k(l) I_k / c_k,z`` at tile coordinates t (...,2) → (...,3) float64.

        ``light``: a unit direction (3,) or one per tile coordinate (...,3).
        """
        w = map_weights(light, self.centres, self.exponent_regions)[..., None]  # (K,1) or (...,K,1)
        h, wd = self.shape
        # The atlas is clamped half a texel inside each tile, as in the node group.
        tc = np.stack([np.clip(t[..., 0], 0.5 / wd, 1 - 0.5 / wd), np.clip(t[..., 1], 0.5 / h, 1 - 0.5 / h)], -1)
        out = 0.0
        for k in range(len(self.centres)):
            wk = w[..., k, :]
            if np.any(wk > 0):
                img = self.scatter[k].astype(np.float64)
                val = sample(img, tc, interpolation) if interpolation == "closest" else sample_extend(img, tc)
                out = out + wk * val
        return np.broadcast_to(out, t.shape[:-1] + (3,)) if np.ndim(out) == 0 else out


def lobe(ndl, ndv, ldv, exponent, blinn) -> np.ndarray:
    """Normalized Phong (blinn=0) / Blinn–Phong (blinn=1) lobe without ks, as the nodes compute it."""
    ndl, ndv = np.asarray(ndl, np.float64), np.asarray(ndv, np.float64)
    c_ph = 2.0 * ndl * ndv - ldv
    c_bl = (ndl + ndv) / np.sqrt(np.maximum(2.0 + 2.0 * np.asarray(ldv, np.float64), 1e-12))
    c = c_ph + (c_bl - c_ph) * blinn
    norm = (exponent + 2.0) / (2 * np.pi) + ((exponent + 8.0) / (8 * np.pi) - (exponent + 2.0) / (2 * np.pi)) * blinn
    return norm * np.maximum(c, 0.0) ** exponent * ((ndl > 0) & (ndv > 0))


def horizon(lz, width: float = HORIZON_WIDTH):
    """Horizon factor of the light's cosine l_z: 0 for l_z ≤ 0, ``t(2 − t)``, ``t = clamp(l_z/width, 0, 1)``.

    Continuous with a continuous slope at l_z = width, and proportional to
    l_z (slope 2/width) just above the horizon, so the direct term of a bump
    normal facing a grazing light vanishes as the cosine does.
    """
    t = np.clip(np.asarray(lz, dtype=np.float64) / float(width), 0.0, 1.0)
    return t * (2.0 - t)


def ellipse_shadow(e0: np.ndarray, e1: np.ndarray, light: np.ndarray, softness: float = DEFAULT_SOFTNESS):
    """Soft ellipse test of eqs. 6.1–6.3 times :func:`horizon` for a light in the tangent frame → (...) in [0, 1].

    ``light``: (3,) or (...,3), one per texel read.
    """
    light = np.asarray(light, dtype=np.float64)
    dx = light[..., 0] - e0[..., 0]
    dy = light[..., 1] - e0[..., 1]
    ax, ay = e1[..., 0], e1[..., 1]
    lx = ax * dx + ay * dy
    ly = -ay * dx + ax * dy
    r1 = np.maximum(e0[..., 2] ** 2, 1e-12)
    r2 = np.maximum(e1[..., 2] ** 2, 1e-12)
    q = 1.0 - lx * lx / r1 - ly * ly / r2
    return np.clip(q / softness + 0.5, 0.0, 1.0) * horizon(light[..., 2])


"""The garment shading model of Loomlight's node groups, evaluated on the CPU.

The add-on's node groups (``addon/nodes_heightfield.py``, ``addon/lod.py``)
evaluate exactly the formulas below per pixel; this module evaluates the
same formulas with numpy, so renders can be checked against it
(``tests/addon/test_cloth_gpu.py``) and pipelines can shade without Blender.

Heightfield cloth (thesis 6.3, 6.5), per pixel with garment UV ``uv``:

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
* indirect light from the scatter regions:
  ``I = max(l_z, 0) · Σ_k w_k(l) I_k / c_k,z`` with normalized cosine-power
  weights (``scatter_regions.map_weights``), 0 at and below the horizon;
* radiance ``L = tint · (E · (f · max(n·l, 0) · σ + I) + ambient · albedo)``
  for a distant light of irradiance E (RGB; a Blender sun of strength S and
  colour C has E = S·C; point, spot and area lights: :func:`local_light`).

BRDF level (thesis 6.1, 6.5: the same bundle for distant objects): the
bundle's BRDF table as a BTF of 1×1 images (:meth:`BTFCloth.from_brdf`),
shaded like BTF cloth (16 taps on regular light × view grids in the tangent
frame, so the azimuths are kept). For a mesh bundle the table is resampled
like the near level's BTF, on its grids, so the far level is the tile
average of the near one, holes included; for a heightfield bundle
(transparency 0) the grid nodes are fitted so the taps give back the table
exactly at its stored directions (``exact=True``, :func:`exact_grid_weights`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import InputError

#: Default width of the soft edge of the ellipse test (in units of q).
DEFAULT_SOFTNESS = 0.05
#: Width in l_z = cos θ_l (about 8.6°) over which the horizon factor rises from 0 to 1. Chosen so the
#: tile-averaged direct term keeps following the cosine down to the horizon (it is ~0.9 · l_z · albedo/π
#: above 10° on the test weaves; without the factor the ellipses leave half the texels lit at l_z → 0).
HORIZON_WIDTH = 0.15
INTERPOLATIONS = ("closest", "linear")


# ------------------------------------------------------------------ sampling
def _texel_closest(t: np.ndarray, size: int) -> np.ndarray:
    return np.mod(np.floor(t * size).astype(np.int64), size)


def sample(image: np.ndarray, t: np.ndarray, interpolation: str = "closest") -> np.ndarray:
    """Sample an (H,W,C) bottom-up map at tile coordinates t (...,2) with wrap-around → (...,C)."""
    h, w = image.shape[:2]
    if interpolation == "closest":
        return image[_texel_closest(t[..., 1], h), _texel_closest(t[..., 0], w)]
    if interpolation != "linear":
        raise InputError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
    x = t[..., 0] * w - 0.5
    y = t[..., 1] * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    xs, ys = np.mod([x0, x0 + 1], w), np.mod([y0, y0 + 1], h)
    a = image[ys[0], xs[0]] * (1 - fx) + image[ys[0], xs[1]] * fx
    b = image[ys[1], xs[0]] * (1 - fx) + image[ys[1], xs[1]] * fx
    return a * (1 - fy) + b * fy


def sample_extend(image: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Bilinear sample of an (H,W,C) map at t (...,2), clamped at the borders (Blender's EXTEND)."""
    h, w = image.shape[:2]
    x = np.clip(t[..., 0] * w - 0.5, 0, w - 1)
    y = np.clip(t[..., 1] * h - 0.5, 0, h - 1)
    x0 = np.minimum(np.floor(x).astype(np.int64), w - 1)
    y0 = np.minimum(np.floor(y).astype(np.int64), h - 1)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    a = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    b = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return a * (1 - fy) + b * fy


def tile_coordinates(uv, tiling: float = 1.0) -> np.ndarray:
    """``fract(uv · tiling)``: (...,2) float64."""
    s = np.asarray(uv, dtype=np.float64) * float(tiling)
    return s - np.floor(s)


def pixel_uvs(width: int, height: int, uv_min=(0.0, 0.0), uv_max=(1.0, 1.0)) -> np.ndarray:
    """UVs of the pixel centres of an image covering [uv_min, uv_max], row 0 at the bottom → (H,W,2)."""
    u = uv_min[0] + (np.arange(width) + 0.5) / width * (uv_max[0] - uv_min[0])
    v = uv_min[1] + (np.arange(height) + 0.5) / height * (uv_max[1] - uv_min[1])
    return np.stack(np.meshgrid(u, v), axis=-1)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    if not n > 0:
        raise InputError("directions must be non-zero vectors")
    return v / n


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
        from ..bundle import BundleError

        prods = b.products
        for name in ("normals", "material", "shadow_ellipses"):
            if name not in prods:
                raise BundleError(f"{b.path}: bundle has no {name!r} product, needed for heightfield cloth")
        normals = b._read(prods["normals"]["file"])[..., :3]
        mat = b._read(prods["material"]["file"])
        lobe = b._read(prods["material"]["lobe_file"])
        e0 = b._read(prods["shadow_ellipses"]["files"][0])[..., :3]
        e1 = b._read(prods["shadow_ellipses"]["files"][1])[..., :3]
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
        return self.normals.shape[:2]

    def mean_albedo(self) -> np.ndarray:
        return self.albedo.reshape(-1, 3).mean(axis=0)

    def shade(self, uv, light, view, irradiance=(1.0, 1.0, 1.0), *, tiling: float = 1.0,
              strength: float = 1.0, tint=(1.0, 1.0, 1.0), ambient=(0.0, 0.0, 0.0),
              softness: float = DEFAULT_SOFTNESS, interpolation: str = "closest",
              indirect: bool = True) -> np.ndarray:
        """Linear RGB radiance (...,3) float64 at garment UVs ``uv`` (...,2).

        ``light`` and ``view`` are directions in the tangent frame of the UV
        map (normalized here); ``irradiance`` is E (RGB).
        """
        l, v = _unit(light), _unit(view)
        t = tile_coordinates(uv, tiling)
        pick = lambda img: sample(np.asarray(img, dtype=np.float64), t, interpolation)  # noqa: E731
        nr = pick(self.normals)
        n = np.stack([nr[..., 0] * strength, nr[..., 1] * strength, nr[..., 2]], axis=-1)
        n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-30)
        albedo = pick(self.albedo)
        ks = pick(self.specular[..., None])[..., 0]
        ex = pick(self.exponent[..., None])[..., 0]
        bl = pick(self.blinn[..., None])[..., 0]
        ndl, ndv, ldv = n @ l, n @ v, float(l @ v)
        f = albedo / np.pi * (ndv > 0)[..., None] + (ks * lobe(ndl, ndv, ldv, ex, bl))[..., None]
        sigma = ellipse_shadow(pick(self.ellipse0), pick(self.ellipse1), l, softness)
        direct = f * (np.maximum(ndl, 0.0) * sigma)[..., None]
        total = direct
        if indirect and self.scatter is not None:
            total = total + self.indirect(t, l, interpolation)
        e = np.asarray(irradiance, dtype=np.float64)
        return np.asarray(tint, dtype=np.float64) * (e * total + np.asarray(ambient, dtype=np.float64) * albedo)

    def indirect(self, t: np.ndarray, light: np.ndarray, interpolation: str = "closest") -> np.ndarray:
        """``max(l_z, 0) · Σ_k w_k(l) I_k / c_k,z`` at tile coordinates t (...,2) → (...,3) float64."""
        from ..transport.scatter_regions import map_weights

        w = map_weights(light, self.centres, self.exponent_regions)
        h, wd = self.shape
        # The atlas is clamped half a texel inside each tile, as in the node group.
        tc = np.stack([np.clip(t[..., 0], 0.5 / wd, 1 - 0.5 / wd), np.clip(t[..., 1], 0.5 / h, 1 - 0.5 / h)], -1)
        out = 0.0
        for k, wk in enumerate(w):
            if wk > 0:
                img = self.scatter[k].astype(np.float64)
                val = sample(img, tc, interpolation) if interpolation == "closest" else sample_extend(img, tc)
                out = out + wk * val
        return np.broadcast_to(out, t.shape[:-1] + (3,)) if np.ndim(out) == 0 else out


def lobe(ndl, ndv, ldv, exponent, blinn) -> np.ndarray:
    """Normalized Phong (blinn=0) / Blinn–Phong (blinn=1) lobe without ks, as the nodes compute it."""
    ndl, ndv = np.asarray(ndl, np.float64), np.asarray(ndv, np.float64)
    c_ph = 2.0 * ndl * ndv - ldv
    c_bl = (ndl + ndv) / np.sqrt(max(2.0 + 2.0 * ldv, 1e-12))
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
    """Soft ellipse test of eqs. 6.1–6.3 times :func:`horizon` for a light in the tangent frame → (...) in [0, 1]."""
    dx = light[0] - e0[..., 0]
    dy = light[1] - e0[..., 1]
    ax, ay = e1[..., 0], e1[..., 1]
    lx = ax * dx + ay * dy
    ly = -ay * dx + ax * dy
    r1 = np.maximum(e0[..., 2] ** 2, 1e-12)
    r2 = np.maximum(e1[..., 2] ** 2, 1e-12)
    q = 1.0 - lx * lx / r1 - ly * ly / r2
    return np.clip(q / softness + 0.5, 0.0, 1.0) * horizon(light[2])


# ------------------------------------------------------------------ Blender lights
#: Irradiance per watt at unit distance on a surface facing a Blender light, as Cycles renders it
#: (measured with a white Diffuse BSDF, ``docs/blender-light-units.md``): point and spot lights
#: E = P/(4π d²) (radiant intensity P/(4π)), a small area light E = P·cos θ_e/(π d²) (a Lambertian
#: emitter, on-axis intensity P/π). A sun's strength is its irradiance (factor 1).
IRRADIANCE_PER_WATT = {"SUN": 1.0, "POINT": 1.0 / (4.0 * np.pi), "SPOT": 1.0 / (4.0 * np.pi), "AREA": 1.0 / np.pi}
LIGHT_KINDS = tuple(IRRADIANCE_PER_WATT)


def local_light(kind: str, power: float, color, position, axis, points, *, spot_size: float = np.pi,
                spot_blend: float = 0.0):
    """Direction toward a Blender light and its irradiance on a surface facing it, at world ``points``.

    Parameters
    ----------
    kind : {'SUN', 'POINT', 'SPOT', 'AREA'}
    power : float
        The light's ``energy`` (W, or W/m² = the irradiance for a sun).
    color : (3,) RGB
    position : (3,) world position of the light (ignored for a sun)
    axis : (3,) the light's world Z axis (a sun: toward the sun; spot and area lights emit along −Z)
    points : (...,3) world positions of the shading points
    spot_size, spot_blend : float
        Blender's spot cone (full angle, radians) and blend.

    Returns
    -------
    l : (...,3) float64
        Unit vectors toward the light.
    e : (...,3) float64
        Irradiance E (RGB) without the receiver's cosine: ``colour · P · k / d²`` with
        :data:`IRRADIANCE_PER_WATT` k, times (spot) the cone
        ``smoothstep((cos θ − cos(size/2)) / ((1 − cos(size/2))·blend))`` and (area)
        ``max(cos θ_e, 0)``; θ the angle from the light's −Z axis. The radius of point and spot
        lights and the size of area lights are not modelled (exact for radius 0 and small areas;
        Cycles' soft falloff of a point light of radius r gives about d²/(d² + r²) of this).
        The key-light mode of the node groups evaluates the same (``addon/nodes_common.key_light_terms``).
    """
    kind = str(kind).upper()
    if kind not in IRRADIANCE_PER_WATT:
        raise InputError(f"light kind must be one of {LIGHT_KINDS}, got {kind!r}")
    pts = np.asarray(points, dtype=np.float64)
    col = np.asarray(color, dtype=np.float64) * float(power) * IRRADIANCE_PER_WATT[kind]
    z = _unit(axis)
    if kind == "SUN":
        return np.broadcast_to(z, pts.shape).copy(), np.broadcast_to(col, pts.shape).copy()
    to = np.asarray(position, dtype=np.float64) - pts
    d2 = np.maximum(np.sum(to * to, axis=-1), 1e-8)
    l = to / np.sqrt(d2)[..., None]
    cos_e = l @ z
    fall = 1.0 / d2
    if kind == "SPOT":
        ch = np.cos(0.5 * float(spot_size))
        t = np.clip((cos_e - ch) / max((1.0 - ch) * float(spot_blend), 1e-6), 0.0, 1.0)
        fall = fall * t * t * (3.0 - 2.0 * t)
    elif kind == "AREA":
        fall = fall * np.maximum(cos_e, 0.0)
    return l, fall[..., None] * col


# ------------------------------------------------------------------ display
def to_srgb(linear) -> np.ndarray:
    """Linear Rec.709 → sRGB-encoded values in [0, 1] (Blender's "Standard" view transform)."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


# ------------------------------------------------------------------ BTF cloth
#: Largest re-packed BTF atlas (pixels) :func:`btf_grid_size` allows by default (64 MiB in float32 RGBA).
BTF_ATLAS_BUDGET = 4 * 1024 * 1024
#: Floor of the coverage that un-premultiplies the BTF colour (holes: colour and coverage are both ~0).
BTF_MIN_ALPHA = 1e-4


def btf_grid_size(n_directions: int, resolution: int, *, budget: int = BTF_ATLAS_BUDGET) -> int:
    """Default side G of the light and view grids for a BTF of ``n_directions`` stored directions.

    The G×G grid over the disk |p| ≤ 1 has about π(G−1)²/4 cells inside the
    hemisphere; G is chosen so there are as many cells as stored directions
    (at least 3), then reduced until the atlas (G²+1)·G² tiles of (R+2)²
    pixels fits ``budget``.
    """
    g = max(3, int(np.ceil(np.sqrt(4.0 * max(int(n_directions), 1) / np.pi))))
    while g > 3 and (g * g + 1) * g * g * (resolution + 2) ** 2 > budget:
        g -= 1
    return g


def hemisphere_to_grid(d) -> np.ndarray:
    """Direction(s) (...,3) in the tangent frame → disk coordinates p (...,2), |p| ≤ 1.

    ``p = (d_x, d_y) / sqrt(1 + max(d_z, 0))``: the Lambert azimuthal
    equal-area projection, scaled so the horizon is the unit circle and the
    zenith the centre (smooth there, no pole). Directions below the horizon
    are treated as z = 0 (their light is cut by the cosine anyway).
    """
    d = np.asarray(d, dtype=np.float64)
    return d[..., :2] / np.sqrt(1.0 + np.maximum(d[..., 2], 0.0))[..., None]


def grid_to_hemisphere(p) -> np.ndarray:
    """Inverse of :func:`hemisphere_to_grid` for (...,2) points; outside the disk → the horizon direction."""
    p = np.asarray(p, dtype=np.float64)
    r2 = np.sum(p * p, axis=-1)
    inside = r2 <= 1.0
    z = np.where(inside, 1.0 - r2, 0.0)
    scale = np.where(inside, np.sqrt(2.0 - np.minimum(r2, 1.0)), 1.0 / np.sqrt(np.maximum(r2, 1e-300)))
    return np.concatenate([p * scale[..., None], z[..., None]], axis=-1)


def grid_directions(g: int) -> np.ndarray:
    """(G²,3) float64: the directions of the grid nodes, node k = j·G + i at p = (−1 + 2i/(G−1), −1 + 2j/(G−1))."""
    x = -1.0 + 2.0 * np.arange(g) / (g - 1)
    px, py = np.meshgrid(x, x)  # [j, i]
    return grid_to_hemisphere(np.stack([px, py], axis=-1).reshape(-1, 2))


def grid_taps(d, g: int):
    """Bilinear taps of direction(s) (...,3) on the G×G grid: node indices (...,4) int64 and weights (...,4).

    Grid coordinate ``c = (p + 1)/2 · (G − 1)``, cell ``i0 = clamp(floor(c), 0, G − 2)``,
    ``f = c − i0``; taps (i0, j0), (i0+1, j0), (i0, j0+1), (i0+1, j0+1) with
    weights (1−f_x)(1−f_y), f_x(1−f_y), (1−f_x)f_y, f_x f_y — the order the
    node group uses.
    """
    c = (hemisphere_to_grid(d) + 1.0) * 0.5 * (g - 1)
    i0 = np.clip(np.floor(c), 0, g - 2)
    f = c - i0
    i0 = i0.astype(np.int64)
    ix, iy, fx, fy = i0[..., 0], i0[..., 1], f[..., 0], f[..., 1]
    idx = np.stack([iy * g + ix, iy * g + ix + 1, (iy + 1) * g + ix, (iy + 1) * g + ix + 1], axis=-1)
    w = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=-1)
    return idx, w


#: Weight of ``|x|²`` against the gradient energy in :func:`exact_grid_weights` (only makes the form definite).
EXACT_FIT_RIDGE = 1e-8


def exact_grid_weights(directions, g: int) -> np.ndarray:
    """(G², N) float64 A: node values ``A @ y`` whose bilinear taps give back ``y`` at the N ``directions``.

    Of all node values x with ``Σ_k w_k(d_i) x_{idx_k(d_i)} = y_i`` (the taps of
    :func:`grid_taps`) for every stored direction d_i, the one of least
    gradient energy over the grid (squared differences of neighbouring nodes,
    plus :data:`EXACT_FIT_RIDGE` · |x|²): ``x = Q⁻¹ Wᵀ (W Q⁻¹ Wᵀ)⁻¹ y``. A
    membrane through the samples: exact at the stored directions, smooth and
    without wild overshoot between them, constant for constant data. Needs
    G² ≥ N and distinct directions (an ill-posed system is solved in the
    least-squares sense).
    """
    d = np.asarray(directions, dtype=np.float64)
    n, m = len(d), g * g
    idx, w = grid_taps(d, g)
    W = np.zeros((n, m))
    np.add.at(W, (np.repeat(np.arange(n), 4), idx.ravel()), w.ravel())
    k = np.arange(m).reshape(g, g)
    pairs = np.concatenate([np.stack([k[:, :-1].ravel(), k[:, 1:].ravel()], 1),
                            np.stack([k[:-1, :].ravel(), k[1:, :].ravel()], 1)])
    D = np.zeros((len(pairs), m))
    D[np.arange(len(pairs)), pairs[:, 0]] = -1.0
    D[np.arange(len(pairs)), pairs[:, 1]] = 1.0
    q_inv = np.linalg.inv(D.T @ D + EXACT_FIT_RIDGE * np.eye(m))
    return q_inv @ W.T @ np.linalg.pinv(W @ q_inv @ W.T, rcond=1e-12)


@dataclass(frozen=True, eq=False)
class BTFCloth:
    """A BTF resampled onto regular light × view grids: what the "BTF Cloth" node group samples.

    Light and view directions in the tangent frame are mapped to the disk by
    :func:`hemisphere_to_grid`; the BTF is resampled (with
    :func:`precompute.measure.btf.sample`, the barycentric interpolation over the
    stored directions) at the nodes of a G_l×G_l light grid and a G_v×G_v
    view grid over [−1, 1]². Per pixel the nodes evaluate a bilinear blend
    over the 4 light nodes around l × a bilinear blend over the 4 view nodes
    around v = 16 image reads; both blends are continuous in the directions,
    so a slowly rotating light or camera shows no popping.

    Attributes
    ----------
    tiles : (G_v², G_l²+1, R, R, 4) float32
        ``tiles[view node, light node]``: RGB in 1/sr without cos θ_l,
        premultiplied, A = coverage. Light node G_l² (the extra column) holds
        per view node the response to a uniform unit sky,
        ``A_rgb = ∫ BTF cos θ_l dω`` (quadrature over the stored lights), and
        the coverage.
    grid_lights, grid_views : int
        G_l, G_v.

    Shading, per pixel with tile coordinate ``t = fract(uv · tiling)``:

    * ``F, α`` = the 16-tap blend at t (``"closest"`` texel or ``"linear"``
      with periodic wrap inside each image);
    * ``c = tint · (E · max(l_z, 0) · F + ambient · A_rgb)`` (premultiplied);
    * coverage α (from the view taps of the extra column); with hole
      strength s, ``α_s = 1 − s·(1 − α)``;
    * pixel = ``α_s · c / max(α, 1e-4) + (1 − α_s) · background`` — for s = 1
      exactly ``c + (1 − α) · background``.
    """

    tiles: np.ndarray
    grid_lights: int
    grid_views: int

    @property
    def resolution(self) -> int:
        return int(self.tiles.shape[2])

    @classmethod
    def from_btf(cls, btf, grid: Optional[int] = None, grid_views: Optional[int] = None) -> "BTFCloth":
        """Resample ``btf`` (:class:`precompute.measure.btf.BTF`); G defaults to :func:`btf_grid_size`."""
        from ..measure import btf as btfmod

        r = btf.resolution
        gl = int(grid) if grid is not None else btf_grid_size(len(btf.lights), r)
        gv = int(grid_views) if grid_views is not None else (
            int(grid) if grid is not None else btf_grid_size(len(btf.views), r))
        if gl < 2 or gv < 2:
            raise InputError(f"BTF grids need at least 2 nodes per side, got {gl} and {gv}")
        dl, dv = grid_directions(gl), grid_directions(gv)
        centres = (np.arange(r) + 0.5) / r
        uv = np.stack(np.meshgrid(centres, centres), axis=-1)  # (R,R,2) bottom-up rows
        uvl = np.broadcast_to(uv, (len(dl), r, r, 2))
        lights = np.asarray(btf.lights)
        up = lights[:, 2] > 0
        solid = (4.0 if btf.sphere else 2.0) * np.pi / len(lights)
        uvs = np.broadcast_to(uv, (int(up.sum()), r, r, 2))
        tiles = np.zeros((len(dv), len(dl) + 1, r, r, 4), np.float32)
        for j, v in enumerate(dv):
            tiles[j, :-1] = btfmod.sample(btf, uvl, dl[:, None, None, :], v)
            stored = btfmod.sample(btf, uvs, lights[up][:, None, None, :], v).astype(np.float64)
            amb = solid * np.einsum("l,lyxc->yxc", lights[up, 2], stored[..., :3])
            tiles[j, -1, ..., :3] = amb
            tiles[j, -1, ..., 3] = stored[..., 3].mean(axis=0)
        return cls(tiles=tiles, grid_lights=gl, grid_views=gv)

    @classmethod
    def from_brdf(cls, table, grid: Optional[int] = None, grid_views: Optional[int] = None, *,
                  sphere: bool = False, exact: bool = False) -> "BTFCloth":
        """The BRDF level of a mesh tile in the same form: its BRDF table as a BTF of 1×1-pixel images.

        A BTF image's mean over the tile is the BRDF sample of the same pair
        (thesis 6.1; ``precompute.measure.btf``: RGB premultiplied, passing rays count
        0, as in the BRDF), so the table (``Bundle.brdf``: lights (L,3),
        views (V,3), values (L,V,3), transparency (V,)) is the BTF with one
        pixel per image, RGB = the BRDF value, A = coverage = 1 − transparency
        of the view. Resampled like :meth:`from_btf`; with the near level's
        grids the light and view taps are the same, so the BRDF level shaded
        by :meth:`shade` is the tile average of the BTF model up to the
        difference between the two simulated tables (holes included: the
        pixel is ``c + (1 − α)·background`` on both levels). G defaults to
        :func:`btf_grid_size` of the table's direction counts.

        ``exact=True`` (the BRDF level of heightfield cloth, whose near level
        is no BTF): instead of resampling, the node values are fitted with
        :func:`exact_grid_weights` (separately over lights and views, the
        taps being a tensor product), so :meth:`lookup` gives back the table
        at every stored pair and blends smoothly between; the ambient column
        is the same quadrature over the stored lights. G defaults to
        ``2·btf_grid_size − 1`` (half the node spacing; the atlas of 1×1
        images stays small). Hemisphere tables only.
        """
        from ..measure import btf as btfmod

        lights = np.asarray(table.lights, dtype=np.float64)
        views = np.asarray(table.views, dtype=np.float64)
        values = np.asarray(table.values, dtype=np.float32)
        if values.shape != (len(lights), len(views), 3):
            raise InputError(f"BRDF table values must be (L={len(lights)}, V={len(views)}, 3), got {values.shape}")
        trans = getattr(table, "transparency", None)
        trans = np.zeros(len(views), np.float32) if trans is None else np.asarray(trans, dtype=np.float32)
        if exact:
            return cls._fit_brdf(lights, views, values, trans, grid, grid_views, sphere)
        images = np.empty((len(views), len(lights), 1, 1, 4), np.float32)
        images[..., :3] = values.transpose(1, 0, 2)[:, :, None, None, :]
        images[..., 3] = np.clip(1.0 - trans, 0.0, 1.0)[:, None, None, None]
        as_btf = btfmod.BTF(lights=lights, views=views, images=images, bounces=int(getattr(table, "bounces", 0)),
                            sphere=bool(sphere))
        gl = int(grid) if grid is not None else btf_grid_size(len(lights), 1)
        gv = int(grid_views) if grid_views is not None else (
            int(grid) if grid is not None else btf_grid_size(len(views), 1))
        return cls.from_btf(as_btf, gl, gv)

    @classmethod
    def _fit_brdf(cls, lights, views, values, trans, grid, grid_views, sphere) -> "BTFCloth":
        if sphere or (lights[:, 2] <= 0).any() or (views[:, 2] <= 0).any():
            raise InputError("an exact BRDF level needs a hemisphere table (all directions above the horizon)")
        gl = int(grid) if grid is not None else 2 * btf_grid_size(len(lights), 1) - 1
        gv = int(grid_views) if grid_views is not None else (
            int(grid) if grid is not None else 2 * btf_grid_size(len(views), 1) - 1)
        if gl < 2 or gv < 2:
            raise InputError(f"BRDF-level grids need at least 2 nodes per side, got {gl} and {gv}")
        if gl * gl < len(lights) or gv * gv < len(views):
            raise InputError(f"grids {gl}² and {gv}² have fewer nodes than the table's {len(lights)} lights and "
                             f"{len(views)} views")
        al, av = exact_grid_weights(lights, gl), exact_grid_weights(views, gv)
        vals = values.astype(np.float64)
        tiles = np.zeros((gv * gv, gl * gl + 1, 1, 1, 4), np.float32)
        tiles[:, :-1, 0, 0, :3] = np.einsum("jv,il,lvc->jic", av, al, vals)
        # Ambient response: the quadrature of from_btf over the stored lights, at the fitted view nodes.
        solid = 2.0 * np.pi / len(lights)
        tiles[:, -1, 0, 0, :3] = solid * np.einsum("jv,l,lvc->jc", av, lights[:, 2], vals)
        tiles[:, :, 0, 0, 3] = np.clip(av @ (1.0 - trans.astype(np.float64)), 0.0, 1.0)[:, None]
        return cls(tiles=tiles, grid_lights=gl, grid_views=gv)

    @classmethod
    def from_bundle(cls, b, grid: Optional[int] = None, grid_views: Optional[int] = None) -> "BTFCloth":
        """From a bundle's ``btf`` product (BundleError for a bundle without one or a broken atlas)."""
        from ..core.errors import BundleError

        try:
            btf = b.btf
        except (BundleError, InputError) as e:
            if str(e).startswith(str(b.path)):
                raise
            # e.g. an atlas that does not hold the manifest's views × lights (reported without the bundle)
            raise BundleError(f"{b.path}: the btf product is inconsistent ({e})") from None
        return cls.from_btf(btf, grid, grid_views)

    def atlas(self) -> np.ndarray:
        """The image the node group samples: (G_v²·(R+2), (G_l²+1)·(R+2), 4) float32, bottom-up.

        Tile (view node j, light node i) is the block of rows j·P … j·P+P−1
        and columns i·P … i·P+P−1, P = R + 2: the image with a one-texel
        periodic border (so Linear sampling wraps inside each image).
        """
        nv, nl, r = self.tiles.shape[0], self.tiles.shape[1], self.resolution
        p = r + 2
        padded = np.pad(self.tiles, ((0, 0), (0, 0), (1, 1), (1, 1), (0, 0)), mode="wrap")
        return np.ascontiguousarray(padded.transpose(0, 2, 1, 3, 4).reshape(nv * p, nl * p, 4))

    def lookup(self, uv, light, view, *, tiling: float = 1.0, interpolation: str = "closest") -> np.ndarray:
        """The 16-tap blend F (RGB, premultiplied) and coverage: (...,4) float64 at garment UVs (...,2).

        ``light`` and ``view`` are (3,) directions in the tangent frame (normalized here).
        """
        l, v = _unit(light), _unit(view)
        t = tile_coordinates(uv, tiling)
        li, lw = grid_taps(l, self.grid_lights)
        vi, vw = grid_taps(v, self.grid_views)
        rgb = 0.0
        for a in range(4):
            for c in range(4):
                w = lw[a] * vw[c]
                rgb = rgb + w * sample(self.tiles[vi[c], li[a], ..., :3].astype(np.float64), t, interpolation)
        extra = self.tiles.shape[1] - 1
        alpha = sum(vw[c] * sample(self.tiles[vi[c], extra, ..., 3:].astype(np.float64), t, interpolation)
                    for c in range(4))
        return np.concatenate([rgb, alpha], axis=-1)

    def ambient_response(self, uv, view, *, tiling: float = 1.0, interpolation: str = "closest") -> np.ndarray:
        """A_rgb (...,3) float64: radiance toward ``view`` under a uniform sky of radiance 1."""
        v = _unit(view)
        t = tile_coordinates(uv, tiling)
        vi, vw = grid_taps(v, self.grid_views)
        extra = self.tiles.shape[1] - 1
        return sum(vw[c] * sample(self.tiles[vi[c], extra, ..., :3].astype(np.float64), t, interpolation)
                   for c in range(4))

    def shade(self, uv, light, view, irradiance=(1.0, 1.0, 1.0), *, tiling: float = 1.0, strength: float = 1.0,
              tint=(1.0, 1.0, 1.0), ambient=(0.0, 0.0, 0.0), background=(0.0, 0.0, 0.0),
              interpolation: str = "closest") -> np.ndarray:
        """Pixel radiance (...,3) float64: the cloth composited over ``background`` (see the class docstring)."""
        l = _unit(light)
        fa = self.lookup(uv, light, view, tiling=tiling, interpolation=interpolation)
        amb = self.ambient_response(uv, view, tiling=tiling, interpolation=interpolation)
        e = np.asarray(irradiance, dtype=np.float64)
        c = np.asarray(tint, dtype=np.float64) * (e * max(l[2], 0.0) * fa[..., :3]
                                                  + np.asarray(ambient, dtype=np.float64) * amb)
        alpha = fa[..., 3:]
        a_s = 1.0 - float(strength) * (1.0 - alpha)
        return a_s * c / np.maximum(alpha, BTF_MIN_ALPHA) + (1.0 - a_s) * np.asarray(background, dtype=np.float64)

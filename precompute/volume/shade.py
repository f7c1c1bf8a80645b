"""Shading a knit volume on the CPU (thesis 9.2.3, 9.3.2): the twin of the "Knit Volume" material.

Per sample point (tile space, x and y replicated over the garment, z
inside the volume's box) :func:`shade` evaluates what the node group
``addon/nodes/knit_volume.py`` evaluates per pixel of a shell layer:

1. **Mip level** by footprint: λ = clamp(log2(footprint), 0, L − 1), the
   footprint in level-0 voxels per pixel; of levels ⌊λ⌋ and ⌊λ⌋ + 1 one is
   read: ⌊λ⌋ + 1 where λ − ⌊λ⌋ exceeds the dither threshold of its voxel
   column (``precompute.shading.dither_threshold``), the linear mix of both
   on average at half the reads (``level_dither=False``: the mix itself).
2. **Slice sampling**: a level's voxel fields (:func:`level_fields`) are
   read per z-slice (closest or bilinear in x and y, wrapping: the volume
   repeats) and interpolated by hand between the two slices around the
   sample's depth (Blender has no 3D textures; clamped at the top and
   bottom slice).
3. **Opacity of the layer**: a voxel's opacity α is of one voxel step in z
   (``precompute.volume.model``); a path of ``spacing`` box heights through
   a level of Z slices has ``1 − (1 − α)^(spacing·Z)``.
4. **Banks shading**, eq. 9.1 with the fibre direction g (the mixed
   direction, normalised), light ω, half vector h::

       f = (k_d · D(⟨g,ω⟩) + k_s · (1 − ⟨g,h⟩²)^(N/2)) / π
       D(c) = (√(1 − c²))^4.8 = (1 − c²)^2.4   ("banks")   or   (1 − c²)²   ("squared", the thesis's form)

   k_d (RGB), k_s and N per material id (:class:`KnitMaterials`), mixed
   per voxel like the other fields. The 1/π makes a white fibre about as
   bright as a white diffuse surface under the same light (the thesis
   worked in display units).
5. **Colour chart** (Fig. 9.8): with a chart, k_d is the chart colour of
   the stitch (⌊tile coordinate · ``volume.stitches``⌋: a tile of 1 × 2
   stitches covers two chart pixels): the loop part takes T_a
   (its own row's colour), the legs T_b (the next row's,
   ``Chart.stitch_colours``); the voxel's loop weight (1 for loop voxels,
   interpolated like every field) mixes the two.
6. **Shadows** (9.3.2): weights ``w_i = max(⟨ω, d_i⟩, 0)^4`` normalised to
   sum 1 over the S shadow directions; the light reaching the voxel is
   ``Σ w_i f_i``. A level without shadows gives 1.
7. **Ambient**: a uniform world radiance A adds ``A · k_d · 4·Ā_D · f̄``
   (Ā_D the sphere average of D, :func:`ambient_factor`; f̄ the mean
   shadow fraction over the directions): the diffuse term integrated over
   the sphere of incoming light with the shadows replaced by their mean.

:func:`shells` composites K layers of a flat patch the way EEVEE draws
them — as the meshes of ``addon/nodes/knit_shells.py`` (inside first, each
layer over what lies below) or marched inside one surface (front to back:
the same sum) — each layer read where the view ray crosses its depth. :func:`atlas` packs the level fields into the one
image the node group samples (layout in its docstring).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..shading.btf_atlas import dither_threshold
from .model import ROLE_LEG, Volume
from .shadows import shadow_weights

__all__ = ["DIFFUSE_MODES", "SHADOW_POWER", "MIN_VIEW_COS", "KnitMaterials", "VoxelShading", "ambient_factor",
           "atlas", "level_fields", "mip_level", "quantities", "shade", "shells"]

#: Diffuse forms of eq. 9.1 → exponent of (1 − ⟨g,ω⟩²): Banks' (√·)^4.8 and the thesis's squared approximation.
DIFFUSE_MODES = {"banks": 2.4, "squared": 2.0}
#: Power of ⟨ω, d_i⟩ in the shadow weights (9.3.2).
SHADOW_POWER = 4
#: Smallest |cos| of the view to the shell normal used for the layer's path length (grazing views).
MIN_VIEW_COS = 0.05
#: Field channels before the shadow groups: (g, α), (k_d, k_s), (N, loop weight, 0, 0).
BASE_CHANNELS = 12


@dataclass(frozen=True, eq=False)
class KnitMaterials:
    """Shading coefficients of eq. 9.1 per material id.

    Attributes
    ----------
    diffuse : (M,3) float64
        k_d, linear RGB.
    specular : (M,) float64
        k_s (grey).
    exponent : (M,) float64
        N, the specular exponent.
    """

    diffuse: np.ndarray
    specular: np.ndarray
    exponent: np.ndarray

    def __post_init__(self):
        kd = np.asarray(self.diffuse, dtype=np.float64).reshape(-1, 3)
        ks = np.asarray(self.specular, dtype=np.float64).reshape(-1)
        n = np.asarray(self.exponent, dtype=np.float64).reshape(-1)
        if not (len(kd) == len(ks) == len(n) >= 1):
            raise InputError(f"knit materials: {len(kd)} diffuse, {len(ks)} specular, {len(n)} exponents")
        if not (np.all(np.isfinite(kd)) and kd.min() >= 0 and ks.min() >= 0 and n.min() >= 0):
            raise InputError("knit materials: k_d, k_s and N must be finite and >= 0")
        for name, value in (("diffuse", kd), ("specular", ks), ("exponent", n)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def from_dicts(cls, materials) -> "KnitMaterials":
        """From the manifest's material dicts (``albedo``, ``specular``, ``exponent``), index = material id."""
        mats = list(materials)
        if not mats:
            raise InputError("knit materials: no materials")
        return cls([m["albedo"] for m in mats], [m["specular"] for m in mats], [m["exponent"] for m in mats])

    @classmethod
    def from_bundle(cls, b) -> "KnitMaterials":
        """The materials of bundle ``b``: its ``mesh_materials`` product, else the manifest's ``materials``.

        A bundle that names none gets one grey diffuse material (k_d 0.8, k_s 0, N 1).
        """
        if "mesh_materials" in b.products:
            return cls.from_dicts(b.products["mesh_materials"]["materials"])
        mats = b.manifest.get("materials") or []
        return cls.from_dicts(mats) if mats else cls([[0.8, 0.8, 0.8]], [0.0], [1.0])

    def fields(self, material: np.ndarray) -> np.ndarray:
        """(…,5) float32 (k_d RGB, k_s, N) of material ids ``material`` (ids past the table take the last)."""
        ids = np.clip(np.asarray(material, dtype=np.int64), 0, len(self.specular) - 1)
        table = np.concatenate([self.diffuse, self.specular[:, None], self.exponent[:, None]], axis=1)
        return table[ids].astype(np.float32)


@dataclass(frozen=True, eq=False)
class VoxelShading:
    """What :func:`shade` gives per point.

    Attributes
    ----------
    radiance : (P,3) float64
        Outgoing radiance toward the view (linear RGB), not yet multiplied by the opacity.
    opacity : (P,) float64
        Opacity of the sample's path (``spacing`` box heights, see :func:`shade`).
    level : (P,) float64
        The mip level λ read.
    """

    radiance: np.ndarray
    opacity: np.ndarray
    level: np.ndarray


def quantities(volume: Volume) -> int:
    """Number of RGBA groups per voxel in :func:`level_fields`: 3 + ⌈S/4⌉ (S shadow directions)."""
    return BASE_CHANNELS // 4 + -(-len(volume.directions) // 4)


def level_fields(volume: Volume, materials: KnitMaterials) -> tuple:
    """The per-voxel fields that are interpolated, per level: a tuple of (Z,Y,X,4Q) float32.

    Channels: 0–2 the fibre direction, 3 the opacity, 4–6 k_d, 7 k_s, 8 N,
    9 the loop weight (1 loop, 0 leg), 10–11 zero, then the shadow
    fractions of direction 0 … S − 1 (1 where the level has none), zero
    padded to a multiple of 4 (Q = :func:`quantities`).
    """
    s = len(volume.directions)
    q = quantities(volume)
    out = []
    for lv in volume.levels:
        f = np.zeros(lv.shape + (4 * q,), dtype=np.float32)
        f[..., 0:3] = lv.direction
        f[..., 3] = lv.opacity
        f[..., 4:9] = materials.fields(lv.material)
        f[..., 9] = (lv.role != ROLE_LEG).astype(np.float32)
        f[..., BASE_CHANNELS:BASE_CHANNELS + s] = 1.0 if lv.shadow is None else lv.shadow
        f.setflags(write=False)
        out.append(f)
    return tuple(out)


def ambient_factor(diffuse: str = "banks") -> float:
    """Ā_D: the average of D(⟨g,ω⟩) over ω on the sphere, ∫₀¹ (1 − c²)^p dc = √π Γ(p+1) / (2 Γ(p+3/2))."""
    p = _diffuse_power(diffuse)
    return math.sqrt(math.pi) * math.gamma(p + 1.0) / (2.0 * math.gamma(p + 1.5))


def _diffuse_power(diffuse: str) -> float:
    if diffuse not in DIFFUSE_MODES:
        raise InputError(f"diffuse must be one of {tuple(DIFFUSE_MODES)}, got {diffuse!r}")
    return DIFFUSE_MODES[diffuse]


def mip_level(volume: Volume, footprint) -> np.ndarray:
    """λ = clamp(log2(footprint), 0, L − 1) of a footprint in level-0 voxels per pixel; (…) float64."""
    fp = np.maximum(np.asarray(footprint, dtype=np.float64), 1e-30)
    return np.clip(np.log2(fp), 0.0, float(len(volume.levels) - 1))


def _sample_slices(field: np.ndarray, t: np.ndarray, depth: np.ndarray, interpolation: str) -> np.ndarray:
    """Read a (Z,Y,X,C) field at tile coordinates t (P,2) in [0,1) and depth (P,) in box heights → (P,C)."""
    z_n, y_n, x_n, _ = field.shape
    zc = np.clip(depth * z_n - 0.5, 0.0, z_n - 1.0)
    z0 = np.floor(zc).astype(np.int64)
    z1 = np.minimum(z0 + 1, z_n - 1)
    fz = (zc - z0)[:, None]
    if interpolation == "closest":
        i = np.mod(np.floor(t[:, 0] * x_n).astype(np.int64), x_n)
        j = np.mod(np.floor(t[:, 1] * y_n).astype(np.int64), y_n)
        return field[z0, j, i] * (1.0 - fz) + field[z1, j, i] * fz
    if interpolation != "linear":
        raise InputError(f"interpolation must be 'closest' or 'linear', got {interpolation!r}")
    x = t[:, 0] * x_n - 0.5
    y = t[:, 1] * y_n - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    i0, j0 = np.mod(x0.astype(np.int64), x_n), np.mod(y0.astype(np.int64), y_n)
    i1, j1 = np.mod(i0 + 1, x_n), np.mod(j0 + 1, y_n)
    out = 0.0
    for z, wz in ((z0, 1.0 - fz), (z1, fz)):
        a = field[z, j0, i0] * (1 - fx) + field[z, j0, i1] * fx
        b = field[z, j1, i0] * (1 - fx) + field[z, j1, i1] * fx
        out = out + (a * (1 - fy) + b * fy) * wz
    return out


def _rows(a, p: int, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape[-1] != 3 or a.ndim > 2 or (a.ndim == 2 and len(a) != p):
        raise InputError(f"{what} must be (3,) or ({p},3), got shape {a.shape}")
    return np.broadcast_to(a, (p, 3))


def _unit_rows(a, p: int, what: str) -> np.ndarray:
    a = _rows(a, p, what)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    if not np.all(n > 0):
        raise InputError(f"{what} must be non-zero directions")
    return a / n


def _normalised(v: np.ndarray) -> np.ndarray:
    """Rows of v over their length, zero rows stay zero (as Blender's Normalize)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 0, v / np.where(n > 0, n, 1.0), 0.0)


def shade(volume: Volume, points, light, view, chart=None, *, materials: KnitMaterials | None = None,
          irradiance=1.0, ambient=0.0, diffuse: str = "banks", footprint=1.0, spacing=None,
          interpolation: str = "linear", fields: tuple | None = None, level_dither: bool = True) -> VoxelShading:
    """Shade sample points of a knit volume (eq. 9.1, charts, shadows, mips; see the module notes).

    Parameters
    ----------
    volume : Volume
    points : (P,3) float
        Tile-space points: x, y anywhere (the volume repeats; ⌊(p − bounds[0]) / size ·
        stitches⌋ is the stitch, column and row, whose chart pixel colours it), z inside
        the box (clamped to the top and bottom slice).
    light, view : (3,) or (P,3) float
        Directions toward the light and toward the viewer, tile frame.
    chart : precompute.volume.model.Chart, optional
        Stitch colour chart; default the volume's own (``volume.chart``, may be None).
    materials : KnitMaterials, optional
        k_d, k_s, N per material id; default one grey diffuse material.
    irradiance : float or (3,) or (P,3)
        Light irradiance E (RGB) on a surface facing it.
    ambient : float or (3,)
        Uniform world radiance.
    diffuse : {'banks', 'squared'}
        The diffuse term: (√(1 − c²))^4.8 or the thesis's (1 − c²)².
    footprint : float or (P,)
        Pixel footprint in level-0 voxels (≤ 1: level 0).
    spacing : float or (P,), optional
        Path length of the sample in box heights (a shell layer: 1 / (K · |cos θ_view|));
        default one level-0 voxel step, 1 / Z₀.
    interpolation : {'linear', 'closest'}
        Reads inside a slice (z is always linear between slices).
    fields : tuple, optional
        Ready :func:`level_fields` of ``volume`` and ``materials`` (saves rebuilding them).
    level_dither : bool
        Read one of the two levels around λ, dithered per voxel column of the coarser (what the
        material does); False: mix both by λ − ⌊λ⌋.

    Returns
    -------
    VoxelShading
    """
    materials = materials if materials is not None else KnitMaterials([[0.8, 0.8, 0.8]], [0.0], [1.0])
    chart = chart if chart is not None else volume.chart
    fields = fields if fields is not None else level_fields(volume, materials)
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"points must be (P,3), got shape {pts.shape}")
    p = len(pts)
    l_dir, v_dir = _unit_rows(light, p, "light"), _unit_rows(view, p, "view")
    e = _rows(irradiance, p, "irradiance")
    power = _diffuse_power(diffuse)
    s = (pts - volume.bounds[0]) / volume.size
    t = s[:, :2] - np.floor(s[:, :2])
    stitch = np.floor(s[:, :2] * np.asarray(volume.stitches, dtype=np.float64))  # (column, row) of the garment
    depth = s[:, 2]
    spacing = np.broadcast_to(np.asarray(1.0 / volume.shape[0] if spacing is None else spacing, dtype=np.float64),
                              (p,))
    lam = np.broadcast_to(mip_level(volume, footprint), (p,))
    k0 = np.floor(lam).astype(np.int64)
    k1 = np.minimum(k0 + 1, len(fields) - 1)
    fk = (lam - k0)[:, None]
    if level_dither:  # level k1 where its weight exceeds the threshold of its voxel column: one level read
        xs, ys = (np.array([fl.shape[axis] for fl in fields]) for axis in (2, 1))
        k0 = np.where(fk[:, 0] > dither_threshold(t, xs[k1], ys[k1]), k1, k0)
        fk = np.zeros_like(fk)
    f = np.zeros((p, fields[0].shape[-1]))
    alpha = np.zeros(p)
    for k in np.unique(np.concatenate([k0, k1])):
        w = np.where(k0 == k, 1.0 - fk[:, 0], 0.0) + np.where(k1 == k, fk[:, 0], 0.0)
        rows = w > 0
        if not rows.any():
            continue
        fr = _sample_slices(fields[k], t[rows], depth[rows], interpolation)
        f[rows] += fr * w[rows, None]
        a_k = 1.0 - np.maximum(1.0 - fr[:, 3], 0.0) ** (spacing[rows] * fields[k].shape[0])
        alpha[rows] += a_k * w[rows]
    g = _normalised(f[:, 0:3])
    kd, ks, n_exp, loop = f[:, 4:7], f[:, 7], f[:, 8], f[:, 9:10]
    if chart is not None:
        row, col = stitch[:, 1].astype(np.int64), stitch[:, 0].astype(np.int64)
        t_a = chart.stitch_colours(row, col, np.zeros(p, dtype=np.int64))
        t_b = chart.stitch_colours(row, col, np.full(p, ROLE_LEG))
        kd = loop * t_a + (1.0 - loop) * t_b
    c = np.sum(g * l_dir, axis=-1)
    dterm = np.maximum(1.0 - c * c, 0.0) ** power
    h = _normalised(l_dir + v_dir)
    sh = np.sum(g * h, axis=-1)
    sterm = np.maximum(1.0 - sh * sh, 0.0) ** (0.5 * n_exp)
    shadow_f = f[:, BASE_CHANNELS:BASE_CHANNELS + len(volume.directions)]
    light_in = np.sum(shadow_weights(l_dir, volume.directions, SHADOW_POWER) * shadow_f, axis=-1)
    direct = e * (light_in / np.pi)[:, None] * (kd * dterm[:, None] + (ks * sterm)[:, None])
    amb = (np.broadcast_to(np.asarray(ambient, dtype=np.float64), (3,)) * kd
           * (4.0 * ambient_factor(diffuse) * shadow_f.mean(axis=-1))[:, None])
    return VoxelShading(direct + amb, np.clip(alpha, 0.0, 1.0), np.asarray(lam, dtype=np.float64))


def shells(volume: Volume, uv, light, view, *, layers: int, steps: int = 1, tiling=1.0, height=0.0,
           normal=(0.0, 0.0, 1.0), **options):
    """The K = ``layers`` × ``steps`` layers of a flat patch, composited as EEVEE draws the Knit Volume material.

    Parameters
    ----------
    volume : Volume
    uv : (…,2) float
        Garment UVs of the pixels where the view ray crosses the middle of the volume; the tile
        repeats ``tiling`` times per UV unit (one number or (x, y)).
    light, view : (3,) float
        Tile-frame directions (the patch's tangent frame).
    layers : int
        Drawn surfaces (the Knit Shells modifier's Layers).
    steps : int
        Layers marched per surface (the material's; 1: the thesis's shells, one layer per mesh).
        Layer ℓ of K samples depth (ℓ + 0.5) / K with path length 1 / (K · max(|⟨view, normal⟩|,
        MIN_VIEW_COS)), at the UV where the view ray crosses that depth: shifted by
        ``(depth − ½) · height · (v_x, v_y) / max(v_z, MIN_VIEW_COS)``.
    height : float or (2,) float
        The volume's thickness in UV units (thickness / UV scale per axis); 0: no parallax.
    normal : (3,) float
        The patch normal in the tile frame (+z).
    **options
        Passed to :func:`shade` (chart, materials, irradiance, ambient, diffuse, footprint, interpolation).

    Returns
    -------
    colour : (…,3) float64
        Radiance over a black background (premultiplied).
    coverage : (…) float64
        1 − the transmittance of all layers.
    """
    k = int(layers) * int(steps)
    if int(layers) < 1 or int(steps) < 1:
        raise InputError(f"layers and steps must be >= 1, got {layers!r}, {steps!r}")
    uv = np.asarray(uv, dtype=np.float64)
    shape = uv.shape[:-1]
    uv = uv.reshape(-1, 2)
    tiling = np.broadcast_to(np.asarray(tiling, dtype=np.float64), (2,))
    v = _unit_rows(view, 1, "view")[0]
    cos_v = abs(float(np.dot(v, _unit_rows(normal, 1, "normal")[0])))
    spacing = 1.0 / (k * max(cos_v, MIN_VIEW_COS))
    shift = np.broadcast_to(np.asarray(height, dtype=np.float64), (2,)) * v[:2] / max(float(v[2]), MIN_VIEW_COS)
    materials = options.pop("materials", None) or KnitMaterials([[0.8, 0.8, 0.8]], [0.0], [1.0])
    fields = options.pop("fields", None) or level_fields(volume, materials)
    colour = np.zeros((len(uv), 3))
    clear = np.ones(len(uv))
    for layer in range(k):  # inside first, each layer over those below
        depth = (layer + 0.5) / k
        xy = volume.bounds[0, :2] + (uv + (depth - 0.5) * shift) * tiling * volume.size[:2]
        pts = np.column_stack([xy, np.full(len(uv), volume.bounds[0, 2] + depth * volume.size[2])])
        r = shade(volume, pts, light, view, materials=materials, fields=fields, spacing=spacing, **options)
        colour = r.opacity[:, None] * r.radiance + (1.0 - r.opacity[:, None]) * colour
        clear *= 1.0 - r.opacity
    return colour.reshape(shape + (3,)), (1.0 - clear).reshape(shape)


def atlas(fields: tuple):
    """Pack :func:`level_fields` into the one image the node group samples, and its level table.

    Layout: level k (Z×Y×X, Q RGBA groups) is a block of Q rows of Z slice
    tiles, each tile (Y+2)×(X+2) texels with a one-texel periodic border (so
    bilinear reads wrap); blocks stacked bottom-up, level 0 first. Group q of
    slice z of level k, voxel (j, i), is the texel at column ``z·(X+2) + 1 + i``,
    row ``o_k + q·(Y+2) + 1 + j`` (rows bottom-up, as Blender images), with
    ``o_k = Σ_{m<k} Q·(Y_m+2)``.

    Returns
    -------
    image : (H,W,4) float32
        H = Σ_k Q·(Y_k+2), W = max_k Z_k·(X_k+2).
    table : (1,L,4) float32
        Per level (o_k, X_k, Y_k, Z_k): what the nodes read to find a level.
    """
    q = fields[0].shape[-1] // 4
    heights = [q * (f.shape[1] + 2) for f in fields]
    width = max(f.shape[0] * (f.shape[2] + 2) for f in fields)
    image = np.zeros((sum(heights), width, 4), dtype=np.float32)
    table = np.zeros((1, len(fields), 4), dtype=np.float32)
    offset = 0
    for k, f in enumerate(fields):
        z_n, y_n, x_n, _ = f.shape
        padded = np.pad(f, ((0, 0), (1, 1), (1, 1), (0, 0)), mode="wrap")  # (Z, Y+2, X+2, 4Q)
        tiles = padded.reshape(z_n, y_n + 2, x_n + 2, q, 4).transpose(3, 1, 0, 2, 4)  # (Q, Y+2, Z, X+2, 4)
        image[offset:offset + heights[k], :z_n * (x_n + 2)] = tiles.reshape(heights[k], z_n * (x_n + 2), 4)
        table[0, k] = (offset, x_n, y_n, z_n)
        offset += heights[k]
    return image, table

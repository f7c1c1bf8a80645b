"""The knitwear silhouette check (thesis Figs. 9.10 and 10.14): a sleeve seen at grazing angles.

Chapter 9 draws a knit volume as K concentric shell layers; at a
silhouette the layers are parallel to the view and the viewer "can see
between layers" (Fig. 9.10). Chapter 10's planes cut the volume instead,
so the silhouette is the volume's own (Fig. 10.14). To measure this, a
sleeve — an open cylinder carrying a volume of thickness t along its
normals — is rendered by a method and compared with the ground truth: a
CPU ray march of the same volume in the *exact* cylindrical shell
(:func:`cylinder_mapping`, no prisms, no layers).

:func:`see_through` counts, inside the reference's silhouette, the pixels
where a method shows background the reference does not (its coverage far
below the reference's): the fraction of background seen through.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..shading.btf_atlas import dither_threshold
from .reference import sample_trilinear

__all__ = ["Sleeve", "sleeve_mesh", "cylinder_mapping", "ortho_rays", "shell_coverage", "SeeThrough", "see_through",
           "MIN_VIEW_COS"]

#: The shells' view-angle compensation: a layer's path length is 1 / (K · max(|cos θ_view|, MIN_VIEW_COS))
#: box heights (``precompute.volume.shade.shells``, the Knit Volume material).
MIN_VIEW_COS = 0.05


@dataclass(frozen=True)
class Sleeve:
    """An open cylinder along x carrying a volume texture.

    Attributes
    ----------
    radius : float
        Radius of the garment surface (the volume's base, w = 0).
    length : float
        Extent along x, centred on the origin.
    thickness : float
        Height of the volume above the surface (w = 1 at radius + thickness).
    tiling : (float, float)
        Volume repetitions per UV unit: U runs 0 → 1 along x, V once around (from the seam at −y).
    segments, rings : int
        Mesh resolution around and along.
    """

    radius: float = 0.5
    length: float = 1.6
    thickness: float = 0.07
    tiling: tuple = (8.0, 10.0)
    segments: int = 96
    rings: int = 8

    def __post_init__(self):
        if min(self.radius, self.length, self.thickness) <= 0 or self.segments < 3 or self.rings < 1:
            raise InputError(f"a sleeve needs positive sizes, >= 3 segments and >= 1 ring: {self}")


def sleeve_mesh(sleeve: Sleeve) -> dict:
    """The sleeve as a triangle mesh with exact radial normals and per-corner UVs.

    Returns
    -------
    dict
        ``vertices`` (V, 3) float64, ``faces`` (F, 3) int64 (counter-clockwise seen from outside),
        ``normals`` (V, 3) float64 unit radial, ``uvs`` (F, 3, 2) float64 (U along x, V around; the seam
        at angle π, i.e. −y, where V jumps from 1 to 0).
    """
    n, m = int(sleeve.segments), int(sleeve.rings)
    i, j = np.meshgrid(np.arange(m + 1), np.arange(n), indexing="ij")           # ring, segment
    theta = np.pi + 2 * np.pi * j / n
    x = -0.5 * sleeve.length + sleeve.length * i / m
    normals = np.stack([np.zeros_like(theta), np.cos(theta), np.sin(theta)], -1).reshape(-1, 3)
    vertices = np.column_stack([x.ravel(), sleeve.radius * normals[:, 1], sleeve.radius * normals[:, 2]])
    ii, jj = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    jn = (jj + 1) % n
    a, b, c, d = ii * n + jj, (ii + 1) * n + jj, (ii + 1) * n + jn, ii * n + jn
    # Corner (ring, segment) of each triangle; the next segment of the last column sits at V = 1.
    corners = np.concatenate([np.stack([np.stack([ii, jj], -1), np.stack([ii, jj + 1], -1),
                                        np.stack([ii + 1, jj + 1], -1)], 1),
                              np.stack([np.stack([ii, jj], -1), np.stack([ii + 1, jj + 1], -1),
                                        np.stack([ii + 1, jj], -1)], 1)])
    faces = np.concatenate([np.stack([a, d, c], 1), np.stack([a, c, b], 1)])
    uvs = np.stack([corners[..., 0] / m, corners[..., 1] / n], -1).astype(np.float64)
    return {"vertices": vertices, "faces": faces.astype(np.int64), "normals": normals, "uvs": uvs}


def cylinder_mapping(sleeve: Sleeve):
    """Exact volume coordinates in the sleeve's shell: world points → (uvw (N,3), inside (N,) bool).

    u = U · tiling_u with U = (x + length/2) / length; v = V · tiling_v with V the angle around x from −y
    over 2π; w = (r − radius) / thickness; inside where |x| ≤ length/2 and 0 ≤ w ≤ 1.
    """
    r0, t, half = float(sleeve.radius), float(sleeve.thickness), 0.5 * float(sleeve.length)
    tu, tv = (float(s) for s in sleeve.tiling)

    def mapping(points):
        p = np.asarray(points, dtype=np.float64)
        r = np.hypot(p[:, 1], p[:, 2])
        angle = np.mod(np.arctan2(p[:, 2], p[:, 1]) - np.pi, 2 * np.pi) / (2 * np.pi)
        uvw = np.stack([(p[:, 0] + half) / (2 * half) * tu, angle * tv, (r - r0) / t], axis=1)
        inside = (np.abs(p[:, 0]) <= half) & (uvw[:, 2] >= 0.0) & (uvw[:, 2] <= 1.0)
        return uvw, inside

    return mapping


def ortho_rays(centre, forward, up, half: float, size: int, back: float) -> tuple:
    """Pixel-centre rays of an orthographic view, bottom row first (as the GPU reads a framebuffer).

    Parameters
    ----------
    centre : (3,) float
        World point at the image centre.
    forward, up : (3,) float
        View direction and the image's up (made orthogonal to ``forward``).
    half : float
        Half the image's width and height in world units.
    size : int
        Pixels per side.
    back : float
        Distance behind ``centre`` (toward the viewer) where the rays start.

    Returns
    -------
    origins : ndarray, shape (size², 3)
    direction : ndarray, shape (3,)
    """
    f = np.asarray(forward, dtype=np.float64)
    f = f / np.linalg.norm(f)
    u = np.asarray(up, dtype=np.float64)
    u = u - (u @ f) * f
    u = u / np.linalg.norm(u)
    right = np.cross(f, u)
    s = ((np.arange(size) + 0.5) / size * 2 - 1) * half
    sy, sx = np.meshgrid(s, s, indexing="ij")
    origins = np.asarray(centre, dtype=np.float64) - back * f + sx.reshape(-1, 1) * right + sy.reshape(-1, 1) * u
    return origins, f


def shell_coverage(levels, sleeve: Sleeve, origins, direction, layers: int, *, compensate: bool = True,
                   closest: bool = True, lam: float = 0.0, level_dither: bool = True) -> np.ndarray:
    """Coverage of K concentric shell layers on the exact cylinder (thesis 9.2.2), per ray.

    Layer ℓ is the cylinder of radius ``radius + (ℓ + ½)/K · thickness`` showing the volume's slice at
    w = (ℓ + ½)/K; a ray meets it at most twice. At each hit the layer lets through
    ``(1 − α)^(Z · spacing)``, spacing = 1/K box heights — divided by max(|cos θ_view|, MIN_VIEW_COS)
    with ``compensate`` (what the Knit Volume material does), not divided in the thesis's scheme,
    where a layer blends with the voxel's opacity. Coverage does not depend on the drawing order.

    Parameters
    ----------
    levels : sequence of ndarray, each (Z_k, Y_k, X_k, 4)
        The volume's mip levels, level 0 first (straight alpha, opacity of one step of the level).
    sleeve : Sleeve
    origins : ndarray, shape (R, 3)
    direction : array_like, shape (3,)
        Unit direction of the parallel rays.
    layers : int
    compensate : bool
    closest : bool
        Read each slice at the nearest texel in u, v (the material's 'Closest'), linear in w.
    lam : float
        Mip level λ of the material's footprint.
    level_dither : bool
        Read one of levels ⌊λ⌋, ⌊λ⌋ + 1 per hit: the coarser where λ − ⌊λ⌋ exceeds the dither threshold
        of its voxel column (``precompute.shading.btf_atlas.dither_threshold``, what the material does);
        False: mix the two levels' layer opacities by λ − ⌊λ⌋.

    Returns
    -------
    ndarray, shape (R,), float64
    """
    k = int(layers)
    if k < 1:
        raise InputError(f"layers must be >= 1, got {layers!r}")
    lam = min(max(float(lam), 0.0), len(levels) - 1.0)
    k0 = int(np.floor(lam))
    k1 = min(k0 + 1, len(levels) - 1)
    frac = lam - k0
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    mapping = cylinder_mapping(sleeve)
    clear = np.ones(len(o))
    qa = d[1] ** 2 + d[2] ** 2
    qb = 2 * (o[:, 1] * d[1] + o[:, 2] * d[2])
    qc0 = o[:, 1] ** 2 + o[:, 2] ** 2
    for layer in range(k):
        depth = (layer + 0.5) / k
        rho = sleeve.radius + depth * sleeve.thickness
        disc = qb * qb - 4 * qa * (qc0 - rho * rho)
        hit = disc > 0
        root = np.sqrt(np.where(hit, disc, 0.0))
        for sign in (-1.0, 1.0):
            p = o + ((-qb + sign * root) / (2 * qa))[:, None] * d
            ok = hit & (np.abs(p[:, 0]) <= 0.5 * sleeve.length)
            cos = np.abs(p[:, 1] * d[1] + p[:, 2] * d[2]) / rho
            spacing = 1.0 / (k * np.maximum(cos, MIN_VIEW_COS)) if compensate else np.full(len(o), 1.0 / k)
            uv = mapping(p)[0][:, :2]
            if k1 == k0:
                weights = {k0: 1.0}
            elif level_dither:
                _, y1, x1, _ = levels[k1].shape
                coarser = frac > dither_threshold(np.mod(uv, 1.0), x1, y1)
                weights = {k0: ~coarser, k1: coarser}
            else:
                weights = {k0: 1.0 - frac, k1: frac}
            alpha = np.zeros(len(o))
            for level, weight in weights.items():
                z, y, x, _ = levels[level].shape
                c = (np.floor(uv * (x, y)) + 0.5) / (x, y) if closest else uv
                a = sample_trilinear(levels[level], np.column_stack([c, np.full(len(o), depth)]))[:, 3]
                alpha += weight * (1.0 - np.power(np.clip(1.0 - a, 0.0, 1.0), z * spacing))
            clear *= np.where(ok, 1.0 - alpha, 1.0)
    return 1.0 - clear


@dataclass(frozen=True)
class SeeThrough:
    """How much background a method shows inside the reference's silhouette.

    Attributes
    ----------
    fraction : float
        Share of the silhouette's pixels where the method's coverage is below the reference's by more
        than the margin (background seen through that the volume does not let through).
    pixels : int
        Pixels inside the silhouette (reference coverage above its threshold).
    mean_alpha_error : float
        Mean |coverage − reference coverage| over those pixels.
    mask : ndarray, shape (H, W), bool
        The see-through pixels.
    """

    fraction: float
    pixels: int
    mean_alpha_error: float
    mask: np.ndarray


def see_through(alpha: np.ndarray, reference: np.ndarray, *, silhouette: float = 0.5,
                margin: float = 0.25) -> SeeThrough:
    """Compare a method's coverage with the reference's inside the reference's silhouette.

    Parameters
    ----------
    alpha, reference : ndarray, shape (H, W), float
        Coverage (1 − transmittance) per pixel of the method and of the ray-marched reference.
    silhouette : float
        Reference coverage above which a pixel is inside the silhouette.
    margin : float
        A pixel is seen through where ``alpha < reference − margin``.
    """
    a, r = np.asarray(alpha, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    if a.shape != r.shape:
        raise InputError(f"coverage images differ in shape: {a.shape} vs {r.shape}")
    inside = r > silhouette
    count = int(inside.sum())
    if count == 0:
        raise InputError("the reference covers no pixel: nothing to compare at this view")
    mask = inside & (a < r - margin)
    return SeeThrough(float(mask.sum() / count), count, float(np.abs(a - r)[inside].mean()), mask)

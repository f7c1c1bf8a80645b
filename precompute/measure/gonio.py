"""BRDF of a heightfield from its precomputed visibility (thesis 6.5).

A BRDF sample f(l, v) of the macro surface is the radiance the tile sends
toward v, averaged over what an orthographic viewer along v sees of one
period, divided by the irradiance the light puts on the macro surface:

    f(l, v) = Σ_p m(p, v) L(p, v) ⟨n_p, v⟩⁺ / n_p,z  /  (T · v_z · l_z)     (irradiance 1)

where the sum runs over the T texels, ⟨n_p, v⟩/n_p,z is the projected area
of a texel's surface element seen from v relative to its footprint, and the
masking m(p, v) comes from the same shadow structure as the shadows, with
the view direction in place of the light (no geometry needed, as the thesis
notes). Approximate shadowing and masking are rescaled per direction so the
lit and the seen surface project exactly onto the footprint (see
:func:`_consistent`), which keeps the BRDF energy conserving. L(p, v) is the transport of :mod:`precompute.transport` with or
without the scattering term. A flat Lambertian tile gives exactly albedo/π. The BRDF is
in 1/sr without the cosine of the light direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress, report
from ..transport import Transport, heightfield_lookup
from ..visibility import heightfield_scene
from ..visibility.shadows import ellipses as shadows

SHADOW_MODES = ("interpolated", "ellipse", "rays")


@dataclass(frozen=True)
class BRDFTable:
    """Tabulated BRDF samples of a tile.

    Attributes
    ----------
    lights : (L,3) float64
        Directions toward the light (upper hemisphere).
    views : (V,3) float64
        Directions toward the viewer.
    values : (L,V,3) float32
        BRDF with the scattering term (all simulated bounces), 1/sr, the
        cosine of the light direction not included.
    direct : (L,V,3) float32
        The same without the scattering term (direct light, shadowing and
        masking only).
    transparency : (V,) float32
        Fraction of light passing straight through per view (0 for a
        heightfield, which has no holes).
    bounces : int
    """

    lights: np.ndarray
    views: np.ndarray
    values: np.ndarray
    direct: np.ndarray
    transparency: np.ndarray
    bounces: int


def _visibility_factor(vis, directions, mode, ell, dset, scene):
    """(K,T) visibility of each texel toward each of K directions."""
    if mode == "interpolated":
        return shadows.interpolated_many(vis, directions, dset).reshape(len(directions), -1)
    if mode == "ellipse":
        return np.stack([ell.test(d) for d in directions]).reshape(len(directions), -1).astype(np.float32)
    return np.stack([shadows.ray_traced(vis, d, scene) for d in directions]).reshape(len(directions), -1)


def _consistent(factor: np.ndarray, normals: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Scale approximate visibility so the lit (or seen) projected area is exact.

    For a heightfield, the surface a distant light reaches (or an
    orthographic viewer sees) projects exactly onto the tile's footprint:
    Σ_p V(p, d) ⟨n_p, d⟩⁺ / n_p,z = T d_z. Interpolated or ellipse shadows
    only approximate V; rescaling each direction's factors to meet this
    identity keeps the simulated BRDF energy-conserving (no more light
    leaves than arrives), most visibly at grazing angles. Exact (ray
    traced) visibility already meets it up to discretization.

    Parameters
    ----------
    factor : (K,T) float
        Visibility of each texel toward each of K directions.
    normals : (T,3) float
    dirs : (K,3) float

    Returns
    -------
    (K,T) float32
    """
    proj = np.clip(dirs @ normals.T, 0.0, None) / normals[:, 2][None]  # (K,T)
    got = (factor * proj).sum(axis=1)
    want = normals.shape[0] * dirs[:, 2]
    scale = np.where(got > 0, want / np.maximum(got, 1e-30), 1.0)
    return (factor * scale[:, None]).astype(np.float32)


def heightfield_brdf(
    vis,
    brdf,
    lights,
    views,
    *,
    bounces: int = 2,
    shadowing: str = "interpolated",
    environment=None,
    progress: Progress = None,
) -> BRDFTable:
    """Simulate BRDF samples of a heightfield tile.

    Parameters
    ----------
    vis : HeightfieldVisibility
    brdf : MicroBRDF
        Micro BRDF, same resolution as ``vis``.
    lights, views : (L,3), (V,3) float
        Light and view directions (z > 0).
    bounces : int
        Scattering bounces in ``values`` (``direct`` has none).
    shadowing : {"interpolated", "ellipse", "rays"}
        Structure used for both shadowing (light) and masking (view).
    environment : (3,) float, optional
        Radiance of escaped rays (adds sky light reflected by the tile; 0 for
        a pure BRDF).

    Returns
    -------
    BRDFTable
    """
    if shadowing not in SHADOW_MODES:
        raise InputError(f"unknown shadowing {shadowing!r}; use one of {', '.join(SHADOW_MODES)}")
    l = np.asarray(lights, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(views, dtype=np.float64).reshape(-1, 3)
    l = l / np.linalg.norm(l, axis=1, keepdims=True)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    if np.any(l[:, 2] <= 0) or np.any(v[:, 2] <= 0):
        raise InputError("BRDF light and view directions must lie above the surface (z > 0)")
    dset = vis.direction_set
    ell = shadows.ellipses(vis) if shadowing == "ellipse" else None
    scene = None
    if shadowing == "rays":
        scene = heightfield_scene(vis.height, vis.extent, vis.periodic)
    table = heightfield_lookup(vis)
    tr = Transport(table, brdf)
    n = table.normals.astype(np.float64)
    # Masking × projected area per texel and view, normalized by T·v_z.
    mask = _consistent(_visibility_factor(vis, v, shadowing, ell, dset, scene), n, v)  # (V,T)
    proj = np.clip(v @ n.T, 0.0, None) / n[:, 2][None]  # (V,T)
    weight = mask * proj / (table.n_texels * v[:, 2:3])  # (V,T)
    shade = _consistent(_visibility_factor(vis, l, shadowing, ell, dset, scene), n, l)  # (L,T)
    values = np.zeros((len(l), len(v), 3), np.float32)
    direct = np.zeros_like(values)
    for i, li in enumerate(l):
        res = tr.run(li, None, views=v, bounces=bounces, light_visibility=shade[i],
                     environment=environment)
        for j, r in enumerate(res):
            d = r.direct.reshape(-1, 3)
            tot = r.total.reshape(-1, 3)
            direct[i, j] = weight[j] @ d / li[2]
            values[i, j] = weight[j] @ tot / li[2]
        report(progress, (i + 1) / len(l), f"BRDF light {i + 1}/{len(l)}")
    return BRDFTable(
        lights=l, views=v, values=values, direct=direct,
        transparency=np.zeros(len(v), np.float32), bounces=int(bounces),
    )

"""Shadows toward distant lights at the samples of any surface (thesis 6.3 (a), 7.2).

One code path for every :class:`~precompute.surfaces.Surface` kind
(heightfield texels, atlas texels, vertex-table entries):

* :func:`ray_traced_shadows` — exact: one real ray per sample toward the
  light;
* :func:`interpolated_escapes` — smooth: the three set directions around
  the light (direction-set triangulation) and their barycentric weights; a
  stored ray that escaped counts as lit, one not traced (below the tangent
  plane) as shadowed;
* :func:`interpolated_shadows` — that interpolation over the whole sphere
  of the visibility's directions (general geometry: light from below the
  macro surface matters for BSDFs). Heightfields interpolate over the upper
  hemisphere only (:func:`~precompute.visibility.shadows.ellipses.interpolated_many`).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ...core.errors import InputError
from ...core.raycast import TileScene
from ... import directions as dirmod
from ...surfaces import Surface
from ..scenes import MAX_REENTRIES, surface_scene

__all__ = ["interpolated_escapes", "interpolated_shadows", "light_direction", "ray_traced_shadows"]


def light_direction(light) -> np.ndarray:
    """(3,) float64 unit direction toward a light; :class:`InputError` for anything else."""
    l = np.asarray(light, dtype=np.float64).reshape(-1)
    if l.shape != (3,) or not np.all(np.isfinite(l)) or np.linalg.norm(l) < 1e-12:
        raise InputError("light direction must be three finite numbers, not all zero")
    return l / np.linalg.norm(l)


def ray_traced_shadows(surface: Surface, light, *, scene: Optional[TileScene] = None,
                       max_reentries: Optional[int] = None) -> np.ndarray:
    """Exact shadows for one distant light: one ray per sample.

    Rays are traced the way the surface's visibility is: a heightfield's
    rays share the light direction (the tracer of its visibility textures,
    :meth:`TileScene.trace_direction`), a mesh surface's go through
    :meth:`TileScene.trace`; so exact and stored shadows of a sample agree.

    Parameters
    ----------
    surface : Surface
    light : (3,) float
        Direction toward the light (any length > 0).
    scene : TileScene, optional
        A prebuilt :func:`surface_scene` of ``surface``.
    max_reentries : int, optional
        Cap on re-entries of periodic rays; default the scene's own for a
        heightfield, :data:`~precompute.visibility.scenes.MAX_REENTRIES` for
        mesh surfaces.

    Returns
    -------
    (T,) float32
        1 lit, 0 shadowed; samples facing away from the light (n·l ≤ 0) and
        non-samples are 0.
    """
    l = light_direction(light)
    if scene is None:
        scene = surface_scene(surface)
    facing = (surface.normals.astype(np.float64) @ l > 0) & surface.valid
    out = np.zeros(surface.n_samples, np.float32)
    idx = np.flatnonzero(facing)
    if len(idx) == 0:
        return out
    origins = surface.origins()[idx]
    if surface.kind == "heightfield":
        hit, _, _ = scene.trace_direction(origins.astype(np.float32), l, max_reentries)
    else:
        reentries = MAX_REENTRIES if max_reentries is None else max_reentries
        hit = scene.trace(origins, np.broadcast_to(l, (len(idx), 3)), max_reentries=reentries).hit
    out[idx] = (~hit).astype(np.float32)
    return out


def interpolated_escapes(escaped: np.ndarray, direction_set, lights) -> np.ndarray:
    """Escaped rays interpolated toward lights over a direction triangulation.

    Parameters
    ----------
    escaped : (K,...) bool
        Per direction of ``direction_set`` and sample: the ray escaped.
    direction_set : DirectionSet
        The K directions with their triangulation.
    lights : (L,3) float
        Directions toward the lights.

    Returns
    -------
    (L,...) float32 in [0, 1]
        Σ over the three set directions around each light of barycentric
        weight × escaped.
    """
    idx, w = direction_set.lookup(lights)  # (L,3), float64 weights
    k = len(escaped)
    esc = np.asarray(escaped).reshape(k, -1)
    out = np.einsum("lk,lkt->lt", w, esc[idx].astype(np.float32))
    return out.astype(np.float32).reshape((len(idx),) + np.shape(escaped)[1:])


def interpolated_shadows(vis, light) -> np.ndarray:
    """Smooth visibility toward a light from the stored rays over the whole sphere.

    Parameters
    ----------
    vis : SurfaceVisibility or HeightfieldVisibility
        Anything with ``directions`` (N,3), ``escaped`` (N,…) and
        ``direction_set``.
    light : (3,) or (L,3) float

    Returns
    -------
    (…) or (L,…) float32 in [0, 1]
        The sample shape of ``escaped`` after its direction axis.
    """
    l = np.asarray(light, dtype=np.float64)
    one = l.ndim == 1
    dset = vis.direction_set
    if dset is None or len(dset) != len(vis.directions):
        dset = dirmod.from_vectors(vis.directions, domain="sphere")
    out = interpolated_escapes(vis.escaped, dset, l.reshape(-1, 3))
    return out[0] if one else out

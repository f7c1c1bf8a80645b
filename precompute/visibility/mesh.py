"""Visibility of general micro geometry: rays from every surface sample (thesis 7.2, 7.3).

For every sample of a :class:`~precompute.surfaces.Surface` (atlas texel,
vertex-table entry, or heightfield texel) and every direction d_i of a direction set, the ray from
the sample (lifted by ``surface.lift`` along its normal) is traced with
embreex through a :class:`~precompute.core.raycast.TileScene` by the same
:func:`~precompute.visibility.trace.trace_visibility` as heightfields. Periodic tiles are
replicated 3×3 and rays re-enter through the opposite side, at most
``max_reentries`` times (50, as the thesis's 9.3.1); a ray still inside the
geometry after that counts as escaped (it runs along a horizontal channel of
the pattern). Rays at or below the sample's tangent plane (d_i·n ≤ 0) are not
traced: they are blocked by the sample's own surface, as for heightfields.

The scene is :func:`~precompute.visibility.scenes.surface_scene`. A
heightfield's own visibility textures (:mod:`.heightfield_tile`) record hit
UVs instead of triangles, through the same trace.

What is stored per (direction, sample): whether the ray escaped, the hit
triangle and its barycentric (u, v) (Embree's convention), and the distance.
:func:`precompute.transport.surface_lookup` turns this into the lookup table
of the Method of Dependent Tests with the surface's own lookups; a ray that
meets the back of a triangle (:func:`back_face_hits`) gathers nothing there.
Shadows toward one light are :mod:`precompute.visibility.shadows.lights`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress, report
from ..core.raycast import TileScene
from ..core.vectors import face_cross
from .. import directions as dirmod
from ..surfaces import Surface
from .scenes import MAX_REENTRIES, surface_scene
from .trace import trace_visibility

@dataclass(frozen=True, eq=False)
class SurfaceVisibility:
    """Precomputed visibility of the samples of a surface.

    Attributes
    ----------
    directions : (N,3) float64
        Unit directions d_i in tile space.
    escaped : (N,T) bool
        The ray from sample p along d_i left the geometry (False for rays
        not traced: below the tangent plane, or from non-samples).
    traced : (N,T) bool
        The ray was cast (p is a sample and d_i·n_p > 0).
    face : (N,T) int32
        Triangle of ``surface.mesh`` hit, -1 where escaped or not traced.
    barycentric : (N,T,2) float32
        Embree (u, v) of the hit on that triangle (0 elsewhere).
    distance : (N,T) float32
        Distance to the hit, or to where the ray left the slab of the
        geometry for escaped rays; 0 for rays not traced.
    surface : Surface
    direction_set : DirectionSet or None
        The set the directions came from, when known.
    periodic : bool
    capped : int
        Rays that ran out of re-entries (counted as escaped).
    """

    directions: np.ndarray
    escaped: np.ndarray
    traced: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    distance: np.ndarray
    surface: Surface
    direction_set: object = None
    periodic: bool = False
    capped: int = 0

    @property
    def shape(self) -> tuple:
        """The surface's sample shape."""
        return tuple(self.surface.shape)

    @property
    def normals(self) -> np.ndarray:
        """(T,3) float32 sample normals."""
        return self.surface.normals

    @property
    def hit(self) -> np.ndarray:
        """(N,T) bool: the ray hit the geometry."""
        return self.face >= 0

    def blocked_fraction(self) -> np.ndarray:
        """(T,) float32: fraction of the traced rays of each sample that hit something."""
        return blocked_fraction(self.hit, self.traced)


def blocked_fraction(hit: np.ndarray, traced: np.ndarray) -> np.ndarray:
    """Fraction of the traced rays of each sample that hit the geometry.

    Parameters
    ----------
    hit, traced : (N,T) bool
        Per direction and sample: the ray hit something / was cast at all.

    Returns
    -------
    (T,) float32
        Hits over traced rays; 0 for samples without a traced ray.
    """
    n = traced.sum(axis=0)
    return np.where(n > 0, hit.sum(axis=0) / np.maximum(n, 1), 0.0).astype(np.float32)


def traced_mask(surface: Surface, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed cosines (N,T) float64 and the (N,T) bool mask of rays to trace."""
    cos = d @ surface.normals.astype(np.float64).T
    return cos, (cos > 0) & surface.valid[None, :]


def surface_visibility(
    surface: Surface,
    directions=None,
    *,
    max_reentries: int = MAX_REENTRIES,
    threads: Optional[int] = None,
    scene: Optional[TileScene] = None,
    progress: Progress = None,
) -> SurfaceVisibility:
    """Trace the visibility rays of every sample of a surface.

    Parameters
    ----------
    surface : Surface
    directions : (N,3) array_like or DirectionSet, optional
        Default: 128 directions over the sphere.
    max_reentries : int
        Cap on re-entries through the opposite side of a periodic tile.
    threads : int, optional
        Tracing threads (default: all usable CPUs).
    scene : TileScene, optional
        A prebuilt :func:`~precompute.visibility.scenes.surface_scene` of ``surface``.
    progress : callable, optional

    Returns
    -------
    SurfaceVisibility
    """
    if directions is None:
        directions = dirmod.sphere(128)
    d, dset = dirmod.as_vectors(directions)
    if max_reentries < 0:
        raise InputError("max_reentries must be >= 0")
    if scene is None:
        scene = surface_scene(surface)
    _, traced = traced_mask(surface, d)
    report(progress, 0.0, "mesh visibility")
    rays = trace_visibility(scene, surface.origins(), d, traced, record="face", max_reentries=max_reentries,
                            threads=threads, progress=progress, label="mesh visibility")
    return SurfaceVisibility(
        directions=d, escaped=rays.escaped, traced=traced, face=rays.face, barycentric=rays.barycentric,
        distance=rays.distance, surface=surface, direction_set=dset, periodic=surface.periodic, capped=rays.capped,
    )


def back_face_hits(surface: Surface, vis: SurfaceVisibility) -> np.ndarray:
    """(N,T) bool: the ray hit a triangle from behind (⟨d_i, n_face⟩ > 0, geometric normal)."""
    m = surface.mesh
    fn = face_cross(m.vertices, m.faces)
    out = np.zeros(vis.face.shape, bool)
    di, si = np.nonzero(vis.face >= 0)
    if len(di):
        out[di, si] = np.einsum("pc,pc->p", vis.directions[di], fn[vis.face[di, si]]) > 0
    return out

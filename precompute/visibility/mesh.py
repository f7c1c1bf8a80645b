"""Visibility of general micro geometry: rays from every surface sample (thesis 7.2, 7.3).

For every sample of a :class:`~precompute.surfaces.Surface` (atlas texel or
vertex-table entry) and every direction d_i of a direction set, the ray from
the sample (lifted by ``surface.lift`` along its normal) is traced with
embreex through a :class:`~precompute.core.raycast.TileScene`. Periodic tiles are
replicated 3×3 and rays re-enter through the opposite side, at most
``max_reentries`` times (50, as the thesis's 9.3.1); a ray still inside the
geometry after that counts as escaped (it runs along a horizontal channel of
the pattern). Rays at or below the sample's tangent plane (d_i·n ≤ 0) are not
traced: they are blocked by the sample's own surface, as for heightfields.

For the scene, each triangle of a periodic mesh is moved by whole periods
so that its centroid lies in the base period. The geometry is the same
periodic pattern, but it overhangs the base period by at most half a
triangle, so the 3×3 replicated block holds every triangle a ray can meet
before it re-enters (a tube mesh that continues far into the next period
would otherwise lose its overhang near the block border).

What is stored per (direction, sample): whether the ray escaped, the hit
triangle and its barycentric (u, v) (Embree's convention), and the distance.
:func:`surface_lookup` turns this into the
:class:`~precompute.transport.LookupTable` of the Method of Dependent Tests
with the surface's own lookups: bilinear taps on an atlas (k = 4),
barycentric weights over the triangle's vertices for a vertex table (k = 3)
for primary lookups, the texel / nearest vertex for secondary ones. A ray
that meets the back of a triangle (⟨d_i, n_face⟩ > 0: a sample inside an
overlapping ply or yarn, or behind an open sheet) gathers nothing — the
stored radiance belongs to the side the normals point to — but keeps its
weight: blocked and dark (:func:`back_face_hits`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress, report
from ..core.raycast import TileScene
from ..core.vectors import face_cross
from ..surfaces import Surface
from ..transport import LookupTable, solid_angles, table_from_taps

#: Re-entry cap of periodic rays (thesis 9.3.1).
MAX_REENTRIES = 50

#: Rays traced per call of the tracer (bounds memory; each call is threaded).
RAYS_PER_BATCH = 1 << 20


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
        n = self.traced.sum(axis=0)
        return np.where(n > 0, self.hit.sum(axis=0) / np.maximum(n, 1), 0.0).astype(np.float32)


def mesh_scene(mesh, *, replicas: int = 3) -> TileScene:
    """The Embree scene of a prepared mesh tile, with triangles moved into the base period.

    Face k of the scene is face k of ``mesh`` (same corner order, so Embree
    barycentrics refer to the mesh's triangles).

    Parameters
    ----------
    mesh : MeshTile
    replicas : int
        Copies per axis of a periodic tile.

    Returns
    -------
    TileScene
    """
    v = mesh.vertices[mesh.faces]  # (F,3,3)
    if mesh.period is not None:
        p = np.asarray(mesh.period, dtype=np.float64)
        c = v[:, :, :2].mean(axis=1)
        shift = np.floor(c / p) * p  # (F,2)
        v = v.copy()
        v[:, :, :2] -= shift[:, None, :]
        return TileScene(v.reshape(-1, 3), np.arange(3 * len(v)).reshape(-1, 3), period=p,
                         origin=(0.0, 0.0), replicas=replicas)
    return TileScene(v.reshape(-1, 3), np.arange(3 * len(v)).reshape(-1, 3), period=None)


def _as_directions(directions):
    from . import _as_directions as conv

    return conv(directions)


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
        A prebuilt :func:`mesh_scene` of ``surface.mesh``.
    progress : callable, optional

    Returns
    -------
    SurfaceVisibility
    """
    from .. import directions as dirmod

    if directions is None:
        directions = dirmod.sphere(128)
    d, dset = _as_directions(directions)
    if max_reentries < 0:
        raise InputError("max_reentries must be >= 0")
    if scene is None:
        scene = mesh_scene(surface.mesh)
    n, t = len(d), surface.n_samples
    _, traced = traced_mask(surface, d)
    escaped = np.zeros((n, t), bool)
    face = np.full((n, t), -1, np.int32)
    bary = np.zeros((n, t, 2), np.float32)
    dist = np.zeros((n, t), np.float32)
    origins = surface.origins()
    per_dir = np.maximum(traced.sum(axis=1), 1)
    capped = 0
    start = 0
    report(progress, 0.0, "mesh visibility")
    while start < n:
        # A batch of directions with at most RAYS_PER_BATCH rays.
        cum = np.cumsum(per_dir[start:])
        stop = start + max(1, int(np.searchsorted(cum, RAYS_PER_BATCH, side="right")))
        sub = traced[start:stop]
        di, si = np.nonzero(sub)
        if len(di):
            hits = scene.trace(origins[si], d[start + di], max_reentries=max_reentries, threads=threads)
            dd = start + di
            escaped[dd, si] = ~hits.hit
            face[dd, si] = np.where(hits.hit, hits.face, -1)
            bary[dd, si] = np.where(hits.hit[:, None], hits.barycentric, 0.0)
            ok = np.isfinite(hits.distance)
            dist[dd, si] = np.where(ok, hits.distance, 0.0)
            capped += int(np.sum(~hits.hit & ~ok))
        start = stop
        report(progress, start / n, f"mesh visibility {start}/{n} directions")
    return SurfaceVisibility(
        directions=d, escaped=escaped, traced=traced, face=face, barycentric=bary, distance=dist,
        surface=surface, direction_set=dset, periodic=surface.periodic, capped=capped,
    )


def surface_lookup(surface: Surface, vis: SurfaceVisibility, importance: Optional[np.ndarray] = None) -> LookupTable:
    """The :class:`~precompute.transport.LookupTable` of a surface's visibility.

    Parameters
    ----------
    surface : Surface
    vis : SurfaceVisibility
        From :func:`surface_visibility` of the same surface.
    importance : (N,T) float, optional
        Relative importance of each direction per sample; 1 if omitted.

    Returns
    -------
    LookupTable
        ``shape`` is the surface's shape; gutter texels are filled from
        their source samples in transport results (``fill``).
    """
    if vis.surface is not surface and vis.escaped.shape[1] != surface.n_samples:
        raise InputError("visibility and surface do not match")
    d = vis.directions
    n, t = vis.escaped.shape
    cos, traced = traced_mask(surface, d)
    w = solid_angles(vis)[:, None] * np.clip(cos, 0.0, None)
    w[:, ~surface.valid] = 0.0
    if importance is not None:
        w = w * np.asarray(importance, dtype=np.float64).reshape(n, t)
    total = w.sum(axis=0)
    w = np.where(total > 0, w * (np.pi / np.where(total > 0, total, 1.0)), 0.0)
    # A ray that meets the back of a triangle runs inside the geometry (a sample
    # inside an overlapping ply or yarn, or behind an open sheet): it sees no
    # radiance, which is kept for the side the normals point to. Such pairs keep
    # their weight (blocked and dark) but gather nothing.
    active = vis.hit & (w > 0) & ~back_face_hits(surface, vis)
    pairs = np.flatnonzero(active)
    fa = vis.face.reshape(-1)[pairs].astype(np.int64)
    ba = vis.barycentric.reshape(-1, 2)[pairs].astype(np.float64)
    taps, tw = surface.locate(fa, ba)
    near = surface.nearest(fa, ba)
    return table_from_taps(
        directions=d, normals=surface.normals, weights=w, cosines=cos, escaped=vis.escaped & (w > 0),
        active=active, taps=taps, tap_weights=tw, nearest=near, shape=tuple(surface.shape),
        fill=surface.source,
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


def ray_traced_shadows(surface: Surface, light, *, scene: Optional[TileScene] = None,
                       max_reentries: int = MAX_REENTRIES) -> np.ndarray:
    """Exact shadows for one distant light: one ray per sample → (T,) float32 (1 lit, 0 shadowed).

    Samples facing away from the light (n·l ≤ 0) and non-samples are 0.
    """
    l = np.asarray(light, dtype=np.float64).reshape(-1)
    if l.shape != (3,) or not np.all(np.isfinite(l)) or np.linalg.norm(l) < 1e-12:
        raise InputError("light direction must be three finite numbers, not all zero")
    l = l / np.linalg.norm(l)
    if scene is None:
        scene = mesh_scene(surface.mesh)
    facing = (surface.normals.astype(np.float64) @ l > 0) & surface.valid
    out = np.zeros(surface.n_samples, np.float32)
    idx = np.flatnonzero(facing)
    if len(idx):
        hits = scene.trace(surface.origins()[idx], np.broadcast_to(l, (len(idx), 3)), max_reentries=max_reentries)
        out[idx] = (~hits.hit).astype(np.float32)
    return out


def interpolated_shadows(vis: SurfaceVisibility, light) -> np.ndarray:
    """Smooth visibility toward a light from the stored rays → (T,) or (L,T) float32 in [0, 1].

    The three set directions around the light (direction-set triangulation)
    and their barycentric weights; a ray that escaped counts as lit, one
    not traced (below the tangent plane) as shadowed.
    """
    from .. import directions as dirmod

    l = np.asarray(light, dtype=np.float64)
    one = l.ndim == 1
    l = l.reshape(-1, 3)
    dset = vis.direction_set
    if dset is None or len(dset) != len(vis.directions):
        dset = dirmod.from_vectors(vis.directions, domain="sphere")
    idx, w = dset.lookup(l)
    esc = vis.escaped.astype(np.float32)
    out = np.einsum("lk,lkt->lt", w.astype(np.float32), esc[idx])
    return out[0] if one else out

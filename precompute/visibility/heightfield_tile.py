"""Visibility textures S_i of a heightfield tile (thesis 6.2.1).

For every texel and every direction d_i of a direction set, the tile UV of the
surface point that the ray from the texel in direction d_i hits, or
"escaped", traced by :func:`~precompute.visibility.trace.trace_visibility`.
Periodic tiles wrap exactly (thesis Fig. 6.3): see :mod:`precompute.core.raycast`.

The texels, their normals and the grid mesh through them are the
heightfield discretization of :mod:`precompute.surfaces.heightfield`; this
module builds the Embree scene and traces.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.progress import Progress
from ..core.raycast import TileScene
from ..directions import as_vectors
from ..surfaces import Surface
from ..surfaces.heightfield import heightfield_normals, heightfield_surface, ray_origins, texel_uv, validate_heightfield
from .scenes import heightfield_scene
from .trace import trace_visibility


@dataclass(frozen=True)
class HeightfieldVisibility:
    """Precomputed visibility of a heightfield.

    Attributes
    ----------
    directions : (N,3) float64
        Unit directions d_i in tile space (z along the macro normal).
    hit_uv : (N,H,W,2) float32
        Tile UV in [0, 1)² of the point seen from texel (i, j) in direction
        d_i; NaN where the ray escaped. Directions below a texel's tangent
        plane (d_i · n ≤ 0) are blocked by the texel itself: its own UV,
        distance 0.
    escaped : (N,H,W) bool
        True where the ray left the heightfield without a hit.
    distance : (N,H,W) float32
        Distance along the ray to the hit, or to where the ray left the slab
        of the heightfield for escaped rays (used by :mod:`curvature`).
    normals : (H,W,3) float32
        Unit surface normals at the texels, z up.
    height : (H,W) float64
        The heightfield.
    extent : (2,) float64
        Tile size (x, y) in scene units.
    periodic : bool
        Whether rays wrapped around the tile.
    direction_set : DirectionSet or None
        The set ``directions`` came from, with its triangulation, when known.
    """

    directions: np.ndarray
    hit_uv: np.ndarray
    escaped: np.ndarray
    distance: np.ndarray
    normals: np.ndarray
    height: np.ndarray
    extent: np.ndarray
    periodic: bool
    direction_set: object = None

    @property
    def shape(self) -> tuple:
        """(H, W) of the heightfield."""
        return self.height.shape

    @property
    def surface(self) -> Surface:
        """The texels as a :class:`~precompute.surfaces.Surface` (:func:`heightfield_surface`; built once)."""
        cached = self.__dict__.get("_surface")
        if cached is None:
            cached = heightfield_surface(self.height, self.extent, self.periodic)
            object.__setattr__(self, "_surface", cached)  # frozen dataclass: a cache, not state
        return cached

    def hit_texel(self) -> np.ndarray:
        """(N,H,W,2) int64 (row, column) of the texel nearest to each hit; -1 where escaped."""
        h, w = self.shape
        out = np.full(self.hit_uv.shape, -1, dtype=np.int64)
        ok = ~self.escaped
        uv = self.hit_uv[ok].astype(np.float64)
        out[ok, 0] = np.mod(np.floor(uv[:, 1] * h), h).astype(np.int64)
        out[ok, 1] = np.mod(np.floor(uv[:, 0] * w), w).astype(np.int64)
        return out


def heightfield(
    height,
    extent,
    directions,
    periodic: bool = True,
    *,
    threads: Optional[int] = None,
    progress: Progress = None,
    scene: Optional[TileScene] = None,
    block: Optional[slice] = None,
) -> HeightfieldVisibility:
    """Visibility textures S_i of a heightfield for a set of directions.

    Parameters
    ----------
    height : (H,W) array_like of float
        Heights in scene units.
    extent : (2,) array_like of float
        Tile size (x, y) in scene units.
    directions : (N,3) array_like of float or DirectionSet
        Directions d_i in tile space; normalized here.
    periodic : bool
        Whether the tile repeats; rays then wrap around it exactly.
    threads : int, optional
        Tracing threads (default: all usable CPUs).
    progress : callable, optional
        ``(fraction, message)``.
    scene : TileScene, optional
        A prebuilt :func:`heightfield_scene` to reuse.
    block : slice, optional
        Trace only ``directions[block]`` (with the re-entry cap of the whole
        set, so each direction's textures are those of the whole set's trace):
        what a farm bake splits a set into (:mod:`precompute.batch`). The
        result then holds the block's directions and no direction set.

    Returns
    -------
    HeightfieldVisibility
    """
    h, e = validate_heightfield(height, extent)
    d, dset = as_vectors(directions)
    rows, cols = h.shape
    normals = heightfield_normals(h, e, periodic)
    if scene is None:
        scene = heightfield_scene(h, e, periodic)
    reentries = scene.default_reentries(d)  # of the whole set, also when tracing a block of it
    if block is not None:
        d, dset = d[block], None
    origins = ray_origins(h, e, normals).reshape(-1, 3)
    n = len(d)
    flat_normals = normals.reshape(-1, 3)
    # Rays below a texel's tangent plane run straight into its own surface:
    # blocked at the texel itself, not traced (about half of a sphere set).
    traced = np.stack([flat_normals @ d[k] > 0 for k in range(n)])
    own_uv = texel_uv(rows, cols).reshape(-1, 2).astype(np.float32)
    rays = trace_visibility(scene, origins, d, traced, record="uv", extent=e, wrap=periodic, blocked_uv=own_uv,
                            max_reentries=reentries, threads=threads, progress=progress)
    hit_uv, escaped, distance = rays.hit_uv, rays.escaped, rays.distance
    hit_uv = hit_uv.reshape(n, rows, cols, 2)
    escaped = escaped.reshape(n, rows, cols)
    distance = distance.reshape(n, rows, cols)
    return HeightfieldVisibility(
        directions=d,
        hit_uv=hit_uv,
        escaped=escaped,
        distance=distance,
        normals=normals.astype(np.float32),
        height=h,
        extent=e,
        periodic=bool(periodic),
        direction_set=dset,
    )

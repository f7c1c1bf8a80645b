"""Visibility textures S_i of a heightfield (thesis 6.2.1).

For every texel and every direction d_i of a direction set, the tile UV of the
surface point that the ray from the texel in direction d_i hits, or
"escaped". Periodic tiles wrap exactly (thesis Fig. 6.3): see
:mod:`precompute.core.raycast`.

Texel (i, j) of an (H, W) heightfield sits at x = (j+0.5)/W·extent_x,
y = (i+0.5)/H·extent_y, height ``height[i, j]``; row i runs along y. The
surface between texel centres is the triangulated grid through them.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress, report


from ..core.raycast import TileScene, default_threads

#: Ray origins are lifted along the normal by this fraction of a texel, so a
#: ray does not hit the triangles around its own vertex.
ORIGIN_LIFT = 1e-3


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

    def hit_texel(self) -> np.ndarray:
        """(N,H,W,2) int64 (row, column) of the texel nearest to each hit; -1 where escaped."""
        h, w = self.shape
        out = np.full(self.hit_uv.shape, -1, dtype=np.int64)
        ok = ~self.escaped
        uv = self.hit_uv[ok].astype(np.float64)
        out[ok, 0] = np.mod(np.floor(uv[:, 1] * h), h).astype(np.int64)
        out[ok, 1] = np.mod(np.floor(uv[:, 0] * w), w).astype(np.int64)
        return out


def validate_heightfield(height, extent) -> tuple[np.ndarray, np.ndarray]:
    """Check a heightfield and its extent; raise :class:`InputError` with one line if unusable.

    Parameters
    ----------
    height : (H,W) array_like of float
    extent : (2,) array_like of float

    Returns
    -------
    height : (H,W) float64
    extent : (2,) float64
    """
    h = np.asarray(height, dtype=np.float64)
    if h.ndim != 2:
        raise InputError(f"heightfield must be a 2D array, got shape {h.shape}")
    if h.shape[0] < 2 or h.shape[1] < 2:
        raise InputError(f"heightfield must be at least 2×2 texels, got {h.shape[0]}×{h.shape[1]}")
    bad = ~np.isfinite(h)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise InputError(
            f"heightfield has {int(bad.sum())} NaN/inf heights (first at row {i}, column {j})"
        )
    e = np.asarray(extent, dtype=np.float64).reshape(-1)
    if e.shape != (2,) or not np.all(np.isfinite(e)) or np.any(e <= 0):
        raise InputError(f"extent must be two positive numbers (x, y), got {list(np.atleast_1d(extent))}")
    return h, e


def heightfield_normals(height: np.ndarray, extent, periodic: bool = True) -> np.ndarray:
    """Unit normals of a heightfield from central differences.

    Parameters
    ----------
    height : (H,W) float
    extent : (2,) float
    periodic : bool
        Wrap differences around the tile; otherwise one-sided at the border.

    Returns
    -------
    (H,W,3) float64
    """
    h = np.asarray(height, dtype=np.float64)
    rows, cols = h.shape
    dx = extent[0] / cols
    dy = extent[1] / rows
    if periodic:
        gx = (np.roll(h, -1, axis=1) - np.roll(h, 1, axis=1)) / (2 * dx)
        gy = (np.roll(h, -1, axis=0) - np.roll(h, 1, axis=0)) / (2 * dy)
    else:
        gy, gx = np.gradient(h, dy, dx)
    n = np.stack([-gx, -gy, np.ones_like(h)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def heightfield_mesh(height, extent, periodic: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh through the texel centres of a heightfield.

    A periodic mesh gets one extra row and column (copies of the first,
    shifted by one period), so it covers exactly one period
    [dx/2, extent_x + dx/2) × [dy/2, extent_y + dy/2).

    Parameters
    ----------
    height : (H,W) float
    extent : (2,) float
    periodic : bool

    Returns
    -------
    vertices : (V,3) float64
    faces : (F,3) int64
        Two triangles per grid cell, counter-clockwise seen from above.
    """
    h = np.asarray(height, dtype=np.float64)
    rows, cols = h.shape
    dx = extent[0] / cols
    dy = extent[1] / rows
    if periodic:
        hz = np.pad(h, ((0, 1), (0, 1)), mode="wrap")
    else:
        hz = h
    nr, nc = hz.shape
    x = (np.arange(nc) + 0.5) * dx
    y = (np.arange(nr) + 0.5) * dy
    xx, yy = np.meshgrid(x, y)
    verts = np.stack([xx, yy, hz], axis=-1).reshape(-1, 3)
    idx = np.arange(nr * nc).reshape(nr, nc)
    a = idx[:-1, :-1].ravel()
    b = idx[:-1, 1:].ravel()
    c = idx[1:, :-1].ravel()
    d = idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return verts, faces


def texel_positions(height: np.ndarray, extent) -> np.ndarray:
    """(H,W,3) float64 tile-space positions of the texel centres on the surface."""
    rows, cols = height.shape
    x = (np.arange(cols) + 0.5) * extent[0] / cols
    y = (np.arange(rows) + 0.5) * extent[1] / rows
    xx, yy = np.meshgrid(x, y)
    return np.stack([xx, yy, height], axis=-1)


def texel_uv(rows: int, cols: int) -> np.ndarray:
    """(H,W,2) float64 tile UV (u along x, v along y) of the texel centres."""
    u = (np.arange(cols) + 0.5) / cols
    v = (np.arange(rows) + 0.5) / rows
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv], axis=-1)


def heightfield_scene(height, extent, periodic: bool = True) -> TileScene:
    """The Embree scene of a heightfield tile (see :func:`heightfield_mesh`)."""
    h, e = validate_heightfield(height, extent)
    verts, faces = heightfield_mesh(h, e, periodic)
    return TileScene(verts, faces, period=e if periodic else None)


def ray_origins(height: np.ndarray, extent, normals: np.ndarray) -> np.ndarray:
    """(H,W,3) float64 ray origins: texel centres lifted slightly along the normal."""
    rows, cols = height.shape
    lift = ORIGIN_LIFT * min(extent[0] / cols, extent[1] / rows)
    return texel_positions(height, extent) + lift * normals


def _as_directions(directions):
    """(N,3) unit float64 array and the DirectionSet it came from (or None)."""
    dset = None
    if hasattr(directions, "vectors"):
        dset = directions
        d = np.asarray(directions.vectors, dtype=np.float64)
    else:
        d = np.asarray(directions, dtype=np.float64)
    if d.ndim == 1 and d.shape == (3,):
        d = d[None]
    if d.ndim != 2 or d.shape[1] != 3:
        raise InputError(f"directions must be an (N,3) array, got shape {d.shape}")
    if len(d) < 1:
        raise InputError("need at least one direction")
    norm = np.linalg.norm(d, axis=1)
    if not np.all(np.isfinite(norm)) or np.any(norm < 1e-12):
        raise InputError("directions must be finite, non-zero vectors")
    return d / norm[:, None], dset


def heightfield(
    height,
    extent,
    directions,
    periodic: bool = True,
    *,
    threads: Optional[int] = None,
    progress: Progress = None,
    scene: Optional[TileScene] = None,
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

    Returns
    -------
    HeightfieldVisibility
    """
    h, e = validate_heightfield(height, extent)
    d, dset = _as_directions(directions)
    rows, cols = h.shape
    normals = heightfield_normals(h, e, periodic)
    if scene is None:
        scene = heightfield_scene(h, e, periodic)
    origins = ray_origins(h, e, normals).reshape(-1, 3)
    n = len(d)
    texels = rows * cols
    hit_uv = np.empty((n, texels, 2), dtype=np.float32)
    escaped = np.empty((n, texels), dtype=bool)
    distance = np.empty((n, texels), dtype=np.float32)
    own_uv = texel_uv(rows, cols).reshape(-1, 2).astype(np.float32)
    flat_normals = normals.reshape(-1, 3)
    max_reentries = scene._default_reentries(d)
    origins32 = origins.astype(np.float32)

    def one_direction(k: int) -> None:
        # Rays below a texel's tangent plane run straight into its own
        # surface: blocked at the texel itself, not traced (about half of a
        # sphere set).
        up = np.nonzero(flat_normals @ d[k] > 0)[0]
        hit_uv[k] = own_uv
        escaped[k] = False
        distance[k] = 0.0
        if len(up) == 0:
            return
        hit, dist, hit_xy = scene.trace_direction(origins32[up], d[k], max_reentries)
        uv32 = np.full((len(up), 2), np.nan, dtype=np.float32)
        uv = hit_xy / e
        if periodic:
            uv = np.mod(uv, 1.0)
        uvh = uv.astype(np.float32)
        uvh[uvh >= 1.0] = 0.0  # float32 rounding of values just below 1 wraps to 0
        uv32[hit] = uvh
        hit_uv[k, up] = uv32
        escaped[k, up] = ~hit
        distance[k, up] = dist

    # One task per direction, traced by a thread pool (embreex releases the GIL).
    nthreads = threads or default_threads()
    if nthreads == 1:
        for k in range(n):
            one_direction(k)
            report(progress, (k + 1) / n, f"visibility {k + 1}/{n} directions")
    else:
        with ThreadPoolExecutor(max_workers=nthreads) as pool:
            for done, _ in enumerate(pool.map(one_direction, range(n)), start=1):
                if done % 8 == 0 or done == n:
                    report(progress, done / n, f"visibility {done}/{n} directions")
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

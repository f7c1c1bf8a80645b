"""The heightfield discretization: texel samples on the grid mesh through the texel centres (thesis 6.2).

Texel (i, j) of an (H, W) heightfield sits at x = (j+0.5)/W·extent_x,
y = (i+0.5)/H·extent_y, height ``height[i, j]``; row i runs along y. The
surface between texel centres is the triangulated grid through them
(:func:`heightfield_mesh`). :func:`heightfield_surface` gives the same
samples as a :class:`~precompute.surfaces.protocol.Surface`, so code that
takes an atlas or a vertex table takes a heightfield too.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..geometry.tile import MeshTile
from .protocol import Surface

__all__ = ["ORIGIN_LIFT", "heightfield_mesh", "heightfield_normals", "heightfield_surface", "origin_lift",
           "ray_origins", "texel_positions", "texel_uv", "validate_heightfield"]

#: Ray origins are lifted along the normal by this fraction of a texel, so a
#: ray does not hit the triangles around its own vertex.
ORIGIN_LIFT = 1e-3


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


def ray_origins(height: np.ndarray, extent, normals: np.ndarray) -> np.ndarray:
    """(H,W,3) float64 ray origins: texel centres lifted slightly along the normal."""
    return texel_positions(height, extent) + origin_lift(height.shape, extent) * normals


def origin_lift(shape, extent) -> float:
    """Distance (scene units) ray origins are lifted: :data:`ORIGIN_LIFT` of the shorter texel side.

    Parameters
    ----------
    shape : (H, W)
    extent : (2,) float
    """
    rows, cols = shape
    return ORIGIN_LIFT * min(extent[0] / cols, extent[1] / rows)


def heightfield_surface(height, extent, periodic: bool = True, material: Optional[np.ndarray] = None) -> Surface:
    """The texels of a heightfield as a :class:`Surface` of kind ``"heightfield"``.

    Parameters
    ----------
    height : (H,W) array_like of float
    extent : (2,) array_like of float
    periodic : bool
        Whether the tile repeats (lookups wrap around the texture).
    material : (H,W) array_like of int, optional
        Material id per texel (default 0).

    Returns
    -------
    Surface
        T = H·W samples in row-major texel order, shape (H, W): positions
        the texel centres, normals :func:`heightfield_normals` (float32),
        tangents along +x in the tangent plane, area the texel's footprint
        dx·dy over n_z, mesh :func:`heightfield_mesh` (periodic with the
        extent as period), lift as :func:`ray_origins`.
    """
    h, e = validate_heightfield(height, extent)
    rows, cols = h.shape
    t = rows * cols
    normals = heightfield_normals(h, e, periodic).reshape(t, 3)
    tangents = np.zeros((t, 3))
    tangents[:, 0] = 1.0
    tangents -= normals[:, :1] * normals
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    verts, faces = heightfield_mesh(h, e, periodic)
    mesh = MeshTile(vertices=verts, faces=faces, period=e if periodic else None, name="heightfield")
    # Texel (i, j) is grid vertex i·(W+1)+j of a periodic mesh, i·W+j otherwise;
    # any triangle around it stands for it.
    nc = cols + 1 if periodic else cols
    vertex = (np.arange(rows)[:, None] * nc + np.arange(cols)[None, :]).reshape(-1)
    around = np.empty(len(verts), np.int64)
    around[faces.reshape(-1)] = np.repeat(np.arange(len(faces)), 3)
    if material is None:
        mat = np.zeros(t, np.int32)
    else:
        mat = np.asarray(material, dtype=np.int32).reshape(-1)
        if mat.shape != (t,) or (t and mat.min() < 0):
            raise InputError(f"heightfield material must be one id >= 0 per texel ({rows}×{cols})")
    return Surface(
        kind="heightfield", mesh=mesh, positions=texel_positions(h, e).reshape(t, 3),
        normals=normals.astype(np.float32), tangents=tangents.astype(np.float32), material=mat,
        valid=np.ones(t, bool), gutter=np.zeros(t, bool), source=np.arange(t, dtype=np.int64),
        area=np.full(t, e[0] / cols * e[1] / rows) / normals[:, 2], shape=(rows, cols),
        sample_face=around[vertex], lift=origin_lift(h.shape, e), extent=e,
    )

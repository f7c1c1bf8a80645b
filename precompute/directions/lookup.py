"""Point location on a triangulated sphere: a cube-map grid of candidate triangles (thesis 6.3).

Each spherical triangle is binned into the cells of a cube map that its
circumcap overlaps; a query tries its cell's candidates, nearest first, and
gets gnomonic (ray-plane) barycentric weights in the triangle that holds it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Grid", "barycentric_weights", "build_grid", "locate", "merge_twins", "sort3_descending"]

# Relative slack for "query inside a triangle" and snapping of weights to 0.
_INSIDE = 1e-12
_SNAP = 1e-12
# Angle between a cube face's axis and its corners, for the lookup grid.
_CUBE_CORNER_COS = 1.0 / math.sqrt(3.0)
_CUBE_CORNER_SIN = math.sqrt(2.0 / 3.0)


@dataclass(frozen=True)
class Grid:
    """Candidate triangles per cube-map cell (build one with :func:`build_grid`).

    ``edge`` (F, 3, 3): rows b x c, c x a, a x b of each triangle (a, b, c)
    (computed from differences for accuracy): q . edge[k] is the k-th
    unnormalized barycentric coordinate. ``pivot`` (F, 3, 3): rows b, c, a,
    a vertex on each edge plane. ``start``/``tris``: CSR lists of triangles
    per cell, best candidate first.
    """

    res: int
    edge: np.ndarray
    pivot: np.ndarray
    start: np.ndarray
    tris: np.ndarray


def _edge_normals(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    # b x c == (b - c) x c, and the difference form loses no digits for small triangles.
    return np.stack([np.cross(b - c, c), np.cross(c - a, a), np.cross(a - b, b)], axis=1)


def _cube_cells(q: np.ndarray, res: int) -> np.ndarray:
    """Cube-map cell of each unit direction: face (2*axis + negative) * res^2 + row * res + column."""
    axis = np.argmax(np.abs(q), axis=1)
    major = np.take_along_axis(q, axis[:, None], axis=1)[:, 0]
    depth = np.abs(major)
    u = np.take_along_axis(q, ((axis + 1) % 3)[:, None], axis=1)[:, 0] / depth
    v = np.take_along_axis(q, ((axis + 2) % 3)[:, None], axis=1)[:, 0] / depth
    iu = np.clip(((u + 1.0) * (0.5 * res)).astype(np.int64), 0, res - 1)
    iv = np.clip(((v + 1.0) * (0.5 * res)).astype(np.int64), 0, res - 1)
    face = 2 * axis + (major < 0)
    return (face * res + iu) * res + iv


def _cap_range(ce: np.ndarray, cs: np.ndarray, sin_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range of x_s / x_e over a cap (centre components ce, cs; ce > sin_r).

    The plane x . (s - k e) = 0 meets the cap iff its angle to the centre is
    at most r, a quadratic in k whose roots bound the gnomonic coordinate.
    """
    root = sin_r * np.sqrt(np.maximum(ce * ce + cs * cs - sin_r * sin_r, 0.0))
    denom = ce * ce - sin_r * sin_r
    return (cs * ce - root) / denom, (cs * ce + root) / denom


def _cell_span(lo: np.ndarray, hi: np.ndarray, res: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.clip(np.floor((lo + 1.0) * (0.5 * res)), 0, res - 1).astype(np.int64)
    hi = np.clip(np.floor((hi + 1.0) * (0.5 * res)), 0, res - 1).astype(np.int64)
    return lo, hi


def build_grid(vertices: np.ndarray, faces: np.ndarray) -> Grid:
    """Bin every triangle into the cube-map cells its circumcap overlaps.

    ``vertices`` (M, 3) float64 unit vectors, ``faces`` (F, 3) int32 CCW triangles.

    The cap {x : n . x >= n . a} above a triangle's plane contains the
    spherical triangle, and its gnomonic bounding box on each cube face is
    exact (:func:`_cap_range`), so the candidate lists are conservative.
    """
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    cos_r = np.clip(np.einsum("ij,ij->i", normal, a), 0.0, 1.0)
    sin_r = np.minimum(np.sqrt((1.0 - cos_r) * (1.0 + cos_r)) + 1e-9, 1.0)  # margin for round-off
    res = max(1, int(math.ceil(math.sqrt(len(faces) / 3.0))))  # about two cells per triangle
    pair_tri, pair_cell = [], []
    for axis in range(3):
        for negative in (0, 1):
            ce = normal[:, axis] * (-1.0 if negative else 1.0)
            cs, ct = normal[:, (axis + 1) % 3], normal[:, (axis + 2) % 3]
            tri, cells = _face_cells(ce, cs, ct, cos_r, sin_r, res)
            pair_tri.append(tri)
            pair_cell.append(cells + (2 * axis + negative) * res * res)
    pair_tri = np.concatenate(pair_tri)
    pair_cell = np.concatenate(pair_cell)
    # Within a cell, try the triangle whose centroid is nearest the cell centre first.
    centroid = a + b + c
    centroid /= np.linalg.norm(centroid, axis=1, keepdims=True)
    closeness = np.einsum("ij,ij->i", centroid[pair_tri], _cell_centres(res)[pair_cell])
    order = np.lexsort((-closeness, pair_cell))
    start = np.searchsorted(pair_cell[order], np.arange(6 * res * res + 1))
    pivot = np.stack([b, c, a], axis=1)
    return Grid(res, _edge_normals(a, b, c), pivot, start, pair_tri[order])


def _face_cells(ce, cs, ct, cos_r, sin_r, res: int) -> tuple[np.ndarray, np.ndarray]:
    """(triangle, cell) pairs on one cube face, cells numbered row * res + column.

    ce, cs, ct: cap centre along the face axis and the face's u, v axes.
    """
    ahead = ce > sin_r + 1e-12
    # A cap over this face's horizon plane has no bounded gnomonic box; if it
    # comes within the face's 54.7 degree corner angle, take the whole face.
    reach = cos_r * _CUBE_CORNER_COS - sin_r * _CUBE_CORNER_SIN - 1e-9
    straddles = ~ahead & (ce >= reach)
    lo_u, hi_u = np.full(len(ce), -1.0), np.full(len(ce), 1.0)
    lo_v, hi_v = lo_u.copy(), hi_u.copy()
    lo_u[ahead], hi_u[ahead] = _cap_range(ce[ahead], cs[ahead], sin_r[ahead])
    lo_v[ahead], hi_v[ahead] = _cap_range(ce[ahead], ct[ahead], sin_r[ahead])
    keep = (ahead | straddles) & (lo_u <= 1.0) & (hi_u >= -1.0) & (lo_v <= 1.0) & (hi_v >= -1.0)
    tri = np.flatnonzero(keep)
    u0, u1 = _cell_span(lo_u[tri] - 1e-9, hi_u[tri] + 1e-9, res)
    v0, v1 = _cell_span(lo_v[tri] - 1e-9, hi_v[tri] + 1e-9, res)
    width = v1 - v0 + 1
    count = (u1 - u0 + 1) * width
    owner = np.repeat(np.arange(len(tri)), count)
    local = np.arange(owner.size) - np.repeat(np.cumsum(count) - count, count)
    cells = (u0[owner] + local // width[owner]) * res + v0[owner] + local % width[owner]
    return tri[owner], cells


def _cell_centres(res: int) -> np.ndarray:
    """(6 res^2, 3) unit direction through the centre of every cell, in :func:`_cube_cells` order."""
    g = -1.0 + (2.0 * np.arange(res) + 1.0) / res
    u, v = np.meshgrid(g, g, indexing="ij")
    out = []
    for axis in range(3):
        for negative in (0, 1):
            d = np.empty((res * res, 3))
            d[:, axis] = -1.0 if negative else 1.0
            d[:, (axis + 1) % 3] = u.ravel()
            d[:, (axis + 2) % 3] = v.ravel()
            out.append(d)
    out = np.concatenate(out)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _inside(edge: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Whether each q (m, 3) lies in its triangle, given the triangles' ``edge`` (m, 3, 3)."""
    w = np.einsum("mij,mj->mi", edge, q)
    w0, w1, w2 = w[:, 0], w[:, 1], w[:, 2]
    total = w0 + w1 + w2
    return (total > 0.0) & (np.minimum(np.minimum(w0, w1), w2) >= -_INSIDE * total)


def locate(grid: Grid, q: np.ndarray) -> np.ndarray:
    """Index of a triangle containing each unit query (m, 3) -> (m,) int64.

    Tries the cell's candidates in order, each round vectorized over the
    queries still unresolved; whatever round-off leaves unresolved falls
    back to a test against every triangle.
    """
    cell = _cube_cells(q, grid.res)
    first = grid.start[cell]
    count = grid.start[cell + 1] - first
    found = np.full(len(q), -1, dtype=np.int64)
    active = np.arange(len(q))
    rank = 0
    while len(active):
        active = active[count[active] > rank]
        candidate = grid.tris[first[active] + rank]
        ok = _inside(grid.edge[candidate], q[active])
        found[active[ok]] = candidate[ok]
        active = active[~ok]
        rank += 1
    lost = np.flatnonzero(found < 0)
    if len(lost):
        found[lost] = _locate_brute_force(grid.edge, q[lost])
    return found


def _locate_brute_force(edge: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The triangle in which each query lies deepest (largest smallest barycentric)."""
    out = np.empty(len(q), dtype=np.int64)
    rows = max(1, (1 << 20) // len(edge))
    for lo in range(0, len(q), rows):
        w = np.einsum("fij,mj->mfi", edge, q[lo:lo + rows])
        total = w.sum(axis=2)
        depth = np.where(total > 0.0, w.min(axis=2) / np.where(total > 0.0, total, 1.0), -np.inf)
        out[lo:lo + rows] = np.argmax(depth, axis=1)
    return out


def barycentric_weights(grid: Grid, tri: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Normalized barycentrics (m, 3) of q in triangles ``tri``.

    Each coordinate is taken relative to a vertex its edge plane passes
    through, (q - b) . (b x c), so it is exactly 0 when q is that vertex
    however small the triangle.
    """
    w = np.einsum("mij,mij->mi", grid.edge[tri], q[:, None, :] - grid.pivot[tri])
    w[w < _SNAP * (w[:, 0] + w[:, 1] + w[:, 2])[:, None]] = 0.0
    return w / (w[:, 0] + w[:, 1] + w[:, 2])[:, None]


def merge_twins(idx: np.ndarray, w: np.ndarray) -> None:
    """Add weights of repeated indices (a direction and its mirror) into one slot, in place.

    ``idx`` (m, 3) int32 and ``w`` (m, 3) float64, modified in place.
    """
    for i, j in ((0, 1), (0, 2), (1, 2)):
        same = idx[:, i] == idx[:, j]
        w[same, i] += w[same, j]
        w[same, j] = 0.0


def sort3_descending(idx: np.ndarray, w: np.ndarray) -> None:
    """Sort each row of 3 by decreasing weight, in place (a 3-element sorting network).

    ``idx`` (m, 3) int32 and ``w`` (m, 3) float64, permuted together.
    """
    for i, j in ((0, 1), (1, 2), (0, 1)):
        swap = w[:, j] > w[:, i]
        wi, wj = w[:, i].copy(), w[:, j].copy()
        w[:, i], w[:, j] = np.where(swap, wj, wi), np.where(swap, wi, wj)
        ii, ij = idx[:, i].copy(), idx[:, j].copy()
        idx[:, i], idx[:, j] = np.where(swap, ij, ii), np.where(swap, ii, ij)

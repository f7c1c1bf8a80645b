"""Implicit yarn surfaces around Bézier skeletons, triangulated on a periodic grid (thesis 8.3).

The thesis builds the micro geometry of knits and weaves as implicit
surfaces whose skeletons are Bézier curves and meshes them with marching
cubes [Lorensen87]. Here the implicit function is the distance to the yarn
centrelines minus the yarn radius,

    f(p) = min over yarns k and their periodic images of ( dist(p, C_k) - r_k ),

so ``f = 0`` is exactly the union of the round yarn tubes (neighbouring
yarns that keep their distance stay apart; the field has a crease where two
tubes would meet). Distances are taken to a dense polyline of each Bézier
curve (chords much shorter than a voxel) and only within a narrow band
around the surface; farther away f is clamped.

The grid is periodic in x and y: ``nx × ny`` nodes per period
(``x_i = i px / nx``) with indices taken modulo the grid, so the field
and the mesh are periodic by construction. In z the grid covers the yarns
plus a margin of at least two voxels (f > 0 on its top and bottom layers,
so the surface is closed there).

Triangulation is *marching tetrahedra on the marching-cubes grid*: every
cube is split into the 6 tetrahedra of the Freudenthal (Kuhn) subdivision
(vertices 000, e_a, e_a + e_b, 111 for each permutation (a, b, c) of the
axes). The split is the same in every cube, so the diagonals on shared cube
faces agree and the surface is watertight, and a tetrahedron has no
ambiguous cases: 1 or 3 corners inside give one triangle, 2 give a quad
(two triangles). No lookup table is needed: each tetrahedron's corners are
sorted inside-first and the triangle is oriented afterwards so its normal
points from the inside corners to the outside ones.

Vertices lie on grid edges at the linear zero crossing; a vertex is shared
by all triangles on its edge. Cubes in the last column/row of the period
reach past the border: their vertices keep unwrapped coordinates
(``x`` up to ``px + dx``), so every triangle is small and the mesh is
continuous across the border. The vertices beyond the border coincide,
modulo the period, with vertices at the start of the period: the mesh is
watertight after welding modulo ``(px, py)``.

Normals are the normalized field gradient (central differences, periodic),
interpolated along the edge; face materials are the material id of the
nearest skeleton segment at an inside corner of the tetrahedron.
"""

from __future__ import annotations

import itertools
import math
from typing import Optional

import numpy as np

from ..core.vectors import face_cross, normalized_or, unit_rows
from ..core.errors import InputError
from .tile import ClothTile, MeshTile, YarnCurve

__all__ = ["implicit_mesh", "distance_field", "marching_tetrahedra", "FREUDENTHAL_TETRAHEDRA"]


def _freudenthal() -> np.ndarray:
    """(6,4) int: the cube corners (bit 0 = x, bit 1 = y, bit 2 = z) of the Freudenthal tetrahedra."""
    tets = []
    for perm in itertools.permutations(range(3)):
        corner, path = 0, [0]
        for axis in perm:
            corner |= 1 << axis
            path.append(corner)
        tets.append(path)
    return np.array(tets, dtype=np.int64)


FREUDENTHAL_TETRAHEDRA = _freudenthal()


def _polyline(curve: YarnCurve, spacing: float):
    """Dense polyline pieces of a curve: starts, ends (P,3) and segment index (P,)."""
    c = curve.control
    chord = np.linalg.norm(np.diff(c, axis=1), axis=-1).sum(axis=1)  # control polygon length >= arc
    n = int(np.clip(np.ceil(chord.max() / spacing), 2, 4096))
    u = np.arange(n + 1) / n
    b = np.stack([(1 - u) ** 3, 3 * u * (1 - u) ** 2, 3 * u * u * (1 - u), u ** 3], axis=1)
    pts = np.einsum("nk,skc->snc", b, c)  # (S, n+1, 3)
    a = pts[:, :-1].reshape(-1, 3)
    e = pts[:, 1:].reshape(-1, 3)
    seg = np.repeat(np.arange(len(c)), n)
    return a, e, seg


def _grid(tile: ClothTile, voxel, resolution):
    """Grid geometry: (nx, ny, nz), (dx, dy, dz), z0."""
    px, py = (float(v) for v in tile.period)
    if not tile.yarns:
        raise InputError(f"implicit mesh of {tile.name!r}: the tile has no yarns")
    rmax = max(c.radius for c in tile.yarns)
    rmin = min(c.radius for c in tile.yarns)
    zs = np.concatenate([c.control[..., 2].ravel() for c in tile.yarns])
    zlo, zhi = float(zs.min()) - rmax, float(zs.max()) + rmax  # the Bézier hull bounds the curve
    if resolution is not None:
        try:
            nx, ny, nz = (int(v) for v in resolution)
        except (TypeError, ValueError):
            raise InputError(f"implicit mesh: resolution must be three integers, got {resolution!r}") from None
        if min(nx, ny) < 4 or nz < 6:
            raise InputError(f"implicit mesh: resolution must be at least 4 × 4 × 6, got {resolution!r}")
        dz = (zhi - zlo) / (nz - 5)  # two voxels of margin above and below, plus rounding
        z0 = zlo - 2.5 * dz
    else:
        if voxel is None:
            voxel = rmin / 3.0
        voxel = float(voxel)
        if not math.isfinite(voxel) or voxel <= 0:
            raise InputError(f"implicit mesh: voxel must be a positive number, got {voxel!r}")
        nx, ny = max(4, int(math.ceil(px / voxel))), max(4, int(math.ceil(py / voxel)))
        dz = voxel
        nz = int(math.ceil((zhi - zlo) / dz)) + 5
        z0 = 0.5 * (zlo + zhi) - 0.5 * (nz - 1) * dz
    if nx * ny * nz > 64_000_000:
        raise InputError(f"implicit mesh: grid {nx}×{ny}×{nz} is too large; use a larger voxel")
    return (nx, ny, nz), (px / nx, py / ny, dz), z0


def distance_field(tile: ClothTile, shape, step, z0):
    """Narrow-band implicit function ``dist - r`` and nearest-segment material on the periodic grid.

    Parameters
    ----------
    tile : ClothTile
    shape : (3,) int
        ``(nx, ny, nz)``; node ``(i, j, k)`` is at ``(i dx, j dy, z0 + k dz)``,
        periodic in i and j.
    step : (3,) float
        ``(dx, dy, dz)``.
    z0 : float

    Returns
    -------
    field : (nx, ny, nz) float64
        Negative inside a yarn; clamped to the band width far from all yarns.
    material : (nx, ny, nz) int32
        Material id of the nearest skeleton segment (-1 far from all yarns).
    """
    nx, ny, nz = shape
    step = np.asarray(step, float)
    band = 2.5 * float(step.max())
    field = np.full(shape, np.inf)
    material = np.full(shape, -1, np.int32)
    spacing = 0.5 * float(step.min())
    for curve in tile.yarns:
        a, e, seg = _polyline(curve, spacing)
        reach = curve.radius + band
        lo = np.floor((np.minimum(a, e) - reach - [0, 0, z0]) / step).astype(np.int64)
        hi = np.floor((np.maximum(a, e) + reach - [0, 0, z0]) / step).astype(np.int64) + 1
        mats = curve.materials[seg]
        for p in range(len(a)):
            rng = []
            for ax, n in enumerate(shape):
                i0, i1 = int(lo[p, ax]), int(hi[p, ax])
                if ax == 2:
                    i0, i1 = max(i0, 0), min(i1, n - 1)
                elif i1 - i0 + 1 > n:  # box wider than the period: every node once, nearest image
                    mid = (i0 + i1) // 2
                    i0, i1 = mid - n // 2, mid - n // 2 + n - 1
                rng.append(np.arange(i0, i1 + 1))
            if len(rng[2]) == 0:
                continue
            ix, iy, iz = np.meshgrid(*rng, indexing="ij")
            q = np.stack([ix * step[0], iy * step[1], z0 + iz * step[2]], axis=-1)
            d = e[p] - a[p]
            dd = float(d @ d)
            rel = q - a[p]
            t = np.clip((rel @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(q.shape[:-1])
            dist = np.linalg.norm(rel - t[..., None] * d, axis=-1) - curve.radius
            idx = (ix % nx, iy % ny, iz)
            cur = field[idx]
            better = dist < cur
            if better.any():
                sel = tuple(k[better] for k in idx)
                field[sel] = dist[better]
                material[sel] = mats[p]
    np.minimum(field, band, out=field)
    # keep vertices off the nodes (a zero on a node would put several vertices on one point):
    # the surface moves by at most 1e-3 voxel
    tiny = 1e-3 * float(step.min())
    field[np.abs(field) < tiny] = tiny
    return field, material


def _gradient(field: np.ndarray, step) -> np.ndarray:
    """(nx, ny, nz, 3) central-difference gradient, periodic in x and y."""
    gx = (np.roll(field, -1, 0) - np.roll(field, 1, 0)) / (2 * step[0])
    gy = (np.roll(field, -1, 1) - np.roll(field, 1, 1)) / (2 * step[1])
    gz = np.gradient(field, step[2], axis=2)
    return np.stack([gx, gy, gz], axis=-1)


def marching_tetrahedra(field: np.ndarray, material: np.ndarray, step, z0):
    """Triangulate ``field = 0`` on a grid periodic in x and y (Freudenthal tetrahedra).

    Parameters
    ----------
    field : (nx, ny, nz) float64
        Negative inside.
    material : (nx, ny, nz) int32
    step : (3,) float
    z0 : float

    Returns
    -------
    vertices : (V,3) float64
        Unwrapped: x in ``[0, px + dx]``, y in ``[0, py + dy]``.
    faces : (F,3) int64
        Counter-clockwise seen from outside.
    face_material : (F,) int32
    normals : (V,3) float32
    """
    nx, ny, nz = field.shape
    step = np.asarray(step, float)
    ex, ey = nx + 1, ny + 1  # extended (unwrapped) node lattice

    def ext_id(i, j, k):
        return (i * ey + j) * nz + k

    inside = field < 0
    # active cubes: corners not all on one side
    ci, cj, ck = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz - 1), indexing="ij")
    ci, cj, ck = ci.ravel(), cj.ravel(), ck.ravel()
    bits = np.arange(8)
    bx, by, bz = bits & 1, (bits >> 1) & 1, (bits >> 2) & 1
    cin = inside[(ci[:, None] + bx) % nx, (cj[:, None] + by) % ny, ck[:, None] + bz]  # (C, 8)
    n_in = cin.sum(1)
    act = (n_in > 0) & (n_in < 8)
    ci, cj, ck = ci[act], cj[act], ck[act]
    empty = (np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int32), np.zeros((0, 3), np.float32))
    if len(ci) == 0:
        return empty
    tet = FREUDENTHAL_TETRAHEDRA  # (6,4) corner bits
    # per tetrahedron corner: unwrapped lattice coordinates
    ti = (ci[:, None, None] + bx[tet]).reshape(-1, 4)
    tj = (cj[:, None, None] + by[tet]).reshape(-1, 4)
    tk = (ck[:, None, None] + bz[tet]).reshape(-1, 4)
    f = field[ti % nx, tj % ny, tk]
    ins = f < 0
    cnt = ins.sum(1)
    keep = (cnt > 0) & (cnt < 4)
    ti, tj, tk, f, ins, cnt = ti[keep], tj[keep], tk[keep], f[keep], ins[keep], cnt[keep]
    # sort corners inside-first (stable): [inside..., outside...]
    order = np.argsort(~ins, axis=1, kind="stable")
    take = lambda arr: np.take_along_axis(arr, order, axis=1)  # noqa: E731
    ti, tj, tk, f = take(ti), take(tj), take(tk), take(f)
    mat_t = material[ti[:, 0] % nx, tj[:, 0] % ny, tk[:, 0]]  # an inside corner
    pos = np.stack([ti * step[0], tj * step[1], z0 + tk * step[2]], axis=-1)  # (T,4,3)
    ids = ext_id(ti, tj, tk)  # (T,4)
    # triangles as lists of corner-pairs (a, b) per triangle vertex, a inside, b outside
    tris_a, tris_b, tris_t = [], [], []
    one = np.nonzero(cnt == 1)[0]  # corner 0 inside
    if len(one):
        tris_a.append(np.zeros((len(one), 3), np.int64))
        tris_b.append(np.tile([1, 2, 3], (len(one), 1)))
        tris_t.append(one)
    three = np.nonzero(cnt == 3)[0]  # corner 3 outside
    if len(three):
        tris_a.append(np.tile([0, 1, 2], (len(three), 1)))
        tris_b.append(np.full((len(three), 3), 3))
        tris_t.append(three)
    two = np.nonzero(cnt == 2)[0]  # 0, 1 inside; 2, 3 outside: quad (0,2) (0,3) (1,3) (1,2)
    if len(two):
        for a_, b_ in (([0, 0, 1], [2, 3, 3]), ([0, 1, 1], [2, 3, 2])):
            tris_a.append(np.tile(a_, (len(two), 1)))
            tris_b.append(np.tile(b_, (len(two), 1)))
            tris_t.append(two)
    A = np.concatenate(tris_a)
    B = np.concatenate(tris_b)
    T = np.concatenate(tris_t)
    ida = ids[T[:, None], A]
    idb = ids[T[:, None], B]
    n_nodes = ex * ey * nz
    key = ida * n_nodes + idb  # a is always the inside corner: the key names the edge uniquely
    uniq, first, inv = np.unique(key.ravel(), return_index=True, return_inverse=True)
    faces = inv.reshape(-1, 3).astype(np.int64)
    # vertex positions and normals from the first triangle corner naming each edge
    tt = np.repeat(T, 3)[first]
    aa, bb = A.ravel()[first], B.ravel()[first]
    fa, fb = f[tt, aa], f[tt, bb]
    s = (fa / (fa - fb))[:, None]
    pa, pb = pos[tt, aa], pos[tt, bb]
    verts = pa + s * (pb - pa)
    grad = _gradient(field, step)
    ga = grad[ti[tt, aa] % nx, tj[tt, aa] % ny, tk[tt, aa]]
    gb = grad[ti[tt, bb] % nx, tj[tt, bb] % ny, tk[tt, bb]]
    g = ga + s * (gb - ga)
    g = normalized_or(g, unit_rows(pb - pa), eps=1e-12)  # a vanishing gradient: the edge, inside -> outside
    # orient: normal from the tetrahedron's inside corners towards its outside corners
    nrm = face_cross(verts, faces)
    k_in = np.where(cnt[T] >= 1, cnt[T], 1)
    cidx = np.arange(4)
    w_in = (cidx[None, :] < k_in[:, None]).astype(float)
    pT = pos[T]
    out_dir = ((1 - w_in)[..., None] * pT).sum(1) / (4 - k_in)[:, None] - (w_in[..., None] * pT).sum(1) / k_in[:, None]
    flip = (nrm * out_dir).sum(1) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    # no triangle is dropped, not even a sliver: that keeps the mesh closed
    return verts, faces, mat_t[T].astype(np.int32), g.astype(np.float32)


def implicit_mesh(tile: ClothTile, *, voxel: Optional[float] = None, resolution=None,
                  name: Optional[str] = None) -> MeshTile:
    """Mesh a tile's yarns as the zero set of an implicit function, by marching tetrahedra.

    Parameters
    ----------
    tile : ClothTile
        Its ``yarns`` (Bézier centrelines with radii and per-segment
        material ids) are the skeletons; strands are not used.
    voxel : float, optional
        Grid spacing in scene units (default: the thinnest yarn radius / 3).
        The period is divided into whole cells, so dx, dy are at most this.
    resolution : (3,) int, optional
        ``(nx, ny, nz)`` grid nodes (per period in x and y; z covers the
        yarns with two voxels to spare). Overrides ``voxel``.
    name : str, optional
        Mesh name (default: the tile's name + ``"-implicit"``).

    Returns
    -------
    MeshTile
        Periodic (``period`` = the tile's), counter-clockwise faces, smooth
        normals from the field gradient, face materials from the nearest
        skeleton segment, the tile's material names.
    """
    if not isinstance(tile, ClothTile):
        raise InputError(f"implicit mesh: expected a ClothTile, got {type(tile).__name__}")
    shape, step, z0 = _grid(tile, voxel, resolution)
    field, material = distance_field(tile, shape, step, z0)
    verts, faces, fmat, normals = marching_tetrahedra(field, material, step, z0)
    if len(faces) == 0:
        raise InputError(f"implicit mesh of {tile.name!r}: the grid is too coarse to resolve the yarns")
    return MeshTile(vertices=verts, faces=faces, period=tile.period, face_material=fmat, normals=normals,
                    material_names=tile.material_names,
                    name=name if name is not None else f"{tile.name}-implicit")

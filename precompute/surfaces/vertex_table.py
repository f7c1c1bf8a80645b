"""Vertex tables (thesis 7.3): one surface sample per mesh vertex, optionally after refining the mesh.

Periodic twins on opposite tile borders share one table entry. Primary
lookups interpolate over the hit triangle's three vertices with the
barycentric weights (Gouraud), secondary lookups take the nearest vertex of
the hit triangle (:class:`~precompute.surfaces.protocol.Surface`).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.vectors import face_areas
from ..geometry.tile import MeshTile
from .prepare import DEFAULT_TOL, any_tangent, edge_lengths, periodic_twins, prepare_mesh, ray_lift, tile_scale
from .protocol import Surface

__all__ = ["edge_turns", "refine", "split_edges", "vertex_surface"]


def refine(mesh: MeshTile, max_edge: Optional[float] = None, *, max_angle: Optional[float] = None,
           max_vertices: Optional[int] = None, max_rounds: int = 12) -> MeshTile:
    """Split edges at their midpoints until none is longer than ``max_edge`` or turns more than ``max_angle``.

    Splitting edges (not triangles) keeps the mesh free of T-junctions: each
    triangle is re-triangulated by how many of its edges were split (2, 3 or
    4 triangles). New vertices get the normalized mean normal of the edge's
    ends; per-corner UVs and face materials are carried over.

    The *turn* of an edge is the angle between the smooth normals of its
    ends: its length times the surface's curvature along it. Splitting by
    turn is adaptive: around a thin yarn (curvature 1/r) the edges are split,
    along it (nearly straight) they are not (docs/method.md, "Surface
    sampling of mesh tiles").

    Parameters
    ----------
    mesh : MeshTile
        A prepared mesh (normals known).
    max_edge : float, optional
        Longest edge allowed, scene units.
    max_angle : float, optional
        Largest turn of an edge allowed, radians.
    max_vertices : int, optional
        Stop before a round that would take the mesh past this many vertices.
    max_rounds : int
        Cap on the rounds of splitting (each halves the longest edges).

    Returns
    -------
    MeshTile
    """
    if max_edge is not None and not (np.isfinite(max_edge) and max_edge > 0):
        raise InputError(f"max_edge must be a positive length, got {max_edge!r}")
    if max_angle is not None and not (np.isfinite(max_angle) and 0 < max_angle < np.pi):
        raise InputError(f"max_angle must be an angle in (0, π) radians, got {max_angle!r}")
    v = mesh.vertices.copy()
    f = mesh.faces.copy()
    n = mesh.normals.astype(np.float64).copy()
    uv = None if mesh.uv is None else mesh.uv.astype(np.float64).copy()
    mat = mesh.face_material.copy()
    for _ in range(max_rounds):
        long = split_edges(v, f, n, max_edge, max_angle)
        if not long.any():
            break
        if max_vertices is not None and len(v) + _unique_edges(f, long) > max_vertices:
            break
        v, f, n, uv, mat = _split_round(v, f, n, uv, mat, long)
    return MeshTile(vertices=v, faces=f, period=mesh.period, face_material=mat, normals=n.astype(np.float32),
                    uv=None if uv is None else uv.astype(np.float32), material_names=mesh.material_names,
                    name=mesh.name)


def edge_turns(n: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(F,3) float64 angle in radians between the unit normals ``n`` (V,3) of the ends of edge k = (f[k], f[k+1])."""
    nn = np.asarray(n, dtype=np.float64)
    cos = np.stack([np.einsum("ij,ij->i", nn[f[:, k]], nn[f[:, (k + 1) % 3]]) for k in range(3)], axis=1)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def split_edges(v, f, n, max_edge: Optional[float], max_angle: Optional[float]) -> np.ndarray:
    """(F,3) bool: edge k of each triangle is longer than ``max_edge`` or turns more than ``max_angle`` (either may be None)."""
    long = np.zeros(f.shape, bool)
    if max_edge is not None:
        long |= edge_lengths(v, f) > max_edge
    if max_angle is not None:
        long |= edge_turns(n, f) > max_angle
    return long


def _unique_edges(f, long) -> int:
    """How many distinct edges ``long`` (F,3) marks (a shared edge counts once)."""
    e = np.stack([np.sort(f[:, [k, (k + 1) % 3]], axis=1) for k in range(3)], axis=1)[long]
    return len(np.unique(e, axis=0)) if len(e) else 0


def _split_round(v, f, n, uv, mat, long):
    """One round of edge splitting; ``long`` (F,3) marks edges k = (f[k], f[k+1])."""
    fe = np.stack([np.sort(f[:, [k, (k + 1) % 3]], axis=1) for k in range(3)], axis=1)  # (F,3,2)
    flat = fe.reshape(-1, 2)
    uniq, inv = np.unique(flat, axis=0, return_inverse=True)
    inv = inv.reshape(len(f), 3)
    # An edge is split when any triangle using it wants it split.
    split = np.zeros(len(uniq), bool)
    split[inv[long]] = True
    new_id = np.full(len(uniq), -1, np.int64)
    ns = int(split.sum())
    new_id[split] = len(v) + np.arange(ns)
    a, b = uniq[split, 0], uniq[split, 1]
    v = np.concatenate([v, 0.5 * (v[a] + v[b])])
    nm = n[a] + n[b]
    ln = np.linalg.norm(nm, axis=1, keepdims=True)
    nm = np.where(ln > 1e-12, nm / np.where(ln > 1e-12, ln, 1.0), n[a])
    n = np.concatenate([n, nm])
    mid = new_id[inv]  # (F,3) midpoint vertex of edge k or -1
    s = mid >= 0
    cnt = s.sum(axis=1)
    fuv_mid = None if uv is None else 0.5 * (uv + np.roll(uv, -1, axis=1))  # (F,3,2) midpoint uv of edge k
    out_f, out_m, out_uv = [], [], []

    def emit(rows, tri, tri_uv):
        out_f.append(tri)
        out_m.append(mat[rows])
        if uv is not None:
            out_uv.append(tri_uv)

    # Rotate each face so its pattern is canonical: r such that corner order is (r, r+1, r+2).
    for c in range(4):
        rows = np.flatnonzero(cnt == c)
        if len(rows) == 0:
            continue
        if c == 0:
            emit(rows, f[rows], None if uv is None else uv[rows])
            continue
        sr = s[rows]
        if c == 1:
            r = np.argmax(sr, axis=1)  # the split edge becomes edge 0
        elif c == 2:
            r = (np.argmin(sr, axis=1) + 1) % 3  # the unsplit edge becomes edge 2
        else:
            r = np.zeros(len(rows), np.int64)
        idx = (r[:, None] + np.arange(3)[None]) % 3
        vv = np.take_along_axis(f[rows], idx, axis=1)
        mm = np.take_along_axis(mid[rows], idx, axis=1)
        A, B, C = vv[:, 0], vv[:, 1], vv[:, 2]
        M0, M1, M2 = mm[:, 0], mm[:, 1], mm[:, 2]
        if uv is not None:
            uu = np.take_along_axis(uv[rows], idx[:, :, None], axis=1)
            um = np.take_along_axis(fuv_mid[rows], idx[:, :, None], axis=1)
            uA, uB, uC, u0, u1, u2 = uu[:, 0], uu[:, 1], uu[:, 2], um[:, 0], um[:, 1], um[:, 2]
        else:
            uA = uB = uC = u0 = u1 = u2 = None

        def tri(p, q, w, up=None, uq=None, uw=None):
            return np.stack([p, q, w], 1), (None if uv is None else np.stack([up, uq, uw], 1))

        if c == 1:
            parts = [tri(A, M0, C, uA, u0, uC), tri(M0, B, C, u0, uB, uC)]
        elif c == 2:
            parts = [tri(M0, B, M1, u0, uB, u1), tri(A, M0, M1, uA, u0, u1), tri(A, M1, C, uA, u1, uC)]
        else:
            parts = [tri(A, M0, M2, uA, u0, u2), tri(M0, B, M1, u0, uB, u1), tri(M2, M1, C, u2, u1, uC),
                     tri(M0, M1, M2, u0, u1, u2)]
        for t, tu in parts:
            emit(rows, t, tu)
    f = np.concatenate(out_f)
    mat = np.concatenate(out_m)
    uv = None if uv is None else np.concatenate(out_uv)
    return v, f, n, uv, mat


def vertex_surface(mesh: MeshTile, *, max_edge: Optional[float] = None, max_angle: Optional[float] = None,
                   max_vertices: Optional[int] = None, tol: float = DEFAULT_TOL) -> Surface:
    """A vertex table (thesis 7.3): one entry per vertex of the (refined) mesh.

    Parameters
    ----------
    mesh : MeshTile
        Prepared here with :func:`prepare_mesh` (warnings are dropped; call
        it yourself to see them).
    max_edge : float, optional
        Refine (:func:`refine`) until no edge is longer, in scene units.
    max_angle : float, optional
        Refine until no edge turns more (angle between its ends' normals),
        radians.
    max_vertices : int, optional
        Cap on the refined mesh's vertices (:func:`refine`).
    tol : float
        Relative tolerance for welding periodic twins.

    Returns
    -------
    Surface
        ``kind="vertices"``, shape (T,); periodic twins (the same point on
        opposite tile borders) share one entry.
    """
    m, _ = prepare_mesh(mesh, tol=tol)
    if max_edge is not None or max_angle is not None:
        m = refine(m, None if max_edge is None else float(max_edge),
                   max_angle=None if max_angle is None else float(max_angle), max_vertices=max_vertices)
    v, f = m.vertices, m.faces
    twins = periodic_twins(m, tol * tile_scale(m) * 10)
    used = np.zeros(len(v), bool)
    used[f.ravel()] = True
    # Entries: the canonical twin of each used vertex, numbered in vertex order.
    canon_used = np.unique(twins[used])
    entry_of_canon = np.full(len(v), -1, np.int64)
    entry_of_canon[canon_used] = np.arange(len(canon_used))
    vertex_entry = entry_of_canon[twins]
    t = len(canon_used)
    positions = v[canon_used]
    normals = m.normals[canon_used].astype(np.float64)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    tangents = any_tangent(normals)
    areas = face_areas(v, f)
    area = np.zeros(t)
    for k in range(3):
        np.add.at(area, vertex_entry[f[:, k]], areas / 3.0)
    material = np.zeros(t, np.int32)
    sample_face = np.zeros(t, np.int64)
    # Material of an entry: that of (the last of) its adjacent faces.
    for k in range(3):
        material[vertex_entry[f[:, k]]] = m.face_material
        sample_face[vertex_entry[f[:, k]]] = np.arange(len(f))
    return Surface(
        kind="vertices", mesh=m, positions=positions, normals=normals.astype(np.float32),
        tangents=tangents.astype(np.float32), material=material, valid=np.ones(t, bool),
        gutter=np.zeros(t, bool), source=np.arange(t, dtype=np.int64), area=area, shape=(t,),
        vertex_entry=vertex_entry, sample_face=sample_face, lift=ray_lift(m),
    )

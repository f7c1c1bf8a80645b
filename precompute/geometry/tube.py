"""Tube meshes around strands: the triangle meshes of swept yarns."""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from ..core.limits import MAX_MESH_FACES, MAX_MESH_VERTICES
from .frames import flat_frames, frames
from .tile import ClothTile, MeshTile, Strand

__all__ = ["tube_mesh", "cloth_mesh"]

_EPS = 1e-12


def tube_mesh(strands, *, sides: int = 8, period=None, material_names=(), name: str = "tile") -> MeshTile:
    """Triangle mesh of tubes around strands.

    Each strand of P points becomes rings of ``sides`` vertices (radius the
    strand's, oriented by its rotation-minimizing frame), joined by quads
    split into two triangles, counter-clockwise seen from outside. A strand
    with a flattened ``section`` gets rings of that outline instead
    (:meth:`~precompute.geometry.sections.YarnSection.boundary`, same
    area as the round ring's circle; a profiled section's aspect at every
    point, :meth:`~precompute.geometry.sections.YarnSection.rings`), in the flat frame of
    :func:`~precompute.geometry.frames.flat_frames`.

    * Open strands (``shift`` None) are closed by a fan cap at each end
      around a centre vertex: each tube is a closed 2-manifold.
    * Periodic strands get one more ring, the first ring plus ``shift``
      (bit for bit), and no caps: the tube is open at its ends, but welding
      vertices modulo the period (see
      :func:`~precompute.geometry.checks.is_watertight_modulo_period`) closes
      it into a 2-manifold (a torus in the periodic tile).

    Parameters
    ----------
    strands : sequence of Strand
    sides : int
        Vertices per ring, >= 3.
    period : (2,) float or None
        Stored on the mesh.
    material_names : tuple of str
    name : str

    Returns
    -------
    MeshTile
        Vertices strand by strand; smooth normals (radial on the tube, ∓t at
        the cap centres); per-corner UVs: u = arc length / strand length
        (0..1 along the tube), v = ring angle / 2π in [0, 1] (the seam corner
        gets v = 1, no duplicated vertices); caps use a disk map
        ``(0.5 + 0.5 cos θ, 0.5 + 0.5 sin θ)``. ``face_material`` is each
        strand's material.
    """
    strands = list(strands)
    S = int(sides)
    if S < 3:
        raise InputError(f"tube sides must be >= 3, got {sides!r}")
    if not strands:
        raise InputError("tube mesh needs at least one strand")
    for st in strands:
        if not isinstance(st, Strand):
            raise InputError(f"tube mesh: expected Strand objects, got {type(st).__name__}")
    npts = np.array([len(st.points) for st in strands])
    # Each point becomes a ring of S vertices and 2 S triangles: refuse a mesh over the limits before building it.
    if int(npts.sum()) * S > MAX_MESH_VERTICES or 2 * int(npts.sum()) * S > MAX_MESH_FACES:
        raise InputError(f"tube mesh {name!r}: {int(npts.sum())} strand points × {S} sides would exceed the "
                         f"limits of {MAX_MESH_VERTICES} vertices and {MAX_MESH_FACES} faces")
    periodic = np.array([st.shift is not None for st in strands])
    rings = npts + periodic  # periodic strands carry the closing ring
    nv = rings * S + 2 * (~periodic)
    nfaces = (rings - 1) * S * 2 + 2 * S * (~periodic)
    voff = np.concatenate([[0], np.cumsum(nv)])
    foff = np.concatenate([[0], np.cumsum(nfaces)])
    V = np.empty((voff[-1], 3))
    NR = np.empty((voff[-1], 3))
    F = np.empty((foff[-1], 3), dtype=np.int64)
    UV = np.empty((foff[-1], 3, 2), dtype=np.float32)
    FM = np.empty(foff[-1], dtype=np.int32)
    theta = 2 * np.pi * np.arange(S) / S
    cs, sn = np.cos(theta), np.sin(theta)
    kk = np.arange(S)
    k1 = (kk + 1) % S
    for P in np.unique(npts):
        for per in (False, True):
            idx = np.flatnonzero((npts == P) & (periodic == per))
            if len(idx) == 0:
                continue
            K = len(idx)
            pts = np.stack([strands[i].points for i in idx])
            rad = np.array([strands[i].radius for i in idx])
            sh = np.stack([strands[i].shift for i in idx]) if per else None
            t, n, b, length, s = frames(pts, sh)
            radial = cs[None, None, :, None] * n[:, :, None] + sn[None, None, :, None] * b[:, :, None]
            ring = pts[:, :, None] + rad[:, None, None, None] * radial  # (K,P,S,3)
            for k in np.flatnonzero([strands[i].section is not None for i in idx]):
                ring[k], radial[k] = _flat_ring(strands[idx[k]], pts[k], t[k], n[k], theta)
            if per:
                ring = np.concatenate([ring, ring[:, :1] + sh[:, None, None]], axis=1)
                radial = np.concatenate([radial, radial[:, :1]], axis=1)
                u = np.concatenate([s, length[:, None]], axis=1) / np.maximum(length[:, None], _EPS)
            else:
                u = s / np.maximum(s[:, -1:], _EPS)
            Pr = ring.shape[1]
            verts = ring.reshape(K, Pr * S, 3)
            norms = radial.reshape(K, Pr * S, 3)
            # Tube quads: ring i, corner k -> vertex i*S + k.
            i = np.arange(Pr - 1)[:, None]
            a = i * S + kk
            bq = i * S + k1
            c = (i + 1) * S + k1
            d = (i + 1) * S + kk
            tri = np.stack([np.stack([a, c, d], -1), np.stack([a, bq, c], -1)], axis=2).reshape(-1, 3)
            ui, ui1 = u[:, :-1, None], u[:, 1:, None]  # (K,Pr-1,1)
            v0 = np.broadcast_to(kk / S, (K, Pr - 1, S))
            v1 = np.broadcast_to((kk + 1) / S, (K, Pr - 1, S))
            U0 = np.broadcast_to(ui, (K, Pr - 1, S))
            U1 = np.broadcast_to(ui1, (K, Pr - 1, S))
            uv_a, uv_b = np.stack([U0, v0], -1), np.stack([U0, v1], -1)
            uv_c, uv_d = np.stack([U1, v1], -1), np.stack([U1, v0], -1)
            uvt = np.stack([np.stack([uv_a, uv_c, uv_d], -2), np.stack([uv_a, uv_b, uv_c], -2)], axis=3)
            uvt = uvt.reshape(K, -1, 3, 2)
            if not per:
                c0, c1 = Pr * S, Pr * S + 1
                last = (Pr - 1) * S
                cap0 = np.stack([np.full(S, c0), k1, kk], -1)
                cap1 = np.stack([np.full(S, c1), last + kk, last + k1], -1)
                tri = np.concatenate([tri, cap0, cap1])
                verts = np.concatenate([verts, pts[:, :1], pts[:, -1:]], axis=1)
                norms = np.concatenate([norms, -t[:, :1], t[:, -1:]], axis=1)
                disk = np.stack([0.5 + 0.5 * cs, 0.5 + 0.5 * sn], -1)  # (S,2)
                centre = np.full((S, 2), 0.5)
                cuv0 = np.stack([centre, disk[k1], disk[kk]], 1)
                cuv1 = np.stack([centre, disk[kk], disk[k1]], 1)
                caps = np.broadcast_to(np.concatenate([cuv0, cuv1])[None], (K, 2 * S, 3, 2))
                uvt = np.concatenate([uvt, caps], axis=1)
            nvg, nfg = verts.shape[1], len(tri)
            vrow = voff[idx][:, None] + np.arange(nvg)[None]
            frow = foff[idx][:, None] + np.arange(nfg)[None]
            V[vrow] = verts
            NR[vrow] = norms
            F[frow] = tri[None] + voff[idx][:, None, None]
            UV[frow] = uvt
            FM[frow] = np.array([strands[j].material for j in idx])[:, None]
    return MeshTile(V, F, period, FM, NR.astype(np.float32), UV, tuple(material_names), name)


def _flat_ring(strand: Strand, pts, t, n, theta):
    """Rings ``(P,S,3)`` and outward normals ``(P,S,3)`` of a strand with a flattened section."""
    w, u = flat_frames(t, n)
    xy, nxy = strand.section.rings(theta, strand.radius, len(pts))  # (P,S,2) each, the aspect at every point
    ring = pts[:, None] + xy[:, :, :1] * w[:, None] + xy[:, :, 1:] * u[:, None]
    normal = nxy[:, :, :1] * w[:, None] + nxy[:, :, 1:] * u[:, None]
    return ring, normal


def cloth_mesh(tile: ClothTile, sides: int = 8) -> MeshTile:
    """:func:`tube_mesh` of a cloth tile's strands, with its period, material names and name."""
    if not isinstance(tile, ClothTile):
        raise InputError(f"cloth_mesh needs a ClothTile, got {type(tile).__name__}")
    return tube_mesh(tile.strands, sides=sides, period=tile.period, material_names=tile.material_names,
                     name=tile.name)

"""Discretizations of general micro geometry for light transport (thesis 7.2, 7.3).

A heightfield is sampled on its own texture. General geometry (woven and
knitted tube meshes) needs a set of surface samples from which visibility
rays start and which the ray hits can be looked up in. Two kinds, one
interface (:class:`Surface`):

* **atlas** (7.2): a parameterization of the mesh into one texture, from the
  mesh's own per-corner UVs when they are a bijection into [0, 1)², else
  made with xatlas (charts packed with padding). Every texel whose centre
  lies in a triangle of the atlas is a sample: its 3D point, interpolated
  smooth normal and tangent (direction of increasing atlas u). Empty texels
  next to a chart (the *gutter*, ``gutter`` texels wide) take the values of
  the nearest sample, so bilinear lookups near chart edges fetch sensible
  values. Hits are located by their atlas UV: bilinear taps for primary
  lookups, the texel containing the hit for secondary ones.
* **vertices** (7.3): one table entry per mesh vertex (periodic twins on
  opposite tile borders share one entry), optionally after refining the
  mesh until no edge is longer than ``max_edge``. Primary lookups
  interpolate over the hit triangle's three vertices with the barycentric
  weights (Gouraud), secondary lookups take the nearest vertex of the hit
  triangle.

Sample indices are flat: T = rows·cols for an atlas of shape (rows, cols),
T = number of table entries for a vertex table, whose shape is (T,).

Embree's barycentric convention is used throughout: a hit (face f, (u, v))
is the point (1−u−v)·v0 + u·v1 + v·v2 of triangle f.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..geometry.tile import MeshTile
from ..core.progress import Progress, report
from ..core.texels import bilinear_taps, nearest_texel
from ..core.vectors import face_areas, face_cross, face_normals

#: Relative tolerance (of the tile size) for welding periodic twins and
#: detecting degenerate triangles.
DEFAULT_TOL = 1e-6

#: A periodic mesh may span at most this many periods in x and y
#: (overhanging geometry continuing into the neighbours is fine — a single
#: knit course's loops reach about 2.1 course spacings; a mesh of three or
#: more repeats is not one tile).
MAX_EXTENT_PERIODS = 2.5

KINDS = ("atlas", "vertices")
UV_MODES = ("auto", "mesh", "xatlas")


# --------------------------------------------------------------------------
# The discretization
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Surface:
    """Surface samples of a mesh tile and how ray hits are looked up in them.

    Attributes
    ----------
    kind : str
        ``"atlas"`` or ``"vertices"``.
    mesh : MeshTile
        The prepared mesh (:func:`prepare_mesh`; refined for a vertex table)
        whose face indices :meth:`locate` and :meth:`nearest` take.
    positions : (T,3) float64
        Tile-space point of each sample (gutter texels: their source's).
    normals : (T,3) float32
        Unit smooth normals ((0, 0, 1) at empty atlas texels).
    tangents : (T,3) float32
        Unit tangents orthogonal to the normal (atlas: direction of
        increasing u; vertex table: any consistent choice).
    material : (T,) int32
        Material id of each sample (0 at empty texels).
    valid : (T,) bool
        Samples: atlas texels covered by a chart, every used vertex.
        Only these cast rays and carry light.
    gutter : (T,) bool
        Atlas texels outside the charts filled from the nearest sample
        (dilation); always False for a vertex table.
    source : (T,) int64
        The sample whose values each entry shows: itself for samples, the
        nearest sample for gutter texels, -1 for empty texels.
    area : (T,) float64
        Surface area each sample stands for (atlas: the texel's area mapped
        onto the surface; vertex table: a third of the adjacent triangles).
        Sums to the mesh area up to rasterization error.
    shape : tuple
        (rows, cols) of an atlas, (T,) of a vertex table; T = prod(shape).
    face_uv : (F,3,2) float64 or None
        Atlas coordinates of each triangle corner (atlas only).
    vertex_entry : (V,) int64 or None
        Table entry of each mesh vertex (vertex table only).
    sample_face : (T,) int64
        Triangle each sample lies on (-1 for empty texels; vertex table: one
        adjacent triangle).
    lift : float
        Ray origins are moved this far along the normal (scene units).
    """

    kind: str
    mesh: MeshTile
    positions: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    material: np.ndarray
    valid: np.ndarray
    gutter: np.ndarray
    source: np.ndarray
    area: np.ndarray
    shape: tuple
    face_uv: Optional[np.ndarray] = None
    vertex_entry: Optional[np.ndarray] = None
    sample_face: Optional[np.ndarray] = None
    lift: float = 0.0
    _face_fallback: Optional[np.ndarray] = None

    @property
    def n_samples(self) -> int:
        """T, the number of entries (including empty atlas texels)."""
        return len(self.positions)

    @property
    def periodic(self) -> bool:
        """Whether the tile repeats."""
        return self.mesh.period is not None

    @property
    def taps(self) -> int:
        """k, the number of entries :meth:`locate` interpolates (4 atlas, 3 vertices)."""
        return 4 if self.kind == "atlas" else 3

    def origins(self) -> np.ndarray:
        """(T,3) float64 ray origins: the samples lifted by :attr:`lift` along the normal."""
        return self.positions + self.lift * self.normals.astype(np.float64)

    def hit_points(self, face, barycentric) -> np.ndarray:
        """(R,3) float64 points of the (base-period) mesh at hits (face, (u, v))."""
        f = self.mesh.faces[np.asarray(face, dtype=np.int64)]
        b = np.asarray(barycentric, dtype=np.float64)
        v = self.mesh.vertices
        return (1 - b[:, 0] - b[:, 1])[:, None] * v[f[:, 0]] + b[:, :1] * v[f[:, 1]] + b[:, 1:2] * v[f[:, 2]]

    def locate(self, face, barycentric) -> tuple[np.ndarray, np.ndarray]:
        """Interpolating ("primary") lookup of ray hits.

        Parameters
        ----------
        face : (R,) int64
            Hit triangle of :attr:`mesh`.
        barycentric : (R,2) float64
            Embree (u, v) on it.

        Returns
        -------
        index : (R,k) int64
            Sample indices (k = 4: bilinear taps on the atlas, gutter taps
            replaced by their source sample; k = 3: the triangle's table
            entries).
        weight : (R,k) float32
            Interpolation weights, summing to 1.
        """
        face = np.asarray(face, dtype=np.int64).reshape(-1)
        b = np.asarray(barycentric, dtype=np.float64).reshape(-1, 2)
        if self.kind == "vertices":
            idx = self.vertex_entry[self.mesh.faces[face]]
            w = np.stack([1 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]], axis=1)
            return idx, np.clip(w, 0.0, 1.0).astype(np.float32)
        rows, cols = self.shape
        uv = self._uv(face, b)
        idx, w = bilinear_taps(uv, rows, cols, periodic=False)
        src = self.source[idx]
        w = np.where(src >= 0, w, 0.0)
        total = w.sum(axis=1)
        near = self.nearest(face, b)
        ok = total > 1e-9
        w = np.where(ok[:, None], w / np.where(ok, total, 1.0)[:, None], 0.0)
        src = np.where(src >= 0, src, near[:, None])
        # No sample around the hit at all: the nearest one takes it.
        w[~ok, 0] = 1.0
        src[~ok, 0] = near[~ok]
        return src.astype(np.int64), w.astype(np.float32)

    def nearest(self, face, barycentric) -> np.ndarray:
        """Quantizing ("secondary") lookup: (R,) int64 sample index of each hit.

        Atlas: the texel containing the hit's UV (through the gutter to its
        source; a triangle too small to hold a texel centre falls back to
        the sample nearest to it). Vertex table: the triangle's vertex
        nearest to the hit point.
        """
        face = np.asarray(face, dtype=np.int64).reshape(-1)
        b = np.asarray(barycentric, dtype=np.float64).reshape(-1, 2)
        if self.kind == "vertices":
            f = self.mesh.faces[face]
            p = self.hit_points(face, b)
            d2 = np.stack([np.sum((self.mesh.vertices[f[:, k]] - p) ** 2, axis=1) for k in range(3)], axis=1)
            return self.vertex_entry[f[np.arange(len(f)), np.argmin(d2, axis=1)]].astype(np.int64)
        rows, cols = self.shape
        src = self.source[nearest_texel(self._uv(face, b), rows, cols, periodic=False)]
        return np.where(src >= 0, src, self._face_fallback[face]).astype(np.int64)

    def fill(self, values: np.ndarray) -> np.ndarray:
        """Copy per-sample values (T,…) into the gutter (zero at empty texels), same shape."""
        v = np.asarray(values)
        flat = v.reshape((self.n_samples,) + v.shape[len(self.shape):]) if v.shape[:len(self.shape)] == \
            tuple(self.shape) else v.reshape((self.n_samples,) + v.shape[1:])
        out = np.where((self.source >= 0).reshape((-1,) + (1,) * (flat.ndim - 1)),
                       flat[np.maximum(self.source, 0)], 0)
        return out.astype(flat.dtype, copy=False).reshape(v.shape)

    def _uv(self, face: np.ndarray, b: np.ndarray) -> np.ndarray:
        c = self.face_uv[face]
        return (1 - b[:, 0] - b[:, 1])[:, None] * c[:, 0] + b[:, :1] * c[:, 1] + b[:, 1:2] * c[:, 2]


# --------------------------------------------------------------------------
# Mesh preparation
# --------------------------------------------------------------------------


def _scale(mesh: MeshTile) -> float:
    ext = np.ptp(mesh.vertices, axis=0) if len(mesh.vertices) else np.zeros(3)
    s = float(np.max(mesh.period)) if mesh.period is not None else float(np.max(ext))
    return s if s > 0 else 1.0


def periodic_twins(mesh: MeshTile, tol: float) -> np.ndarray:
    """(V,) int64 canonical index per vertex: copies of a vertex across the tile border share one.

    Uses :func:`precompute.geometry.checks.weld_modulo_period` (open-edge
    vertices equal up to whole periods, or coincident for an isolated mesh).
    """
    from ..geometry.checks import weld_modulo_period

    remap, _ = weld_modulo_period(mesh, tol=tol)
    return np.asarray(remap, dtype=np.int64)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, twins: Optional[np.ndarray] = None) -> np.ndarray:
    """Area-weighted smooth vertex normals, (V,3) float32 unit.

    ``twins`` (from :func:`periodic_twins`) shares the sums between periodic
    copies of a vertex so normals are continuous across the tile border.
    Vertices used by no triangle get (0, 0, 1).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = face_cross(v, f)  # length = 2·area
    key = np.arange(len(v)) if twins is None else np.asarray(twins)
    acc = np.zeros((len(v), 3))
    for k in range(3):
        np.add.at(acc, key[f[:, k]], fn)
    acc = acc[key]
    norm = np.linalg.norm(acc, axis=1)
    out = np.where(norm[:, None] > 0, acc / np.where(norm > 0, norm, 1.0)[:, None], np.array([0.0, 0.0, 1.0]))
    return out.astype(np.float32)


def _open_edges(faces: np.ndarray) -> np.ndarray:
    """(E,2) vertex pairs of the edges used by exactly one triangle."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    return uniq[counts == 1]


def prepare_mesh(mesh: MeshTile, *, tol: float = DEFAULT_TOL) -> tuple[MeshTile, list]:
    """Check a mesh tile and make it ready for discretization.

    * triangles with repeated vertices or (near) zero area are dropped (a
      warning says how many);
    * missing normals are computed (area-weighted, shared across periodic
      twins), zero-length given normals are replaced the same way;
    * a periodic mesh must be one repeat: its x/y extent at most
      :data:`MAX_EXTENT_PERIODS` periods, and every open edge must have a
      twin open edge shifted by whole periods (the geometry continues in
      the neighbouring tile). Open edges away from the tile border (holes)
      only give a warning.

    Parameters
    ----------
    mesh : MeshTile
    tol : float
        Tolerance relative to the tile size (period, or extent of an
        isolated mesh) for welding twins and for degenerate areas.

    Returns
    -------
    mesh : MeshTile
        The prepared mesh (a new object; the input is not changed).
    warnings : list of str

    Raises
    ------
    InputError
        One line saying what is wrong.
    """
    if not isinstance(mesh, MeshTile):
        raise InputError(f"expected a MeshTile, got {type(mesh).__name__}")
    if mesh.n_faces == 0:
        raise InputError(f"mesh {mesh.name!r} has no triangles")
    warnings: list = []
    scale = _scale(mesh)
    atol = tol * scale
    v, f = mesh.vertices, mesh.faces
    area = face_areas(v, f)
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    degenerate = repeated | (area <= atol * atol)
    keep = ~degenerate
    if not keep.any():
        raise InputError(f"mesh {mesh.name!r}: all {mesh.n_faces} triangles are degenerate (zero area)")
    if degenerate.any():
        warnings.append(f"mesh {mesh.name!r}: dropped {int(degenerate.sum())} degenerate triangle(s) "
                        "(zero area or repeated vertices)")
    f = f[keep]
    used = np.unique(f)
    period = mesh.period
    twins = None
    if period is not None:
        lo = v[used].min(axis=0)
        hi = v[used].max(axis=0)
        for a, name in ((0, "x"), (1, "y")):
            span = (hi[a] - lo[a]) / period[a]
            if span > MAX_EXTENT_PERIODS + tol:
                raise InputError(
                    f"mesh {mesh.name!r} spans {span:.2f} periods in {name} ({hi[a] - lo[a]:.4g} for a period of "
                    f"{period[a]:.4g}); a periodic tile must be one repeat of the pattern"
                )
    kept = MeshTile(vertices=v, faces=f, period=period, name=mesh.name)
    twins = periodic_twins(kept, atol * 10)
    if period is not None:
        _check_border(v, f, twins, period, lo, hi, atol * 10, mesh.name, warnings)
    normals = mesh.normals
    if normals is None:
        normals = vertex_normals(v, f, twins)
    else:
        n = np.asarray(normals, dtype=np.float64)
        ln = np.linalg.norm(n, axis=1)
        bad = ln < 1e-6
        n = n / np.where(bad, 1.0, ln)[:, None]
        if bad[used].any():
            n[bad] = vertex_normals(v, f, twins)[bad]
            warnings.append(f"mesh {mesh.name!r}: replaced {int(bad[used].sum())} zero-length vertex normal(s)")
        normals = n.astype(np.float32)
    out = MeshTile(
        vertices=v, faces=f, period=period, face_material=mesh.face_material[keep], normals=normals,
        uv=None if mesh.uv is None else mesh.uv[keep], material_names=mesh.material_names, name=mesh.name,
    )
    return out, warnings


def _check_border(v, f, twins, period, lo, hi, atol, name, warnings) -> None:
    """Raise if an open edge at the tile border has no twin on the opposite side."""
    from ..geometry.checks import boundary_edges

    welded = twins[f]
    ok = (welded[:, 0] != welded[:, 1]) & (welded[:, 1] != welded[:, 2]) & (welded[:, 2] != welded[:, 0])
    unmatched = boundary_edges(welded[ok])
    if len(unmatched) == 0:
        return
    pa, pb = v[unmatched[:, 0]], v[unmatched[:, 1]]
    near = max(atol, 1e-3 * float(np.min(period)))
    for a, name_ax in ((0, "x"), (1, "y")):
        for side, other, sign in ((lo[a], hi[a], 1.0), (hi[a], lo[a], -1.0)):
            at = (np.abs(pa[:, a] - side) <= near) & (np.abs(pb[:, a] - side) <= near)
            if at.any():
                k = int(np.argmax(at))
                raise InputError(
                    f"mesh {name!r} is open at the tile border {name_ax}={side:.4g} (edge {np.round(pa[k], 4).tolist()}"
                    f"–{np.round(pb[k], 4).tolist()}), which does not match the opposite side "
                    f"{name_ax}={side + sign * period[a]:.4g} shifted by the period {period[a]:.4g}"
                )
    warnings.append(f"mesh {name!r} has {len(unmatched)} open edge(s) inside the tile (holes); "
                    "rays pass through them")


# --------------------------------------------------------------------------
# Vertex tables (7.3)
# --------------------------------------------------------------------------


def _edge_lengths(v, f):
    return np.stack([np.linalg.norm(v[f[:, (k + 1) % 3]] - v[f[:, k]], axis=1) for k in range(3)], axis=1)


def refine(mesh: MeshTile, max_edge: float, *, max_rounds: int = 12) -> MeshTile:
    """Split every edge longer than ``max_edge`` at its midpoint until none is.

    Splitting edges (not triangles) keeps the mesh free of T-junctions: each
    triangle is re-triangulated by how many of its edges were split (2, 3 or
    4 triangles). New vertices get the normalized mean normal of the edge's
    ends; per-corner UVs and face materials are carried over.

    Parameters
    ----------
    mesh : MeshTile
        A prepared mesh (normals known).
    max_edge : float
        Longest edge allowed, scene units.
    max_rounds : int
        Cap on the rounds of splitting (each halves the longest edges).

    Returns
    -------
    MeshTile
    """
    if not (np.isfinite(max_edge) and max_edge > 0):
        raise InputError(f"max_edge must be a positive length, got {max_edge!r}")
    v = mesh.vertices.copy()
    f = mesh.faces.copy()
    n = mesh.normals.astype(np.float64).copy()
    uv = None if mesh.uv is None else mesh.uv.astype(np.float64).copy()
    mat = mesh.face_material.copy()
    for _ in range(max_rounds):
        lengths = _edge_lengths(v, f)
        if lengths.max() <= max_edge:
            break
        v, f, n, uv, mat = _split_round(v, f, n, uv, mat, lengths > max_edge)
    return MeshTile(vertices=v, faces=f, period=mesh.period, face_material=mat, normals=n.astype(np.float32),
                    uv=None if uv is None else uv.astype(np.float32), material_names=mesh.material_names,
                    name=mesh.name)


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


def _any_tangent(n: np.ndarray) -> np.ndarray:
    """(R,3) unit vectors orthogonal to unit normals n (Duff et al.)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    return np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)


def _lift(mesh: MeshTile, extra: float = np.inf) -> float:
    f = mesh.faces
    e = _edge_lengths(mesh.vertices, f)
    return float(min(1e-3 * np.median(e), 1e-3 * extra))


def vertex_surface(mesh: MeshTile, *, max_edge: Optional[float] = None, tol: float = DEFAULT_TOL) -> Surface:
    """A vertex table (thesis 7.3): one entry per vertex of the (refined) mesh.

    Parameters
    ----------
    mesh : MeshTile
        Prepared here with :func:`prepare_mesh` (warnings are dropped; call
        it yourself to see them).
    max_edge : float, optional
        Refine (:func:`refine`) until no edge is longer, in scene units.
    tol : float
        Relative tolerance for welding periodic twins.

    Returns
    -------
    Surface
        ``kind="vertices"``, shape (T,); periodic twins (the same point on
        opposite tile borders) share one entry.
    """
    m, _ = prepare_mesh(mesh, tol=tol)
    if max_edge is not None:
        m = refine(m, float(max_edge))
    v, f = m.vertices, m.faces
    twins = periodic_twins(m, tol * _scale(m) * 10)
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
    tangents = _any_tangent(normals)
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
        vertex_entry=vertex_entry, sample_face=sample_face, lift=_lift(m),
    )


# --------------------------------------------------------------------------
# Atlases (7.2)
# --------------------------------------------------------------------------


def mesh_uv_problem(mesh: MeshTile, resolution: int = 256) -> Optional[str]:
    """Why the mesh's per-corner UVs are not a bijection into [0, 1)², or None if they are.

    Checks: UVs present, inside [0, 1], every triangle of non-zero UV area
    with one orientation, and no two triangles covering the same point
    (tested on the centres of a ``resolution``² grid, plus the total UV
    area not exceeding 1).
    """
    if mesh.uv is None:
        return "the mesh has no UVs"
    uv = mesh.uv.astype(np.float64)
    if uv.min() < 0 or uv.max() > 1:
        return f"UVs leave [0, 1] (range {uv.min():.3g}..{uv.max():.3g})"
    e1 = uv[:, 1] - uv[:, 0]
    e2 = uv[:, 2] - uv[:, 0]
    signed = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    tiny = 1e-12
    if np.any(np.abs(signed) <= tiny):
        return f"{int(np.sum(np.abs(signed) <= tiny))} triangle(s) have zero area in UV"
    if np.any(signed > 0) and np.any(signed < 0):
        return "UV triangles have mixed orientation (folded or mirrored parts overlap)"
    if np.abs(signed).sum() > 1 + 1e-6:
        return f"UV triangles cover an area of {np.abs(signed).sum():.3f} > 1: they overlap"
    face, _, _ = _rasterize(uv, resolution, resolution, strict=True)
    if face.size and np.any(np.bincount(face[1], minlength=resolution * resolution) > 1):
        return "UV triangles overlap"
    return None


def _rasterize(face_uv: np.ndarray, rows: int, cols: int, strict: bool = False):
    """Texel centres inside UV triangles.

    Returns (pairs, bary): pairs (2,P) int64 rows (face, flat texel) of every
    covering, bary (P,2) Embree barycentrics; with ``strict`` only interior
    points (for the overlap test), else edges included (tolerance 1e-9).
    """
    px = face_uv[..., 0] * cols - 0.5  # texel centre j sits at x = j
    py = face_uv[..., 1] * rows - 0.5
    j0 = np.clip(np.ceil(px.min(axis=1) - 1e-9), 0, cols - 1).astype(np.int64)
    j1 = np.clip(np.floor(px.max(axis=1) + 1e-9), -1, cols - 1).astype(np.int64)
    i0 = np.clip(np.ceil(py.min(axis=1) - 1e-9), 0, rows - 1).astype(np.int64)
    i1 = np.clip(np.floor(py.max(axis=1) + 1e-9), -1, rows - 1).astype(np.int64)
    wj = np.maximum(j1 - j0 + 1, 0)
    wi = np.maximum(i1 - i0 + 1, 0)
    cnt = wj * wi
    total = int(cnt.sum())
    if total == 0:
        return np.zeros((2, 0), np.int64), np.zeros((0, 2)), np.zeros(0, np.int64)
    fid = np.repeat(np.arange(len(face_uv)), cnt)
    r = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    jj = j0[fid] + r % wj[fid]
    ii = i0[fid] + r // wj[fid]
    ax, ay = px[fid, 0], py[fid, 0]
    e1x, e1y = px[fid, 1] - ax, py[fid, 1] - ay
    e2x, e2y = px[fid, 2] - ax, py[fid, 2] - ay
    det = e1x * e2y - e1y * e2x
    qx, qy = jj - ax, ii - ay
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (qx * e2y - qy * e2x) / det
        v = (e1x * qy - e1y * qx) / det
    eps = -1e-9 if not strict else 1e-9
    inside = (u >= eps) & (v >= eps) & (1 - u - v >= eps) & np.isfinite(u) & np.isfinite(v)
    return (np.stack([fid[inside], ii[inside] * cols + jj[inside]]), np.stack([u[inside], v[inside]], 1),
            np.arange(total)[inside])


def _xatlas_uv(mesh: MeshTile, resolution: int, gutter: int) -> np.ndarray:
    """Per-corner atlas UVs (F,3,2) in [0,1)² of a ``resolution``² texture, made by xatlas."""
    import xatlas

    v = mesh.vertices.astype(np.float32)
    f = mesh.faces.astype(np.uint32)
    tpu = 0.0
    for attempt in range(12):
        atlas = xatlas.Atlas()
        atlas.add_mesh(v, f)
        po = xatlas.PackOptions()
        # bilinear=True already keeps one texel free around each chart.
        po.padding = max(0, int(gutter) - 1)
        po.bilinear = True
        if tpu == 0.0:
            po.resolution = int(resolution)
        else:
            po.texels_per_unit = float(tpu)
            po.resolution = 0
        co = xatlas.ChartOptions()
        # Larger charts than xatlas's default: fewer seams, less padding (tubes
        # otherwise fall apart into many thin strips).
        co.max_cost = 8.0
        atlas.generate(co, po)
        w, h = int(atlas.width), int(atlas.height)
        if atlas.atlas_count == 1 and w <= resolution and h <= resolution:
            vmap, idx, uvs = atlas[0]
            # xatlas keeps the triangle order; map its vertices back to corners.
            corner_uv = uvs.astype(np.float64)[idx.astype(np.int64)]  # (F,3,2) normalized to w, h
            corner_uv[..., 0] *= w / resolution
            corner_uv[..., 1] *= h / resolution
            return corner_uv
        used_tpu = float(atlas.texels_per_unit)
        tpu = used_tpu * 0.95 * min(1.0, resolution / max(w, h, 1))
    raise InputError(f"xatlas could not pack the mesh into one {resolution}×{resolution} atlas")


def atlas_surface(mesh: MeshTile, resolution: int = 64, *, uv: str = "auto", gutter: int = 2,
                  tol: float = DEFAULT_TOL, progress: Progress = None) -> Surface:
    """A texture-space discretization (thesis 7.2): one sample per covered atlas texel.

    Parameters
    ----------
    mesh : MeshTile
        Prepared here with :func:`prepare_mesh`.
    resolution : int
        The atlas is ``resolution × resolution`` texels.
    uv : {"auto", "mesh", "xatlas"}
        ``"mesh"``: the mesh's own UVs (InputError if they are not a
        bijection into [0, 1)², see :func:`mesh_uv_problem`); ``"xatlas"``:
        a new parameterization; ``"auto"``: the mesh's UVs when usable,
        else xatlas.
    gutter : int
        Free texels between xatlas charts and dilation width, in texels.
    tol : float
        Relative tolerance of :func:`prepare_mesh`.
    progress : callable, optional

    Returns
    -------
    Surface
        ``kind="atlas"``, shape (resolution, resolution).
    """
    if uv not in UV_MODES:
        raise InputError(f"uv must be one of {', '.join(UV_MODES)}, got {uv!r}")
    resolution = int(resolution)
    if resolution < 4:
        raise InputError(f"atlas resolution must be at least 4, got {resolution}")
    if gutter < 0:
        raise InputError("gutter must be >= 0")
    m, _ = prepare_mesh(mesh, tol=tol)
    report(progress, 0.05, "parameterizing")
    problem = mesh_uv_problem(m) if uv != "xatlas" else "xatlas requested"
    if uv == "mesh" and problem is not None:
        raise InputError(f"mesh {m.name!r}: its UVs cannot be used as an atlas: {problem}")
    if problem is None:
        face_uv = m.uv.astype(np.float64)
    else:
        face_uv = _xatlas_uv(m, resolution, gutter)
    report(progress, 0.5, "rasterizing atlas")
    rows = cols = resolution
    t = rows * cols
    pairs, bary, _ = _rasterize(face_uv, rows, cols)
    texel_face = np.full(t, -1, np.int64)
    texel_bary = np.zeros((t, 2))
    # First triangle covering a texel wins (shared edges).
    order = np.lexsort((pairs[0], pairs[1]))
    tex_sorted = pairs[1][order]
    first = np.ones(len(order), bool)
    first[1:] = tex_sorted[1:] != tex_sorted[:-1]
    sel = order[first]
    texel_face[pairs[1][sel]] = pairs[0][sel]
    texel_bary[pairs[1][sel]] = bary[sel]
    valid = texel_face >= 0
    vs = m.vertices
    fc = m.faces[np.maximum(texel_face, 0)]
    w0 = 1 - texel_bary[:, 0] - texel_bary[:, 1]
    wb = np.stack([w0, texel_bary[:, 0], texel_bary[:, 1]], 1)
    positions = np.einsum("tk,tkc->tc", wb, vs[fc])
    nrm = np.einsum("tk,tkc->tc", wb, m.normals.astype(np.float64)[fc])
    ln = np.linalg.norm(nrm, axis=1)
    # Interpolated normals that cancel (opposite normals at a fold): the face normal.
    fn = face_normals(vs, fc)
    nrm = np.where((ln > 1e-6)[:, None], nrm / np.maximum(ln, 1e-300)[:, None], fn)
    # Tangent: dP/du of the face, orthogonalized against the normal.
    cu = face_uv[np.maximum(texel_face, 0)]
    du1, du2 = cu[:, 1] - cu[:, 0], cu[:, 2] - cu[:, 0]
    dp1, dp2 = vs[fc[:, 1]] - vs[fc[:, 0]], vs[fc[:, 2]] - vs[fc[:, 0]]
    det = du1[:, 0] * du2[:, 1] - du1[:, 1] * du2[:, 0]
    det = np.where(np.abs(det) > 1e-300, det, 1e-300)
    tu = (dp1 * du2[:, 1:2] - dp2 * du1[:, 1:2]) / det[:, None]
    tu -= np.sum(tu * nrm, axis=1, keepdims=True) * nrm
    lt = np.linalg.norm(tu, axis=1)
    tu = np.where((lt > 1e-12)[:, None], tu / np.maximum(lt, 1e-300)[:, None], _any_tangent(nrm))
    # Area per texel: the face's 3D area over its UV area, times a texel.
    uv_area = 0.5 * np.abs(du1[:, 0] * du2[:, 1] - du1[:, 1] * du2[:, 0])
    area3 = 0.5 * np.linalg.norm(np.cross(dp1, dp2), axis=1)
    area = np.where(valid, area3 / np.maximum(uv_area, 1e-300) / t, 0.0)
    material = np.where(valid, m.face_material[np.maximum(texel_face, 0)], 0).astype(np.int32)
    nrm[~valid] = (0.0, 0.0, 1.0)
    tu[~valid] = (1.0, 0.0, 0.0)
    positions[~valid] = 0.0
    report(progress, 0.8, "filling gutters")
    source = _dilate(np.where(valid, np.arange(t), -1).reshape(rows, cols), max(gutter, 1)).reshape(-1)
    gut = (source >= 0) & ~valid
    src = np.maximum(source, 0)
    positions[gut] = positions[src[gut]]
    nrm[gut] = nrm[src[gut]]
    tu[gut] = tu[src[gut]]
    material[gut] = material[src[gut]]
    fallback = _face_fallback(m, face_uv, source, positions, valid, rows, cols)
    report(progress, 1.0, "atlas ready")
    return Surface(
        kind="atlas", mesh=m, positions=positions, normals=nrm.astype(np.float32), tangents=tu.astype(np.float32),
        material=material, valid=valid, gutter=gut, source=source.astype(np.int64), area=area,
        shape=(rows, cols), face_uv=face_uv, sample_face=texel_face, lift=_lift(m, _scale(m) / resolution),
        _face_fallback=fallback,
    )


def _dilate(src: np.ndarray, steps: int) -> np.ndarray:
    """Grow the non-negative entries of a (rows, cols) index map into -1 neighbours, ``steps`` times.

    Edge neighbours are preferred over diagonal ones.
    """
    s = src.copy()
    offs = [(0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)]
    for _ in range(steps):
        pad = np.pad(s, 1, constant_values=-1)
        new = s.copy()
        empty = s < 0
        for di, dj in offs:
            cand = pad[1 + di:1 + di + s.shape[0], 1 + dj:1 + dj + s.shape[1]]
            take = empty & (new < 0) & (cand >= 0)
            new[take] = cand[take]
        if np.array_equal(new, s):
            break
        s = new
    return s


def _face_fallback(m: MeshTile, face_uv, source, positions, valid, rows, cols) -> np.ndarray:
    """(F,) sample index per triangle, for hits whose texel is empty: the sample nearest to its centroid."""
    cuv = face_uv.mean(axis=1)
    out = source[nearest_texel(cuv, rows, cols, periodic=False)].astype(np.int64)
    miss = np.flatnonzero(out < 0)
    if len(miss) and valid.any():
        cen = m.vertices[m.faces[miss]].mean(axis=1)
        vi = np.flatnonzero(valid)
        pv = positions[vi]
        for s in range(0, len(miss), 256):
            d2 = ((cen[s:s + 256, None, :] - pv[None]) ** 2).sum(-1)
            out[miss[s:s + 256]] = vi[np.argmin(d2, axis=1)]
    return np.maximum(out, 0)


def make_surface(mesh: MeshTile, kind: str = "atlas", **options) -> Surface:
    """:func:`atlas_surface` or :func:`vertex_surface` by name (``kind`` in :data:`KINDS`)."""
    if kind == "atlas":
        return atlas_surface(mesh, **options)
    if kind == "vertices":
        return vertex_surface(mesh, **options)
    raise InputError(f"surface kind must be one of {', '.join(KINDS)}, got {kind!r}")

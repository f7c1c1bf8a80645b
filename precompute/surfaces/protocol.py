"""Surface samples of micro geometry for light transport (thesis 6.2, 7.2, 7.3).

Visibility rays start from a set of surface samples, and ray hits are looked
up in them. Three kinds, one interface (:class:`Surface`):

* **heightfield** (6.2): one sample per texel of the heightfield texture, on
  the triangulated grid through the texel centres
  (:func:`~precompute.surfaces.heightfield.heightfield_surface`). Hits are
  located by their tile UV: bilinear taps for primary lookups, the texel
  containing the hit for secondary ones (wrapping on a periodic tile).

General geometry (woven and knitted tube meshes) has two:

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

Sample indices are flat: T = rows·cols for a heightfield or an atlas of
shape (rows, cols), T = number of table entries for a vertex table, whose
shape is (T,).

This module holds the one :class:`Surface` record every kind fills in;
:mod:`.heightfield`, :mod:`.atlas` and :mod:`.vertex_table` build them,
:mod:`.prepare` checks and prepares a mesh for the last two.

Embree's barycentric convention is used throughout: a hit (face f, (u, v))
is the point (1−u−v)·v0 + u·v1 + v·v2 of triangle f.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.texels import bilinear_taps, nearest_texel
from ..geometry.tile import MeshTile

__all__ = ["KINDS", "Surface"]

#: The surface kinds of a mesh tile (:func:`~precompute.surfaces.make_surface`);
#: a heightfield's own kind is ``"heightfield"``.
KINDS = ("atlas", "vertices")


@dataclass(frozen=True, eq=False)
class Surface:
    """Surface samples of a tile and how ray hits are looked up in them.

    Attributes
    ----------
    kind : str
        ``"heightfield"``, ``"atlas"`` or ``"vertices"``.
    mesh : MeshTile
        The mesh whose face indices :meth:`locate` and :meth:`nearest` take:
        the heightfield's grid mesh, the prepared mesh
        (:func:`prepare_mesh`; refined for a vertex table).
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
        Surface area each sample stands for (heightfield: the texel's
        footprint on its tangent plane; atlas: the texel's area mapped onto
        the surface; vertex table: a third of the adjacent triangles). Sums
        to the mesh area up to rasterization error.
    shape : tuple
        (rows, cols) of a heightfield or an atlas, (T,) of a vertex table;
        T = prod(shape).
    face_uv : (F,3,2) float64 or None
        Atlas coordinates of each triangle corner (atlas only).
    vertex_entry : (V,) int64 or None
        Table entry of each mesh vertex (vertex table only).
    sample_face : (T,) int64
        Triangle each sample lies on (-1 for empty texels; vertex table: one
        adjacent triangle).
    lift : float
        Ray origins are moved this far along the normal (scene units).
    extent : (2,) float64 or None
        Tile size (x, y) whose UV a hit has (heightfield only).
    face_fallback : (F,) int64 or None
        The sample nearest to each triangle (atlas only): what
        :meth:`nearest` gives for a hit whose texel holds no sample (a
        triangle too small to hold a texel centre).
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
    extent: Optional[np.ndarray] = None
    face_fallback: Optional[np.ndarray] = None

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
        """k, the number of entries :meth:`locate` interpolates (4 heightfield and atlas, 3 vertices)."""
        return 3 if self.kind == "vertices" else 4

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
            Sample indices (k = 4: bilinear taps on the heightfield texture
            or the atlas, gutter taps replaced by their source sample; k = 3:
            the triangle's table entries).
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
        if self.kind == "heightfield":
            idx, w = bilinear_taps(self.tile_uv(face, b), rows, cols, self.periodic)
            return idx.astype(np.int64), w.astype(np.float32)
        uv = self.atlas_uv(face, b)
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

        Heightfield: the texel containing the hit's tile UV. Atlas: the
        texel containing the hit's atlas UV (through the gutter to its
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
        if self.kind == "heightfield":
            return nearest_texel(self.tile_uv(face, b), rows, cols, self.periodic).astype(np.int64)
        src = self.source[nearest_texel(self.atlas_uv(face, b), rows, cols, periodic=False)]
        return np.where(src >= 0, src, self.face_fallback[face]).astype(np.int64)

    def fill(self, values: np.ndarray) -> np.ndarray:
        """Copy per-sample values (T,…) into the gutter (zero at empty texels), same shape."""
        v = np.asarray(values)
        flat = v.reshape((self.n_samples,) + v.shape[len(self.shape):]) if v.shape[:len(self.shape)] == \
            tuple(self.shape) else v.reshape((self.n_samples,) + v.shape[1:])
        out = np.where((self.source >= 0).reshape((-1,) + (1,) * (flat.ndim - 1)),
                       flat[np.maximum(self.source, 0)], 0)
        return out.astype(flat.dtype, copy=False).reshape(v.shape)

    def atlas_uv(self, face, barycentric) -> np.ndarray:
        """(R,2) float64 atlas UV of ray hits (atlas only), from :attr:`face_uv`; arguments as in :meth:`locate`."""
        face = np.asarray(face, dtype=np.int64).reshape(-1)
        b = np.asarray(barycentric, dtype=np.float64).reshape(-1, 2)
        c = self.face_uv[face]
        return (1 - b[:, 0] - b[:, 1])[:, None] * c[:, 0] + b[:, :1] * c[:, 1] + b[:, 1:2] * c[:, 2]

    def tile_uv(self, face, barycentric) -> np.ndarray:
        """(R,2) float64 tile UV of ray hits (heightfield only): hit x/y over :attr:`extent`, wrapped if periodic."""
        uv = self.hit_points(face, barycentric)[:, :2] / self.extent
        return np.mod(uv, 1.0) if self.periodic else uv

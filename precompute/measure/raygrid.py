"""Orthographic ray grids through a periodic mesh tile (thesis 7.4.1, Fig. 7.6).

The thesis renders an orthographic image of one period of the lit micro
geometry along each view direction and composites copies of it so that
neighbouring periods occlude each other. Here the orthographic image is a
grid of parallel rays traced through the periodic Embree scene of
:class:`~precompute.core.raycast.TileScene`: a ray that leaves the 3×3 block
through a side re-enters through the opposite one, so occlusion by any
neighbouring period is exact.

For a view direction v (toward the viewer) the rays run along −v through a
stratified, jittered R×R grid (``supersample``² rays per cell) of points of
a *reference plane* z = z_ref covering exactly one period (:func:`ray_grid`),
so every ray stands for the same area of the macro surface. A ray that
passes through counts toward the **transparency** of v: the fraction of the
period's rays that leave the slab on the far side (the thesis's alpha mask).

Energy. Smooth (interpolated, renormalized) normals do not integrate to
the triangles' normals: on a coarse bumpy sheet they intercept 2–3 % more
flux from a distant light than the triangles' projected area.
:meth:`TileRays.flux_scale` = min(1, geometric flux / smooth-normal flux)
over the whole tile (a 16-point quadrature per triangle,
:func:`smooth_quadrature`) is the one number per light the gonioreflectometer
scales the direct term by.

No shading here: :class:`~precompute.measure.meshgonio.MeshGonio` shades the hits.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property
from typing import Optional, Sequence

import numpy as np

from ..core.errors import InputError
from ..core.raycast import default_threads
from ..core.vectors import face_areas, face_normals, normalized_or
from ..surfaces import periodic_twins
from ..visibility.scenes import mesh_scene

#: Default rays per side of the ray grid of one period.
DEFAULT_RESOLUTION = 64


def ray_grid(period, res: int, *, supersample: int = 1, seed: int = 0, jitter: bool = True) -> np.ndarray:
    """Stratified points of one period: (res, res, S, 2) float64, S = supersample².

    Cell (i, j) covers x ∈ [j, j+1)·px/res, y ∈ [i, i+1)·py/res (row i along
    y, bottom-up as every Loomlight image). Each cell is split into
    ``supersample``×``supersample`` strata with one point each, jittered
    uniformly inside its stratum (or at its centre without ``jitter``).

    Parameters
    ----------
    period : (2,) float
    res : int
    supersample : int
    seed : int
    jitter : bool

    Returns
    -------
    (res, res, S, 2) float64
    """
    p = tile_period(period)
    res = positive_int(res, "ray grid resolution")
    s = positive_int(supersample, "supersampling")
    n = res * s
    if jitter:
        off = np.random.default_rng(seed).random((n, n, 2))
    else:
        off = np.full((n, n, 2), 0.5)
    x = (np.arange(n)[None, :] + off[..., 0]) / n * p[0]
    y = (np.arange(n)[:, None] + off[..., 1]) / n * p[1]
    pts = np.stack([x, y], axis=-1)  # (n, n, 2): fine row, fine column
    # (res, s, res, s, 2) → (res, res, s·s, 2)
    pts = pts.reshape(res, s, res, s, 2).transpose(0, 2, 1, 3, 4).reshape(res, res, s * s, 2)
    return pts


def tile_period(period) -> np.ndarray:
    """A mesh tile's period as (2,) float64, checked (two positive numbers).

    Raises
    ------
    InputError
        When the tile has no period or it is not two positive numbers.
    """
    if period is None:
        raise InputError("the mesh tile needs a period: a BRDF or BTF is simulated over one period")
    p = np.asarray(period, dtype=np.float64).reshape(-1)
    if p.shape != (2,) or not np.all(np.isfinite(p)) or np.any(p <= 0):
        raise InputError(f"tile period must be two positive numbers, got {period!r}")
    return p


def positive_int(v, what: str) -> int:
    """``v`` as an int ≥ 1, else an InputError naming ``what``."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise InputError(f"{what} must be a whole number >= 1, got {v!r}")
    return int(v)


def unit_rows(d, what: str) -> np.ndarray:
    """Directions ``d`` ((3,) or (N,3) finite, non-zero) as unit rows (N,3) float64, else an InputError."""
    a = np.asarray(d, dtype=np.float64)
    if a.ndim == 1:
        a = a.reshape(1, -1)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) == 0 or not np.all(np.isfinite(a)):
        raise InputError(f"{what} must be an (N,3) array of finite directions")
    n = np.linalg.norm(a, axis=1)
    if np.any(n < 1e-12):
        raise InputError(f"{what} contain a zero vector")
    return a / n[:, None]


# ------------------------------------------------------------------ results
@dataclass(frozen=True)
class ViewRays:
    """The primary rays of one view direction and what they hit.

    Attributes
    ----------
    view : (3,) float64
        Direction toward the viewer.
    hit : (res, res, S) bool
        Ray hit the micro geometry.
    passed : (res, res, S) bool
        Ray passed through the tile (left the slab on the far side); rays
        that neither hit nor passed ran out of re-entries (almost
        horizontal views) and count as covered but dark.
    face : (H,) int64
        Hit triangle per hit ray (``hit`` order).
    barycentric : (H,2) float64
        Embree (u, v) on that triangle.
    position : (H,3) float64
        Hit points, x/y in the base period.
    geo_normal, normal : (H,3) float64
        Geometric and shading normal at the hits, flipped toward the viewer
        where the viewer sees the back of a face (``flipped``).
    flipped : (H,) bool
    """

    view: np.ndarray
    hit: np.ndarray
    passed: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    position: np.ndarray
    geo_normal: np.ndarray
    normal: np.ndarray
    flipped: np.ndarray

    @property
    def transparency(self) -> float:
        """Fraction of the period's rays that passed through."""
        return float(self.passed.mean())


class TileRays:
    """Orthographic ray grids and shadow rays through a periodic mesh tile (no shading).

    Parameters
    ----------
    mesh : MeshTile
        A periodic tile (``period`` set).
    threads : int, optional
        Ray tracing threads.
    """

    def __init__(self, mesh, *, threads: Optional[int] = None):
        self.mesh = mesh
        self.period = tile_period(getattr(mesh, "period", None))
        self.threads = threads
        v = np.asarray(mesh.vertices, dtype=np.float64)
        f = np.asarray(mesh.faces, dtype=np.int64)
        # Triangles moved by whole periods into the base period (face k stays face k),
        # so the 3×3 block holds whatever a ray can meet, overhangs included.
        self.scene = mesh_scene(mesh)
        self.z_lo, self.z_hi = self.scene.z_range
        #: Reference plane of the ray grids (and BTF pixels): the middle of the slab.
        self.z_ref = 0.5 * (self.z_lo + self.z_hi)
        extent = max(float(self.period.max()), float(self.z_hi - self.z_lo))
        self.eps = 1e-5 * extent
        self.face_normals = face_normals(v, f)
        self.vertex_normals = None if mesh.normals is None else np.asarray(mesh.normals, np.float64)
        #: Renormalized smooth normals at a 16-point quadrature of every triangle, (F,P,3) float32,
        #: and the triangle areas (see :meth:`flux_scale`).
        self._quad = None
        if self.vertex_normals is not None:
            self._quad = (smooth_quadrature(v, f, self.vertex_normals, self.face_normals),
                          face_areas(v, f))

    # ---------------------------------------------------------------- rays
    def trace_view(self, view, points: np.ndarray) -> ViewRays:
        """Trace the orthographic rays of one view through ``points`` of the reference plane.

        Parameters
        ----------
        view : (3,) float
            Direction toward the viewer (|v_z| > 0).
        points : (res, res, S, 2) float
            From :func:`ray_grid`.

        Returns
        -------
        ViewRays
        """
        v = unit_rows(view, "view direction")[0]
        if abs(v[2]) < 1e-6:
            raise InputError(f"view direction {v.tolist()} is horizontal: it sees no period of the tile")
        shape = points.shape[:-1]
        xy = points.reshape(-1, 2)
        z0 = self.z_hi if v[2] > 0 else self.z_lo
        # The ray through (x, y, z_ref) along −v starts at height z0.
        o_xy = xy + (z0 - self.z_ref) * v[None, :2] / v[2]
        o_xy = np.mod(o_xy, self.period)
        origins = np.concatenate([o_xy, np.full((len(xy), 1), z0)], axis=1)
        dirs = np.broadcast_to(-v, origins.shape)
        hits = self.scene.trace(origins, dirs, threads=self.threads)
        hit = hits.hit
        passed = ~hit & np.isfinite(hits.distance)
        face = hits.face[hit]
        bary = hits.barycentric[hit]
        pos = hits.position[hit]
        gn = self.face_normals[face]
        if self.vertex_normals is not None:
            tri = self.mesh.faces[face]
            u, w = bary[:, 0:1], bary[:, 1:2]
            sn = (1 - u - w) * self.vertex_normals[tri[:, 0]] + u * self.vertex_normals[tri[:, 1]] \
                + w * self.vertex_normals[tri[:, 2]]
            sn = normalized_or(sn, gn, 1e-12)
        else:
            sn = gn.copy()
        flipped = gn @ v < 0
        fl = np.where(flipped, -1.0, 1.0)[:, None]
        return ViewRays(view=v, hit=hit.reshape(shape), passed=passed.reshape(shape), face=face,
                        barycentric=bary, position=pos, geo_normal=fl * gn, normal=fl * sn, flipped=flipped)

    def flux_scale(self, light) -> float:
        """min(1, Σ_f A_f ⟨n_g, l⟩⁺ / Σ_f ∫_f ⟨n_s, l⟩⁺ dA): how much the smooth normals over-count the flux.

        The flux a distant light puts on the triangles, over what the
        renormalized interpolated shading normals make of it (both
        unshadowed, both sides of open sheets counted). The direct term
        at the hits is scaled by it; 1 where the shading normals do not
        gain energy (module notes: energy).
        """
        if self._quad is None:
            return 1.0
        l = np.asarray(light, dtype=np.float64).reshape(3)
        qn, area = self._quad
        fn = self.face_normals @ l
        both = not self.closed
        geo = float(area @ (np.abs(fn) if both else np.clip(fn, 0.0, None)))
        c = qn @ l.astype(np.float32)  # (F,P)
        sm = np.abs(c) if both else np.clip(c, 0.0, None)
        smooth = float(area @ sm.mean(axis=1, dtype=np.float64))
        return min(1.0, geo / smooth) if smooth > 0 else 1.0

    @cached_property
    def closed(self) -> bool:
        """Whether every edge of the mesh (periodic twins welded) has two triangles: no open sheet."""
        f = np.asarray(self.mesh.faces, dtype=np.int64)
        tw = periodic_twins(self.mesh, 1e-5 * float(np.max(self.period)))[f]
        e = np.sort(np.concatenate([tw[:, [0, 1]], tw[:, [1, 2]], tw[:, [2, 0]]]), axis=1)
        _, counts = np.unique(e, axis=0, return_counts=True)
        return bool(np.all(counts >= 2))

    def occluded(self, origins: np.ndarray, light: np.ndarray) -> np.ndarray:
        """(R,) bool: the rays from ``origins`` toward one distant light hit the geometry.

        All rays share the light's direction: :meth:`TileScene.trace_direction`
        (the same periodic re-entries as :meth:`TileScene.trace`, float32
        origins) on a few chunks in threads.
        """
        o = np.ascontiguousarray(origins, dtype=np.float32)
        n_th = max(1, int(self.threads or default_threads()))
        parts = [p for p in np.array_split(np.arange(len(o)), n_th) if len(p)] if len(o) >= 4096 * n_th \
            else [np.arange(len(o))]
        if len(parts) == 1:
            return self.scene.trace_direction(o, light)[0]
        with ThreadPoolExecutor(max_workers=len(parts)) as pool:
            got = list(pool.map(lambda ix: self.scene.trace_direction(o[ix], light)[0], parts))
        return np.concatenate(got)

    def light_visibility(self, rays: Sequence[ViewRays], light: np.ndarray) -> list:
        """Visibility of one distant light from the hits of several views, with one trace call.

        Parameters
        ----------
        rays : sequence of ViewRays
        light : (3,) float64
            Unit direction toward the light.

        Returns
        -------
        list of (H,) float32
            Per view, 1 where a hit sees the light (0 where it faces away).
        """
        starts, keep = [], []
        for r in rays:
            lit = (r.geo_normal @ light > 0) & (r.normal @ light > 0)
            keep.append(lit)
            starts.append(r.position[lit] + self.eps * r.geo_normal[lit])
        o = np.concatenate(starts) if starts else np.zeros((0, 3))
        out = []
        if len(o):
            o[:, :2] = np.mod(o[:, :2], self.period)
            blocked = self.occluded(o, light)
        else:
            blocked = np.zeros(0, bool)
        k = 0
        for lit in keep:
            vis = np.zeros(len(lit), np.float32)
            m = int(lit.sum())
            vis[lit] = (~blocked[k:k + m]).astype(np.float32)
            k += m
            out.append(vis)
        return out


#: Barycentric quadrature of :func:`smooth_quadrature`: the centroids of the 16
#: triangles of a 4×4 subdivision (equal weights).
_QUAD_LEVEL = 4


def _subdivision_centroids(n: int = _QUAD_LEVEL) -> np.ndarray:
    """(n², 2) Embree barycentrics (u, v) of the centroids of an n-fold subdivided triangle."""
    pts = []
    for i in range(n):
        for j in range(n - i):
            pts.append(((i + 1 / 3) / n, (j + 1 / 3) / n))  # upright sub-triangle
            if i + j < n - 1:
                pts.append(((i + 2 / 3) / n, (j + 2 / 3) / n))  # inverted sub-triangle
    return np.asarray(pts, dtype=np.float64)


def smooth_quadrature(vertices, faces, vertex_normals, triangle_normals=None) -> np.ndarray:
    """Renormalized interpolated shading normals at P = 16 points of every triangle.

    The centroids of a 4×4 subdivision (equal weights): the quadrature of
    :meth:`TileRays.flux_scale`. Where the interpolation cancels (opposite
    normals) the face normal is used.

    Parameters
    ----------
    vertices : (V,3) float
    faces : (F,3) int
    vertex_normals : (V,3) float
    triangle_normals : (F,3) float, optional
        Unit face normals (computed if omitted).

    Returns
    -------
    (F,P,3) float32
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    vn = np.asarray(vertex_normals, dtype=np.float64)
    fn = face_normals(v, f) if triangle_normals is None else np.asarray(triangle_normals, dtype=np.float64)
    q = _subdivision_centroids()
    w = np.stack([1 - q[:, 0] - q[:, 1], q[:, 0], q[:, 1]], axis=1)  # (P,3)
    n = np.einsum("pk,fkc->fpc", w, vn[f])  # (F,P,3)
    return normalized_or(n, fn[:, None, :], 1e-12).astype(np.float32)


def transparency(mesh, views, *, res: int = DEFAULT_RESOLUTION, supersample: int = 1, seed: int = 0,
                 jitter: bool = True, threads: Optional[int] = None) -> np.ndarray:
    """(V,) float32 fraction of one period's rays along each view that pass through the tile."""
    g = TileRays(mesh, threads=threads)
    pts = ray_grid(g.period, res, supersample=supersample, seed=seed, jitter=jitter)
    return np.array([g.trace_view(vv, pts).transparency for vv in unit_rows(views, "view directions")],
                    np.float32)

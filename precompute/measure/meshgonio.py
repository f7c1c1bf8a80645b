"""Virtual gonioreflectometer for triangle-mesh tiles (thesis 7.4.1).

The thesis renders an orthographic image of one period of the lit micro
geometry along each view direction, composites copies of it so that
neighbouring periods occlude each other (Fig. 7.6), and averages the area
one copy covers. Here the orthographic image is a grid of parallel rays
traced through the periodic Embree scene of :class:`~precompute.core.raycast.TileScene`:
a ray that leaves the 3×3 block through a side re-enters through the
opposite one, so occlusion by any neighbouring period is exact.

For a view direction v (toward the viewer) the rays run along −v through a
stratified, jittered R×R grid (``supersample``² rays per cell) of points of
a *reference plane* z = z_ref covering exactly one period, so every ray
stands for the same area of the macro surface. Each ray either hits the
micro geometry or passes through the tile:

* the radiance it carries back toward v is the **direct** light at the hit
  point itself — the micro BRDF at the hit with the interpolated normal,
  ⟨n, l⟩⁺ and a shadow ray toward the light through the periodic scene —
  plus the **indirect** light of the Method of Dependent Tests
  (:class:`~precompute.transport.Transport` over the surface discretization
  of :mod:`precompute.surfaces`), read at the hit through
  ``Surface.locate`` (bilinear in an atlas, barycentric over vertices);
* a ray that passes through counts toward the **transparency** of v: the
  fraction of the period's rays that leave the slab on the far side (the
  thesis's alpha mask). Coverage is 1 − transparency.

The BRDF sample is the mean radiance of all of the period's rays (passing
rays carry none) over the irradiance the light puts on the macro surface,

    f(l, v) = mean_rays L(ray) / (E |l_z|)      (E = 1, 1/sr, cos θ_l not included),

so a flat Lambertian plane gives exactly albedo/π (every ray hits, the
direct term is evaluated at the hit, no interpolation). With ``sphere``
lights and views cover the whole sphere: light from below reaches the
viewer through holes and around the yarns, and ``transparency`` is the
Dirac peak of light passing straight through — a BSDF.

Open sheets (a single-sided surface) are shaded on the side the viewer
sees: the normals of a back-facing hit are flipped for the direct term.
Indirect light reaches only the side the surface's normals point to.

Energy. Smooth (interpolated, renormalized) normals do not integrate to
the triangles' normals: on a coarse bumpy sheet they intercepted 2–3 %
more flux from a distant light than the triangles' projected area, and
with albedo 1 the hemispherical reflectance came out above 1. Per light,
the irradiance cosine of the direct term at the hits is scaled by
:meth:`TileRays.flux_scale` = min(1, geometric flux / smooth-normal flux)
over the whole tile (a 16-point quadrature per triangle), and that of
the transport's samples by the same ratio over the samples
(:meth:`MeshGonio._sample_scale`). Only a gain is corrected, with one
number per light, so the shading pattern — and the agreement with
renderers that shade with the same smooth normals — is kept. Each gather
of the dependent-test transport is in addition scaled down (never up) so
the samples receive no more flux than was sent into the geometry
(:meth:`MeshGonio._conserve_factor`; the discrete gather gains 1–2 % under
grazing light).

Buried samples. Overlapping plies bury surface samples inside the other
ply (:func:`buried_samples`: most of the hemisphere meets back faces).
Their radiance is not that of the visible surface around them, so lookups
skip them (:func:`skip_buried`, the transport's and the view hits'), and at
a hit on a triangle with a buried vertex — in the crease between two
plies — the last gather is taken at the hit itself with its own rays
(:meth:`MeshGonio._final_gather`; ``final_gather="none"`` turns it off).
The Lambert part of a sample's gathered radiance is kept toward views its
normal faces away from: the hits that interpolate it are seen. See
docs/method.md, "Buried samples and crease gathers".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from ..core.errors import InputError
from .gonio import BRDFTable
from ..core.microbrdf import MicroBRDF, from_materials, lobe_from_cosines
from ..core.progress import Progress, report, scaled
from ..core.vectors import face_areas, face_normals
from ..directions import table_directions

#: Default rays per side of the ray grid of one period.
DEFAULT_RESOLUTION = 64

#: Default number of directions of the transport's direction set.
DEFAULT_DIRECTIONS = 128


# ------------------------------------------------------------------ ray grid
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
    p = _period(period)
    res = _positive_int(res, "ray grid resolution")
    s = _positive_int(supersample, "supersampling")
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


def _period(period) -> np.ndarray:
    if period is None:
        raise InputError("the mesh tile needs a period: a BRDF or BTF is simulated over one period")
    p = np.asarray(period, dtype=np.float64).reshape(-1)
    if p.shape != (2,) or not np.all(np.isfinite(p)) or np.any(p <= 0):
        raise InputError(f"tile period must be two positive numbers, got {period!r}")
    return p


def _positive_int(v, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise InputError(f"{what} must be a whole number >= 1, got {v!r}")
    return int(v)


def _unit_rows(d, what: str) -> np.ndarray:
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
        from ..visibility.mesh import mesh_scene

        self.mesh = mesh
        self.period = _period(getattr(mesh, "period", None))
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
        v = _unit_rows(view, "view direction")[0]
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
            ln = np.linalg.norm(sn, axis=1, keepdims=True)
            sn = np.where(ln > 1e-12, sn / np.where(ln > 1e-12, ln, 1.0), gn)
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
        both = not self._closed
        geo = float(area @ (np.abs(fn) if both else np.clip(fn, 0.0, None)))
        c = qn @ l.astype(np.float32)  # (F,P)
        sm = np.abs(c) if both else np.clip(c, 0.0, None)
        smooth = float(area @ sm.mean(axis=1, dtype=np.float64))
        return min(1.0, geo / smooth) if smooth > 0 else 1.0

    @property
    def _closed(self) -> bool:
        """Whether every edge of the mesh (periodic twins welded) has two triangles: no open sheet."""
        c = self.__dict__.get("_closed_v")
        if c is None:
            from ..surfaces import periodic_twins

            f = np.asarray(self.mesh.faces, dtype=np.int64)
            tw = periodic_twins(self.mesh, 1e-5 * float(np.max(self.period)))[f]
            e = np.sort(np.concatenate([tw[:, [0, 1]], tw[:, [1, 2]], tw[:, [2, 0]]]), axis=1)
            _, counts = np.unique(e, axis=0, return_counts=True)
            c = self._closed_v = bool(np.all(counts >= 2))
        return c

    def _occluded(self, origins: np.ndarray, light: np.ndarray) -> np.ndarray:
        """(R,) bool: the rays from ``origins`` toward one distant light hit the geometry.

        All rays share the light's direction: :meth:`TileScene.trace_direction`
        (the same periodic re-entries as :meth:`TileScene.trace`, float32
        origins) on a few chunks in threads.
        """
        from concurrent.futures import ThreadPoolExecutor

        from ..core.raycast import default_threads

        o = np.ascontiguousarray(origins, dtype=np.float32)
        n_th = max(1, int(self.threads or default_threads()))
        parts = [p for p in np.array_split(np.arange(len(o)), n_th) if len(p)] if len(o) >= 4096 * n_th \
            else [np.arange(len(o))]
        if len(parts) == 1:
            return self.scene.trace_direction(o, light)[0]
        with ThreadPoolExecutor(max_workers=len(parts)) as pool:
            got = list(pool.map(lambda ix: self.scene.trace_direction(o[ix], light)[0], parts))
        return np.concatenate(got)

    def _shadow(self, rays: Sequence[ViewRays], light: np.ndarray) -> list:
        """Light visibility (H,) float32 of the hits of several views (one trace call)."""
        starts, keep = [], []
        for r in rays:
            lit = (r.geo_normal @ light > 0) & (r.normal @ light > 0)
            keep.append(lit)
            starts.append(r.position[lit] + self.eps * r.geo_normal[lit])
        o = np.concatenate(starts) if starts else np.zeros((0, 3))
        out = []
        if len(o):
            o[:, :2] = np.mod(o[:, :2], self.period)
            blocked = self._occluded(o, light)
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


class MeshGonio(TileRays):
    """Shading of orthographic ray grids through a periodic mesh tile.

    The shared engine of :func:`mesh_brdf` and :func:`precompute.measure.btf.simulate_btf`:
    both call :meth:`radiance`, so a BTF averaged over its pixels is the
    BRDF of the same rays.

    Parameters
    ----------
    mesh : MeshTile
        A periodic tile (``period`` set), ideally from ``surface.prepare_mesh``.
    brdf : MicroBRDF or sequence of materials
        The micro BRDF: per surface sample (shape ``surface.shape``; hits
        take the nearest sample's parameters), or one material
        ``(albedo, specular, exponent, lobe)`` (or MaterialSpec) per
        material id of the mesh's faces.
    surface : Surface, optional
        Discretization for the indirect light (:mod:`precompute.surfaces`);
        built by ``discretization`` when bounces > 0 and not given.
    bounces : int
        Scattering bounces of the indirect light (0: direct light only).
    directions : int or DirectionSet
        Direction set of the transport's visibility (default 128 over the sphere).
    discretization : {"atlas", "vertices"}
        How to build the surface when not given.
    resolution : int
        Atlas resolution (texels per side) when building an atlas surface.
    max_edge : float, optional
        Longest edge when building a vertex surface.
    shadows : "rays" or object with ``evaluate(light) -> (T,)``
        Light visibility of the surface samples for the transport: ray
        traced per light, or e.g. fitted ``regions.ShadowFractions``. The
        direct term at the hits always uses a shadow ray.
    threads : int, optional
    table : LookupTable, optional
        A prepared lookup table of ``surface`` (skips its visibility).
    final_gather : {"crease", "none"}
        Take the last gather at the hits on triangles with a buried vertex
        themselves (module notes: buried samples), or interpolate it
        everywhere.
    progress : callable, optional
        For the set-up (surface visibility).
    """

    def __init__(self, mesh, brdf, *, surface=None, bounces: int = 2, directions=DEFAULT_DIRECTIONS,
                 discretization: str = "atlas", resolution: int = 64, max_edge: Optional[float] = None,
                 shadows="rays", threads: Optional[int] = None, table=None, final_gather: str = "crease",
                 progress: Progress = None):
        if isinstance(bounces, bool) or not isinstance(bounces, (int, np.integer)) or bounces < 0:
            raise InputError(f"bounces must be a whole number >= 0, got {bounces!r}")
        if surface is None and (bounces > 0 or isinstance(brdf, MicroBRDF)):
            surface = build_surface(mesh, discretization, resolution=resolution, max_edge=max_edge)
        # Hits are located on the surface's own (prepared, maybe refined) mesh.
        super().__init__(mesh if surface is None else surface.mesh, threads=threads)
        self.bounces = int(bounces)
        if isinstance(shadows, str) and shadows != "rays":
            raise InputError(f"shadows must be 'rays' or fitted shadow fractions, got {shadows!r}")
        self.shadows = shadows
        if final_gather not in ("crease", "none"):
            raise InputError(f"final_gather must be 'crease' or 'none', got {final_gather!r}")
        self.final_gather = final_gather
        self.surface = surface
        self.transport = None
        self.buried = None
        self.sample_brdf, self._hit_params = self._materials(brdf)
        if self.bounces > 0:
            self.transport = self._make_transport(directions, table, progress)

    # ---------------------------------------------------------------- set-up
    def _materials(self, brdf):
        """(per-sample MicroBRDF or None, function face,bary → flat MicroBRDF of the hits)."""
        if isinstance(brdf, MicroBRDF):
            if int(np.prod(brdf.shape)) != int(np.prod(self.surface.shape)):
                raise InputError(f"micro BRDF has {int(np.prod(brdf.shape))} samples but the surface "
                                 f"has {int(np.prod(self.surface.shape))}")
            flat = brdf.flat()

            def hits(face, bary):
                return flat.take(np.asarray(self.surface.nearest(face, bary)).reshape(-1))

            return brdf, hits
        materials = _material_list(brdf)
        n_ids = int(self.mesh.face_material.max()) + 1 if self.mesh.n_faces else 1
        if n_ids > len(materials):
            raise InputError(f"the mesh uses material ids up to {n_ids - 1} but {len(materials)} "
                             f"material(s) are given")
        face_brdf = from_materials(np.asarray(self.mesh.face_material), materials)
        sample = None
        if self.surface is not None:
            sample = from_materials(np.asarray(self.surface.material).reshape(self.surface.shape), materials)

        def hits(face, bary):
            return face_brdf.take(face)

        return sample, hits

    def _make_transport(self, directions, table, progress):
        from .. import directions as dirmod
        from ..visibility import mesh as meshvis
        from ..transport import Transport, solid_angles

        #: The surface visibility the lookup table was built from (None when a table was given).
        self.visibility = None
        #: Solid angle of each direction of the table (for the final gathers at hits).
        self._omega = None
        if table is None:
            dset = dirmod.make(int(directions)) if isinstance(directions, (int, np.integer)) else directions
            vis = meshvis.surface_visibility(self.surface, dset, threads=self.threads, scene=self.scene,
                                             progress=progress)
            table = meshvis.surface_lookup(self.surface, vis)
            self.visibility = vis
            self._omega = solid_angles(vis)
        #: (T,) bool samples buried in other geometry (module notes: buried samples).
        self.buried = buried_samples(table)
        return Transport(skip_buried(table, self.buried), self.sample_brdf)

    def sample_light_visibility(self, light: np.ndarray) -> np.ndarray:
        """(T,) float32 visibility of the light from each surface sample (for the transport)."""
        if isinstance(self.shadows, str):
            from ..visibility.mesh import ray_traced_shadows

            return ray_traced_shadows(self.surface, light, scene=self.scene)
        return np.asarray(self.shadows.evaluate(light), dtype=np.float32).reshape(-1)

    def indirect(self, lights: np.ndarray, views) -> np.ndarray:
        """Light scattered 1..B times toward each view, per surface sample and light.

        The Method of Dependent Tests of :meth:`Transport.run` for several
        lights at once (their RGB stacked as channels), with the same
        sums: the final gathers of all bounces are summed first (they are
        linear); the Lambert part of the gather is shared by every view;
        the specular parts — of the internal bounces and of the gathers
        toward the views — are small dense matrices per surface sample
        (:class:`_SampleBlocks`), multiplied for all lights of the batch.

        Parameters
        ----------
        lights : (B,3) float
            Unit directions toward the lights.
        views : sequence of (3,) float

        Returns
        -------
        (V,B,T,3) float32
        """
        return self._indirect(lights, views)[0]

    def _indirect(self, lights: np.ndarray, views):
        """:meth:`indirect` and the (T,B,3) float32 radiance the samples send (the final gathers' input).

        The second result is, per sample, the mean over its radiance entries
        of all bounces (each scaled by its conservation factor): what a
        final gather at a hit (:meth:`_final_gather`) reads.
        """
        tr = self.transport
        t = tr.table
        b = tr.brdf
        blocks = self._blocks()
        n_l = len(lights)
        k = len(t.targets)
        y = np.empty((k, n_l, 3), np.float32)
        for i, l in enumerate(lights):
            vis_s = self.sample_light_visibility(l)
            # Irradiance per sample, scaled where the sample normals over-count the flux.
            e_q = np.clip(t.normals @ l.astype(np.float32), 0.0, None) * (vis_s * np.float32(self._sample_scale(l)))
            y[:, i] = self._reflect_light(l, e_q)
        y = y.reshape(k, n_l * 3)
        # The final (primary) gathers are linear in y: the radiance of all bounces,
        # each scaled by its conservation factor, is summed first and gathered once.
        y_sum = y * self._conserve_factor(y, "primary")
        alb = (b.albedo / np.pi)[:, None, :]  # (T,1,3)
        for _ in range(1, self.bounces):
            zs = t.secondary(y)
            zs *= self._conserve_factor(y, "secondary")
            y = (blocks.pair_sum(zs).reshape(-1, n_l, 3) * alb).reshape(t.n_texels, -1)[t.target_texel]
            if b.has_specular:
                y = y + blocks.scatter(zs)
            y_sum += y * self._conserve_factor(y, "primary")
        z = _primary(t, y_sum)
        y_mean = self._sample_mean(y_sum).reshape(-1, n_l, 3)
        lam = blocks.pair_sum(z).reshape(-1, n_l, 3) * alb  # (T,B,3), the same toward every view
        vv = np.asarray(views, dtype=np.float32).reshape(-1, 3)
        spec = blocks.gather(z, vv) if b.has_specular else None  # (T,V,3B)
        out = np.empty((len(vv), n_l, t.n_texels, 3), np.float32)
        for j, v in enumerate(vv):
            # The Lambert part is the same toward every direction: it is kept even where a
            # sample's normal faces away from v, for the hits that interpolate it are seen.
            g = lam if spec is None else \
                lam + np.where((t.normals @ v > 0)[:, None, None], spec[:, j].reshape(-1, n_l, 3), 0.0)
            out[j] = np.asarray(t.filled(g.reshape(t.n_texels, -1)), np.float32).reshape(-1, n_l, 3) \
                .transpose(1, 0, 2)
        return out, y_mean

    def _sample_mean(self, y: np.ndarray) -> np.ndarray:
        """(T,C) float32 mean of each sample's radiance entries (0 for samples nothing reads)."""
        t = self.transport.table
        c = self.__dict__.get("_mean_data")
        if c is None:
            order = np.argsort(t.target_texel, kind="stable")
            cnt = np.bincount(t.target_texel, minlength=t.n_texels)
            has = np.flatnonzero(cnt)
            starts = (np.cumsum(cnt) - cnt)[has]
            c = self._mean_data = (order, has, starts, (1.0 / cnt[has]).astype(np.float32))
        order, has, starts, inv = c
        out = np.zeros((t.n_texels, y.shape[1]), np.float32)
        if len(has):
            out[has] = np.add.reduceat(y[order], starts, axis=0) * inv[:, None]
        return out

    def _reflect_light(self, l: np.ndarray, e_q: np.ndarray) -> np.ndarray:
        """Y_0 at the targets, f(q, l → −d_i) · e_q[q] → (K,3) float32.

        The sums of :meth:`Transport.reflect_light` times the irradiance, with
        what does not depend on the light (per-target normals, outgoing
        directions, micro BRDF parameters) gathered once per engine.
        """
        t, b = self.transport.table, self.transport.brdf
        c = self.__dict__.get("_target_data")
        if c is None:
            q = t.target_texel
            n = t.normals[q]
            wo = -t.directions.astype(np.float32)[t.target_dir]
            c = self._target_data = {
                "q": q, "n": n, "wo": wo, "ndo": np.einsum("pc,pc->p", n, wo),
                "alb": (b.albedo / np.pi).astype(np.float32)[q],
                "spec": (b.specular[q], b.exponent[q], b.blinn[q]) if b.has_specular else None,
            }
        lf = l.astype(np.float32)
        ndl = c["n"] @ lf
        e = e_q[c["q"]] * (ndl > 0)
        out = c["alb"] * e[:, None]
        if c["spec"] is not None:
            ks, ex, bl = c["spec"]
            lobe = lobe_from_cosines(ndl, c["ndo"], c["wo"] @ lf, ex, bl)
            out += (ks * lobe * e_q[c["q"]])[:, None]
        return out

    def _conserve_factor(self, y: np.ndarray, lookup: str) -> np.ndarray:
        """(C,) float32 factors ≤ 1 so a gather of radiance ``y`` (K,C) receives no more than was sent.

        The flux the samples send into the geometry is Σ_q area_q · π (1 − esc_q) · Ȳ_q
        (esc_q the escaping share of q's weights, Ȳ_q the mean of q's
        radiance entries: exact for Lambert); the flux a gather receives is
        Σ_pairs area_p · z_pair, with z the ``"primary"`` (interpolating) or
        ``"secondary"`` (nearest) lookup of y — linear in y, so both sums
        are one dot product per channel with vectors prepared once. In the
        continuum the two are equal (reciprocity of the form factors); on a
        discrete direction set and sample grid the receivers can see a
        sharply lit region more often than it sends light (grazing light on
        crests: +1–2 %). Per channel, the gather is scaled down to the sent
        flux when it exceeds it, never up.
        """
        t = self.transport.table
        c = self.__dict__.get("_conserve_data")
        if c is None:
            area = np.asarray(self.surface.area, dtype=np.float64).reshape(-1)
            hitw = np.bincount(t.pair_texel, weights=t.pair_weights.astype(np.float64), minlength=t.n_texels)
            count = np.bincount(t.target_texel, minlength=t.n_texels).astype(np.float64)
            send = area * hitw / np.maximum(count, 1.0)  # per target entry: area·π(1−esc)/K_q of its texel
            recv = area[t.pair_texel]
            n = len(t.targets)
            prim = np.bincount(t.taps.ravel(), weights=(t.tap_weights * recv[:, None]).ravel(), minlength=n)
            sec = np.bincount(t.nearest, weights=t.pair_weights * recv, minlength=n)
            c = self._conserve_data = {"send": send[t.target_texel].astype(np.float32),
                                       "primary": prim.astype(np.float32), "secondary": sec.astype(np.float32)}
        sent = (c["send"] @ y).astype(np.float64)  # (C,) float32 sums: ample for a scale-down test
        got = (c[lookup] @ y).astype(np.float64)
        return np.where(got > sent, sent / np.where(got > 0, got, 1.0), 1.0).astype(np.float32)

    def _sample_scale(self, light) -> float:
        """min(1, Σ_f A_f ⟨n_g, l⟩⁺ / Σ_q area_q ⟨n_q, l⟩⁺) of the transport's samples (1 for open sheets)."""
        if not self._closed:
            return 1.0
        l = np.asarray(light, dtype=np.float64).reshape(3)
        s = self.surface
        area = np.where(s.valid, s.area, 0.0)
        geo = float(0.5 * np.linalg.norm(np.cross(
            self.mesh.vertices[self.mesh.faces[:, 1]] - self.mesh.vertices[self.mesh.faces[:, 0]],
            self.mesh.vertices[self.mesh.faces[:, 2]] - self.mesh.vertices[self.mesh.faces[:, 0]]), axis=1)
            @ np.clip(self.face_normals @ l, 0.0, None))
        smooth = float(area @ np.clip(s.normals.astype(np.float64) @ l, 0.0, None))
        return min(1.0, geo / smooth) if smooth > 0 else 1.0

    def _blocks(self) -> "_SampleBlocks":
        blocks = self.__dict__.get("_sample_blocks")
        if blocks is None:
            blocks = self._sample_blocks = _SampleBlocks(self.transport.table, self.transport.brdf)
        return blocks

    def _prepare(self, r: ViewRays, use_tr: bool) -> dict:
        """What shading the hits of one view needs for every light: micro BRDF, cosines, lookups."""
        b = self._hit_params(r.face, r.barycentric)
        prep = {"brdf": b, "ndv": r.normal @ r.view}
        if use_tr:
            idx, w = self.surface.locate(r.face, r.barycentric)
            idx = np.asarray(idx).reshape(len(r.face), -1)
            w = _unburied_weights(np.asarray(w, dtype=np.float32).reshape(len(r.face), -1), self.buried[idx])
            w[r.flipped] = 0.0  # indirect light reaches only the side the normals point to
            prep["taps"] = (idx, w)
            if self.final_gather == "crease":
                prep["gather"] = self._final_gather(r, b, prep["ndv"], self.buried[idx].any(axis=1) & ~r.flipped)
        return prep

    def _final_gather(self, r: ViewRays, b, ndv: np.ndarray, which: np.ndarray):
        """Final gathers at some hits: the hits' own rays along the table's directions.

        At a hit on a triangle that crosses into another ply (a buried
        vertex, :func:`buried_samples`) the vertices' radiance does not
        interpolate to the hit's: the hit sits in the crease, next to the
        other ply, which the remaining vertices see far less of. There the
        last gather L(h, v) = Σ_j f(h, d_j → v) w_j(h) Ȳ(S_j(h)) is taken at
        the hit itself (the Method of Dependent Tests' final step with the
        eye's point's own rays, thesis 6.2.2): w_j = ω_j ⟨n_h, d_j⟩⁺
        normalized to Σ_j w_j = π over the shading normal's hemisphere,
        rays below the triangle's plane dark (as a renderer's cosine
        samples under the geometric surface), back-face hits dark, and
        Ȳ the radiance the samples around each ray's hit send
        (:meth:`_sample_mean`, read with the buried samples skipped) — exact
        for Lambert; a specular neighbour's radiance is averaged over its
        stored directions.

        Returns
        -------
        dict or None
            ``hits`` (G,) positions among the hits, and the gathers as
            sparse rows: ``cols`` (nnz,) samples, ``vals`` (nnz,3) float32
            weights (BRDF × w_j × interpolation), sorted by row; ``filled``
            the rows that have entries and ``starts`` where they begin.
        """
        from ..visibility.mesh import MAX_REENTRIES
        from ..core.raycast import default_threads

        hs = np.flatnonzero(which)
        if len(hs) == 0:
            return None
        t = self.transport.table
        d = np.asarray(t.directions, dtype=np.float64)
        n_dir, n_t = len(d), t.n_texels
        omega = self._omega if self._omega is not None else np.full(n_dir, 4 * np.pi / n_dir)
        n, gn = r.normal[hs], r.geo_normal[hs]
        cos = n @ d.T  # (G,N)
        w = omega[None, :] * np.clip(cos, 0.0, None)
        tot = w.sum(axis=1)
        w *= np.where(tot > 0, np.pi / np.where(tot > 0, tot, 1.0), 0.0)[:, None]
        gi, dj = np.nonzero((cos > 0) & (gn @ d.T > 0))
        o = r.position[hs][gi] + self.eps * gn[gi]
        o[:, :2] = np.mod(o[:, :2], self.period)
        n_th = max(1, int(self.threads or default_threads()))
        hits = self.scene.trace(o, d[dj], max_reentries=MAX_REENTRIES, threads=self.threads,
                                chunk=max(4096, -(-len(o) // n_th)))
        front = hits.hit.copy()
        front[front] = np.einsum("rc,rc->r", d[dj][front], self.face_normals[hits.face[front]]) < 0
        gi, dj = gi[front], dj[front]
        taps, tw = self.surface.locate(hits.face[front], hits.barycentric[front])
        taps = np.asarray(taps).reshape(len(gi), -1)
        unread = self.__dict__.get("_unread")
        if unread is None:
            unread = self._unread = self.buried | (np.bincount(t.target_texel, minlength=n_t) == 0)
        tw = _unburied_weights(np.asarray(tw, np.float32).reshape(len(gi), -1), unread[taps])
        # Micro BRDF of the hit toward the viewer for each ray, times w_j.
        h = hs[gi]
        f = (b.albedo[h] / np.pi).astype(np.float64)
        if b.has_specular:
            lobe = lobe_from_cosines(cos[gi, dj], ndv[h], d[dj] @ r.view, b.exponent[h], b.blinn[h])
            f = f + (b.specular[h] * lobe)[:, None]
        f *= w[gi, dj][:, None]
        key = (gi[:, None] * n_t + taps).reshape(-1)
        uniq, inv = np.unique(key, return_inverse=True)
        vals = np.stack([np.bincount(inv, weights=(f[:, c:c + 1] * tw).reshape(-1), minlength=len(uniq))
                         for c in range(3)], axis=1).astype(np.float32)
        rows = uniq // n_t
        filled = np.unique(rows)  # gathers whose rays all escaped or met back faces stay 0
        return {"hits": hs, "filled": filled, "starts": np.searchsorted(rows, filled),
                "cols": (uniq % n_t).astype(np.int64), "vals": vals}

    @staticmethod
    def _apply_gather(fg: dict, y_mean: np.ndarray) -> np.ndarray:
        """(G,B,3) float32 final gathers of :meth:`_final_gather` for the radiance (T,B,3)."""
        out = np.zeros((len(fg["hits"]),) + y_mean.shape[1:], np.float32)
        if len(fg["cols"]):
            out[fg["filled"]] = np.add.reduceat(y_mean[fg["cols"]] * fg["vals"][:, None, :], fg["starts"], axis=0)
        return out

    def _direct(self, r: ViewRays, prep: dict, light: np.ndarray, shadow: np.ndarray,
                scale: float = 1.0) -> np.ndarray:
        """(H,3) float32 direct radiance toward the viewer at the hits (irradiance 1)."""
        b = prep["brdf"]
        ndl = r.normal @ light
        # Lambert: the viewer sees the hit, so the outgoing side needs no test (see
        # microbrdf.evaluate's check_outgoing); the light side is the cosine, scaled
        # where the smooth normals over-count the light's flux (module notes: energy).
        cos_l = np.clip(ndl, 0.0, None) * (shadow * np.float32(scale))
        f = b.albedo / np.pi
        if b.has_specular:
            lobe = lobe_from_cosines(ndl, prep["ndv"], float(light @ r.view), b.exponent, b.blinn)
            f = f + (b.specular * lobe)[:, None]
        return (f * cos_l[:, None]).astype(np.float32)

    def radiance(self, lights, rays: Sequence[ViewRays], *, direct_only: bool = False, batch: int = 16):
        """Radiance toward each view of every primary ray, for lights of irradiance 1.

        Parameters
        ----------
        lights : (3,) or (L,3) float
            Directions toward the lights.
        rays : sequence of ViewRays
        direct_only : bool
            Skip the indirect light.
        batch : int
            Lights whose transport runs together.

        Yields
        ------
        (light index, list over views of (direct, total)), each
        (res, res, S, 3) float32; rays that did not hit carry 0.
        """
        ls = _unit_rows(lights, "light directions")
        use_tr = self.transport is not None and not direct_only and self.bounces > 0
        prep = [self._prepare(r, use_tr) for r in rays]
        for a in range(0, len(ls), max(1, int(batch))):
            group = ls[a:a + max(1, int(batch))]
            ind, y_mean = self._indirect(group, [r.view for r in rays]) if use_tr else (None, None)
            fgs = [None] * len(rays)
            if ind is not None:
                fgs = [None if p.get("gather") is None else self._apply_gather(p["gather"], y_mean) for p in prep]
            for i, l in enumerate(group):
                shadows = self._shadow(rays, l)
                scale = self.flux_scale(l)
                out = []
                for k, r in enumerate(rays):
                    shape = r.hit.shape + (3,)
                    d = np.zeros(shape, np.float32)
                    dh = self._direct(r, prep[k], l, shadows[k], scale)
                    d[r.hit] = dh
                    if ind is not None:
                        idx, w = prep[k]["taps"]
                        t = np.zeros(shape, np.float32)
                        ih = np.einsum("hk,hkc->hc", w, ind[k, i][idx])
                        if fgs[k] is not None:
                            ih[prep[k]["gather"]["hits"]] = fgs[k][:, i]
                        t[r.hit] = dh + ih
                    else:
                        t = d.copy()
                    out.append((d, t))
                yield a + i, out


class _SampleBlocks:
    """The specular sums of the transport as small dense matrices, one per surface sample.

    Sample q has K_q radiance entries Y[i, q] that lookups read (targets)
    and M_q active pairs that gather light (incident). One bounce's
    specular part at q is the (K_q × M_q) matrix of ks·lobe(d_j → −d_i)
    times the incident light of its pairs; a gather toward views is the
    (V × M_q) matrix of ks·lobe(d_j → v). Samples are bucketed by
    (K_q, M_q) rounded up to multiples of 16 and each bucket is one
    batched matrix product over all lights of a batch — the exact sums of
    :meth:`Transport.scatter_pairs` / :meth:`Transport.reflect_pairs`,
    without materializing one product per (combination, channel).

    Parameters
    ----------
    table : LookupTable
    brdf : MicroBRDF
        Flat, per sample.
    cache_bytes : int
        Lobe matrices are kept when they fit, else rebuilt per use.
    """

    def __init__(self, table, brdf, cache_bytes: Optional[int] = None):
        from ..transport import LOBE_CACHE_BYTES

        t = table
        self.table = t
        self.brdf = brdf
        self.cache_bytes = LOBE_CACHE_BYTES if cache_bytes is None else int(cache_bytes)
        nt = t.n_texels
        m = len(t.pairs)
        self.n_pairs = m
        t_order = np.argsort(t.target_texel, kind="stable")
        t_cnt = np.bincount(t.target_texel, minlength=nt)
        i_order = np.argsort(t.pair_texel, kind="stable")
        i_cnt = np.bincount(t.pair_texel, minlength=nt)
        t_off = np.r_[0, np.cumsum(t_cnt)]
        i_off = np.r_[0, np.cumsum(i_cnt)]
        kp = (t_cnt + 15) // 16 * 16
        mp = (i_cnt + 15) // 16 * 16
        has = i_cnt > 0
        key = kp.astype(np.int64) * (int(mp.max()) + 1 if nt else 1) + mp
        self.buckets = []
        total = 0
        for k in np.unique(key[has]):
            qs = np.flatnonzero(has & (key == k))
            kk, mm = int(kp[qs[0]]), int(mp[qs[0]])
            tidx = _padded(t_order, t_off[qs], t_cnt[qs], kk, -1)
            iidx = _padded(i_order, i_off[qs], i_cnt[qs], mm, m)
            self.buckets.append({"texels": qs, "targets": tidx, "pairs": iidx, "lobe": None})
            total += len(qs) * kk * mm
        self.keep = total * 4 <= self.cache_bytes
        self.d = t.directions.astype(np.float32)
        self._views = None

    def _pad(self, z: np.ndarray) -> np.ndarray:
        return np.concatenate([z, np.zeros((1, z.shape[1]), z.dtype)])

    def pair_sum(self, z: np.ndarray) -> np.ndarray:
        """Σ over the active pairs of each sample: (M,C) → (T,C) float32."""
        out = np.zeros((self.table.n_texels, z.shape[1]), np.float32)
        zp = self._pad(z)
        for bk in self.buckets:
            out[bk["texels"]] = zp[bk["pairs"]].sum(axis=1)
        return out

    def _lobe(self, bk) -> np.ndarray:
        """(nb, Kp, Mp) float32 ks·lobe(d_j → −d_i) of a bucket (zero in the padding)."""
        if bk["lobe"] is not None:
            return bk["lobe"]
        t, b, d = self.table, self.brdf, self.d
        qs, tidx, iidx = bk["texels"], bk["targets"], bk["pairs"]
        n = t.normals[qs]  # (nb,3)
        d_out = -d[t.target_dir[np.maximum(tidx, 0)]]  # (nb,Kp,3)
        d_in = d[t.pair_dir[np.minimum(iidx, self.n_pairs - 1)]]  # (nb,Mp,3)
        cos_out = np.einsum("bkc,bc->bk", d_out, n)[:, :, None]
        cos_in = np.einsum("bmc,bc->bm", d_in, n)[:, None, :]
        dot = np.einsum("bkc,bmc->bkm", d_out, d_in)
        lobe = lobe_from_cosines(cos_in, cos_out, dot, b.exponent[qs][:, None, None], b.blinn[qs][:, None, None])
        lobe *= b.specular[qs][:, None, None]
        lobe[(tidx < 0)[:, :, None] | (iidx >= self.n_pairs)[:, None, :]] = 0.0
        if self.keep:
            bk["lobe"] = lobe
        return lobe

    def scatter(self, z: np.ndarray) -> np.ndarray:
        """Specular part of one bounce: incident light (M,C) → radiance at the targets (K,C) float32."""
        out = np.zeros((len(self.table.targets), z.shape[1]), np.float32)
        zp = self._pad(z)
        for bk in self.buckets:
            yb = np.matmul(self._lobe(bk), zp[bk["pairs"]])  # (nb,Kp,C)
            valid = bk["targets"] >= 0
            out[bk["targets"][valid]] = yb[valid]
        return out

    def gather(self, z: np.ndarray, views: np.ndarray) -> np.ndarray:
        """Specular part of the gathers toward ``views`` (V,3): (M,C) → (T,V,C) float32."""
        t, b = self.table, self.brdf
        key = views.tobytes()
        if self._views is None or self._views[0] != key:
            texel = t.pair_texel
            dd = self.d[t.pair_dir]
            cos_in = t.cosines.reshape(-1)[t.pairs]
            w = np.zeros((len(views), self.n_pairs + 1), np.float32)
            for j, v in enumerate(views):
                ndo = (t.normals @ v)[texel]
                w[j, :-1] = lobe_from_cosines(cos_in, ndo, dd @ v, b.exponent[texel], b.blinn[texel]) \
                    * b.specular[texel]
            self._views = (key, w)
        w = self._views[1]
        out = np.zeros((t.n_texels, len(views), z.shape[1]), np.float32)
        zp = self._pad(z)
        for bk in self.buckets:
            wb = w[:, bk["pairs"]].transpose(1, 0, 2)  # (nb,V,Mp)
            out[bk["texels"]] = np.matmul(wb, zp[bk["pairs"]])
        return out


def _primary(table, y: np.ndarray) -> np.ndarray:
    """:meth:`LookupTable.primary` (the same sums) for many channels: one gather per tap, no (M,k,C) temporary."""
    taps, tw = table.taps, table.tap_weights
    out = y[taps[:, 0]]
    out *= tw[:, 0:1]
    for j in range(1, taps.shape[1]):
        g = y[taps[:, j]]
        g *= tw[:, j:j + 1]
        out += g
    return out.astype(np.float32, copy=False)


#: A sample is buried when more than this share of its cosine-weighted hemisphere
#: meets the back of triangles (it lies inside another ply or yarn).
BURIED_SHARE = 0.5


def buried_samples(table) -> np.ndarray:
    """(T,) bool: samples whose rays mostly run inside the geometry (inside another ply or yarn).

    A traced ray that neither escaped nor is an active pair met the back of
    a triangle (:func:`precompute.visibility.mesh.back_face_hits`); a sample whose
    hemisphere is mostly such rays is not on the visible surface, and its
    radiance (computed from a dark, blocked hemisphere) is not the
    radiance of the surface around it.
    """
    n, t = table.weights.shape
    w = table.weights.astype(np.float64)
    lit = np.where(table.escaped, w, 0.0).sum(axis=0)
    lit += np.bincount(table.pair_texel, weights=table.pair_weights.astype(np.float64), minlength=t)
    total = w.sum(axis=0)
    return (total > 0) & (total - lit > BURIED_SHARE * total)


def _unburied_weights(w: np.ndarray, buried: np.ndarray) -> np.ndarray:
    """Interpolation weights (R,k) with the buried taps dropped and the rest rescaled to the same sum.

    Rows whose taps are all buried keep their weights.
    """
    keep = np.where(buried, 0.0, w).astype(w.dtype)
    s_old, s_new = w.sum(axis=1), keep.sum(axis=1)
    ok = s_new > 1e-6 * np.maximum(s_old, 1e-30)
    scale = np.where(ok, s_old / np.where(ok, s_new, 1.0), 1.0).astype(w.dtype)
    return np.where(ok[:, None], keep * scale[:, None], w)


def skip_buried(table, buried: np.ndarray):
    """A copy of a lookup table whose lookups do not read buried samples.

    A hit on a triangle that crosses into another ply interpolates its
    vertices; those inside the other ply carry no radiance of the visible
    surface, so their share of the primary lookups goes to the other taps,
    and a secondary (nearest) lookup of a buried sample reads the heaviest
    unburied tap instead. Hits whose taps are all buried are left as they
    are. The table's total weights (Σ_i w_i = π) are unchanged.
    """
    from dataclasses import replace

    if not np.any(buried) or len(table.pairs) == 0:
        return table
    tb = buried[table.target_texel[table.taps]]  # (M,k)
    tw = _unburied_weights(table.tap_weights, tb)
    near = table.nearest
    bad = buried[table.target_texel[near]]
    alt = np.argmax(np.where(tb, -1.0, tw), axis=1)
    swap = bad & ~tb[np.arange(len(tb)), alt]
    near = np.where(swap, table.taps[np.arange(len(tb)), alt], near)
    return replace(table, tap_weights=tw.astype(np.float32), nearest=near)


def _padded(order: np.ndarray, offsets: np.ndarray, counts: np.ndarray, width: int, pad: int) -> np.ndarray:
    """(n, width) int64 rows order[offsets[r] : offsets[r] + counts[r]], padded with ``pad``."""
    n = len(offsets)
    out = np.full((n, width), pad, np.int64)
    total = int(counts.sum())
    if total:
        row = np.repeat(np.arange(n), counts)
        col = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        out[row, col] = order[offsets[row] + col]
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


def smooth_quadrature(vertices, faces, vertex_normals, face_normals=None) -> np.ndarray:
    """(F,P,3) float32 renormalized interpolated shading normals at P = 16 points of every triangle.

    The centroids of a 4×4 subdivision (equal weights): the quadrature of
    :meth:`TileRays.flux_scale`. Where the interpolation cancels (opposite
    normals) the face normal is used.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    vn = np.asarray(vertex_normals, dtype=np.float64)
    if face_normals is None:
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    else:
        fn = np.asarray(face_normals, dtype=np.float64)
    q = _subdivision_centroids()
    w = np.stack([1 - q[:, 0] - q[:, 1], q[:, 0], q[:, 1]], axis=1)  # (P,3)
    n = np.einsum("pk,fkc->fpc", w, vn[f])  # (F,P,3)
    ln = np.linalg.norm(n, axis=2, keepdims=True)
    n = np.where(ln > 1e-12, n / np.maximum(ln, 1e-300), fn[:, None, :])
    return n.astype(np.float32)


def _material_list(brdf) -> list:
    """Materials from one material or a sequence of them."""
    if hasattr(brdf, "albedo"):
        return [brdf]
    seq = list(brdf)
    if len(seq) == 4 and isinstance(seq[3], str):
        return [tuple(seq)]  # one (albedo, specular, exponent, lobe)
    if not seq:
        raise InputError("at least one material is needed")
    return seq


def build_surface(mesh, discretization: str = "atlas", *, resolution: int = 64, max_edge=None):
    """The surface discretization of a mesh for the transport (:mod:`precompute.surfaces`).

    Parameters
    ----------
    mesh : MeshTile
    discretization : {"atlas", "vertices"}
    resolution : int
        Atlas texels per side.
    max_edge : float, optional
        Vertex table: split edges longer than this.

    Returns
    -------
    Surface
    """
    from .. import surfaces as surfmod

    if discretization == "atlas":
        return surfmod.atlas_surface(mesh, resolution=resolution)
    if discretization in ("vertices", "vertex"):
        return surfmod.vertex_surface(mesh, max_edge=max_edge)
    raise InputError(f"unknown discretization {discretization!r}; use atlas or vertices")


def check_directions(lights, views, sphere: bool):
    """Normalized (L,3), (V,3) arrays; above the surface unless ``sphere``."""
    l = _unit_rows(lights, "light directions")
    v = _unit_rows(views, "view directions")
    if np.any(np.abs(v[:, 2]) < 1e-6):
        raise InputError("view directions must not be horizontal (|z| > 0)")
    if np.any(np.abs(l[:, 2]) < 1e-6):
        raise InputError("light directions must not be horizontal (|z| > 0)")
    if not sphere and (np.any(l[:, 2] <= 0) or np.any(v[:, 2] <= 0)):
        raise InputError("BRDF light and view directions must lie above the surface (z > 0); "
                         "use sphere=True (--sphere) for a BSDF")
    return l, v


def mesh_brdf(
    mesh,
    brdf,
    lights=16,
    views=16,
    *,
    sphere: bool = False,
    res: int = DEFAULT_RESOLUTION,
    supersample: int = 1,
    bounces: int = 2,
    seed: int = 0,
    jitter: bool = True,
    surface=None,
    gonio: Optional[MeshGonio] = None,
    progress: Progress = None,
    **engine,
) -> BRDFTable:
    """Simulate the BRDF (or, with ``sphere``, the BSDF) of a periodic mesh tile.

    Parameters
    ----------
    mesh : MeshTile
        Periodic tile.
    brdf : MicroBRDF or sequence of materials
        Micro BRDF (see :class:`MeshGonio`).
    lights, views : int or (L,3), (V,3) float
        Directions, or how many Fibonacci directions over the hemisphere
        (the sphere with ``sphere``); 16 each by default.
    sphere : bool
        Lights and views over the whole sphere: a BSDF with transmission.
    res : int
        Rays per side of the grid over one period (res² rays per view,
        times ``supersample``²).
    bounces : int
        Scattering bounces of the indirect light.
    seed : int
        Jitter of the ray grid (the same grid serves every view).
    surface : Surface, optional
    gonio : MeshGonio, optional
        A prepared engine (its mesh, BRDF and bounces are used).
    progress : callable, optional
    **engine
        Passed to :class:`MeshGonio` (``directions``, ``discretization``,
        ``resolution``, ``max_edge``, ``shadows``, ``threads``, ``table``, ``final_gather``).

    Returns
    -------
    BRDFTable
        ``values``/``direct`` (L,V,3) float32 in 1/sr without cos θ_l,
        ``transparency`` (V,) float32 = fraction of rays passing through.
    """
    l = table_directions(lights, sphere) if isinstance(lights, (int, np.integer)) else lights
    v = table_directions(views, sphere) if isinstance(views, (int, np.integer)) else views
    l, v = check_directions(l, v, sphere)
    g = gonio or MeshGonio(mesh, brdf, surface=surface, bounces=bounces,
                           progress=scaled(progress, 0.0, 0.2), **engine)
    pts = ray_grid(g.period, res, supersample=supersample, seed=seed, jitter=jitter)
    rays = [g.trace_view(vv, pts) for vv in v]
    report(progress, 0.25, "primary rays traced")
    values = np.zeros((len(l), len(v), 3), np.float32)
    direct = np.zeros_like(values)
    for i, shaded in g.radiance(l, rays):
        for j, (d, t) in enumerate(shaded):
            direct[i, j] = d.reshape(-1, 3).mean(axis=0, dtype=np.float64) / abs(l[i, 2])
            values[i, j] = t.reshape(-1, 3).mean(axis=0, dtype=np.float64) / abs(l[i, 2])
        report(progress, 0.25 + 0.75 * (i + 1) / len(l), f"BRDF light {i + 1}/{len(l)}")
    trans = np.array([r.transparency for r in rays], np.float32)
    return BRDFTable(lights=l, views=v, values=values, direct=direct, transparency=trans,
                     bounces=int(g.bounces))


def transparency(mesh, views, *, res: int = DEFAULT_RESOLUTION, supersample: int = 1, seed: int = 0,
                 jitter: bool = True, threads: Optional[int] = None) -> np.ndarray:
    """(V,) float32 fraction of one period's rays along each view that pass through the tile."""
    g = TileRays(mesh, threads=threads)
    pts = ray_grid(g.period, res, supersample=supersample, seed=seed, jitter=jitter)
    return np.array([g.trace_view(vv, pts).transparency for vv in _unit_rows(views, "view directions")],
                    np.float32)

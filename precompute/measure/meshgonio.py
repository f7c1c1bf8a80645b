"""Virtual gonioreflectometer for triangle-mesh tiles (thesis 7.4.1).

The orthographic ray grids of :mod:`precompute.measure.raygrid` through one
period of the tile are shaded here. Each ray either hits the micro geometry
or passes through the tile (transparency). The radiance a hit sends back
toward the viewer is

* the **direct** light at the hit point itself — the micro BRDF at the hit
  with the interpolated normal, ⟨n, l⟩⁺ and a shadow ray toward the light
  through the periodic scene, the cosine scaled by
  :meth:`~precompute.measure.raygrid.TileRays.flux_scale` (smooth normals
  over-count the flux);
* plus the **indirect** light of the Method of Dependent Tests, the one
  engine of :mod:`precompute.transport` (:meth:`Transport.run_many` over the
  surface discretization of :mod:`precompute.surfaces`, with the samples'
  areas, so every gather conserves energy), read at the hit through
  ``Surface.locate`` (bilinear in an atlas, barycentric over vertices).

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

Energy. Per light, the irradiance of the transport's samples is scaled by
min(1, geometric flux / smooth-normal flux) over the samples
(:meth:`MeshGonio.sample_scale`), as the direct term is by the tile's
:meth:`~precompute.measure.raygrid.TileRays.flux_scale`: only a gain is
corrected, with one number per light, so the shading pattern — and the
agreement with renderers that shade with the same smooth normals — is kept.

Buried samples. Overlapping plies bury surface samples inside the other
ply (:func:`precompute.transport.buried_samples`). Lookups skip them (the
transport's, :func:`precompute.transport.skip_buried`, and the view hits'),
and at a hit on a triangle with a buried vertex — in the crease between
two plies — the last gather is taken at the hit itself with its own rays
(:meth:`MeshGonio.final_gather`; ``final_gather="none"`` turns it off).
The Lambert part of a sample's gathered radiance is kept toward views its
normal faces away from: the hits that interpolate it are seen. See
docs/method.md, "Buried samples and crease gathers".
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from .. import directions as dirmod
from .. import surfaces as surfmod
from ..core.errors import InputError
from ..core.microbrdf import MicroBRDF, from_materials, lobe_from_cosines
from ..core.progress import Progress, report, scaled
from ..core.raycast import default_threads
from ..core.vectors import face_areas
from ..directions import table_directions
from ..transport import Transport, buried_samples, skip_buried, solid_angles, surface_lookup, unburied_weights
from ..visibility import mesh as meshvis
from ..visibility.scenes import MAX_REENTRIES
from ..visibility.shadows.lights import ray_traced_shadows
from .gonio import BRDFTable
from .raygrid import DEFAULT_RESOLUTION, TileRays, ViewRays, ray_grid, unit_rows

#: Default number of directions of the transport's direction set.
DEFAULT_DIRECTIONS = 128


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
        traced per light, or e.g. fitted ``ShadowFractions``. The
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
        #: The surface visibility the lookup table was built from (None when a table was given).
        self.visibility = None
        #: Solid angle of each direction of the table (for the final gathers at hits).
        self.omega = None
        if table is None:
            dset = dirmod.make(int(directions)) if isinstance(directions, (int, np.integer)) else directions
            vis = meshvis.surface_visibility(self.surface, dset, threads=self.threads, scene=self.scene,
                                             progress=progress)
            table = surface_lookup(self.surface, vis)
            self.visibility = vis
            self.omega = solid_angles(vis)
        #: (T,) bool samples buried in other geometry (module notes: buried samples).
        self.buried = buried_samples(table)
        # The samples' areas make every gather of the engine conserve energy.
        return Transport(skip_buried(table, self.buried), self.sample_brdf,
                         areas=np.asarray(self.surface.area, dtype=np.float64).reshape(-1))

    def sample_light_visibility(self, light: np.ndarray) -> np.ndarray:
        """(T,) float32 visibility of the light from each surface sample (for the transport)."""
        if isinstance(self.shadows, str):
            return ray_traced_shadows(self.surface, light, scene=self.scene)
        return np.asarray(self.shadows.evaluate(light), dtype=np.float32).reshape(-1)

    def indirect(self, lights: np.ndarray, views):
        """Light scattered 1..B times toward each view, per surface sample and light.

        :meth:`Transport.run_many` with the lights' ray-traced (or fitted)
        sample shadows and the per-light flux scale of the sample normals
        (:meth:`sample_scale`).

        Parameters
        ----------
        lights : (B,3) float
            Unit directions toward the lights.
        views : sequence of (3,) float

        Returns
        -------
        BatchResult
            ``indirect`` (V,B,T,3) float32 and ``sample_radiance`` (T,B,3)
            float32, what :meth:`final_gather` reads.
        """
        ls = np.asarray(lights, dtype=np.float64).reshape(-1, 3)
        vis = np.stack([self.sample_light_visibility(l) for l in ls])
        scale = np.array([self.sample_scale(l) for l in ls])
        return self.transport.run_many(ls, views, bounces=self.bounces, light_visibility=vis,
                                       irradiance_scale=scale)

    def sample_scale(self, light) -> float:
        """min(1, Σ_f A_f ⟨n_g, l⟩⁺ / Σ_q area_q ⟨n_q, l⟩⁺) of the transport's samples (1 for open sheets).

        The flux a distant light puts on the triangles over what the
        samples' smooth normals make of it (module notes: energy).
        """
        if not self.closed:
            return 1.0
        l = np.asarray(light, dtype=np.float64).reshape(3)
        s = self.surface
        area = np.where(s.valid, s.area, 0.0)
        geo = float(face_areas(self.mesh.vertices, self.mesh.faces) @ np.clip(self.face_normals @ l, 0.0, None))
        smooth = float(area @ np.clip(s.normals.astype(np.float64) @ l, 0.0, None))
        return min(1.0, geo / smooth) if smooth > 0 else 1.0

    def prepare(self, r: ViewRays, use_tr: bool) -> dict:
        """What shading the hits of one view needs for every light.

        Parameters
        ----------
        r : ViewRays
        use_tr : bool
            Also the lookups of the indirect light (and the crease gathers).

        Returns
        -------
        dict
            ``brdf`` (flat MicroBRDF of the H hits), ``ndv`` (H,) cosines
            toward the viewer; with ``use_tr`` ``taps`` = (indices (H,k)
            int, weights (H,k) float32, buried samples skipped, 0 on
            flipped hits) and ``gather`` (:meth:`crease_gather`, or None).
        """
        b = self._hit_params(r.face, r.barycentric)
        prep = {"brdf": b, "ndv": r.normal @ r.view}
        if use_tr:
            idx, w = self.surface.locate(r.face, r.barycentric)
            idx = np.asarray(idx).reshape(len(r.face), -1)
            w = unburied_weights(np.asarray(w, dtype=np.float32).reshape(len(r.face), -1), self.buried[idx])
            w[r.flipped] = 0.0  # indirect light reaches only the side the normals point to
            prep["taps"] = (idx, w)
            if self.final_gather == "crease":
                prep["gather"] = self.crease_gather(r, b, prep["ndv"], self.buried[idx].any(axis=1) & ~r.flipped)
        return prep

    def crease_gather(self, r: ViewRays, b, ndv: np.ndarray, which: np.ndarray):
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
        (``BatchResult.sample_radiance``, read with the buried samples skipped) — exact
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
        hs = np.flatnonzero(which)
        if len(hs) == 0:
            return None
        t = self.transport.table
        d = np.asarray(t.directions, dtype=np.float64)
        n_dir, n_t = len(d), t.n_texels
        omega = self.omega if self.omega is not None else np.full(n_dir, 4 * np.pi / n_dir)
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
        if len(gi) == 0:  # every ray escaped or met a back face: the gathers are 0
            return {"hits": hs, "filled": np.zeros(0, np.int64), "starts": np.zeros(0, np.int64),
                    "cols": np.zeros(0, np.int64), "vals": np.zeros((0, 3), np.float32)}
        taps, tw = self.surface.locate(hits.face[front], hits.barycentric[front])
        taps = np.asarray(taps).reshape(len(gi), -1)
        unread = self.__dict__.get("_unread")
        if unread is None:
            unread = self._unread = self.buried | (np.bincount(t.target_texel, minlength=n_t) == 0)
        tw = unburied_weights(np.asarray(tw, np.float32).reshape(len(gi), -1), unread[taps])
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
    def apply_crease_gather(fg: dict, y_mean: np.ndarray) -> np.ndarray:
        """(G,B,3) float32 final gathers of :meth:`crease_gather` for the radiance (T,B,3)."""
        out = np.zeros((len(fg["hits"]),) + y_mean.shape[1:], np.float32)
        if len(fg["cols"]):
            out[fg["filled"]] = np.add.reduceat(y_mean[fg["cols"]] * fg["vals"][:, None, :], fg["starts"], axis=0)
        return out

    def direct(self, r: ViewRays, prep: dict, light: np.ndarray, shadow: np.ndarray,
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
        ls = unit_rows(lights, "light directions")
        use_tr = self.transport is not None and not direct_only and self.bounces > 0
        prep = [self.prepare(r, use_tr) for r in rays]
        for a in range(0, len(ls), max(1, int(batch))):
            group = ls[a:a + max(1, int(batch))]
            ind, fgs = None, [None] * len(rays)
            if use_tr:
                batch_res = self.indirect(group, [r.view for r in rays])
                ind = batch_res.indirect
                fgs = [None if p.get("gather") is None else
                       self.apply_crease_gather(p["gather"], batch_res.sample_radiance) for p in prep]
            for i, l in enumerate(group):
                shadows = self.light_visibility(rays, l)
                scale = self.flux_scale(l)
                out = []
                for k, r in enumerate(rays):
                    shape = r.hit.shape + (3,)
                    d = np.zeros(shape, np.float32)
                    dh = self.direct(r, prep[k], l, shadows[k], scale)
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


def build_surface(mesh, discretization: str = "atlas", *, resolution: int = 64, max_edge=None,
                  sampling: str = "mesh"):
    """The surface discretization of a mesh for the transport (:mod:`precompute.surfaces`).

    Parameters
    ----------
    mesh : MeshTile
    discretization : {"atlas", "vertices"}
    resolution : int
        Atlas texels per side.
    max_edge : float, optional
        Vertex table: split edges longer than this.
    sampling : {"mesh", "auto"}
        ``"auto"``: the mesh bake's rule (:func:`precompute.surfaces.sample_surface`:
        vertex-table edges split where the normals turn quickly, an atlas
        grown when it holds too few samples); ``"mesh"`` (here the default):
        the mesh's vertices, the requested atlas.

    Returns
    -------
    Surface
    """
    if discretization not in ("atlas", "vertices", "vertex"):
        raise InputError(f"unknown discretization {discretization!r}; use atlas or vertices")
    if discretization == "atlas" and sampling == "mesh":
        return surfmod.atlas_surface(mesh, resolution=resolution)
    m, _ = surfmod.prepare_mesh(mesh)
    return surfmod.sample_surface(m, discretization, rule=sampling, resolution=resolution, max_edge=max_edge)[0]


def check_directions(lights, views, sphere: bool):
    """Normalized (L,3), (V,3) arrays; above the surface unless ``sphere``."""
    l = unit_rows(lights, "light directions")
    v = unit_rows(views, "view directions")
    if np.any(np.abs(v[:, 2]) < 1e-6):
        raise InputError("view directions must not be horizontal (|z| > 0)")
    if np.any(np.abs(l[:, 2]) < 1e-6):
        raise InputError("light directions must not be horizontal (|z| > 0)")
    if not sphere and (np.any(l[:, 2] <= 0) or np.any(v[:, 2] <= 0)):
        raise InputError("BRDF light and view directions must lie above the surface (z > 0); "
                         "use sphere=True (--sphere) for a BSDF")
    return l, v


def trace_measurement(mesh, brdf, lights, views, *, sphere: bool, res: int, supersample: int, seed: int,
                      jitter: bool, bounces: int, surface, gonio: Optional[MeshGonio], progress: Progress,
                      engine: dict) -> tuple:
    """The set-up a BRDF table and a BTF share: directions, the engine, the primary rays of every view.

    Parameters are those of :func:`mesh_brdf` (``engine`` the keywords for
    :class:`MeshGonio`); progress runs to 0.25.

    Returns
    -------
    lights : (L,3) float64
    views : (V,3) float64
    gonio : MeshGonio
    rays : list of V ViewRays
    """
    l = table_directions(lights, sphere) if isinstance(lights, (int, np.integer)) else lights
    v = table_directions(views, sphere) if isinstance(views, (int, np.integer)) else views
    l, v = check_directions(l, v, sphere)
    g = gonio or MeshGonio(mesh, brdf, surface=surface, bounces=bounces,
                           progress=scaled(progress, 0.0, 0.2), **engine)
    pts = ray_grid(g.period, res, supersample=supersample, seed=seed, jitter=jitter)
    rays = [g.trace_view(vv, pts) for vv in v]
    report(progress, 0.25, "primary rays traced")
    return l, v, g, rays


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
    l, v, g, rays = trace_measurement(mesh, brdf, lights, views, sphere=sphere, res=res, supersample=supersample,
                                      seed=seed, jitter=jitter, bounces=bounces, surface=surface, gonio=gonio,
                                      progress=progress, engine=engine)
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


"""Path-traced reference of a mesh tile's BRDF: the gonioreflectometer's rays, shaded by Monte Carlo.

An independent check of :func:`precompute.measure.meshgonio.mesh_brdf`
(docs/method.md, "Surface sampling of mesh tiles"): the same orthographic
ray grid through one period (:class:`~precompute.measure.raygrid.TileRays`,
no surface discretization, no visibility table, no transport), and at every
hit the radiance toward the viewer from the path tracer
(:func:`precompute.measure.pathtracer.render` over the mesh scene adapter
:class:`~precompute.measure.pathtracer_adapters.MeshPaths`): cosine-sampled
bounces, a real shadow ray at every path vertex, shading at the exact hit.

The convention is the gonioreflectometer's: a hit the viewer sees is shaded
toward the viewer whatever its smooth normal says (``check_eye=False``),
the light's cosine is taken with the interpolated normal, and f(l, v) is the
mean radiance over all of the period's rays (passing rays carry none) over
|l_z|. Order 0 (direct light) is computed the same way as the
gonioreflectometer's direct term; the orders 1…B are what the Method of
Dependent Tests approximates.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from ..core.progress import Progress, report
from ..core.raycast import RayHits
from ..core.vectors import face_normals
from ..surfaces import Surface, prepare_mesh, vertex_surface
from .pathtracer import ReferenceResult, render
from .pathtracer_adapters import MeshPaths
from .raygrid import TileRays, ViewRays, ray_grid, unit_rows

__all__ = ["ReferenceBRDF", "ViewHitPaths", "reference_brdf"]


class ViewHitPaths:
    """The hits of one view's primary rays as the start samples of the path tracer.

    Rays that leave a path vertex below the geometric plane of its triangle
    are dark — they would meet the surface right next to it (the smooth
    normal's hemisphere reaches under the polygon): sun rays count as
    shadowed, bounce rays end on a black surface. The gonioreflectometer
    does the same (its direct term needs the light above both planes, its
    final gathers darken such rays); without it, 1.4 % of the cosine samples
    from a hit would add light from the lit triangles next to it — 7–12 %
    of the first bounce on the shipped tube meshes.

    Parameters
    ----------
    rays : ViewRays
        Primary rays of one view (:meth:`TileRays.trace_view`).
    paths : MeshPaths
        The mesh scene: traces and shades every later bounce.
    lift : float
        How far the start points leave the surface along their geometric
        normal (the gonioreflectometer's ``eps``), scene units.
    """

    def __init__(self, rays: ViewRays, paths: MeshPaths, lift: float):
        self.rays = rays
        self.paths = paths
        self.start_lift = float(lift)
        #: One start sample per hit.
        self.shape = (len(rays.face),)
        self.lift = paths.lift
        self.face_normals = face_normals(paths.mesh.vertices, paths.mesh.faces)
        #: Geometric normals of the current path vertices, in the order the loop traces them.
        self.plane = np.zeros((0, 3))

    def default_samples(self) -> np.ndarray:
        """(H,) int64: every hit."""
        return np.arange(self.shape[0])

    def start(self, samples: np.ndarray) -> tuple:
        """Hit points lifted along the geometric normal, the shading normals seen by the viewer, their BRDF."""
        r = self.rays
        self.plane = r.geo_normal[samples]
        origin = r.position[samples] + self.start_lift * self.plane
        return origin, r.normal[samples], self.paths.mats.take(self.paths.mesh.face_material[r.face[samples]])

    def trace(self, origins: np.ndarray, directions: np.ndarray) -> RayHits:
        """Rays through the periodic mesh scene; those below their vertex's geometric plane meet a dark point."""
        below = np.einsum("rc,rc->r", np.broadcast_to(directions, origins.shape), self.plane) <= 0
        h = self.paths.trace(origins, directions)
        if not below.any():
            return h
        hit, face, pos = h.hit | below, h.face.copy(), h.position.copy()
        face[below] = -1
        pos[below] = origins[below]
        return RayHits(hit=hit, distance=np.where(below, 0.0, h.distance), position=pos, face=face,
                       barycentric=h.barycentric, reentries=h.reentries)

    def shade(self, hits: RayHits) -> tuple:
        """Interpolated normals and the triangles' micro BRDF at the hits (black at the dark points)."""
        face = hits.face[hits.hit]
        dark = face < 0
        safe = RayHits(hit=hits.hit, distance=hits.distance, position=hits.position,
                       face=np.where(hits.face < 0, 0, hits.face), barycentric=hits.barycentric,
                       reentries=hits.reentries)
        n, brdf = self.paths.shade(safe)
        gn = self.face_normals[np.maximum(face, 0)]
        # The next vertex's plane faces the ray's origin side, as its shading normal is taken.
        self.plane = np.where((np.einsum("rc,rc->r", gn, n) < 0)[:, None], -gn, gn)
        if dark.any():
            keep = (~dark).astype(np.float32)
            brdf = replace(brdf, albedo=brdf.albedo * keep[:, None], specular=brdf.specular * keep)
        return n, brdf


@dataclass(frozen=True)
class ReferenceBRDF(ReferenceResult):
    """A path-traced BRDF table: :class:`~precompute.measure.pathtracer.ReferenceResult` over (light, view) pairs.

    Attributes
    ----------
    orders : (B+1,L,V,3) float64
        BRDF (1/sr, cos θ_l not included) by path order: 0 direct, k light
        scattered k times inside the geometry.
    stderr : (B+1,L,V,3) float64
        Standard error of each order's estimate.
    samples : int
        Paths per hit.
    lights, views : (L,3), (V,3) float64
    """

    lights: np.ndarray
    views: np.ndarray

    @property
    def values(self) -> np.ndarray:
        """(L,V,3) total BRDF (all orders)."""
        return self.total

    @property
    def indirect(self) -> np.ndarray:
        """(L,V,3) orders 1…B."""
        return self.orders[1:].sum(axis=0)

    @property
    def indirect_stderr(self) -> np.ndarray:
        """(L,V,3) standard error of :attr:`indirect` (orders share paths: their errors are added)."""
        return self.stderr[1:].sum(axis=0)


def reference_brdf(mesh, materials, lights, views, *, res: int = 32, samples: int = 64, bounces: int = 2,
                   seed: int = 0, surface: Optional[Surface] = None,
                   progress: Progress = None) -> ReferenceBRDF:
    """Path-trace the BRDF of a periodic mesh tile through the gonioreflectometer's ray grid.

    Parameters
    ----------
    mesh : MeshTile
        Periodic tile (prepared here).
    materials : sequence of (albedo, specular, exponent, lobe) or MicroBRDF
        Micro BRDF per material id.
    lights, views : (L,3), (V,3) float
        Directions toward the lights and the viewers (z > 0).
    res : int
        Rays per side of the grid over one period (one jittered ray per cell).
    samples : int
        Paths per hit.
    bounces : int
        Longest path order.
    seed : int
        Jitter of the ray grid and of the paths.
    surface : Surface, optional
        Gives the mesh the paths run on (its own, maybe refined, mesh) and
        the lift of later bounces; a vertex table of ``mesh`` by default.
        Nothing else of it is used.
    progress : callable, optional

    Returns
    -------
    ReferenceBRDF
    """
    l = unit_rows(lights, "light directions")
    v = unit_rows(views, "view directions")
    if surface is None:
        surface = vertex_surface(prepare_mesh(mesh)[0])
    paths = MeshPaths(surface, materials)
    tile = TileRays(surface.mesh)
    pts = ray_grid(tile.period, res, seed=seed)
    orders = np.zeros((bounces + 1, len(l), len(v), 3))
    stderr = np.zeros_like(orders)
    for j, vv in enumerate(v):
        rays = tile.trace_view(vv, pts)
        scene = ViewHitPaths(rays, paths, tile.eps)
        n_rays = rays.hit.size
        for i, ll in enumerate(l):
            got = render(scene, ll, vv, bounces=bounces, samples=samples, seed=seed + 1 + i + len(l) * j,
                         check_eye=False)
            orders[:, i, j] = got.orders.sum(axis=1) / (n_rays * abs(ll[2]))
            # Paths of different hits are independent: the errors of the sum add in quadrature.
            stderr[:, i, j] = np.sqrt((got.stderr ** 2).sum(axis=1)) / (n_rays * abs(ll[2]))
        report(progress, (j + 1) / len(v), f"reference view {j + 1}/{len(v)}")
    return ReferenceBRDF(orders=orders, stderr=stderr, samples=int(samples), lights=l, views=v)

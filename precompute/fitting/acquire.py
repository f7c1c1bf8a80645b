"""Data acquisition for the SVBRDF fit (thesis 8.3), through the BTF's ray grid.

The thesis places R×R sampling points on the top face of the tile's
bounding box, projects them along each view and gathers the radiance of
the surface seen through each projection, with neighbouring copies of the
tile pasted around it (Fig. 8.1–8.2). That is the BTF's orthographic ray
grid (:mod:`precompute.measure.raygrid`, :func:`precompute.measure.btf.simulate_btf`):
pixel (i, j) of a BTF image of resolution R is the bundle of rays along −v
through cell (i, j) of one period, shaded by the chapter-7 transport, rays
re-entering through the opposite side where they leave the period (so a
point's radiance comes from several surface points: parallax). The one
difference from the thesis is the plane the points lie on: the middle of
the tile's slab (the BTF's reference plane) rather than its top face — a
shift of the grid by (z_top − z_mid)·v_xy/v_z per view that halves the
largest parallax and makes the fitted SVBRDF and the BTF the same quantity
(they compare directly, point by point).

Per point and view the acquisition keeps

* the radiance for every light, RGB, premultiplied (rays through holes
  count 0) in 1/sr without cos θ_l — the BTF pixel;
* the coverage alpha: the fraction of the point's ``supersample``² rays that
  hit (fractional, the thesis's super-sampling);
* the sum of the interpolated normals at the hits, summed over the views,
  whose direction is the point's average normal (the frame, 8.3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress, report, scaled
from ..directions import table_directions
from ..measure import btf as btfmod
from ..measure.meshgonio import MeshGonio, check_directions
from ..measure.raygrid import positive_int, ray_grid
from .model import level_count

#: Defaults of thesis 8.6: 32² sampling points, 32 views × 32 lights, 2×2 rays per point.
DEFAULT_RESOLUTION = 32
DEFAULT_VIEWS = 32
DEFAULT_LIGHTS = 32
DEFAULT_SUPERSAMPLE = 2


@dataclass(frozen=True, eq=False)
class Acquisition:
    """Radiance samples, coverage and normals of R×R sampling points.

    Attributes
    ----------
    radiance : (R,R,V,L,3) float32
        Premultiplied RGB in 1/sr without cos θ_l (BTF units), per point, view and light.
    alpha : (R,R,V) float32
        Coverage per point and view, in [0, 1].
    normal_sum : (R,R,3) float64
        Sum of the interpolated normals of every hit of the point, all views.
    views : (V,3) float64
    lights : (L,3) float64
    period : (2,) float64 or None
    """

    radiance: np.ndarray
    alpha: np.ndarray
    normal_sum: np.ndarray
    views: np.ndarray
    lights: np.ndarray
    period: Optional[np.ndarray] = None

    def __post_init__(self):
        rad = np.asarray(self.radiance, dtype=np.float32)
        v = np.asarray(self.views, dtype=np.float64).reshape(-1, 3)
        l = np.asarray(self.lights, dtype=np.float64).reshape(-1, 3)
        if rad.ndim != 5 or rad.shape[0] != rad.shape[1] or rad.shape[2:] != (len(v), len(l), 3):
            raise InputError(f"acquisition radiance must be (R,R,V={len(v)},L={len(l)},3), got {rad.shape}")
        level_count(rad.shape[0])
        r = rad.shape[0]
        alpha = np.asarray(self.alpha, dtype=np.float32)
        ns = np.asarray(self.normal_sum, dtype=np.float64)
        if alpha.shape != (r, r, len(v)) or ns.shape != (r, r, 3):
            raise InputError(f"acquisition alpha must be ({r},{r},{len(v)}) and normals ({r},{r},3); "
                             f"got {alpha.shape} and {ns.shape}")
        if np.any(v[:, 2] <= 0) or np.any(l[:, 2] <= 0):
            raise InputError("SVBRDF views and lights must lie above the tile (z > 0)")
        for name, a in (("radiance", rad), ("alpha", alpha), ("normal_sum", ns), ("views", v), ("lights", l)):
            if not np.all(np.isfinite(a)):
                raise InputError(f"acquisition {name} holds NaN or infinite values")
            object.__setattr__(self, name, a)

    @property
    def resolution(self) -> int:
        """R, sampling points per side."""
        return int(self.radiance.shape[0])


def directions(views, lights):
    """(V,3), (L,3) hemisphere directions from counts or arrays, checked (z > 0, at least one each)."""
    v = table_directions(positive_int(views, "SVBRDF views")) if np.ndim(views) == 0 else views
    l = table_directions(positive_int(lights, "SVBRDF lights")) if np.ndim(lights) == 0 else lights
    l, v = check_directions(l, v, sphere=False)
    return v, l


def acquire(mesh, brdf, views=DEFAULT_VIEWS, lights=DEFAULT_LIGHTS, *, resolution: int = DEFAULT_RESOLUTION,
            supersample: int = DEFAULT_SUPERSAMPLE, bounces: int = 2, seed: int = 0, jitter: bool = True,
            surface=None, gonio: Optional[MeshGonio] = None, progress: Progress = None, **engine) -> Acquisition:
    """Acquire the samples of an R×R grid of points of a periodic mesh tile (thesis 8.3).

    Parameters
    ----------
    mesh : MeshTile
        Periodic tile.
    brdf : MicroBRDF or sequence of materials
        Micro BRDF (ignored with ``gonio``).
    views, lights : int or (V,3), (L,3) float
        Directions above the tile, or how many Fibonacci hemisphere directions.
    resolution : int
        R, points per side (a power of two: the mip levels halve it).
    supersample : int
        Rays per point side (coverage in steps of 1/supersample²).
    bounces : int
        Scattering bounces of the indirect light.
    seed, jitter
        Ray grid jitter (the grid is the same for every view).
    surface : Surface, optional
    gonio : MeshGonio, optional
        A prepared engine (a bake's).
    progress : callable, optional
    **engine
        Passed to :class:`~precompute.measure.meshgonio.MeshGonio` (``discretization``
        defaults to ``"vertices"``, as in a mesh bake).

    Returns
    -------
    Acquisition
    """
    level_count(resolution)
    v, l = directions(views, lights)
    engine.setdefault("discretization", "vertices")  # the mesh bake's default surface
    g = gonio or MeshGonio(mesh, brdf, surface=surface, bounces=bounces, progress=scaled(progress, 0.0, 0.2),
                           **engine)
    btf = btfmod.simulate_btf(mesh, None, v, l, res=int(resolution), supersample=positive_int(supersample,
                              "supersampling"), seed=seed, jitter=jitter, gonio=g,
                              progress=scaled(progress, 0.2 if gonio is None else 0.0, 0.95))
    normals = normal_sums(g, v, int(resolution), int(supersample), seed=seed, jitter=jitter)
    report(progress, 1.0, "SVBRDF samples acquired")
    return from_btf(btf, normals)


def normal_sums(tile_rays, views: np.ndarray, resolution: int, supersample: int, *, seed: int = 0,
                jitter: bool = True) -> np.ndarray:
    """Σ over views and hits of the interpolated normals seen through each point (the "normal pass" of Fig. 8.2).

    Parameters
    ----------
    tile_rays : TileRays
        The ray grid's tracer (a :class:`MeshGonio` is one).
    views : (V,3) float
    resolution, supersample : int
        As for the radiance (the same grid: same seed and jitter).

    Returns
    -------
    (R,R,3) float64
    """
    pts = ray_grid(tile_rays.period, resolution, supersample=supersample, seed=seed, jitter=jitter)
    total = np.zeros((resolution, resolution, 3), np.float64)
    for vv in np.asarray(views, dtype=np.float64).reshape(-1, 3):
        r = tile_rays.trace_view(vv, pts)
        n = np.zeros(r.hit.shape + (3,), np.float64)
        n[r.hit] = r.normal
        total += n.sum(axis=2)
    return total


def from_btf(btf, normal_sum: np.ndarray, resolution: Optional[int] = None) -> Acquisition:
    """The acquisition of a BTF (its pixels are the sampling points), box-filtered to ``resolution``.

    A BTF of 64² pixels read at R = 32 is the acquisition of 32² points
    with 2×2 more rays each (pixel means: coverage and premultiplied
    radiance average exactly).

    Parameters
    ----------
    btf : BTF
        Images (V,L,R_b,R_b,4), hemisphere views and lights.
    normal_sum : (R_b,R_b,3) or (R,R,3) float
        Normal sums of the BTF's pixels or of the points.
    resolution : int, optional
        R, a power of two dividing the BTF's resolution (default: the BTF's).

    Returns
    -------
    Acquisition
    """
    rb = btf.resolution
    r = rb if resolution is None else int(resolution)
    level_count(r)
    if r < 1 or rb % r:
        raise InputError(f"the SVBRDF resolution {r} must divide the BTF's resolution {rb}")
    f = rb // r
    im = btf.images.reshape(len(btf.views), len(btf.lights), r, f, r, f, 4).mean(axis=(3, 5), dtype=np.float64)
    ns = np.asarray(normal_sum, dtype=np.float64)
    if ns.shape[0] != r:
        ns = ns.reshape(r, ns.shape[0] // r, r, ns.shape[0] // r, 3).sum(axis=(1, 3))
    return Acquisition(radiance=im[..., :3].transpose(2, 3, 0, 1, 4).astype(np.float32),
                       alpha=im[:, 0, :, :, 3].transpose(1, 2, 0).astype(np.float32), normal_sum=ns,
                       views=btf.views, lights=btf.lights, period=btf.period)

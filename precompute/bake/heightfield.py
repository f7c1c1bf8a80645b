"""The heightfield bake: from a heightfield tile to a bundle, every product of thesis chapter 6.

Stages (each reports progress): visibility textures S_i → shadow ellipses
and their agreement with interpolated visibility → the five-ellipse
curvature model → illumination maps (direct and direct + indirect for the
preset's lights) → indirect light per direction region → the tile's BRDF
table with and without scattering → bundle. The output is checked before
any work starts and written atomically at the end.

Each stage is a function of plain inputs (arrays, records, settings) that
returns plain outputs; :func:`run_job` only composes them. Stages that trace
rays take the embree scene as an argument: the driver builds it once, a
stage run in another process builds its own with
:func:`precompute.visibility.heightfield_scene`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from .. import visibility
from ..bundle import BundleWriter, check_output
from ..core import microbrdf
from ..core.errors import InputError
from ..core.progress import Progress, report, scaled
from ..directions import table_directions
from ..measure import gonio
from ..transport import Transport, heightfield_lookup, scatter_regions
from ..visibility.shadows import curvature as curvmod
from ..visibility.shadows import ellipses as shadows
from .jobs import PRODUCTS, BakeJob
from .memory import check_memory
from .provenance import commit, directions_entry, material_dict, provenance, settings_dict
from .stages import StageClock, check_threads, direction_set, stages

#: The BRDF table is simulated on the tile resampled to at most this many
#: texels per side (it is an average over the tile; 64² keeps its cost low).
BRDF_MAX_RESOLUTION = 64

#: Progress shares of the stages (rough cost), in the order they run (so that progress never goes back).
PLAN = (("visibility", 0.3), ("shadow_ellipses", 0.05), ("curvature_ellipses", 0.1), ("illumination", 0.15),
        ("scatter_regions", 0.1), ("brdf", 0.35), ("write", 0.05))


@dataclass
class Products:
    """What the stages of a heightfield bake made (None or empty: not asked for)."""

    vis: visibility.HeightfieldVisibility
    ellipses: Optional[shadows.ShadowEllipses] = None
    agreement: Optional[shadows.Agreement] = None
    curvature: Optional[curvmod.CurvatureEllipses] = None
    maps: tuple = ()
    scatter: Optional[scatter_regions.ScatterRegions] = None
    brdf: Optional[gonio.BRDFTable] = None


# ------------------------------------------------------------------ stages
def check_job(job: BakeJob, threads: Optional[int]) -> tuple[np.ndarray, np.ndarray]:
    """The job's validated (H,W) float64 heights and (2,) extent; :class:`InputError` for a job that cannot run."""
    h, e = visibility.validate_heightfield(job.height, job.extent)
    unknown = set(job.products) - set(PRODUCTS)
    if unknown:
        raise InputError(f"unknown products: {', '.join(sorted(unknown))}")
    if int(job.settings.directions) < 3:
        raise InputError(f"need at least 3 directions, got {job.settings.directions}")
    check_threads(threads)
    return h, e


def check_directions(products, dset) -> None:
    """Shadow ellipses are fitted to directions above the base plane: :class:`InputError` with fewer than 3."""
    n_up = int(np.count_nonzero(dset.vectors[:, 2] > 0))
    if "shadow_ellipses" in products and n_up < 3:
        raise InputError(f"shadow ellipses need at least 3 directions above the base plane; "
                         f"{len(dset)} {dset.domain} directions have {n_up}")


def escaped_fraction_upper(vis) -> float:
    """Mean fraction of the rays towards directions above the base plane that leave the tile."""
    up = vis.directions[:, 2] > 0
    return float(vis.escaped[up].mean()) if np.any(up) else 0.0


def unit_lights(lights) -> np.ndarray:
    """(L,3) float64 unit light directions of the settings' ``lights``."""
    l = np.asarray(lights, dtype=np.float64).reshape(-1, 3)
    return l / np.linalg.norm(l, axis=1, keepdims=True)


def illumination(vis, brdf, scene, settings, progress: Progress = None) -> list:
    """Direct and total illumination of the tile for each light of ``settings`` (ray-traced light visibility).

    Returns
    -------
    list of ((3,) float64, TransportResult)
        Unit light direction and its maps.
    """
    tr = Transport(heightfield_lookup(vis), brdf)
    lights = unit_lights(settings.lights)
    env = np.asarray(settings.environment, dtype=np.float64)
    env = env if np.any(env > 0) else None
    maps = []
    for i, l in enumerate(lights):
        lv = shadows.ray_traced(vis, l, scene)
        res = tr.run(l, settings.view, bounces=int(settings.bounces), light_visibility=lv, environment=env,
                     progress=scaled(progress, i / len(lights), (i + 1) / len(lights)))
        maps.append((l, res))
    return maps


def resample(height: np.ndarray, ids: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-texel resampling of (H,W) heights and material ids to at most ``size`` texels per side."""
    rows, cols = height.shape
    r, c = min(rows, size), min(cols, size)
    if (r, c) == (rows, cols):
        return height, ids
    ri = ((np.arange(r) + 0.5) * rows / r).astype(int)
    ci = ((np.arange(c) + 0.5) * cols / c).astype(int)
    return height[np.ix_(ri, ci)], ids[np.ix_(ri, ci)]


def brdf_table(job: BakeJob, height, extent, dset, vis, *, threads=None, progress: Progress = None):
    """The tile's BRDF table (thesis 6.5), simulated on the tile resampled to :data:`BRDF_MAX_RESOLUTION`.

    ``vis`` (the visibility of the full tile) is reused when no resampling is
    needed. Returns the :class:`~precompute.measure.gonio.BRDFTable` and the
    (rows, cols) it was simulated at.
    """
    s = job.settings
    hb, ib = resample(height, np.asarray(job.material_ids), BRDF_MAX_RESOLUTION)
    vis_b = vis if hb.shape == height.shape else visibility.heightfield(hb, extent, dset, job.periodic,
                                                                         threads=threads)
    brdf_b = microbrdf.from_materials(ib, job.materials)
    lights = table_directions(int(s.brdf_lights))
    views = table_directions(int(s.brdf_views))
    table = gonio.heightfield_brdf(vis_b, brdf_b, lights, views, bounces=int(s.bounces), progress=progress)
    return table, list(hb.shape)


# ------------------------------------------------------------------ driver
def run_job(job: BakeJob, out, *, force: bool = False, progress: Progress = None,
            max_memory: Optional[float] = None, threads: Optional[int] = None) -> Path:
    """Bake ``job`` into the bundle ``out`` (see the module docstring).

    Parameters
    ----------
    job : BakeJob
    out : path-like
        ``NAME.loom``.
    force : bool
        Replace an existing bundle.
    progress : callable, optional
        ``(fraction, message)``; may raise CancelledError to stop.
    max_memory : float, optional
        Memory budget in GiB.
    threads : int, optional
        Ray tracing threads.

    Returns
    -------
    Path of the bundle.
    """
    out = check_output(out, force)
    h, e = check_job(job, threads)
    s, wanted = job.settings, set(job.products)
    brdf = microbrdf.from_materials(job.material_ids, job.materials)
    est = check_memory(job, max_memory)
    clock = StageClock()
    with clock("directions"):
        dset = direction_set(s)
    check_directions(wanted, dset)
    stats: dict = {}
    stage = stages(progress, PLAN, wanted, always=("visibility", "write"))
    report(progress, 0.0, "starting")

    with clock("visibility"):
        scene = visibility.heightfield_scene(h, e, job.periodic)
        vis = visibility.heightfield(h, e, dset, job.periodic, threads=threads, progress=stage("visibility"),
                                     scene=scene)
    stats["escaped_fraction_upper"] = escaped_fraction_upper(vis)
    made = Products(vis)
    if "shadow_ellipses" in wanted:
        with clock("shadow_ellipses"):
            made.ellipses = shadows.ellipses(vis, progress=stage("shadow_ellipses"))
        made.agreement = shadows.agreement(vis, made.ellipses, direction_set=dset)
        stats["ellipse_agreement"] = made.agreement.as_dict()
    if "curvature_ellipses" in wanted:
        with clock("curvature_ellipses"):
            made.curvature = curvmod.curvature_ellipses(vis, float(s.curvature_step),
                                                        progress=stage("curvature_ellipses"))
    if "illumination" in wanted:
        with clock("illumination"):
            made.maps = tuple(illumination(vis, brdf, scene, s, progress=stage("illumination")))
    if "scatter_regions" in wanted:
        with clock("scatter_regions"):
            made.scatter = scatter_regions.bake(
                vis, brdf, scene, bounces=int(s.bounces),
                count=int(s.scatter_regions),
                progress=stage("scatter_regions"))
    if "brdf" in wanted:
        with clock("brdf"):
            made.brdf, stats["brdf_resolution"] = brdf_table(job, h, e, dset, vis, threads=threads,
                                                             progress=stage("brdf"))
    return write_bundle(out, job, h, e, dset, brdf, made, stats, clock, est, force=force, progress=progress)


# ------------------------------------------------------------------ bundle
def write_bundle(out: Path, job: BakeJob, height, extent, dset, brdf, made: Products, stats: dict,
                 clock: StageClock, memory_estimate: int, *, force: bool = False,
                 progress: Progress = None) -> Path:
    """Write what the stages ``made`` and the manifest into the bundle ``out``; return its path."""
    s = job.settings
    with BundleWriter(out, force=force) as w:
        with clock("write"):
            products = write_products(w, job, height, brdf, made, stats)
        manifest = {
            "name": job.name,
            "kind": "heightfield",
            "tile": {"resolution": list(height.shape), "extent": [float(extent[0]), float(extent[1])],
                     "periodic": bool(job.periodic)},
            "directions": directions_entry(dset),
            "products": products,
            "parameters": settings_dict(s),
            "statistics": stats,
            "provenance": provenance(getattr(s, "seed", 0), memory_estimate, clock.timings, job.source),
        }
        return commit(w, manifest, progress)


def write_products(w: BundleWriter, job: BakeJob, height, brdf, made: Products, stats: dict) -> dict:
    """Write the tile and what the stages ``made`` with the product codecs; return the manifest's ``products``."""
    s = job.settings
    products: dict = {
        "height": w.product("height", height),
        "normals": w.product("normals", made.vis.normals),
        "material": w.product("material", brdf, materials=[material_dict(m) for m in job.materials]),
        "visibility": w.product("visibility", made.vis),
    }
    if made.ellipses is not None:
        products["shadow_ellipses"] = w.product("shadow_ellipses", made.ellipses,
                                                agreement=made.agreement.as_dict())
    if made.curvature is not None:
        products["curvature_ellipses"] = w.product("curvature_ellipses", made.curvature)
    if made.maps:
        products["illumination"] = w.product("illumination", made.maps, view=s.view, bounces=int(s.bounces),
                                             environment=s.environment)
    if made.scatter is not None:
        products["scatter_regions"] = w.product("scatter_regions", made.scatter)
    if made.brdf is not None:
        products["brdf"] = w.product("brdf", made.brdf, shadowing="interpolated",
                                     resolution=stats.get("brdf_resolution"))
    return products

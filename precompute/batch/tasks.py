"""The tasks of a batch bake: top-level functions of plain inputs, run in worker processes.

Every task takes a :class:`TaskSpec` (the preset file, its digest, a
:class:`~.plan.Block`, a thread count) and returns plain records and arrays
that pickle. Nothing heavy travels to a worker: the worker reads the preset
file itself and rebuilds the tile, the surface samples and the Embree scenes,
kept per process (:func:`job_of`, :func:`mesh_engine`) for the next block of
the same preset. Scenes are never pickled.

The stages called here are the bake's own (:mod:`precompute.bake`), with the
same arguments the local drivers pass, so a merged bundle is byte-identical
to a local bake of the same preset and seed (:mod:`.merge`).
"""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Optional

import numpy as np

from .. import presets, visibility
from ..bake import heightfield as hfbake
from ..bake import mesh as meshbake
from ..bake.jobs import MeshBakeJob, mesh_setting, preset_job
from ..bake.stages import direction_set
from ..bake.svbrdf import fit_statistics
from ..core import microbrdf
from ..core.errors import InputError
from ..directions import as_vectors, table_directions
from ..fitting.acquire import (DEFAULT_LIGHTS, DEFAULT_RESOLUTION, DEFAULT_SUPERSAMPLE, DEFAULT_VIEWS, from_btf,
                               normal_sums)
from ..fitting.acquire import directions as svbrdf_directions
from ..fitting.fit import FitSettings, fit_svbrdf
from ..measure import btf as btfmod
from ..measure import meshgonio
from ..surfaces import prepare_mesh
from ..transport import scatter_regions
from ..visibility.shadows import curvature as curvmod
from ..visibility.shadows import ellipses as shadows
from ..volume import parts
from ..volume.job import volume_job
from ..volume.shadows import shadow_directions
from .plan import DEPENDS, Block

#: Presets (and their engines) a worker process keeps for later blocks.
CACHED_PRESETS = 4


@dataclass(frozen=True)
class TaskSpec:
    """What a task is given: plain data only.

    Attributes
    ----------
    preset : str
        Absolute path of the preset file (readable on the worker).
    digest : str
        The preset's SHA-256 as planned: a worker that reads another file refuses it.
    block : Block
    threads : int or None
        Ray tracing threads of the task (None: all the worker's CPUs).
    volume_only : bool
        The preset's knit volume alone (``batch --volume``): its volume job
        is the ``volume`` command's, not the mesh bake's.
    """

    preset: str
    digest: str
    block: Block
    threads: Optional[int] = None
    volume_only: bool = False


@dataclass(frozen=True)
class TaskResult:
    """A finished task.

    Attributes
    ----------
    block : Block
    value : object
        What the block made (per kind, see :func:`run_block`).
    seconds : float
        Wall-clock time of the work.
    worker : str
        ``host:pid`` of the process that ran it.
    stats : dict
        Manifest statistics the block contributes (in the driver's order).
    """

    block: Block
    value: object
    seconds: float
    worker: str
    stats: dict = field(default_factory=dict)


@dataclass(frozen=True)
class MeshSurface:
    """What the ``surface`` block of a mesh preset gives the bundle (the rest of ``run_mesh_job``'s set-up)."""

    mesh: object
    surface: object
    surface_products: object
    z_lo: float
    z_hi: float
    sampling: object = None


def worker_name() -> str:
    """``host:pid`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"


@lru_cache(maxsize=CACHED_PRESETS)
def job_of(preset: str, digest: str):
    """The bake job of a preset file, as :func:`precompute.bake.preset_job` makes it (kept per process)."""
    job = preset_job(preset)
    if job.source.get("preset_sha256") != digest:
        raise InputError(f"preset {preset} changed since the batch was planned; plan it again")
    return job


@lru_cache(maxsize=CACHED_PRESETS)
def mesh_engine(preset: str, digest: str, threads: Optional[int]):
    """(prepared mesh, warnings, MeshGonio, surface, SurfaceSampling) of a mesh preset, as ``run_mesh_job`` makes them (kept)."""
    job = job_of(preset, digest)
    meshbake.check_mesh_job(job, threads)
    mesh, warnings = prepare_mesh(job.mesh)
    microbrdf.from_materials(np.asarray(mesh.face_material), job.materials)
    s = job.settings
    bounces = int(s.bounces)
    surface, sampling = (meshbake.sample_job_surface(job, mesh) if bounces > 0 or job.surface_products
                         else (None, None))
    g = meshgonio.MeshGonio(mesh, list(job.materials), surface=surface, bounces=bounces,
                            directions=direction_set(s), threads=threads)
    return mesh, tuple(warnings), g, surface, sampling


@lru_cache(maxsize=CACHED_PRESETS)
def heightfield_inputs(preset: str, digest: str, threads: Optional[int]):
    """(job, heights, extent, direction set, Embree scene) of a heightfield preset (kept per process)."""
    job = job_of(preset, digest)
    h, e = hfbake.check_job(job, threads)
    dset = direction_set(job.settings)
    return job, h, e, dset, visibility.heightfield_scene(h, e, job.periodic)


# ------------------------------------------------------------------ heightfield blocks
def visibility_block(spec: TaskSpec):
    """The visibility textures of directions ``[lo, hi)`` (a HeightfieldVisibility of those directions)."""
    job, h, e, dset, scene = heightfield_inputs(spec.preset, spec.digest, spec.threads)
    b = spec.block
    return visibility.heightfield(h, e, dset, job.periodic, threads=spec.threads, scene=scene,
                                  block=slice(b.lo, b.hi))


def merge_visibility(parts, dset) -> visibility.HeightfieldVisibility:
    """The visibility of the whole direction set from its blocks (in direction order)."""
    d, _ = as_vectors(dset)
    parts = list(parts)
    if sum(len(p.directions) for p in parts) != len(d):
        raise InputError("visibility blocks do not cover the direction set")
    return replace(parts[0], directions=d, direction_set=dset,
                   hit_uv=np.concatenate([p.hit_uv for p in parts]),
                   escaped=np.concatenate([p.escaped for p in parts]),
                   distance=np.concatenate([p.distance for p in parts]))


def rest_block(spec: TaskSpec, *parts) -> tuple:
    """The stages of ``run_job`` after the visibility, on the merged visibility of ``parts``.

    Returns
    -------
    (Products, stats)
        The heightfield bake's products and statistics, in the driver's order.
    """
    job, h, e, dset, scene = heightfield_inputs(spec.preset, spec.digest, spec.threads)
    s, wanted = job.settings, set(job.products)
    hfbake.check_directions(wanted, dset)
    brdf = microbrdf.from_materials(job.material_ids, job.materials)
    vis = merge_visibility(values_of(parts), dset)
    stats: dict = {"escaped_fraction_upper": hfbake.escaped_fraction_upper(vis)}
    made = hfbake.Products(vis)
    if "shadow_ellipses" in wanted:
        made.ellipses = shadows.ellipses(vis)
        made.agreement = shadows.agreement(vis, made.ellipses, direction_set=dset)
        stats["ellipse_agreement"] = made.agreement.as_dict()
    if "curvature_ellipses" in wanted:
        made.curvature = curvmod.curvature_ellipses(vis, float(s.curvature_step))
    if "illumination" in wanted:
        made.maps = tuple(hfbake.illumination(vis, brdf, scene, s))
    if "scatter_regions" in wanted:
        made.scatter = scatter_regions.bake(vis, brdf, scene, bounces=int(s.bounces), count=int(s.scatter_regions))
    if "brdf" in wanted:
        made.brdf, stats["brdf_resolution"] = hfbake.brdf_table(job, h, e, dset, vis, threads=spec.threads)
    return made, stats


# ------------------------------------------------------------------ mesh blocks
def lights_of(count: int, sphere: bool, block: Block) -> np.ndarray:
    """The raw table directions ``[lo, hi)`` of a set of ``count`` (normalized by the stage as in a local bake)."""
    return table_directions(int(count), sphere)[block.lo:block.hi]


def brdf_block(spec: TaskSpec):
    """The BRDF table of lights ``[lo, hi)`` (every view), as ``run_mesh_job``'s BRDF stage makes it."""
    job: MeshBakeJob = job_of(spec.preset, spec.digest)
    mesh, _, g, _, _ = mesh_engine(spec.preset, spec.digest, spec.threads)
    s = job.settings
    return meshgonio.mesh_brdf(mesh, None, lights_of(s.brdf_lights, job.sphere, spec.block), int(s.brdf_views),
                               sphere=job.sphere, res=int(job.rays), seed=int(getattr(s, "seed", 0)), gonio=g)


def btf_block(spec: TaskSpec):
    """The BTF images of lights ``[lo, hi)`` (every view), as ``run_mesh_job``'s BTF stage makes them."""
    job: MeshBakeJob = job_of(spec.preset, spec.digest)
    mesh, _, g, _, _ = mesh_engine(spec.preset, spec.digest, spec.threads)
    s = job.settings
    lights = lights_of(mesh_setting(s, "btf_lights"), job.sphere, spec.block)
    return btfmod.simulate_btf(mesh, None, mesh_setting(s, "btf_views"), lights,
                               res=mesh_setting(s, "btf_resolution"), sphere=job.sphere,
                               seed=int(getattr(s, "seed", 0)), gonio=g)


def concat_btf(parts) -> btfmod.BTF:
    """One BTF from BTFs of consecutive light blocks (same views)."""
    first = parts[0]
    return btfmod.BTF(lights=np.concatenate([p.lights for p in parts]), views=first.views,
                      images=np.concatenate([p.images for p in parts], axis=1), bounces=first.bounces,
                      sphere=first.sphere, period=first.period)


def values_of(parts) -> list:
    """The values of merged blocks (TaskResults, or values already)."""
    return [p.value if isinstance(p, TaskResult) else p for p in parts]


def svbrdf_btf_block(spec: TaskSpec):
    """The SVBRDF acquisition's BTF for lights ``[lo, hi)`` (``svbrdf_stage`` → ``acquire`` at its defaults)."""
    job = job_of(spec.preset, spec.digest)
    mesh, _, g, _, _ = mesh_engine(spec.preset, spec.digest, spec.threads)
    v, l = svbrdf_directions(DEFAULT_VIEWS, DEFAULT_LIGHTS)
    return btfmod.simulate_btf(mesh, None, v, l[spec.block.lo:spec.block.hi], res=DEFAULT_RESOLUTION,
                               supersample=DEFAULT_SUPERSAMPLE, seed=int(getattr(job.settings, "seed", 0)),
                               jitter=True, gonio=g)


def svbrdf_fit_block(spec: TaskSpec, *parts) -> tuple:
    """The fitted SVBRDF from the acquisition's BTF blocks (the normal pass and the fit of ``acquire``,
    ``svbrdf_stage``) and its statistics."""
    job = job_of(spec.preset, spec.digest)
    _, _, g, _, _ = mesh_engine(spec.preset, spec.digest, spec.threads)
    v, _ = svbrdf_directions(DEFAULT_VIEWS, DEFAULT_LIGHTS)
    normals = normal_sums(g, v, DEFAULT_RESOLUTION, DEFAULT_SUPERSAMPLE,
                              seed=int(getattr(job.settings, "seed", 0)), jitter=True)
    fitted = fit_svbrdf(from_btf(concat_btf(values_of(parts)), normals), FitSettings())
    return fitted, fit_statistics(fitted)


# ------------------------------------------------------------------ knit volume parts
@lru_cache(maxsize=CACHED_PRESETS)
def volume_alone(preset: str, digest: str):
    """The ``volume`` command's job of a preset file (``batch --volume``; kept per process)."""
    loaded = presets.load(preset)
    if loaded.digest() != digest:
        raise InputError(f"preset {preset} changed since the batch was planned; plan it again")
    return volume_job(loaded)


def volume_of(spec: TaskSpec):
    """The VolumeJob a block belongs to: the ``volume`` command's, or the mesh bake's (``[bake] volume``)."""
    if spec.volume_only:
        return volume_alone(spec.preset, spec.digest)
    job = job_of(spec.preset, spec.digest)
    if job.volume is None:
        raise InputError(f"preset {spec.preset} has no knit volume to bake ([bake] volume = true)")
    return job.volume


@lru_cache(maxsize=CACHED_PRESETS)
def strands(preset: str, digest: str, volume_only: bool) -> parts.Strands:
    """The segments and grid box of a preset's volume (kept per process for its other slabs)."""
    return parts.strands_of(volume_of(TaskSpec(preset, digest, Block("volume_slab"), None, volume_only)).tile)


def strands_for(spec: TaskSpec) -> parts.Strands:
    """:func:`strands` of a task's preset."""
    return strands(spec.preset, spec.digest, spec.volume_only)


def volume_slab_block(spec: TaskSpec):
    """Level 0's sums of the grid rows ``[lo, hi)`` (a VoxelSums)."""
    v = volume_of(spec)
    return parts.voxel_slab(strands_for(spec), v.settings.shape, (spec.block.lo, spec.block.hi))


def volume_grid_block(spec: TaskSpec, *slabs) -> parts.Grid:
    """Level 0 stacked from its slabs and every mip level (no shadows)."""
    return parts.grid_of(strands_for(spec), volume_of(spec).settings.shape, values_of(slabs))


def volume_shadow_block(spec: TaskSpec, grid) -> tuple:
    """Every level's transmittances towards the traced shadow directions ``[lo, hi)``."""
    (grid,) = values_of([grid])
    return parts.shadow_block(grid, volume_of(spec).settings.shadow_rays, (spec.block.lo, spec.block.hi))


def volume_lit_block(spec: TaskSpec, grid, *blocks) -> parts.Grid:
    """Every level with its shadow fractions, from all the shadow blocks."""
    s = volume_of(spec).settings
    (grid,) = values_of([grid])
    return parts.lit(grid, shadow_directions(s.shadow_directions), s.shadow_rays, values_of(blocks))


def volume_scatter_block(spec: TaskSpec, grid, *previous) -> tuple:
    """Scattering order ``block.order + 1`` in the layers ``[lo, hi)`` (of level 0) of every level of the lit grid."""
    v = volume_of(spec)
    (grid,) = values_of([grid])
    return parts.scatter_block(grid, v.settings, shadow_directions(v.settings.shadow_directions), spec.block.order,
                               (spec.block.lo, spec.block.hi), values_of(previous), albedo=v.albedo, seed=v.seed)


def merged_volume(spec: TaskSpec, lit, scatter, timings: dict):
    """The Volume of a preset from its lit grid and scattering blocks (what a local build returns).

    ``scatter``: the ``volume_scatter`` results in block order (order by order).
    """
    v = volume_of(spec)
    (lit,) = values_of([lit])
    orders: list = [[] for _ in range(int(v.settings.scatter_bounces) if v.settings.scatter else 0)]
    for r in scatter:
        if not isinstance(r, TaskResult) or r.block.order >= len(orders):
            raise InputError("scattering blocks must be the results of the plan's volume_scatter blocks")
        orders[r.block.order].append(r.value)
    return parts.assemble(v.tile, v.settings, lit, shadow_directions(v.settings.shadow_directions),
                          scatter=orders, chart=v.chart, albedo=v.albedo, seed=v.seed, timings=timings)


def surface_block(spec: TaskSpec) -> tuple:
    """The prepared mesh, the surface samples and the surface products, and their statistics.

    Returns
    -------
    (MeshSurface, stats)
        ``stats`` in ``run_mesh_job``'s order: warnings, blocked fraction,
        capped rays, surface samples.
    """
    job: MeshBakeJob = job_of(spec.preset, spec.digest)
    mesh, warnings, g, surface, sampling = mesh_engine(spec.preset, spec.digest, spec.threads)
    stats: dict = {"warnings": list(warnings)}
    products = None
    if job.surface_products:
        products = meshbake.surface_products(surface, g, direction_set(job.settings),
                                             mesh_setting(job.settings, "shadow_regions"), threads=spec.threads)
        svis = products.visibility
        stats["blocked_fraction_mean"] = float(svis.blocked_fraction()[surface.valid].mean())
        stats["capped_rays"] = int(svis.capped)
    if surface is not None:
        stats["surface_samples"] = int(np.count_nonzero(surface.valid))
        if sampling.note:
            stats["warnings"].append(f"surface sampling: {sampling.note}")
    else:
        sampling = None
    return MeshSurface(mesh, surface, products, float(g.z_lo), float(g.z_hi), sampling), stats


#: Block kind → the function that computes it (kinds in DEPENDS also take the blocks they merge).
RUNNERS = {"visibility": visibility_block, "rest": rest_block, "brdf": brdf_block, "btf": btf_block,
           "svbrdf_btf": svbrdf_btf_block, "svbrdf": svbrdf_fit_block, "volume_slab": volume_slab_block,
           "volume_grid": volume_grid_block, "volume_shadow": volume_shadow_block, "volume_lit": volume_lit_block,
           "volume_scatter": volume_scatter_block, "surface": surface_block}

#: Kinds whose runner returns (value, manifest statistics).
WITH_STATS = ("rest", "svbrdf", "surface")


def run_block(spec: TaskSpec, *inputs) -> TaskResult:
    """Run one block (the task a batch submits); ``inputs`` are the results a merging block merges.

    Returns
    -------
    TaskResult
        ``value`` per kind: ``visibility`` a HeightfieldVisibility of the
        block's directions; ``rest`` heightfield Products; ``brdf`` a
        BRDFTable and ``btf``, ``svbrdf_btf`` a BTF of the block's lights;
        ``svbrdf`` an SVBRDF; ``volume_slab`` a VoxelSums of its rows,
        ``volume_grid`` and ``volume_lit`` a :class:`~precompute.volume.parts.Grid`,
        ``volume_shadow`` and ``volume_scatter`` a tuple of arrays per level;
        ``surface`` a :class:`MeshSurface`.
    """
    t0 = time.perf_counter()
    kind = spec.block.kind
    if kind not in RUNNERS:
        raise InputError(f"unknown block kind {kind!r}")
    out = RUNNERS[kind](spec, *inputs) if kind in DEPENDS else RUNNERS[kind](spec)
    value, stats = out if kind in WITH_STATS else (out, {})
    return TaskResult(spec.block, value, time.perf_counter() - t0, worker_name(), stats)

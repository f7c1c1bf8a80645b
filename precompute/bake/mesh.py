"""The mesh bake: from a periodic triangle-mesh tile to a bundle with its BRDF/BSDF table and BTF (thesis 7.4).

Stages: prepare the mesh → surface discretization and the gonioreflectometer
with its transport (the surface and its visibility are only needed for the
indirect light; skipped with 0 bounces unless the surface products are
stored) → surface products (surface, its visibility, shadow fractions) →
BRDF table → BTF → bundle. The output and the memory estimate are checked
before any work; the bundle is written atomically at the end.

Each stage is a function of plain inputs (the job's records, the prepared
mesh, arrays) returning plain outputs; :func:`run_mesh_job` composes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..bundle import BundleWriter, check_output
from ..core import microbrdf
from ..core.errors import InputError
from ..core.progress import Progress, report
from ..measure import btf as btfmod
from ..measure import meshgonio
from ..measure.gonio import BRDFTable
from ..shading.btf_cloth import BTFCloth
from ..surfaces import SurfaceSampling, prepare_mesh, sample_surface
from ..visibility import mesh as meshvis
from ..visibility.shadows.fractions import ShadowFractions
from .jobs import MESH_DEFAULTS, MESH_PRODUCTS, MeshBakeJob, mesh_setting
from .memory import check_mesh_memory
from .prepared import svbrdf_products, volume_atlas_product
from .provenance import commit, directions_entry, material_dict, provenance, settings_dict
from .stages import StageClock, check_threads, direction_set, stages
from .svbrdf import check_svbrdf_memory, fit_statistics, svbrdf_stage

#: Progress shares of the stages (rough cost), in the order they run.
PLAN = (("setup", 0.25), ("brdf", 0.3), ("btf", 0.4), ("svbrdf", 0.4), ("volume", 0.1), ("write", 0.05))

#: Discretizations of the surface samples a mesh bake can use.
DISCRETIZATIONS = ("atlas", "vertices")


@dataclass
class SurfaceProducts:
    """The surface samples of a mesh bake, their visibility and shadow fractions (docs/bundle-format.md)."""

    surface: object
    visibility: meshvis.SurfaceVisibility
    fractions: ShadowFractions


@dataclass
class Products:
    """What the stages of a mesh bake made (None: not asked for)."""

    gonio: meshgonio.MeshGonio
    surface: object = None
    surface_products: Optional[SurfaceProducts] = None
    brdf: Optional[BRDFTable] = None
    btf: Optional[btfmod.BTF] = None
    volume: Optional[object] = None
    svbrdf: Optional[object] = None
    sampling: Optional[SurfaceSampling] = None


# ------------------------------------------------------------------ stages
def check_mesh_job(job: MeshBakeJob, threads: Optional[int]) -> None:
    """:class:`InputError` for a mesh job that cannot run (products, threads, discretization, no period)."""
    unknown = set(job.products) - set(MESH_PRODUCTS)
    if unknown or not job.products:
        raise InputError(f"unknown mesh products: {', '.join(sorted(unknown)) or '(none)'}; "
                         f"use {', '.join(MESH_PRODUCTS)}")
    check_threads(threads)
    if job.discretization not in DISCRETIZATIONS:
        raise InputError(f"unknown discretization {job.discretization!r}; use atlas or vertices")
    if getattr(job.mesh, "period", None) is None:
        raise InputError(f"mesh {job.mesh.name!r} has no period; a BRDF or BTF needs a periodic tile")


def sample_job_surface(job: MeshBakeJob, mesh) -> tuple:
    """(Surface, SurfaceSampling): the surface samples of the prepared ``mesh`` by the job's discretization and rule.

    The default rule refines a vertex table where the normals turn quickly
    and grows an atlas that holds too few samples
    (:func:`precompute.surfaces.sample_surface`, docs/method.md "Surface sampling of mesh tiles").
    """
    return sample_surface(mesh, job.discretization, rule=job.sampling, resolution=int(job.resolution),
                          max_edge=job.max_edge)


def build_surface(job: MeshBakeJob, mesh):
    """The surface samples of the prepared ``mesh`` in the job's discretization (atlas or vertex table)."""
    return sample_job_surface(job, mesh)[0]


def surface_products(surface, gonio: meshgonio.MeshGonio, dset, n_regions: int, *,
                     threads: Optional[int] = None) -> SurfaceProducts:
    """The surface's visibility (the gonioreflectometer's when it traced this surface) and its shadow fractions."""
    svis = getattr(gonio, "visibility", None) if gonio.surface is surface else None
    if svis is None:
        svis = meshvis.surface_visibility(surface, dset, threads=threads, scene=gonio.scene)
    return SurfaceProducts(surface, svis, ShadowFractions.fit(svis, int(n_regions)))


# ------------------------------------------------------------------ driver
def run_mesh_job(job: MeshBakeJob, out, *, force: bool = False, progress: Progress = None,
                 max_memory: Optional[float] = None, threads: Optional[int] = None) -> Path:
    """Bake a mesh tile into the bundle ``out`` (see the module docstring).

    Parameters are those of :func:`precompute.bake.run_job`.

    Returns
    -------
    Path of the bundle.
    """
    out = check_output(out, force)
    check_mesh_job(job, threads)
    s, wanted = job.settings, set(job.products) | ({"volume"} if job.volume is not None else set())
    wanted |= {"svbrdf"} if getattr(s, "svbrdf", False) else set()
    mesh, warnings = prepare_mesh(job.mesh)
    microbrdf.from_materials(np.asarray(mesh.face_material), job.materials)  # checks every material
    est = check_mesh_memory(job, max_memory)
    if "svbrdf" in wanted:  # the fitting defaults: 32² points, 32 views × 32 lights, 2×2 rays per point
        est = max(est, check_svbrdf_memory(32, 32, 32, 2, max_memory))
    clock = StageClock()
    stats: dict = {"warnings": list(warnings)}
    with clock("directions"):
        dset = direction_set(s)
    stage = stages(progress, PLAN, wanted, always=("setup", "write"))
    report(progress, 0.0, "starting")

    bounces, seed = int(s.bounces), int(getattr(s, "seed", 0))
    with clock("setup"):
        surface, sampling = sample_job_surface(job, mesh) if bounces > 0 or job.surface_products else (None, None)
        g = meshgonio.MeshGonio(mesh, list(job.materials), surface=surface, bounces=bounces, directions=dset,
                                threads=threads, progress=stage("setup"))
    made = Products(g, surface)
    if job.surface_products:
        with clock("shadow_fractions"):
            made.surface_products = surface_products(made.surface, g, dset, mesh_setting(s, "shadow_regions"),
                                                     threads=threads)
        svis = made.surface_products.visibility
        stats["blocked_fraction_mean"] = float(svis.blocked_fraction()[made.surface.valid].mean())
        stats["capped_rays"] = int(svis.capped)
    if made.surface is not None:
        stats["surface_samples"] = int(np.count_nonzero(made.surface.valid))
        made.sampling = sampling
        if sampling.note:
            stats["warnings"].append(f"surface sampling: {sampling.note}")
    if "brdf" in wanted:
        with clock("brdf"):
            made.brdf = meshgonio.mesh_brdf(mesh, None, int(s.brdf_lights), int(s.brdf_views), sphere=job.sphere,
                                            res=int(job.rays), seed=seed, gonio=g, progress=stage("brdf"))
    if "btf" in wanted:
        with clock("btf"):
            made.btf = btfmod.simulate_btf(mesh, None, mesh_setting(s, "btf_views"), mesh_setting(s, "btf_lights"),
                                           res=mesh_setting(s, "btf_resolution"), sphere=job.sphere, seed=seed,
                                           gonio=g, progress=stage("btf"))
    if "svbrdf" in wanted:
        with clock("svbrdf"):
            made.svbrdf = svbrdf_stage(mesh, g, seed=seed, progress=stage("svbrdf"))
        stats.update(fit_statistics(made.svbrdf))
    if job.volume is not None:
        with clock("volume"):
            made.volume = job.volume.run(progress=stage("volume"))
    return write_mesh_bundle(out, job, mesh, dset, made, stats, clock, est, force=force, progress=progress)


# ------------------------------------------------------------------ bundle
def write_mesh_bundle(out: Path, job: MeshBakeJob, mesh, dset, made: Products, stats: dict, clock: StageClock,
                      memory_estimate: int, *, force: bool = False, progress: Progress = None) -> Path:
    """Write what the stages ``made`` and the manifest into the bundle ``out``; return its path."""
    s, surface, g = job.settings, made.surface, made.gonio
    with BundleWriter(out, force=force) as w:
        with clock("write"):
            products = write_mesh_products(w, job, mesh, made)
        shape = list(surface.shape) if surface is not None else [0, 0]
        if len(shape) == 1:
            shape = [1, shape[0]]
        manifest = {
            "name": job.name,
            "kind": "mesh",
            "tile": {"resolution": shape, "extent": [float(x) for x in mesh.period], "periodic": True,
                     "discretization": job.discretization if surface is not None else None,
                     "vertices": int(mesh.n_vertices), "faces": int(mesh.n_faces),
                     "z_range": [float(g.z_lo), float(g.z_hi)],
                     **({"units": job.units} if job.units else {})},
            "directions": directions_entry(dset),
            "products": products,
            "parameters": {**settings_dict(s), "discretization": job.discretization,
                           "atlas_resolution": int(job.resolution), "max_edge": job.max_edge,
                           "surface_sampling": job.sampling,
                           "sphere": bool(job.sphere), "rays": int(job.rays),
                           **{k: mesh_setting(s, k) for k in MESH_DEFAULTS}},
            "statistics": {**stats, **({"textile": job.textile} if job.textile else {})},
            "provenance": provenance(getattr(s, "seed", 0), memory_estimate, clock.timings, job.source),
        }
        if made.sampling is not None:  # what the surface sampling rule chose (docs/bundle-format.md)
            manifest["provenance"]["surface_sampling"] = made.sampling.to_dict()
        return commit(w, manifest, progress)


def write_mesh_products(w: BundleWriter, job: MeshBakeJob, mesh, made: Products) -> dict:
    """Write what the stages ``made`` with the product codecs; return the manifest's ``products``."""
    products: dict = {
        "mesh_materials": w.product("mesh_materials", [material_dict(m) for m in job.materials],
                                    names=mesh.material_names),
    }
    if made.brdf is not None:
        surface = made.surface
        products["brdf"] = w.product(
            "brdf", made.brdf, shadowing="rays", sphere=bool(job.sphere), rays=int(job.rays),
            resolution=list(surface.shape) if surface is not None else None)
    if made.btf is not None:
        products["btf"] = w.product("btf", made.btf)
        # What the BTF material samples, prepared here so applying it only loads an image (docs/bundle-format.md).
        products["btf_grid"] = w.product("btf_grid", BTFCloth.from_btf(made.btf))
    sp = made.surface_products
    if sp is not None:
        products["surface"] = w.product("surface", sp.surface)
        products["visibility"] = w.product("visibility", sp.visibility, surface=sp.surface)
        products["shadow_fractions"] = w.product("shadow_fractions", sp.fractions, surface=sp.surface)
    if made.volume is not None:
        products["volume"] = w.product("volume", made.volume)
        products.update(volume_atlas_product(w, made.volume, products["mesh_materials"]))
    if made.svbrdf is not None:
        products.update(svbrdf_products(w, made.svbrdf))
    return products

"""Block results → the bundle, through the bake's own bundle writers.

The blocks of a preset (:mod:`.tasks`) are put back in order — BRDF and
BTF lights concatenated, visibility directions already merged by the
``rest`` block — and written with
:func:`precompute.bake.heightfield.write_bundle` or
:func:`precompute.bake.mesh.write_mesh_bundle`: the same codecs, manifest
and atomic commit as a local bake; a knit volume is assembled from its
parts (:func:`precompute.volume.parts.assemble`) as a local build
assembles it, and a ``batch --volume`` bundle is written by the ``volume``
command's writer (:func:`precompute.bake.volume.write_volume_bundle`).
Only ``provenance.timings`` differ: they hold the seconds the blocks of
each stage took on their workers, summed (the surface block counts as
``setup``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import presets
from ..bake import heightfield as hfbake
from ..bake import mesh as meshbake
from ..bake.memory import check_memory, check_mesh_memory
from ..bake.stages import StageClock, direction_set
from ..bake.svbrdf import check_svbrdf_memory
from ..bake.volume import check_volume_memory, volume_settings, write_volume_bundle
from ..core import microbrdf
from ..core.errors import InputError
from ..core.progress import Progress
from ..measure.gonio import BRDFTable
from .plan import VOLUME_KINDS, PresetPlan
from .tasks import TaskSpec, concat_btf, job_of, merged_volume

#: Stage name of each block kind in ``provenance.timings`` (the local drivers' names).
STAGE_OF = {"visibility": "visibility", "rest": "rest", "brdf": "brdf", "btf": "btf", "svbrdf_btf": "svbrdf",
            "svbrdf": "svbrdf", "surface": "setup", **{k: "volume" for k in VOLUME_KINDS}}

#: The volume's own timing (``Volume.parameters["timings"]``, as :func:`precompute.volume.build` names them).
VOLUME_STEP = {"volume_slab": "voxelize", "volume_grid": "voxelize", "volume_shadow": "shadows",
               "volume_lit": "shadows", "volume_scatter": "scatter"}


@dataclass(frozen=True)
class GonioRange:
    """The z range of a mesh tile's slab: what the mesh bundle's manifest reads from the gonioreflectometer."""

    z_lo: float
    z_hi: float


def stage_clock(results) -> StageClock:
    """A clock whose timings are the blocks' seconds summed per stage, in the order the stages first appear."""
    clock = StageClock()
    for r in results:
        stage = STAGE_OF[r.block.kind]
        clock.timings[stage] = clock.timings.get(stage, 0.0) + float(r.seconds)
    return clock


def by_kind(plan: PresetPlan, results: dict, kind: str) -> list:
    """The results of the plan's blocks of ``kind``, in block order (``results``: block name → TaskResult)."""
    missing = [b.name for b in plan.of_kind(kind) if b.name not in results]
    if missing:
        raise InputError(f"{plan.name}: blocks {', '.join(missing)} are missing")
    return [results[b.name] for b in plan.of_kind(kind)]


def concat_brdf(parts) -> BRDFTable:
    """One BRDF table from tables of consecutive light blocks (same views)."""
    first = parts[0]
    return BRDFTable(lights=np.concatenate([p.lights for p in parts]), views=first.views,
                     values=np.concatenate([p.values for p in parts]),
                     direct=np.concatenate([p.direct for p in parts]),
                     transparency=first.transparency, bounces=first.bounces)


def write_heightfield(plan: PresetPlan, results: dict, *, force: bool, progress: Progress = None,
                      max_memory=None) -> Path:
    """Write a heightfield preset's bundle from its ``rest`` block (which merged the visibility)."""
    job = job_of(plan.preset, plan.digest)
    h, e = hfbake.check_job(job, None)
    est = check_memory(job, max_memory)
    (rest,) = by_kind(plan, results, "rest")
    made, stats = rest.value, dict(rest.stats)
    brdf = microbrdf.from_materials(job.material_ids, job.materials)
    clock = stage_clock(by_kind(plan, results, "visibility") + [rest])
    return hfbake.write_bundle(plan.out, job, h, e, direction_set(job.settings), brdf, made, stats, clock, est,
                               force=force, progress=progress)


def write_mesh(plan: PresetPlan, results: dict, *, force: bool, progress: Progress = None,
               max_memory=None) -> Path:
    """Write a mesh preset's bundle from its blocks."""
    job = job_of(plan.preset, plan.digest)
    s = job.settings
    est = check_mesh_memory(job, max_memory)
    if getattr(s, "svbrdf", False):  # as run_mesh_job: the fitting defaults' estimate
        est = max(est, check_svbrdf_memory(32, 32, 32, 2, max_memory))
    (surf,) = by_kind(plan, results, "surface")
    part = surf.value
    stats = dict(surf.stats)
    made = meshbake.Products(GonioRange(part.z_lo, part.z_hi), part.surface, part.surface_products)
    made.sampling = part.sampling
    brdf_parts, btf_parts = by_kind(plan, results, "brdf"), by_kind(plan, results, "btf")
    made.brdf = concat_brdf([r.value for r in brdf_parts]) if brdf_parts else None
    made.btf = concat_btf([r.value for r in btf_parts]) if btf_parts else None
    timed = [surf] + brdf_parts + btf_parts
    timed += by_kind(plan, results, "svbrdf_btf")
    for r in by_kind(plan, results, "svbrdf"):
        timed.append(r)
        made.svbrdf = r.value
        stats.update(r.stats)
    if plan.of_kind("volume_lit"):
        made.volume, parts = volume_of_plan(plan, results)
        timed += parts
    return meshbake.write_mesh_bundle(plan.out, job, part.mesh, direction_set(s), made, stats, stage_clock(timed),
                                      est, force=force, progress=progress)


def volume_of_plan(plan: PresetPlan, results: dict) -> tuple:
    """(Volume, its blocks' results): the knit volume assembled from its parts, with their summed timings."""
    timed = [r for kind in VOLUME_KINDS for r in by_kind(plan, results, kind)]
    steps: dict = {}
    for r in timed:
        steps[VOLUME_STEP[r.block.kind]] = steps.get(VOLUME_STEP[r.block.kind], 0.0) + float(r.seconds)
    (lit,) = by_kind(plan, results, "volume_lit")
    spec = TaskSpec(plan.preset, plan.digest, lit.block, volume_only=plan.kind == "volume")
    return merged_volume(spec, lit, by_kind(plan, results, "volume_scatter"), steps), timed


def write_volume(plan: PresetPlan, results: dict, *, force: bool, progress: Progress = None,
                 max_memory=None) -> Path:
    """Write a ``batch --volume`` preset's bundle: the ``volume`` command's, from the volume's parts."""
    p = presets.load(plan.preset)
    if p.digest() != plan.digest:
        raise InputError(f"preset {plan.preset} changed since the batch was planned; plan it again")
    settings = volume_settings(p)
    est = check_volume_memory(settings, max(1, len(p.materials)), max_memory)
    vol, timed = volume_of_plan(plan, results)
    return write_volume_bundle(plan.out, plan.preset, p, settings, vol, est,
                               {"volume": sum(float(r.seconds) for r in timed)}, force=force, progress=progress)


def write_preset(plan: PresetPlan, results: dict, *, force: bool, progress: Progress = None,
                 max_memory=None) -> Path:
    """Write the bundle of a preset whose blocks are all in ``results``; return its path."""
    write = {"heightfield": write_heightfield, "volume": write_volume}.get(plan.kind, write_mesh)
    return write(plan, results, force=force, progress=progress, max_memory=max_memory)

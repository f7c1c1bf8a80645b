"""Block results → the bundle, through the bake's own bundle writers.

The blocks of a preset (:mod:`.tasks`) are put back in order — BRDF and
BTF lights concatenated, visibility directions already merged by the
``rest`` block — and written with
:func:`precompute.bake.heightfield.write_bundle` or
:func:`precompute.bake.mesh.write_mesh_bundle`: the same codecs, manifest
and atomic commit as a local bake. Only ``provenance.timings`` differ: they
hold the seconds the blocks of each stage took on their workers, summed
(the surface block counts as ``setup``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..bake import heightfield as hfbake
from ..bake import mesh as meshbake
from ..bake.memory import check_memory, check_mesh_memory
from ..bake.stages import StageClock, direction_set
from ..bake.svbrdf import check_svbrdf_memory
from ..core import microbrdf
from ..core.errors import InputError
from ..core.progress import Progress
from ..measure.gonio import BRDFTable
from .plan import PresetPlan
from .tasks import concat_btf, job_of

#: Stage name of each block kind in ``provenance.timings`` (the local drivers' names).
STAGE_OF = {"visibility": "visibility", "rest": "rest", "brdf": "brdf", "btf": "btf", "svbrdf_btf": "svbrdf",
            "svbrdf": "svbrdf", "volume": "volume", "surface": "setup"}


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
    for kind in ("svbrdf", "volume"):
        for r in by_kind(plan, results, kind):
            timed.append(r)
            if kind == "svbrdf":
                made.svbrdf = r.value
                stats.update(r.stats)
            else:
                made.volume = r.value
    return meshbake.write_mesh_bundle(plan.out, job, part.mesh, direction_set(s), made, stats, stage_clock(timed),
                                      est, force=force, progress=progress)


def write_preset(plan: PresetPlan, results: dict, *, force: bool, progress: Progress = None,
                 max_memory=None) -> Path:
    """Write the bundle of a preset whose blocks are all in ``results``; return its path."""
    write = write_heightfield if plan.kind == "heightfield" else write_mesh
    return write(plan, results, force=force, progress=progress, max_memory=max_memory)

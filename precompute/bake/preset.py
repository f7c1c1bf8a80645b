"""Bake a preset: the heightfield or the mesh driver, by the preset's kind."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from ..bundle import check_output
from ..core.progress import Progress
from .heightfield import run_job
from .jobs import MeshBakeJob, preset_job
from .mesh import run_mesh_job


def bake_preset(preset, out, *, force: bool = False, progress: Progress = None,
                max_memory: Optional[float] = None, threads: Optional[int] = None) -> Path:
    """Bake a preset (path or loaded preset) into the bundle ``out``.

    Heightfield presets make every product of :data:`~precompute.bake.PRODUCTS`
    (:func:`~precompute.bake.run_job`); weave, knit and tile presets are meshes
    and make the BRDF table and the BTF (:func:`~precompute.bake.run_mesh_job`,
    thesis 7.4). Parameters are those of :func:`~precompute.bake.run_job`.

    Returns
    -------
    Path of the bundle.
    """
    check_output(out, force)  # fail before loading or building anything
    job = preset_job(preset)
    run = run_mesh_job if isinstance(job, MeshBakeJob) else run_job
    return run(job, out, force=force, progress=progress, max_memory=max_memory, threads=threads)

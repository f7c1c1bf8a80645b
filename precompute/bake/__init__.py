"""The bake: from a tile (heightfield or mesh) to a bundle, in small stages composed by a short driver.

- :mod:`.jobs`: the job records (:class:`BakeJob`, :class:`MeshBakeJob`), the
  products they can ask for and how a preset becomes a job;
- :mod:`.memory`: memory estimates, checked against a budget before any work;
- :mod:`.stages`: progress shares and timings of the stages, shared checks;
- :mod:`.heightfield`: the stages of thesis chapter 6 and :func:`run_job`;
- :mod:`.mesh`: the stages of thesis 7.4 and :func:`run_mesh_job`;
- :mod:`.provenance`: what both bundle kinds record about how they were made,
  and the commit that ends every bake;
- :mod:`.preset`: :func:`bake_preset`, either driver by the preset's kind.
- :mod:`.volume`: :func:`bake_volume`, the knit volume of a knit preset alone (thesis 9).
"""

from .heightfield import BRDF_MAX_RESOLUTION, run_job
from .jobs import (MESH_DEFAULTS, MESH_PRODUCTS, PRODUCTS, BakeJob, MeshBakeJob, job_from_preset,
                   mesh_job_from_preset, preset_job)
from .memory import (check_memory, check_mesh_memory, check_tile_memory, estimate_memory, estimate_mesh_memory,
                     memory_budget)
from .mesh import run_mesh_job
from .preset import bake_preset
from .volume import bake_volume

__all__ = [
    "BRDF_MAX_RESOLUTION", "MESH_DEFAULTS", "MESH_PRODUCTS", "PRODUCTS", "BakeJob", "MeshBakeJob",
    "bake_preset", "bake_volume", "check_memory", "check_mesh_memory", "check_tile_memory", "estimate_memory",
    "estimate_mesh_memory", "job_from_preset", "memory_budget", "mesh_job_from_preset", "preset_job",
    "run_job", "run_mesh_job",
]

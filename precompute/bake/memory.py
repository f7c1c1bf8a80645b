"""Memory estimates of a bake, checked against a budget before any work starts."""

from __future__ import annotations

import os
from typing import Optional, Sequence

import numpy as np

from ..core.errors import MemoryBudgetError
from ..core.limits import memory_gib
from ..core.vectors import face_areas
from ..surfaces import prepare_mesh, sample_surface
from ..surfaces.sampling import ATLAS_MIN_SAMPLES_PER_VERTEX
from .jobs import BakeJob, MeshBakeJob, mesh_setting


def memory_budget(max_memory: Optional[float] = None) -> int:
    """Bytes a job may use: ``max_memory`` GiB if given, else ``$LOOMLIGHT_MAX_MEMORY`` GiB,
    else 80 % of the memory available now.

    Raises
    ------
    InputError
        A budget that is not a finite number in ``(0, MAX_MEMORY_GIB]``
        (:func:`~precompute.core.limits.memory_gib`).
    """
    if max_memory is None and os.environ.get("LOOMLIGHT_MAX_MEMORY"):
        max_memory = memory_gib(os.environ["LOOMLIGHT_MAX_MEMORY"], "LOOMLIGHT_MAX_MEMORY")
    if max_memory is not None:
        return int(memory_gib(max_memory, "the memory budget") * 2**30)
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(int(line.split()[1]) * 1024 * 0.8)
    except OSError:  # pragma: no cover - not Linux
        pass
    return 8 * 2**30  # pragma: no cover


def _within_budget(estimate: int, max_memory: Optional[float], what: str) -> int:
    """``estimate``, or :class:`MemoryBudgetError` naming ``what`` when it exceeds the budget."""
    budget = memory_budget(max_memory)
    if estimate > budget:
        raise MemoryBudgetError(estimate, budget, what)
    return estimate


# ------------------------------------------------------------ heightfield tiles
def estimate_memory(rows: int, cols: int, n_directions: int, products: Sequence[str], bounces: int,
                    specular: bool) -> int:
    """Rough peak bytes of a bake (the largest stage plus what stays resident).

    Per (direction, texel) pair: the visibility textures keep 13 B; building
    the lookup table needs about 150 B transiently and keeps 45 B; the
    transport keeps 24 B per bounce; the curvature model's bent directions
    need about 120 B transiently. Fixed: the libraries and work batches.
    Measured on the default 128² weave (128 directions, 2 bounces): estimate
    542 MiB, peak RSS 411 MiB.
    """
    pairs = rows * cols * n_directions
    resident = 13 * pairs
    stages = [90 * pairs]  # visibility: result conversions (tracing batches are bounded)
    if "curvature_ellipses" in products:
        stages.append(140 * pairs)
    if "illumination" in products or "brdf" in products:
        stages.append(150 * pairs + 24 * max(1, bounces) * pairs)
    # Interpreter, numpy, Embree and OpenImageIO (~60 MiB measured) plus batches.
    fixed = 100 * 2**20 + (20 * 2**20 if specular else 0)
    return int(resident + max(stages) + fixed)


def check_memory(job: BakeJob, max_memory: Optional[float] = None) -> int:
    """Raise :class:`MemoryBudgetError` if the job's estimate exceeds the budget; return the estimate."""
    rows, cols = job.height.shape
    specular = any((m.specular if hasattr(m, "specular") else m[1]) > 0 for m in job.materials)
    return check_tile_memory(rows, cols, job.settings, job.products, specular, max_memory)


def check_tile_memory(rows: int, cols: int, settings, products: Sequence[str], specular: bool,
                      max_memory: Optional[float] = None) -> int:
    """:func:`check_memory` from the sizes alone, so a height image is checked from its header before it is read.

    Parameters
    ----------
    rows, cols : int
        Texels of the tile.
    settings : BakeSettings
        Its ``directions`` and ``bounces`` count.
    products : sequence of str
    specular : bool
        Whether a micro BRDF has a specular lobe.
    max_memory : float, optional
        GiB (see :func:`memory_budget`).

    Returns
    -------
    int
        The estimate in bytes.

    Raises
    ------
    MemoryBudgetError
        The estimate exceeds the budget.
    """
    est = estimate_memory(rows, cols, int(settings.directions), products, int(settings.bounces), specular)
    return _within_budget(est, max_memory, f"baking {rows}×{cols} texels × {settings.directions} directions")


# ------------------------------------------------------------ mesh tiles
def estimate_mesh_memory(n_samples: int, n_directions: int, products: Sequence[str], bounces: int, *,
                         brdf_views: int = 16, rays: int = 64, btf_views: int = 40, btf_lights: int = 40,
                         btf_resolution: int = 64, surface_products: bool = False) -> int:
    """Rough peak bytes of a mesh bake.

    Per (direction, sample) pair: the surface visibility keeps 18 B, building
    the lookup table needs about 150 B transiently and keeps 45 B, the
    transport keeps 24 B per bounce (only when ``bounces`` > 0). Per primary
    ray of every view about 200 B (hits, normals, radiance); the BTF keeps
    16 B per pixel and writing it needs 24 B more. Storing the surface
    products writes 16 B per pair (and keeps the visibility with 0 bounces).
    """
    pairs = n_samples * n_directions if bounces > 0 else 0
    resident = 63 * pairs + 24 * bounces * pairs
    stages = [150 * pairs]
    if surface_products:
        # Surface visibility kept for the bundle (18 B) and its images (16 B) per pair.
        resident += 18 * n_samples * n_directions if bounces == 0 else 0
        stages.append(34 * n_samples * n_directions)
    if "brdf" in products:
        stages.append(200 * rays * rays * brdf_views)
    if "btf" in products:
        px = btf_views * btf_lights * btf_resolution * btf_resolution
        stages.append(200 * btf_resolution * btf_resolution * btf_views + 40 * px)
    fixed = 120 * 2**20
    return int(resident + max(stages) + fixed)


def mesh_samples(job: MeshBakeJob) -> int:
    """Surface samples a mesh job will have, known before the surface is built (0 when it builds none)."""
    if int(job.settings.bounces) == 0 and not job.surface_products:
        return 0
    if job.discretization == "atlas":
        # The auto rule may grow the atlas; the samples it must hold bound the growth (surfaces.sampling).
        grown = ATLAS_MIN_SAMPLES_PER_VERTEX * int(job.mesh.n_vertices) if job.sampling == "auto" else 0
        return int(max(int(job.resolution) ** 2, 8 * grown))
    n = int(job.mesh.n_vertices)
    if job.max_edge:
        area = float(face_areas(job.mesh.vertices, job.mesh.faces).sum())
        n = max(n, int(2 * area / (float(job.max_edge) ** 2 * 0.433)))
    elif job.sampling == "auto":
        # Cheap next to the bake (0.2 s on the shipped knits) and exact: the refined table's size.
        n = int(np.prod(sample_surface(prepare_mesh(job.mesh)[0], "vertices", rule="auto")[0].shape))
    return n


def check_mesh_memory(job: MeshBakeJob, max_memory: Optional[float] = None) -> int:
    """Raise :class:`MemoryBudgetError` if a mesh job's estimate exceeds the budget; return the estimate."""
    s = job.settings
    t = mesh_samples(job)
    est = estimate_mesh_memory(
        t, int(s.directions), job.products, int(s.bounces), brdf_views=int(s.brdf_views), rays=int(job.rays),
        surface_products=bool(job.surface_products),
        btf_views=mesh_setting(s, "btf_views"), btf_lights=mesh_setting(s, "btf_lights"),
        btf_resolution=mesh_setting(s, "btf_resolution"),
    )
    what = f"baking a mesh tile ({t} surface samples × {s.directions} directions"
    if "btf" in job.products:
        what += (f", BTF {mesh_setting(s, 'btf_views')}×{mesh_setting(s, 'btf_lights')} at "
                 f"{mesh_setting(s, 'btf_resolution')}²")
    if job.volume is not None:  # built after the BTF: the larger of the two peaks
        est = max(est, job.volume.memory())
        what += ", knit volume"
    return _within_budget(est, max_memory, what + ")")

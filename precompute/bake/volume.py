"""The knit-volume stage (thesis 9): a preset's strands → :class:`~precompute.volume.Volume`, and its bundle.

:func:`bake_volume` is the ``volume`` command's bake (a bundle of the volume
and the materials alone). The mesh bake of a preset with ``[bake] volume =
true`` runs the same :class:`~precompute.volume.job.VolumeJob` as one of its
stages (:mod:`.mesh`) and stores the volume beside the BRDF and BTF.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

from ..bundle import BundleWriter, check_output
from ..core.errors import MemoryBudgetError
from ..core.progress import Progress, report, scaled
from ..volume import VolumeSettings, estimate_volume_memory
from ..volume.job import require_yarns, volume_job
from .jobs import load_preset, preset_source
from .memory import memory_budget
from .prepared import volume_atlas_product
from .provenance import commit, material_dict, provenance

__all__ = ["volume_settings", "check_volume_memory", "bake_volume", "write_volume_bundle"]


def volume_settings(preset, **overrides) -> VolumeSettings:
    """The preset's ``[volume]`` settings (defaults without the table), some replaced.

    Parameters
    ----------
    preset : Preset
    **overrides
        VolumeSettings fields; None values are ignored.

    Raises
    ------
    InputError
        Values out of range (sizes of 0 …).
    """
    base = preset.volume or VolumeSettings()
    values = base.to_dict()
    values.update({k: v for k, v in overrides.items() if v is not None})
    return VolumeSettings(**values)


def check_volume_memory(settings: VolumeSettings, n_materials: int, max_memory: Optional[float] = None) -> int:
    """The memory estimate of a volume build, or :class:`MemoryBudgetError` when it is over the budget."""
    est = estimate_volume_memory(settings, n_materials)
    budget = memory_budget(max_memory)
    if est > budget:
        x, y = settings.resolution
        raise MemoryBudgetError(est, budget, f"a {x}×{y}×{settings.layers} knit volume")
    return est


def bake_volume(preset, out, *, settings: VolumeSettings = None, chart=None, force: bool = False,
                progress: Progress = None, max_memory: Optional[float] = None) -> Path:
    """Build a preset's knit volume and write it as a bundle (``volume`` and ``mesh_materials`` products).

    Parameters
    ----------
    preset : path-like or Preset
    out : path-like
        ``NAME.loom``.
    settings : VolumeSettings, optional
        Default: the preset's ``[volume]`` table.
    chart : path-like, optional
    force : bool
    progress : callable, optional
    max_memory : float, optional
        GiB.

    Returns
    -------
    Path of the bundle.
    """
    out = check_output(out, force)
    p = load_preset(preset)
    require_yarns(p)
    settings = settings or volume_settings(p)
    est = check_volume_memory(settings, max(1, len(p.materials)), max_memory)
    job = volume_job(p, settings=settings, chart=chart)
    report(progress, 0.0, f"knit volume {settings.resolution[0]}×{settings.resolution[1]}×{settings.layers}, "
                          f"about {est / 2**20:.0f} MiB")
    t0 = time.perf_counter()
    vol = job.run(progress=scaled(progress, 0.0, 0.95))
    return write_volume_bundle(out, preset, p, settings, vol, est, {"volume": time.perf_counter() - t0},
                               force=force, progress=progress)


def write_volume_bundle(out, preset, p, settings: VolumeSettings, vol, est: int, timings: dict, *,
                        force: bool = False, progress: Progress = None) -> Path:
    """Write a built knit volume as the ``volume`` command's bundle (a batch bake's merge writes it too).

    Parameters
    ----------
    out : path-like
    preset : path-like or Preset
        What :func:`bake_volume` was given (its provenance).
    p : Preset
        ``preset`` loaded.
    settings : VolumeSettings
    vol : Volume
    est : int
        The memory estimate (bytes).
    timings : dict
        Stage seconds (``write`` is added).
    force : bool
    progress : callable, optional

    Returns
    -------
    Path of the bundle.
    """
    timings = dict(timings)
    with BundleWriter(out, force=force) as w:
        t1 = time.perf_counter()
        products = {"volume": w.product("volume", vol),
                    "mesh_materials": w.product("mesh_materials", [material_dict(m) for m in p.materials],
                                                names=p.material_names)}
        products.update(volume_atlas_product(w, vol, products["mesh_materials"]))  # what the add-on samples
        timings["write"] = time.perf_counter() - t1
        b = vol.bounds
        manifest = {
            "name": p.name, "kind": "mesh",
            "tile": {"resolution": [0, 0], "extent": [float(b[1, 0] - b[0, 0]), float(b[1, 1] - b[0, 1])],
                     "periodic": True, "discretization": None, "vertices": 0, "faces": 0,
                     "z_range": [float(b[0, 2]), float(b[1, 2])],
                     # A preset in textile units is in metres: the add-on's real scale reads it (as for mesh bakes).
                     **({"units": p.units} if getattr(p, "units", None) else {})},
            "products": products,
            "parameters": {"volume": settings.to_dict()},
            "statistics": {"fibre_length": vol.parameters["fibre_length"], "segments": vol.parameters["segments"],
                           "mean_opacity": float(vol.levels[0].opacity.mean())},
            "provenance": provenance(int(p.bake.seed), est, {**vol.parameters["timings"], **timings},
                                     preset_source(preset, p)),
        }
        return commit(w, manifest, progress)

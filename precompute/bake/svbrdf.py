"""The SVBRDF stage (thesis chapter 8): acquisition and fit, in a mesh bake or from an existing mesh bundle.

In a bake (``[bake] svbrdf = true`` on a mesh preset) the stage uses the
bake's own gonioreflectometer (:class:`~precompute.measure.meshgonio.MeshGonio`),
so the samples come from the same transport as the BRDF and the BTF. For
``python -m precompute svbrdf IN.loom`` the tile is rebuilt from the
bundle's provenance (its preset, or its mesh file with the period of the
bundle) with the bundle's micro BRDF, bounces, transport directions and
surface discretization; the new bundle holds the input's products (files
copied as they are) plus ``svbrdf``.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from typing import Optional

from .. import presets, tilefiles
from ..bundle import BundleWriter
from ..core.errors import InputError, LoomlightError, MemoryBudgetError
from ..core.progress import Progress, report, scaled
from ..fitting.acquire import (DEFAULT_LIGHTS, DEFAULT_RESOLUTION, DEFAULT_SUPERSAMPLE, DEFAULT_VIEWS, acquire,
                               from_btf, normal_sums)
from ..fitting.fit import FitSettings, fit_svbrdf
from ..fitting.model import SVBRDF, level_count
from ..measure.meshgonio import MeshGonio
from ..surfaces import prepare_mesh
from .memory import memory_budget
from .prepared import svbrdf_products
from .provenance import commit

#: Bytes per (point, view, light) sample the acquisition and the fit hold at their peak
#: (BTF images, samples, products l′⊙v′, model, Jacobian chunks aside).
BYTES_PER_SAMPLE = 80
#: Fixed part of the estimate: libraries, the transport, the Jacobian chunks of the LM.
BASE_BYTES = 600 * 2 ** 20


def estimate_svbrdf_memory(resolution: int, views: int, lights: int, supersample: int = 2) -> int:
    """Rough peak bytes of acquiring and fitting R² points × V views × L lights."""
    samples = int(resolution) ** 2 * int(views) * int(lights)
    rays = (int(resolution) * int(supersample)) ** 2 * int(views)
    return BASE_BYTES + BYTES_PER_SAMPLE * samples + 200 * rays


def check_svbrdf_memory(resolution: int, views: int, lights: int, supersample: int,
                        max_memory: Optional[float] = None) -> int:
    """The estimate, or :class:`MemoryBudgetError` when it exceeds the budget."""
    est = estimate_svbrdf_memory(resolution, views, lights, supersample)
    budget = memory_budget(max_memory)
    if est > budget:
        raise MemoryBudgetError(est, budget, f"an SVBRDF of {resolution}² points × {views} views × {lights} lights")
    return est


def svbrdf_stage(mesh, gonio: MeshGonio, *, resolution: int = DEFAULT_RESOLUTION,
                 views=DEFAULT_VIEWS, lights=DEFAULT_LIGHTS,
                 supersample: int = DEFAULT_SUPERSAMPLE, seed: int = 0, btf=None,
                 settings: FitSettings = FitSettings(), progress: Progress = None) -> SVBRDF:
    """Acquire (or reuse a BTF) and fit an SVBRDF.

    Parameters
    ----------
    mesh : MeshTile
        The prepared tile.
    gonio : MeshGonio
        Its gonioreflectometer (transport set up).
    resolution : int
        R, points per side (a power of two).
    views, lights : int or arrays
        Directions of the acquisition.
    supersample : int
        Rays per point side.
    seed : int
        Ray grid jitter.
    btf : BTF, optional
        A BTF of the same tile with these views and lights whose resolution
        R divides: its pixels are used as the samples (only the normals are traced).
    settings : FitSettings
    progress : callable, optional

    Returns
    -------
    SVBRDF
    """
    level_count(resolution)
    if btf is not None:
        normals = normal_sums(gonio, btf.views, btf.resolution, 1, seed=seed)
        acq = from_btf(btf, normals, resolution)
        report(progress, 0.5, "SVBRDF samples taken from the BTF")
    else:
        acq = acquire(mesh, None, views, lights, resolution=resolution, supersample=supersample,
                             seed=seed, gonio=gonio, progress=scaled(progress, 0.0, 0.5))
    return fit_svbrdf(acq, settings, progress=scaled(progress, 0.5, 1.0))


# ------------------------------------------------------------ from a bundle
def source_preset(bundle):
    """The preset a mesh bundle was baked from (loaded), or None if it records none.

    A recorded file that still exists is preferred to the bundled preset of
    the same name; a digest that differs from the recorded one gives a
    warning on stderr (the preset changed since the bake).
    """
    prov = bundle.manifest.get("provenance", {})
    where = prov.get("preset_file")
    if where and Path(where).is_file():
        p = presets.load(where)
    elif prov.get("preset"):
        p = presets.load(presets.find(prov["preset"]))
    else:
        return None
    if prov.get("preset_sha256") and p.digest() != prov["preset_sha256"]:
        print(f"warning: preset {p.name!r} changed since {bundle.path.name} was baked; "
              f"acquiring from the preset as it is now", file=sys.stderr)
    return p


def source_tile(bundle):
    """(prepared mesh, materials) of a mesh bundle, rebuilt from its provenance.

    Raises
    ------
    InputError
        A heightfield bundle, or a bundle that records neither a preset nor
        an existing mesh file.
    """
    if not bundle.is_mesh:
        raise InputError(f"{bundle.path}: a heightfield bundle; the SVBRDF is acquired from a mesh tile "
                         f"(weave, knit or mesh file): bake a mesh preset or `btf --mesh` first")
    p = source_preset(bundle)
    if p is not None:
        mesh, materials = p.mesh(), list(p.materials)
    else:
        file = bundle.manifest.get("provenance", {}).get("mesh_file")
        if not file:
            raise InputError(f"{bundle.path}: the bundle records no mesh source (preset or mesh file) to "
                             f"acquire the SVBRDF from")
        if not Path(file).is_file():
            raise InputError(f"{bundle.path}: its mesh file {file} is gone; cannot acquire the SVBRDF")
        mesh = tilefiles.read_mesh(file, period=tuple(bundle.tile["extent"]))
        materials = [tuple(m[k] for k in ("albedo", "specular", "exponent", "lobe"))
                     for m in bundle.material["materials"]]
    mesh, _ = prepare_mesh(mesh)
    return mesh, materials


def bundle_gonio(bundle, mesh, materials, *, threads: Optional[int] = None, progress: Progress = None) -> MeshGonio:
    """The gonioreflectometer of a mesh bundle's bake: its bounces, transport directions and surface."""
    par = bundle.manifest.get("parameters", {})
    bounces = int(par.get("bounces", 2))
    return MeshGonio(mesh, materials, bounces=bounces, directions=bundle.direction_set,
                     discretization=par.get("discretization") or "vertices",
                     resolution=int(par.get("atlas_resolution", 64)), max_edge=par.get("max_edge"),
                     threads=threads, progress=progress)


def btf_matches(entry: dict, views: Optional[int], lights: Optional[int], resolution: int) -> bool:
    """Whether a ``btf`` manifest entry can serve as the samples: a hemisphere BTF whose resolution R
    divides, with the views and lights asked for (or none asked for)."""
    if entry.get("sphere") or int(entry["resolution"]) % int(resolution):
        return False
    return (views, lights) in ((None, None), (len(entry["views"]), len(entry["lights"])))


def matching_btf(bundle, views: Optional[int], lights: Optional[int], resolution: int):
    """The bundle's BTF if :func:`btf_matches`, else None."""
    if "btf" in bundle.products and btf_matches(bundle.products["btf"], views, lights, resolution):
        return bundle.btf
    return None


def write_with_svbrdf(bundle, out, svbrdf: SVBRDF, extra: dict, *, force: bool = False,
                      progress: Progress = None) -> Path:
    """A copy of ``bundle`` (its files as they are) with the ``svbrdf`` product added; atomic.

    Parameters
    ----------
    bundle : Bundle
        The input (already checked when opened).
    out : path-like
        NAME.loom to write.
    svbrdf : SVBRDF
    extra : dict
        ``statistics`` and ``provenance`` additions (timings, settings).

    Returns
    -------
    Path
    """
    manifest = {k: v for k, v in bundle.manifest.items() if k not in ("format", "schema", "files")}
    with BundleWriter(out, force=force) as w:
        for name, meta in bundle.manifest.get("files", {}).items():
            if name.startswith("svbrdf_"):
                continue  # replaced below
            try:
                shutil.copyfile(bundle.path / name, w.tmp / name)
            except OSError as exc:
                raise InputError(f"cannot copy {name} from {bundle.path}: {exc.strerror or exc}") from None
            w.files[name] = dict(meta)
        products = dict(manifest.get("products", {}))
        products.update(svbrdf_products(w, svbrdf))  # with svbrdf_grid: what the add-on samples
        manifest["products"] = products
        manifest["statistics"] = {**manifest.get("statistics", {}), **extra.get("statistics", {})}
        prov = dict(manifest.get("provenance", {}))
        prov["timings"] = {**prov.get("timings", {}), **extra.get("timings", {})}
        prov["svbrdf"] = extra.get("settings", {})
        manifest["provenance"] = prov
        return commit(w, manifest, progress)


def fit_statistics(svbrdf: SVBRDF) -> dict:
    """Per level RMSE, iterations and counts, for the manifest's ``statistics``."""
    return {"svbrdf_levels": [dict(lv.stats.as_dict(), resolution=lv.resolution) for lv in svbrdf.levels]}


def svbrdf_from_bundle(bundle, *, resolution: int, views: Optional[int], lights: Optional[int],
                       supersample: int, settings: FitSettings, threads: Optional[int] = None,
                       progress: Progress = None) -> SVBRDF:
    """Acquire and fit the SVBRDF of a mesh bundle's tile (see the module docstring).

    ``views``/``lights`` None: the bundle's BTF directions when it has a
    BTF R divides (its pixels are reused), else 32 × 32.

    Raises
    ------
    InputError
        A heightfield bundle, no mesh source, bad counts.
    """
    level_count(resolution)
    for what, n in (("--views", views), ("--lights", lights)):
        if n is not None and n < 1:
            raise InputError(f"{what} must be at least 1, got {n}")
    mesh, materials = source_tile(bundle)
    btf = matching_btf(bundle, views, lights, resolution)
    try:
        gonio = bundle_gonio(bundle, mesh, materials, threads=threads, progress=scaled(progress, 0.0, 0.15))
    except LoomlightError as exc:
        raise InputError(f"{bundle.path}: cannot rebuild its tile's transport: {exc}") from None
    seed = int(bundle.manifest.get("provenance", {}).get("seed", 0))
    v = DEFAULT_VIEWS if views is None else views
    li = DEFAULT_LIGHTS if lights is None else lights
    return svbrdf_stage(mesh, gonio, resolution=resolution, views=v, lights=li, supersample=supersample,
                        seed=seed, btf=btf, settings=settings, progress=scaled(progress, 0.15, 0.95))


def direction_counts(bundle, views: Optional[int], lights: Optional[int], resolution: int) -> tuple:
    """(V, L) an SVBRDF of the bundle will be acquired with (for the memory estimate)."""
    e = bundle.products.get("btf")
    if e is not None and btf_matches(e, views, lights, resolution):
        return len(e["views"]), len(e["lights"])
    return (views or DEFAULT_VIEWS, lights or DEFAULT_LIGHTS)

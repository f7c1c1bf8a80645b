"""The bake: from a heightfield tile to a bundle, every product of thesis chapter 6.

Stages (each reports progress): visibility textures S_i → shadow ellipses
and their agreement with interpolated visibility → the five-ellipse
curvature model → illumination maps (direct and direct + indirect for the
preset's lights) → the tile's BRDF table with and without scattering →
bundle. The output is checked before any work starts and written
atomically at the end.
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import dataclass, field
from dataclasses import replace as dataclasses_replace
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from .. import __version__
from ..visibility.shadows import curvature as curvmod
from .. import directions as dirmod
from ..measure import gonio
from ..core import microbrdf
from ..visibility.shadows import ellipses as shadows
from .. import visibility
from ..bundle import BundleWriter, check_output, to_atlas
from ..core.errors import CancelledError, InputError, MemoryBudgetError
from ..core.progress import Progress, report, scaled
from ..transport import Transport, heightfield_lookup

#: Products a bake can make, in the order they are computed.
PRODUCTS = ("visibility", "shadow_ellipses", "curvature_ellipses", "illumination", "brdf")
#: Made by every bake unless left out: indirect light per direction region (precompute/transport/scatter_regions.py).
PRODUCTS = PRODUCTS + ("scatter_regions",)

#: The BRDF table is simulated on the tile resampled to at most this many
#: texels per side (it is an average over the tile; 64² keeps its cost low).
BRDF_MAX_RESOLUTION = 64


@dataclass(frozen=True)
class BakeJob:
    """Everything a bake needs, independent of where it came from (preset, CLI flags, Blender).

    Attributes
    ----------
    name : str
    height : (H,W) float64
    extent : (2,) float
    periodic : bool
    material_ids : (H,W) int
    materials : sequence of (albedo, specular, exponent, lobe) or MaterialSpec
    settings : BakeSettings-like
        ``directions``, ``direction_domain``, ``direction_method``, ``bounces``,
        ``environment``, ``lights``, ``view``, ``brdf_lights``, ``brdf_views``,
        ``curvature_step``, ``seed``.
    products : tuple of str
        Which of :data:`PRODUCTS` to make.
    source : dict
        Provenance of the inputs (preset path and digest, image file …).
    """

    name: str
    height: np.ndarray
    extent: tuple
    periodic: bool
    material_ids: np.ndarray
    materials: Sequence
    settings: object
    products: tuple = PRODUCTS
    source: dict = field(default_factory=dict)


# ----------------------------------------------------------------- memory
def memory_budget(max_memory: Optional[float] = None) -> int:
    """Bytes a job may use: ``max_memory`` GiB if given, else ``$LOOMLIGHT_MAX_MEMORY`` GiB,
    else 80 % of the memory available now."""
    if max_memory is None and os.environ.get("LOOMLIGHT_MAX_MEMORY"):
        try:
            max_memory = float(os.environ["LOOMLIGHT_MAX_MEMORY"])
        except ValueError:
            raise InputError("LOOMLIGHT_MAX_MEMORY must be a number of GiB") from None
    if max_memory is not None:
        if not max_memory > 0:
            raise InputError("the memory budget must be a positive number of GiB")
        return int(max_memory * 2**30)
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(int(line.split()[1]) * 1024 * 0.8)
    except OSError:  # pragma: no cover - not Linux
        pass
    return 8 * 2**30  # pragma: no cover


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
    s = job.settings
    specular = any((m.specular if hasattr(m, "specular") else m[1]) > 0 for m in job.materials)
    est = estimate_memory(rows, cols, int(s.directions), job.products, int(s.bounces), specular)
    budget = memory_budget(max_memory)
    if est > budget:
        raise MemoryBudgetError(est, budget, f"baking {rows}×{cols} texels × {s.directions} directions")
    return est


# ------------------------------------------------------------------ stages
def _resample(height: np.ndarray, ids: np.ndarray, size: int):
    """Nearest-texel resampling of a tile to at most ``size`` texels per side."""
    rows, cols = height.shape
    r, c = min(rows, size), min(cols, size)
    if (r, c) == (rows, cols):
        return height, ids
    ri = ((np.arange(r) + 0.5) * rows / r).astype(int)
    ci = ((np.arange(c) + 0.5) * cols / c).astype(int)
    return height[np.ix_(ri, ci)], ids[np.ix_(ri, ci)]


def _lights(settings) -> np.ndarray:
    l = np.asarray(settings.lights, dtype=np.float64).reshape(-1, 3)
    return l / np.linalg.norm(l, axis=1, keepdims=True)


def _stages(progress: Progress, plan, wanted, always=()):
    """``stage(name)``: a progress callback for stage ``name`` over its share of the whole job.

    ``plan`` lists (stage, rough cost) in order; stages neither ``wanted``
    nor in ``always`` are left out and the others share [0, 1] by cost.
    """
    plan = [(k, w) for k, w in plan if k in wanted or k in always]
    total_w = sum(w for _, w in plan)
    spans, acc = {}, 0.0
    for k, w in plan:
        spans[k] = (acc / total_w, (acc + w) / total_w)
        acc += w

    def stage(name):
        return scaled(progress, *spans[name])

    return stage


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
    h, e = visibility.validate_heightfield(job.height, job.extent)
    s = job.settings
    unknown = set(job.products) - set(PRODUCTS)
    if unknown:
        raise InputError(f"unknown products: {', '.join(sorted(unknown))}")
    if int(s.directions) < 3:
        raise InputError(f"need at least 3 directions, got {s.directions}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
                                or threads < 1):
        raise InputError(f"threads must be a whole number >= 1, got {threads!r}")
    brdf = microbrdf.from_materials(job.material_ids, job.materials)
    est = check_memory(job, max_memory)
    timings: dict[str, float] = {}
    # Built before any progress is reported: a count the domain cannot take
    # (a sphere needs 4) is an input error, not a failure of a started bake.
    t0 = time.perf_counter()
    dset = dirmod.make(int(s.directions), s.direction_domain, s.direction_method)
    timings["directions"] = time.perf_counter() - t0
    n_up = int(np.count_nonzero(dset.vectors[:, 2] > 0))
    if "shadow_ellipses" in job.products and n_up < 3:
        raise InputError(f"shadow ellipses need at least 3 directions above the base plane; "
                         f"{len(dset)} {dset.domain} directions have {n_up}")
    stats: dict = {}
    wanted = set(job.products)
    # Progress shares of the stages (rough cost).
    plan = [("visibility", 0.3), ("shadow_ellipses", 0.05), ("curvature_ellipses", 0.1),
            ("illumination", 0.15), ("brdf", 0.35), ("write", 0.05)]
    plan.insert(-1, ("scatter_regions", 0.1))
    stage = _stages(progress, plan, wanted, always=("visibility", "write"))

    report(progress, 0.0, "starting")

    t0 = time.perf_counter()
    scene = visibility.heightfield_scene(h, e, job.periodic)
    vis = visibility.heightfield(h, e, dset, job.periodic, threads=threads, progress=stage("visibility"),
                                 scene=scene)
    timings["visibility"] = time.perf_counter() - t0
    stats["escaped_fraction_upper"] = float(vis.escaped[vis.directions[:, 2] > 0].mean()) \
        if np.any(vis.directions[:, 2] > 0) else 0.0

    ell = agree = curv = None
    if "shadow_ellipses" in wanted:
        t0 = time.perf_counter()
        ell = shadows.ellipses(vis, progress=stage("shadow_ellipses"))
        timings["shadow_ellipses"] = time.perf_counter() - t0
        agree = shadows.agreement(vis, ell, direction_set=dset)
        stats["ellipse_agreement"] = agree.as_dict()
    if "curvature_ellipses" in wanted:
        t0 = time.perf_counter()
        curv = curvmod.curvature_ellipses(vis, float(s.curvature_step), progress=stage("curvature_ellipses"))
        timings["curvature_ellipses"] = time.perf_counter() - t0

    maps = []
    if "illumination" in wanted:
        t0 = time.perf_counter()
        table = heightfield_lookup(vis)
        tr = Transport(table, brdf)
        lights = _lights(s)
        env = np.asarray(s.environment, dtype=np.float64)
        env = env if np.any(env > 0) else None
        sub = stage("illumination")
        for i, l in enumerate(lights):
            lv = shadows.ray_traced(vis, l, scene)
            res = tr.run(l, s.view, bounces=int(s.bounces), light_visibility=lv, environment=env,
                         progress=scaled(sub, i / len(lights), (i + 1) / len(lights)))
            maps.append((l, res))
        timings["illumination"] = time.perf_counter() - t0
        del table, tr

    scatter = None
    if "scatter_regions" in wanted:
        from ..transport import scatter_regions

        t0 = time.perf_counter()
        scatter = scatter_regions.bake(
            vis, brdf, scene, bounces=int(s.bounces),
            count=int(getattr(s, "scatter_regions", scatter_regions.DEFAULT_COUNT)),
            progress=stage("scatter_regions"))
        timings["scatter_regions"] = time.perf_counter() - t0

    table_brdf = None
    if "brdf" in wanted:
        t0 = time.perf_counter()
        hb, ib = _resample(h, np.asarray(job.material_ids), BRDF_MAX_RESOLUTION)
        vis_b = vis if hb.shape == h.shape else visibility.heightfield(hb, e, dset, job.periodic, threads=threads)
        brdf_b = microbrdf.from_materials(ib, job.materials)
        lights = dirmod.table_directions(int(s.brdf_lights))
        views = dirmod.table_directions(int(s.brdf_views))
        table_brdf = gonio.heightfield_brdf(vis_b, brdf_b, lights, views, bounces=int(s.bounces),
                                            progress=stage("brdf"))
        timings["brdf"] = time.perf_counter() - t0
        stats["brdf_resolution"] = list(hb.shape)

    t0 = time.perf_counter()
    with BundleWriter(out, force=force) as w:
        products: dict = {}
        products["height"] = {"file": w.image("height.exr", h.astype(np.float32), dtype="float", channels=["Y"])}
        products["normals"] = {"file": w.image("normals.exr", vis.normals, dtype="half", channels=["R", "G", "B"])}
        mat = np.concatenate([brdf.albedo, brdf.specular[..., None]], axis=-1)
        lobe = np.stack([brdf.exponent, brdf.blinn.astype(np.float32)], axis=-1)
        products["material"] = {
            "file": w.image("material.exr", mat, dtype="half", channels=["R", "G", "B", "A"]),
            "lobe_file": w.image("material_lobe.exr", lobe, dtype="float", channels=["R", "G"]),
            "materials": [_material_dict(m) for m in job.materials],
        }
        stack = np.zeros(vis.hit_uv.shape[:3] + (4,), np.float32)
        stack[..., :2] = np.nan_to_num(vis.hit_uv, nan=0.0)
        stack[..., 2] = vis.distance
        stack[..., 3] = (~vis.escaped).astype(np.float32)
        products["visibility"] = {
            "file": w.image("visibility.exr", to_atlas(stack), dtype="float", channels=["R", "G", "B", "A"]),
            "layout": {"tiles": len(dset), "tile_size": list(h.shape),
                       "columns": int(np.ceil(np.sqrt(len(dset))))},
        }
        if ell is not None:
            e0, e1 = ell.packed()
            products["shadow_ellipses"] = {
                "files": [w.image("ellipse_0.exr", e0, dtype="half", channels=["R", "G", "B"]),
                          w.image("ellipse_1.exr", e1, dtype="half", channels=["R", "G", "B"])],
                "agreement": agree.as_dict(),
            }
        if curv is not None:
            files = {}
            for key in ("base", "d_dx", "d_dy"):
                arr = getattr(curv, key)
                files[key] = [
                    w.image(f"curvature_{key}_0.exr", arr[..., 0:3], dtype="float", channels=["R", "G", "B"]),
                    w.image(f"curvature_{key}_1.exr", arr[..., 3:6], dtype="float", channels=["R", "G", "B"]),
                ]
            products["curvature_ellipses"] = {"step": curv.step, "files": files}
        if maps:
            entries = []
            for i, (l, res) in enumerate(maps):
                entries.append({
                    "light": l.tolist(),
                    "direct": w.image(f"light{i}_direct.exr", res.direct, dtype="half", channels=["R", "G", "B"]),
                    "total": w.image(f"light{i}_total.exr", res.total, dtype="half", channels=["R", "G", "B"]),
                    "mean_direct": res.direct.reshape(-1, 3).mean(axis=0).tolist(),
                    "mean_total": res.total.reshape(-1, 3).mean(axis=0).tolist(),
                })
            products["illumination"] = {
                "view": list(map(float, np.asarray(s.view, dtype=np.float64) / np.linalg.norm(s.view))),
                "bounces": int(s.bounces), "shadows": "rays", "irradiance": 1.0,
                "environment": list(map(float, s.environment)), "maps": entries,
            }
        if scatter is not None:
            products["scatter_regions"] = scatter_regions.write(w, scatter)
        if table_brdf is not None:
            products["brdf"] = {
                "lights": table_brdf.lights.tolist(), "views": table_brdf.views.tolist(),
                "files": {
                    "values": w.image("brdf.exr", table_brdf.values, dtype="float", channels=["R", "G", "B"]),
                    "direct": w.image("brdf_direct.exr", table_brdf.direct, dtype="float", channels=["R", "G", "B"]),
                },
                "transparency": table_brdf.transparency.tolist(),
                "bounces": table_brdf.bounces, "shadowing": "interpolated",
                "resolution": stats.get("brdf_resolution"),
            }
        timings["write"] = time.perf_counter() - t0
        manifest = {
            "name": job.name,
            "kind": "heightfield",
            "tile": {"resolution": list(h.shape), "extent": [float(e[0]), float(e[1])],
                     "periodic": bool(job.periodic)},
            "directions": {"domain": dset.domain, "method": dset.method, "count": len(dset),
                           "vectors": dset.vectors.tolist()},
            "products": products,
            "parameters": _settings_dict(s),
            "statistics": stats,
            "provenance": {
                "tool": "loomlight", "version": __version__, "seed": int(getattr(s, "seed", 0)),
                "python": platform.python_version(), "numpy": np.__version__,
                "memory_estimate": est, "timings": {k: round(v, 4) for k, v in timings.items()},
                **job.source,
            },
        }
        path = w.commit(manifest)
    try:
        report(progress, 1.0, f"wrote {path.name}")
    except CancelledError:
        pass  # the bundle is complete; a cancel now is too late to undo it

    return path


def _material_dict(m) -> dict:
    if hasattr(m, "albedo"):
        return {"name": getattr(m, "name", ""), "albedo": list(map(float, m.albedo)),
                "specular": float(m.specular), "exponent": float(m.exponent), "lobe": m.lobe}
    alb, ks, n, lobe = m
    return {"albedo": list(map(float, np.broadcast_to(alb, (3,)))), "specular": float(ks),
            "exponent": float(n), "lobe": lobe}


def _settings_dict(s) -> dict:
    from dataclasses import asdict, is_dataclass

    d = asdict(s) if is_dataclass(s) else dict(vars(s))
    # Mesh-only settings (BTF sizes) at their defaults stay out, as in the preset digest.
    for k, default in getattr(s, "MESH_ONLY", {}).items():
        if d.get(k) == default:
            del d[k]
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


# ------------------------------------------------------------ entry points
def job_from_preset(preset, products: Sequence[str] = PRODUCTS) -> BakeJob:
    """A :class:`BakeJob` from a preset file path or a loaded preset."""
    from .. import presets

    p = presets.load(preset) if isinstance(preset, (str, os.PathLike)) else preset
    tile = p.tile()
    source = {"preset": p.name, "preset_sha256": p.digest()}
    if isinstance(preset, (str, os.PathLike)):
        source["preset_file"] = str(Path(preset).absolute())
    return BakeJob(
        name=p.name, height=tile.height, extent=tuple(tile.extent), periodic=tile.periodic,
        material_ids=tile.material, materials=tuple(p.materials), settings=p.bake,
        products=tuple(products), source=source,
    )


def bake_preset(preset, out, *, force: bool = False, progress: Progress = None,
                max_memory: Optional[float] = None, threads: Optional[int] = None) -> Path:
    """Bake a preset (path or loaded preset) into the bundle ``out``; see :func:`run_job`."""
    check_output(out, force)  # fail before loading or building anything
    from .. import presets

    loaded = presets.load(preset) if isinstance(preset, (str, os.PathLike)) else preset
    if getattr(loaded, "kind", "heightfield") != "heightfield":
        # Weave and knit presets are meshes: BRDF table and BTF (thesis 7.4).
        job = mesh_job_from_preset(loaded)
        if isinstance(preset, (str, os.PathLike)):
            job = dataclasses_replace(job, source={**job.source, "preset_file": str(Path(preset).absolute())})
        return run_mesh_job(job, out, force=force, progress=progress, max_memory=max_memory, threads=threads)
    return run_job(job_from_preset(preset), out, force=force, progress=progress,
                   max_memory=max_memory, threads=threads)


# ------------------------------------------------------------ mesh tiles (thesis 7.4)
#: Products a mesh bake can make: the simulated BRDF/BSDF table (7.4.1) and the BTF (7.4.2).
MESH_PRODUCTS = ("brdf", "btf")

#: Defaults of the mesh-only bake settings when a settings record lacks them.
MESH_DEFAULTS = {"btf_views": 40, "btf_lights": 40, "btf_resolution": 64, "shadow_regions": 32}


@dataclass(frozen=True)
class MeshBakeJob:
    """A bake of a periodic triangle-mesh tile (a mesh file, a weave or knit preset).

    Attributes
    ----------
    name : str
    mesh : MeshTile
        Periodic tile; prepared (``surface.prepare_mesh``) by the job.
    materials : sequence of (albedo, specular, exponent, lobe) or MaterialSpec
        One per material id of the mesh's faces.
    settings : BakeSettings-like
        ``directions``, ``direction_domain``, ``direction_method``,
        ``bounces``, ``brdf_lights``, ``brdf_views``, ``seed`` and (defaults
        :data:`MESH_DEFAULTS`) ``btf_views``, ``btf_lights``, ``btf_resolution``.
    products : tuple of str
        Which of :data:`MESH_PRODUCTS` to make.
    discretization : {"vertices", "atlas"}
        Surface samples of the indirect light: a vertex table (thesis 7.3,
        the default: tube meshes are fine and uniform) or an atlas (7.2).
    resolution : int
        Atlas texels per side.
    max_edge : float or None
        Vertex table: split longer edges.
    sphere : bool
        BRDF/BTF directions over the whole sphere (a BSDF).
    rays : int
        Rays per side of the ray grid of the BRDF table.
    source : dict
        Provenance of the inputs.
    surface_products : bool
        Also store the surface discretization, its visibility and the
        shadow fractions (``surface``, ``visibility``, ``shadow_fractions``;
        docs/bundle-format.md).
    """

    name: str
    mesh: object
    materials: Sequence
    settings: object
    products: tuple = ("brdf",)
    discretization: str = "vertices"
    resolution: int = 64
    max_edge: Optional[float] = None
    sphere: bool = False
    rays: int = 64
    source: dict = field(default_factory=dict)
    surface_products: bool = True


def _mesh_setting(s, key: str) -> int:
    return int(getattr(s, key, MESH_DEFAULTS[key]))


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


def _mesh_samples(job: MeshBakeJob) -> int:
    """Surface samples a job will have (before building the surface; 0 when it builds none)."""
    if int(job.settings.bounces) == 0 and not job.surface_products:
        return 0
    if job.discretization == "atlas":
        return int(job.resolution) ** 2
    n = int(job.mesh.n_vertices)
    if job.max_edge:
        from ..core.vectors import face_areas

        area = float(face_areas(job.mesh.vertices, job.mesh.faces).sum())
        n = max(n, int(2 * area / (float(job.max_edge) ** 2 * 0.433)))
    return n


def check_mesh_memory(job: MeshBakeJob, max_memory: Optional[float] = None) -> int:
    """Raise :class:`MemoryBudgetError` if a mesh job's estimate exceeds the budget; return the estimate."""
    s = job.settings
    t = _mesh_samples(job)
    est = estimate_mesh_memory(
        t, int(s.directions), job.products, int(s.bounces), brdf_views=int(s.brdf_views), rays=int(job.rays),
        surface_products=bool(job.surface_products),
        btf_views=_mesh_setting(s, "btf_views"), btf_lights=_mesh_setting(s, "btf_lights"),
        btf_resolution=_mesh_setting(s, "btf_resolution"),
    )
    budget = memory_budget(max_memory)
    if est > budget:
        what = f"baking a mesh tile ({t} surface samples × {s.directions} directions"
        if "btf" in job.products:
            what += (f", BTF {_mesh_setting(s, 'btf_views')}×{_mesh_setting(s, 'btf_lights')} at "
                     f"{_mesh_setting(s, 'btf_resolution')}²")
        raise MemoryBudgetError(est, budget, what + ")")
    return est


def run_mesh_job(job: MeshBakeJob, out, *, force: bool = False, progress: Progress = None,
                 max_memory: Optional[float] = None, threads: Optional[int] = None) -> Path:
    """Bake a mesh tile into the bundle ``out``: BRDF/BSDF table and/or BTF (thesis 7.4).

    Stages: prepare the mesh → surface discretization and its visibility
    (for the indirect light; skipped with 0 bounces) → BRDF table → BTF →
    bundle. The output and the memory estimate are checked before any work.

    Returns
    -------
    Path of the bundle.
    """
    from ..measure import btf as btfmod
    from ..measure import meshgonio
    from ..surfaces import prepare_mesh

    out = check_output(out, force)
    s = job.settings
    unknown = set(job.products) - set(MESH_PRODUCTS)
    if unknown or not job.products:
        raise InputError(f"unknown mesh products: {', '.join(sorted(unknown)) or '(none)'}; "
                         f"use {', '.join(MESH_PRODUCTS)}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
                                or threads < 1):
        raise InputError(f"threads must be a whole number >= 1, got {threads!r}")
    if job.discretization not in ("atlas", "vertices"):
        raise InputError(f"unknown discretization {job.discretization!r}; use atlas or vertices")
    if getattr(job.mesh, "period", None) is None:
        raise InputError(f"mesh {job.mesh.name!r} has no period; a BRDF or BTF needs a periodic tile")
    mesh, warnings = prepare_mesh(job.mesh)
    microbrdf.from_materials(np.asarray(mesh.face_material), job.materials)  # checks every material
    est = check_mesh_memory(job, max_memory)
    timings: dict[str, float] = {}
    stats: dict = {"warnings": list(warnings)}
    t0 = time.perf_counter()
    dset = dirmod.make(int(s.directions), s.direction_domain, s.direction_method)
    timings["directions"] = time.perf_counter() - t0
    wanted = set(job.products)
    plan = [("setup", 0.25), ("brdf", 0.3), ("btf", 0.4), ("write", 0.05)]
    stage = _stages(progress, plan, wanted, always=("setup", "write"))

    report(progress, 0.0, "starting")
    t0 = time.perf_counter()
    bounces = int(s.bounces)
    surface = None
    if bounces > 0:
        surface = meshgonio.build_surface(mesh, job.discretization, resolution=int(job.resolution),
                                          max_edge=job.max_edge)
    g = meshgonio.MeshGonio(mesh, list(job.materials), surface=surface, bounces=bounces, directions=dset,
                            threads=threads, progress=stage("setup"))
    timings["setup"] = time.perf_counter() - t0
    svis = fractions = None
    if job.surface_products:
        from ..visibility import mesh as meshvis
        from ..directions import regions

        t0 = time.perf_counter()
        if surface is None:
            surface = meshgonio.build_surface(mesh, job.discretization, resolution=int(job.resolution),
                                              max_edge=job.max_edge)
        svis = getattr(g, "visibility", None) if g.surface is surface else None
        if svis is None:
            svis = meshvis.surface_visibility(surface, dset, threads=threads, scene=g.scene)
        fractions = regions.ShadowFractions.fit(svis, int(_mesh_setting(s, "shadow_regions")))
        timings["shadow_fractions"] = time.perf_counter() - t0
        stats["blocked_fraction_mean"] = float(svis.blocked_fraction()[surface.valid].mean())
        stats["capped_rays"] = int(svis.capped)
    if surface is not None:
        stats["surface_samples"] = int(np.count_nonzero(surface.valid))
    seed = int(getattr(s, "seed", 0))
    table = btf = None
    if "brdf" in wanted:
        t0 = time.perf_counter()
        table = meshgonio.mesh_brdf(mesh, None, int(s.brdf_lights), int(s.brdf_views), sphere=job.sphere,
                                    res=int(job.rays), seed=seed, gonio=g, progress=stage("brdf"))
        timings["brdf"] = time.perf_counter() - t0
    if "btf" in wanted:
        t0 = time.perf_counter()
        btf = btfmod.simulate_btf(mesh, None, _mesh_setting(s, "btf_views"), _mesh_setting(s, "btf_lights"),
                                  res=_mesh_setting(s, "btf_resolution"), sphere=job.sphere, seed=seed, gonio=g,
                                  progress=stage("btf"))
        timings["btf"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    with BundleWriter(out, force=force) as w:
        products: dict = {
            "mesh_materials": {"materials": [_material_dict(m) for m in job.materials],
                               "names": list(mesh.material_names)},
        }
        if table is not None:
            products["brdf"] = {
                "lights": table.lights.tolist(), "views": table.views.tolist(),
                "files": {
                    "values": w.image("brdf.exr", table.values, dtype="float", channels=["R", "G", "B"]),
                    "direct": w.image("brdf_direct.exr", table.direct, dtype="float", channels=["R", "G", "B"]),
                },
                "transparency": table.transparency.tolist(),
                "bounces": table.bounces, "shadowing": "rays", "sphere": bool(job.sphere),
                "rays": int(job.rays), "resolution": list(surface.shape) if surface is not None else None,
            }
        if btf is not None:
            products["btf"] = btfmod.write(w, btf)
        if svis is not None:
            products.update(_write_surface_products(w, surface, svis, fractions))
        timings["write"] = time.perf_counter() - t0
        shape = list(surface.shape) if surface is not None else [0, 0]
        if len(shape) == 1:
            shape = [1, shape[0]]
        manifest = {
            "name": job.name,
            "kind": "mesh",
            "tile": {"resolution": shape, "extent": [float(x) for x in mesh.period], "periodic": True,
                     "discretization": job.discretization if surface is not None else None,
                     "vertices": int(mesh.n_vertices), "faces": int(mesh.n_faces),
                     "z_range": [float(g.z_lo), float(g.z_hi)]},
            "directions": {"domain": dset.domain, "method": dset.method, "count": len(dset),
                           "vectors": dset.vectors.tolist()},
            "products": products,
            "parameters": {**_settings_dict(s), "discretization": job.discretization,
                           "atlas_resolution": int(job.resolution), "max_edge": job.max_edge,
                           "sphere": bool(job.sphere), "rays": int(job.rays),
                           **{k: _mesh_setting(s, k) for k in MESH_DEFAULTS}},
            "statistics": stats,
            "provenance": {
                "tool": "loomlight", "version": __version__, "seed": seed,
                "python": platform.python_version(), "numpy": np.__version__,
                "memory_estimate": est, "timings": {k: round(v, 4) for k, v in timings.items()},
                **job.source,
            },
        }
        path = w.commit(manifest)
    try:
        report(progress, 1.0, f"wrote {path.name}")
    except CancelledError:
        pass  # the bundle is complete; a cancel now is too late to undo it
    return path


def _per_sample_image(surface, values: np.ndarray) -> np.ndarray:
    """(T,C) per-sample values as an image: the atlas itself (rows, cols, C) or a table image."""
    from ..bundle import to_table_image

    v = np.asarray(values).reshape(surface.n_samples, -1)
    if surface.kind == "atlas":
        return v.reshape(tuple(surface.shape) + (v.shape[1],))
    return to_table_image(v)


def _write_surface_products(w, surface, vis, fractions) -> dict:
    """Write the surface, its visibility and the shadow fractions of a mesh bake; return the manifest entries.

    Layouts (docs/bundle-format.md): an atlas is stored as images of the
    atlas; a vertex table of T entries as "table images" of
    ``bundle.table_width(T)`` columns, entry e at row e // W, column e % W.
    """
    from ..bundle import to_atlas

    t = surface.n_samples
    kind = surface.kind
    shape = [int(x) for x in surface.shape]
    flag = np.where(surface.valid, 1.0, np.where(surface.gutter, 2.0, 0.0)).astype(np.float32)
    pos = np.concatenate([surface.positions.astype(np.float32), flag[:, None]], axis=1)
    mat = np.stack([surface.material.astype(np.float32), surface.area.astype(np.float32)], axis=1)
    out = {"surface": {
        "kind": kind, "shape": shape, "samples": int(np.count_nonzero(surface.valid)),
        "files": {
            "position": w.image("surface_position.exr", _per_sample_image(surface, pos), dtype="float",
                                channels=["R", "G", "B", "A"]),
            "normal": w.image("surface_normal.exr", _per_sample_image(surface, surface.normals), dtype="half",
                              channels=["R", "G", "B"]),
            "material": w.image("surface_material.exr", _per_sample_image(surface, mat), dtype="float",
                                channels=["R", "G"]),
        },
        "channels": {"position": "x, y, z, sample flag (1 sample, 2 gutter, 0 empty)", "normal": "x, y, z",
                     "material": "material id, area"},
        "layout": ({"atlas": shape} if kind == "atlas" else
                   {"table_width": int(to_table_width(t)), "entries": int(t)}),
    }}
    n = len(vis.directions)
    hit = vis.face >= 0
    flag = np.where(hit, 1.0, np.where(vis.traced, 0.0, -1.0)).astype(np.float32)  # (N,T)
    di, si = np.nonzero(hit)
    face = vis.face[di, si].astype(np.int64)
    bary = vis.barycentric[di, si].astype(np.float64)
    if kind == "atlas":
        stack = np.zeros((n, t, 4), np.float32)
        stack[di, si, :2] = surface._uv(face, bary)
        stack[..., 2] = vis.distance
        stack[..., 3] = flag
        img = to_atlas(stack.reshape((n,) + tuple(shape) + (4,)))
        channels = ["R", "G", "B", "A"]
        layout = {"tiles": n, "tile_size": shape, "columns": int(np.ceil(np.sqrt(n)))}
        meaning = "hit atlas u, hit atlas v, distance, flag (1 hit, 0 escaped, -1 not traced)"
    else:
        img = np.zeros((n, t, 3), np.float32)
        img[di, si, 0] = surface.nearest(face, bary)  # exact in float32 below 2^24 entries
        img[..., 1] = vis.distance
        img[..., 2] = flag
        channels = ["R", "G", "B"]
        layout = {"rows": "directions", "columns": "table entries"}
        meaning = "hit table entry (nearest vertex), distance, flag (1 hit, 0 escaped, -1 not traced)"
    out["visibility"] = {
        "kind": kind, "shape": shape, "file": w.image("visibility.exr", img, dtype="float", channels=channels),
        "layout": layout, "channels": meaning, "capped": int(vis.capped),
        "max_reentries": 50,
    }
    packed = fractions.pack(np.float16)  # (ceil(K/4), *shape, 4)
    files = []
    for j in range(packed.shape[0]):
        img = packed[j] if kind == "atlas" else _per_sample_image(surface, packed[j].reshape(t, 4))
        files.append(w.image(f"shadow_fractions_{j}.exr", img, dtype="half", channels=["R", "G", "B", "A"]))
    out["shadow_fractions"] = {
        "kind": kind, "shape": shape, "files": files, "centres": fractions.centres.tolist(),
        "exponent": float(fractions.exponent), "regions": int(fractions.n_regions),
        "packing": "region 4j + c is channel c of files[j]",
    }
    return out


def to_table_width(count: int) -> int:
    """Columns of a vertex-table image (:func:`precompute.bundle.table_width`)."""
    from ..bundle import table_width

    return table_width(count)


def mesh_job_from_preset(preset, products: Sequence[str] = MESH_PRODUCTS) -> MeshBakeJob:
    """A :class:`MeshBakeJob` from a weave or knit preset (path or loaded preset)."""
    from .. import presets

    p = presets.load(preset) if isinstance(preset, (str, os.PathLike)) else preset
    source = {"preset": p.name, "preset_sha256": p.digest()}
    if isinstance(preset, (str, os.PathLike)):
        source["preset_file"] = str(Path(preset).absolute())
    return MeshBakeJob(name=p.name, mesh=p.mesh(), materials=tuple(p.materials), settings=p.bake,
                       products=tuple(products), source=source)

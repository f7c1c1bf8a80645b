"""``python -m precompute.bench fitting``: SVBRDF acquisition and fit (thesis 8.6) against the issue's targets.

Workload of the thesis's largest case: the shipped ``jersey-wool`` knit,
32² sampling points (6 levels, 1365 entries), 64 views × 64 lights (4096
samples per point), 2×2 rays per point, 2 bounces, 2 lobes. Figures: the
acquisition (ray grid + transport, :func:`precompute.fitting.acquire`) and
the fit of every level (:func:`precompute.fitting.fit_svbrdf`), each the
best of ``repeat`` runs, with their ratios to the 10 s targets; the fit
statistics per level; the peak memory; and, measured in the same run as a
yardstick of the machine's load, the BTF of thesis Table 7.2 (40 × 40 at
64²) with the same engine, with the ratios of both figures to it. The thesis took 15–45 minutes to
acquire and 2.5 hours to fit a 32² array.

``python -m precompute.bench fitting-quality [--ablation-picture FILE]``:
the error of every level against the BTF it came from for a shipped knit
and weave, with and without T(v) (Fig. 8.6), and the ablation picture.
"""

from __future__ import annotations

import time

import numpy as np

from .. import presets
from ..core.images import write_image
from ..fitting import FitSettings, acquire, evaluate, fit_svbrdf, from_btf, level_errors
from ..fitting.acquire import normal_sums
from ..measure.btf import sample as btf_sample
from ..measure.btf import simulate_btf
from ..measure.meshgonio import MeshGonio
from ..surfaces import prepare_mesh
from .timing import best_of, memory_line, peak_rss_bytes, targets_line

__all__ = ["run_fitting", "print_fitting", "run_quality", "print_quality", "add_quality_options", "PRESET", "TARGET_S"]

#: The knit of the workload.
PRESET = "jersey-wool"
#: Seconds allowed for the acquisition and for the fit (2 cores).
TARGET_S = 10.0


def run_fitting(repeat: int = 1, *, preset: str = PRESET, views: int = 64, lights: int = 64,
                resolution: int = 32) -> dict:
    """Time the acquisition and the fit; returns the figures.

    Parameters
    ----------
    repeat : int
        Runs per figure (the best is kept).
    preset : str
        A bundled mesh preset.
    views, lights, resolution : int
        The workload (thesis 8.6: 64 × 64 directions, 32² points).

    Returns
    -------
    dict
        ``acquire_s``, ``fit_s``, ratios to :data:`TARGET_S`, ``levels`` (resolution and
        statistics per level), ``entries``, ``samples_per_point``, ``peak_rss``.
    """
    p = presets.load(str(presets.PRESETS_DIR / f"{preset}.toml"))
    mesh, _ = prepare_mesh(p.mesh())
    t0 = time.perf_counter()
    # The acquisition includes setting up the transport (surface samples, their visibility, lookup table).
    acq_s, acq = best_of(lambda: acquire(mesh, list(p.materials), views, lights, resolution=resolution,
                                         bounces=int(p.bake.bounces)), repeat)
    fit_s, sv = best_of(lambda: fit_svbrdf(acq, FitSettings(lobes=2)), repeat)
    # The load of the machine, measured in the same run: the BTF of thesis Table 7.2 (40 × 40 at 64², the
    # mesh suite's workload, 5.6 s on 2 idle cores in docs/benchmarks.md) with the same engine.
    ref_s, _ = best_of(lambda: simulate_btf(mesh, list(p.materials), 40, 40, res=64, bounces=int(p.bake.bounces),
                                            discretization="vertices"), 1)
    return {
        "preset": preset, "views": views, "lights": lights, "resolution": resolution,
        "samples_per_point": views * lights, "entries": sv.entries, "levels_count": len(sv.levels),
        "acquire_s": acq_s, "fit_s": fit_s, "reference_btf_s": ref_s,
        "acquire_ratio": acq_s / TARGET_S, "fit_ratio": fit_s / TARGET_S,
        "levels": [dict(lv.stats.as_dict(), resolution=lv.resolution) for lv in sv.levels],
        "wall_s": time.perf_counter() - t0, "peak_rss": peak_rss_bytes(),
    }


def print_fitting(res: dict) -> None:
    """Print the figures of :func:`run_fitting`."""
    print(f"SVBRDF of {res['preset']}: {res['resolution']}² points, {res['levels_count']} levels "
          f"({res['entries']} entries), 2 lobes, {res['views']} views x {res['lights']} lights "
          f"({res['samples_per_point']} samples per point)")
    print(f"  acquisition {res['acquire_s']:.2f} s ({res['acquire_ratio']:.2f}x the {TARGET_S:g} s target; "
          f"thesis 15-45 min)")
    print(f"  fit of every level {res['fit_s']:.2f} s ({res['fit_ratio']:.2f}x the {TARGET_S:g} s target; "
          f"thesis 2.5 h)")
    for k, lv in enumerate(res["levels"]):
        print(f"  level {k} {lv['resolution']}x{lv['resolution']}: RMSE {100 * lv['rmse']:.1f} % of the mean "
              f"(against its group means {100 * lv['rmse_fit']:.1f} %), {lv['iterations']} alternations, "
              f"{lv['clamped']} clamped, {lv['albedo_over_one']} with albedo > 1")
    print(f"  reference in the same run: BTF 40 x 40 at 64^2 (thesis Table 7.2) {res['reference_btf_s']:.2f} s; "
          f"acquisition / reference {res['acquire_s'] / res['reference_btf_s']:.2f}, "
          f"fit / reference {res['fit_s'] / res['reference_btf_s']:.2f}")
    print(memory_line(res["peak_rss"]))
    print(targets_line({f"acquisition <= {TARGET_S:g} s": res["acquire_s"] <= TARGET_S,
                        f"fit <= {TARGET_S:g} s": res["fit_s"] <= TARGET_S}))


# ------------------------------------------------------------ fit quality and the Fig. 8.6 ablation
#: Presets of the quality table: a knit and a weave.
QUALITY_PRESETS = ("jersey-wool", "plain-weave-cotton")
#: The models compared: label → fit settings.
MODELS = {"T(v), 2 lobes": FitSettings(lobes=2), "T(v), 1 lobe": FitSettings(lobes=1),
          "no T, 2 lobes": FitSettings(lobes=2, use_table=False)}


def add_quality_options(ap) -> None:
    """``--ablation-picture FILE`` of the ``fitting-quality`` suite."""
    ap.add_argument("--ablation-picture", metavar="FILE.png",
                    help="fitting-quality: also draw the Fig. 8.6 ablation (BTF / with T / without T)")


def run_quality(repeat: int = 1, options=None) -> dict:
    """Per preset and model: the error of every level against the BTF it came from (``level_errors``).

    The samples are each preset's BTF with 32 × 32 directions at 64², read
    at R = 32 (2×2 rays per point). ``repeat`` is unused (the figures are errors).

    Returns
    -------
    dict
        preset → model → ``vs_btf`` (per level), ``max_albedo``, ``albedo_over_one``.
    """
    out, rows = {}, []
    for name in QUALITY_PRESETS:
        p = presets.load(str(presets.PRESETS_DIR / f"{name}.toml"))
        mesh, _ = prepare_mesh(p.mesh())
        g = MeshGonio(mesh, list(p.materials), bounces=int(p.bake.bounces), discretization="vertices")
        btf = simulate_btf(mesh, None, 32, 32, res=64, gonio=g)
        acq = from_btf(btf, normal_sums(g, btf.views, 64, 1), 32)
        fits = {label: fit_svbrdf(acq, s) for label, s in MODELS.items()}
        out[name] = {label: {"vs_btf": level_errors(sv, btf), "max_albedo": [lv.stats.max_albedo for lv in sv.levels],
                             "albedo_over_one": [lv.stats.albedo_over_one for lv in sv.levels]}
                     for label, sv in fits.items()}
        rows.append(ablation_row(btf, fits["T(v), 2 lobes"], fits["no T, 2 lobes"]))
    picture = getattr(options, "ablation_picture", None)
    if picture:
        gap = np.ones((4, rows[0].shape[1], 3), np.float32)
        write_image(picture, np.concatenate([rows[0], gap, rows[1]], axis=0), dtype="uint8")
        out["picture"] = str(picture)
    return out


def ablation_row(btf, with_table, without_table, n: int = 192) -> np.ndarray:
    """(n, 3n+8, 3) float32 display image: 3 × 3 periods by the BTF, the SVBRDF, the SVBRDF without T.

    Seen at 70° from the normal, lit at 50° from the side; radiance (× cos θ_l),
    the same exposure for the three panels (the BTF's 99th percentile = 1), gamma 2.2.
    """
    yy, xx = np.mgrid[0:n, 0:n]
    uv = np.stack([(xx + 0.5) / n * 3, (yy + 0.5) / n * 3], -1) % 1.0
    v = np.array([0.0, -np.sin(np.radians(70)), np.cos(np.radians(70))])
    l = np.array([np.sin(np.radians(50)), -0.2, np.cos(np.radians(50))])
    l /= np.linalg.norm(l)
    panels = [btf_sample(btf, uv, l, v)] + [evaluate(sv, uv, l, v) for sv in (with_table, without_table)]
    scale = 1.0 / max(1e-6, float(np.percentile(panels[0][..., :3] * l[2], 99)))
    gap = np.ones((n, 4, 3))
    row = np.concatenate([panels[0][..., :3], gap / (l[2] * scale), panels[1][..., :3], gap / (l[2] * scale),
                          panels[2][..., :3]], axis=1) * l[2] * scale
    return (np.clip(row, 0, 1) ** (1 / 2.2)).astype(np.float32)


def print_quality(res: dict) -> None:
    """Print :func:`run_quality` as the table of docs/benchmarks.md."""
    print("| preset | model | " + " | ".join(f"level {k}" for k in range(6)) + " |")
    for name in QUALITY_PRESETS:
        for label, r in res[name].items():
            print(f"| {name} | {label} | " + " | ".join(f"{100 * e:.0f} %" for e in r["vs_btf"])
                  + f" | max albedo {max(r['max_albedo']):.2f}, over 1: {sum(r['albedo_over_one'])}")
    if "picture" in res:
        print(f"wrote {res['picture']}")

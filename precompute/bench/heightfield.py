"""Heightfield benchmark: ``python -m precompute.bench heightfield`` (``make bench``).

Prints figures measured side by side in one run on the same inputs — never
used as timed unit tests. ``heightfield`` measures:

* visibility throughput (rays/s) of :func:`precompute.visibility.heightfield`
  next to one plain single-threaded embreex call on the same rays;
* the thesis's Table 6.1 workloads (corduroy 32×32, plaid 64×128, weave
  128×128, 128 directions): visibility textures S_i, shadow ellipses and one
  scattering pass, beside the thesis's seconds (AMD Athlon 1 GHz for S_i and
  shadows, Pentium III 1.2 GHz for the software scattering pass);
* peak memory.

Each figure is the best of ``--repeat`` runs (default 3) to damp the noise of
a shared machine.
"""

from __future__ import annotations

import sys

import numpy as np

from .. import directions, presets, visibility
from ..core import microbrdf
from ..visibility.shadows import ellipses as shadows
from ..core.raycast import default_threads
from ..transport import Transport, heightfield_lookup
from .timing import best_of, memory_line, peak_rss_bytes, targets_line

#: Thesis Table 6.1 (seconds): S_i, shadows, software scattering pass.
THESIS_6_1 = {
    "corduroy": (0.76, 0.35, 0.19),
    "plaid": (10.57, 3.14, 1.29),
    "weave": (21.36, 6.35, 2.40),
}
#: Our targets on 2 cores for the weave, and the throughput ratio.
TARGETS = {"weave_si": 0.5, "weave_shadows": 0.3, "weave_pass": 0.05, "throughput_ratio": 1.5}

WORKLOADS = (("corduroy", "corduroy.toml"), ("plaid", "plaid.toml"), ("weave", "weave-128.toml"))


def _tile(preset_file: str):
    """(preset, heightfield tile) of a bundled preset file."""
    p = presets.load(str(presets.PRESETS_DIR / preset_file))
    return p, p.tile()


def scattering_pass(tr: Transport, y0: np.ndarray, view) -> np.ndarray:
    """One scattering pass: every texel gathers, through S_i, the light its
    neighbours reflect toward it, and reflects it toward the viewer."""
    return tr.gather(y0, view)


def throughput(repeat: int) -> dict:
    """Rays/s of the threaded, periodic visibility vs one raw embreex call."""
    _, tile = _tile("weave-128.toml")
    h, e = tile.height, np.asarray(tile.extent)
    dset = directions.hemisphere(128)
    scene = visibility.heightfield_scene(h, e, tile.periodic)
    normals = visibility.heightfield_normals(h, e, tile.periodic)
    o = visibility.ray_origins(h, e, normals).reshape(-1, 3)
    n_rays = len(o) * len(dset)
    origins = np.broadcast_to(o, (len(dset),) + o.shape).reshape(-1, 3)
    dirs = np.repeat(dset.vectors, len(o), axis=0)
    t_raw, _ = best_of(lambda: scene.raw(origins, dirs), repeat)
    t_ours, _ = best_of(lambda: visibility.heightfield(h, e, dset, tile.periodic, scene=scene), repeat)
    return {
        "rays": n_rays, "threads": default_threads(),
        "raw_embreex_rays_per_s": n_rays / t_raw, "visibility_rays_per_s": n_rays / t_ours,
        "ratio": t_raw / t_ours,
    }


def table_6_1(repeat: int) -> list:
    """Timings of the thesis's Table 6.1 workloads."""
    rows = []
    dset = directions.hemisphere(128)
    view = np.array([0.0, 0.0, 1.0])
    light = np.array([0.5, 0.3, 0.81]) / np.linalg.norm([0.5, 0.3, 0.81])
    for name, fname in WORKLOADS:
        p, tile = _tile(fname)
        h, e = tile.height, np.asarray(tile.extent)
        t_si, vis = best_of(lambda: visibility.heightfield(h, e, dset, tile.periodic), repeat)
        t_sh, _ = best_of(lambda: shadows.ellipses(vis), repeat)
        brdf = microbrdf.from_materials(tile.material, p.materials)
        tr = Transport(heightfield_lookup(vis), brdf)
        lv = shadows.interpolated(vis, light)
        y0 = tr.sun(light, light_visibility=lv)
        scattering_pass(tr, y0, view)  # warm the per-view lobe cache, as a renderer would
        t_pass, _ = best_of(lambda: scattering_pass(tr, y0, view), repeat)
        th = THESIS_6_1[name]
        rows.append({
            "workload": name, "resolution": list(h.shape), "directions": len(dset),
            "si_s": t_si, "shadows_s": t_sh, "pass_s": t_pass,
            "thesis_si_s": th[0], "thesis_shadows_s": th[1], "thesis_pass_s": th[2],
        })
    return rows


def run_heightfield(repeat: int) -> dict:
    """All heightfield figures, as a dict."""
    thr = throughput(repeat)
    rows = table_6_1(repeat)
    weave = next(r for r in rows if r["workload"] == "weave")
    peak_rss = peak_rss_bytes()
    return {
        "throughput": thr, "table_6_1": rows, "peak_rss_bytes": peak_rss,
        "targets": {
            "weave S_i <= 0.5 s": weave["si_s"] <= TARGETS["weave_si"],
            "weave ellipses <= 0.3 s": weave["shadows_s"] <= TARGETS["weave_shadows"],
            "weave scattering pass <= 0.05 s": weave["pass_s"] <= TARGETS["weave_pass"],
            "throughput >= 1.5x raw embreex": thr["ratio"] >= TARGETS["throughput_ratio"],
        },
    }


def print_heightfield(res: dict, out=sys.stdout) -> None:
    """Human-readable report of :func:`run_heightfield`."""
    t = res["throughput"]
    print(f"visibility throughput ({t['rays']:,} rays, weave 128x128, 128 hemisphere directions, "
          f"{t['threads']} threads)", file=out)
    print(f"  raw embreex, one call:     {t['raw_embreex_rays_per_s'] / 1e6:8.2f} Mrays/s", file=out)
    print(f"  precompute.visibility:     {t['visibility_rays_per_s'] / 1e6:8.2f} Mrays/s   "
          f"ratio {t['ratio']:.2f}x (target >= 1.5x)", file=out)
    print("", file=out)
    print("thesis Table 6.1 workloads, 128 hemisphere directions (seconds; thesis in brackets)", file=out)
    print(f"  {'workload':<10} {'size':>9} {'S_i':>16} {'shadows':>16} {'scattering pass':>18}",
          file=out)
    for r in res["table_6_1"]:
        size = f"{r['resolution'][0]}x{r['resolution'][1]}"
        print(f"  {r['workload']:<10} {size:>9} {r['si_s']:7.3f} [{r['thesis_si_s']:6.2f}] "
              f"{r['shadows_s']:7.3f} [{r['thesis_shadows_s']:6.2f}] "
              f"{r['pass_s']:9.4f} [{r['thesis_pass_s']:6.2f}]", file=out)
    w = next(r for r in res["table_6_1"] if r["workload"] == "weave")
    print(f"  weave speed-up over the thesis: S_i {w['thesis_si_s'] / w['si_s']:.0f}x, "
          f"shadows {w['thesis_shadows_s'] / w['shadows_s']:.0f}x, pass {w['thesis_pass_s'] / w['pass_s']:.0f}x",
          file=out)
    print("", file=out)
    print(memory_line(res["peak_rss_bytes"]), file=out)
    print(targets_line(res["targets"]), file=out)

"""Benchmarks of mesh tiles (thesis 7.4): ``python -m precompute.bench mesh``.

Measured side by side in one run on the same inputs (never timed unit
tests), on one course of the knit preset ``jersey-wool`` as a vertex table of about 3,600
entries — the thesis's sofa model of Fig. 7.8(c) had about 3,400 vertices
in a 64×64 table:

* thesis **Table 7.1**: scattering textures (surface visibility of 128
  sphere directions and the lookup table of the Method of Dependent Tests)
  and shadow fractions for 32 regions (:mod:`precompute.visibility.shadows.fractions`);
* thesis **Table 7.2**: a BTF of 40 views × 40 lights at 64², two bounces,
  total time (surface visibility, transport set-up, all images);
* the same BTF images **path traced by Blender's Cycles**
  (:mod:`precompute.bench.mesh_cycles`; ``--no-cycles`` of
  ``python -m precompute.bench.mesh`` leaves it out).

The thesis's seconds are from an AMD Athlon 1 GHz with a GeForce3.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace

from .. import directions, presets
from ..core import atomic
from ..directions import regions
from ..measure import btf as btfmod
from ..measure import meshgonio
from ..surfaces import prepare_mesh, vertex_surface
from ..transport import surface_lookup
from ..visibility import mesh as meshvis
from ..visibility.scenes import mesh_scene
from ..visibility.shadows.fractions import ShadowFractions
from .mesh_cycles import compare_cycles, print_cycles
from .timing import best_of, memory_line, peak_rss_bytes, targets_line

#: Thesis Table 7.1, model 7.8(c) (64×64, 128 directions, 32 regions): seconds.
THESIS_7_1 = {"model": "7.8(c)", "size": "64x64", "scattering_s": 39.0, "shadows_s": 92.0}
#: Thesis Table 7.2 (40 views × 40 lights): total seconds.
THESIS_7_2 = {"wicker 64x64": 1049.0, "shawl 64x64": 999.0, "skirt 32x32": 297.0}
#: Our targets on 2 cores.
TARGETS = {"scattering_s": 1.0, "shadows_s": 0.5, "btf_s": 20.0, "cycles_speedup": 20.0}

PRESET = "jersey-wool.toml"
N_DIRECTIONS = 128
N_REGIONS = 32
BTF_VIEWS = BTF_LIGHTS = 40
BTF_RES = 64
BOUNCES = 2


def workload():
    """(preset, prepared mesh) of the benchmark: one course of the preset's stitch."""
    p = presets.load(str(presets.PRESETS_DIR / PRESET))
    # One course of the preset's stitch (the preset tiles two): about the
    # thesis's workload size (a 64×64 texture; the sofa's ~3,400 vertices).
    p = replace(p, knit=replace(p.knit, rows=1))
    mesh, _ = prepare_mesh(p.mesh())
    return p, mesh


def table_7_1(mesh, repeat: int) -> dict:
    """Scattering textures and shadow fractions of the thesis's Table 7.1 workload."""
    surf = vertex_surface(mesh)
    dset = directions.sphere(N_DIRECTIONS)
    scene = mesh_scene(surf.mesh)

    def scattering():
        vis = meshvis.surface_visibility(surf, dset, scene=scene)
        return vis, surface_lookup(surf, vis)

    t_scat, (vis, table) = best_of(scattering, repeat)
    centres = regions.region_centres(N_REGIONS)
    t_shad, _ = best_of(lambda: ShadowFractions.fit(vis, centres), repeat)
    return {
        "preset": PRESET, "samples": int(surf.n_samples), "faces": int(surf.mesh.n_faces),
        "directions": N_DIRECTIONS, "regions": N_REGIONS,
        "scattering_s": t_scat, "shadows_s": t_shad,
        "active_pairs": int(len(table.pairs)),
        "thesis": THESIS_7_1,
    }


def table_7_2(preset, mesh, repeat: int) -> dict:
    """The thesis's Table 7.2 workload: BTF 40 × 40 at 64², two bounces, total time."""
    def run():
        t0 = time.perf_counter()
        g = meshgonio.MeshGonio(mesh, list(preset.materials), bounces=BOUNCES,
                                directions=directions.sphere(N_DIRECTIONS), discretization="vertices")
        t1 = time.perf_counter()
        b = btfmod.simulate_btf(mesh, None, BTF_VIEWS, BTF_LIGHTS, res=BTF_RES, gonio=g)
        return t1 - t0, b, g

    t_total, (t_setup, b, g) = best_of(run, repeat)
    return {
        "views": BTF_VIEWS, "lights": BTF_LIGHTS, "resolution": BTF_RES, "bounces": BOUNCES,
        "samples": int(g.surface.n_samples), "total_s": t_total, "setup_s": t_setup,
        "per_image_s": (t_total - t_setup) / (BTF_VIEWS * BTF_LIGHTS), "bytes_rgba_float32": int(b.images.nbytes),
        "thesis": THESIS_7_2,
    }


def run_mesh(repeat: int, cycles: bool = True) -> dict:
    """All mesh figures, as a dict (``cycles``: with the Cycles comparison, which needs ``bpy``)."""
    preset, mesh = workload()
    t71 = table_7_1(mesh, repeat)
    t72 = table_7_2(preset, mesh, max(1, min(repeat, 2)))
    out = {"table_7_1": t71, "table_7_2": t72}
    if cycles:
        out["cycles"] = compare_cycles(preset, mesh, t72["per_image_s"], res=BTF_RES, bounces=BOUNCES,
                                       n_directions=N_DIRECTIONS, btf_images=BTF_VIEWS * BTF_LIGHTS)
    out["peak_rss_bytes"] = peak_rss_bytes()
    out["targets"] = {
        "scattering textures <= 1 s": t71["scattering_s"] <= TARGETS["scattering_s"],
        "shadow fractions <= 0.5 s": t71["shadows_s"] <= TARGETS["shadows_s"],
        "BTF 40x40 at 64^2, 2 bounces <= 20 s": t72["total_s"] <= TARGETS["btf_s"],
    }
    if cycles:
        out["targets"][">= 20x faster than Cycles at equal error"] = \
            out["cycles"]["speedup"] >= TARGETS["cycles_speedup"]
    return out


def print_mesh(res: dict, out=sys.stdout) -> None:
    """Human-readable report of :func:`run_mesh`."""
    a = res["table_7_1"]
    th = a["thesis"]
    print(f"thesis Table 7.1 workload: {a['preset']} as a vertex table of {a['samples']} entries "
          f"({a['faces']} triangles), {a['directions']} sphere directions, {a['regions']} regions "
          f"(seconds; thesis {th['model']} {th['size']} in brackets)", file=out)
    print(f"  scattering textures: {a['scattering_s']:7.3f} [{th['scattering_s']:5.0f}]   "
          f"shadow fractions: {a['shadows_s']:7.3f} [{th['shadows_s']:5.0f}]   "
          f"speed-up {th['scattering_s'] / a['scattering_s']:.0f}x / {th['shadows_s'] / a['shadows_s']:.0f}x",
          file=out)
    b = res["table_7_2"]
    print("", file=out)
    print(f"thesis Table 7.2 workload: BTF {b['views']} views x {b['lights']} lights at {b['resolution']}^2, "
          f"{b['bounces']} bounces, vertex table of {b['samples']} entries", file=out)
    print(f"  total {b['total_s']:.2f} s (set-up {b['setup_s']:.2f} s, {b['per_image_s'] * 1e3:.2f} ms per image); "
          f"thesis: " + ", ".join(f"{k} {v:.0f} s" for k, v in b["thesis"].items())
          + f"; speed-up {b['thesis']['shawl 64x64'] / b['total_s']:.0f}x over the shawl", file=out)
    if res.get("cycles"):
        print("", file=out)
        print_cycles(res["cycles"], out)
    print("", file=out)
    print(memory_line(res["peak_rss_bytes"]), file=out)
    print(targets_line(res["targets"]), file=out)


def main(argv=None) -> int:
    """``python -m precompute.bench.mesh [--repeat N] [--no-cycles] [--json FILE]``; returns the exit status."""
    ap = argparse.ArgumentParser(prog="python -m precompute.bench.mesh", description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-cycles", action="store_true", help="skip the Cycles comparison")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    res = run_mesh(args.repeat, cycles=not args.no_cycles)
    print_mesh(res)
    if args.json:
        atomic.write_bytes(args.json, json.dumps(res, indent=2).encode("utf-8"))
    return 0


if __name__ == "__main__":
    sys.exit(main())

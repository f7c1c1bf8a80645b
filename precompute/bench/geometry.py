"""Geometry benchmark: ``python -m precompute.bench geometry``.

Measures (best of ``repeat`` runs, on the cores this process may use):

* generation of a fibre-level jersey tile — knit skeleton, iterated yarn sweep
  (2 plies × 16 fibres, split at the leg/loop material changes: 128 strands)
  and the 8-sided tube mesh, about 200k triangles; target <= 1 s;
* rasterization of that mesh to a 256² heightfield with the multi-crossing
  count; target <= 0.5 s.
"""

from __future__ import annotations

import sys

from ..geometry.knit import KnitSpec, build_knit
from ..geometry.rasterize import rasterize
from ..geometry.tube import cloth_mesh
from ..geometry.yarn import YarnSpec
from .timing import best_of, targets_line

#: Targets in seconds (2 cores).
TARGETS = {"generate_s": 1.0, "rasterize_s": 0.5}
RESOLUTION = 256
#: Yarn of the benchmark tile, and the sampling that gives about 200k triangles.
YARN = YarnSpec(plies=2, fibres_per_ply=16, ply_twist=1.0, fibre_twist=2.0, samples_per_radius=8.0)
WORKLOAD = "jersey (2 plies x 16 fibres)"


def run_geometry(repeat: int = 3) -> dict:
    """Geometry figures as a dict (seconds, counts, targets met)."""
    tiles = []

    def gen():
        tile = build_knit(KnitSpec(stitch="jersey"), YARN)
        tiles.append(tile)
        return cloth_mesh(tile, sides=8)

    t_gen, mesh = best_of(gen, repeat)
    t_ras, res = best_of(lambda: rasterize(mesh, RESOLUTION), repeat)
    return {
        "workload": WORKLOAD,
        "strands": len(tiles[-1].strands),
        "triangles": int(mesh.n_faces),
        "vertices": int(mesh.n_vertices),
        "generate_s": t_gen,
        "rasterize_s": t_ras,
        "resolution": RESOLUTION,
        "multi_crossing": res.multi_crossing,
        "targets": {
            "generate <= 1 s": t_gen <= TARGETS["generate_s"],
            "rasterize 256^2 <= 0.5 s": t_ras <= TARGETS["rasterize_s"],
        },
    }


def print_geometry(res: dict, out=sys.stdout) -> None:
    """Human-readable report of :func:`run_geometry`."""
    print(f"geometry: {res['workload']}", file=out)
    print(f"  {res['strands']} strands, {res['triangles']:,} triangles, {res['vertices']:,} vertices", file=out)
    g, r = res["generate_s"], res["rasterize_s"]
    print(f"  generate (sweep + tube mesh): {g:7.3f} s   target {TARGETS['generate_s']:.1f} s "
          f"({g / TARGETS['generate_s']:.2f} of it)", file=out)
    print(f"  rasterize {res['resolution']}^2:              {r:7.3f} s   target {TARGETS['rasterize_s']:.1f} s "
          f"({r / TARGETS['rasterize_s']:.2f} of it)", file=out)
    print(f"  multi-crossing fraction: {res['multi_crossing']:.3f}", file=out)
    print(targets_line(res["targets"]), file=out)

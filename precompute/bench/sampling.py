"""Surface-sampling benchmark: ``python -m precompute.bench sampling``.

The mesh bake's BRDF at grazing light and view against the path-traced
reference (:func:`precompute.measure.brdf_reference.reference_brdf`, same
tile, same ray grid, same Lambertian convention), for the surface sampling
rules of :func:`precompute.surfaces.sample_surface` (the mesh's own
vertices, the default ``auto`` rule, a uniform ``max_edge``): relative
error of the total BRDF over the BRDF table's grazing directions (θ ≥ 70°,
6 × 6 pairs of the 16-direction table), how many pairs are beyond
2 % + 3σ of the reference, the sample count and the time of the transport
set-up plus the BRDF (``bake s``). The ratio of ``auto`` to the mesh's
vertices is printed for samples and time; the time of one run, as the
reference dominates.

Tiles: the shipped knit ``jersey-wool`` and weave ``denim-twill`` (Lambert
with their albedos, 2 bounces, 128 directions), and the fixed two-ply knit
of the tests (``tests/precompute/test_surface_sampling.py``).
"""

from __future__ import annotations

import time

import numpy as np

from .. import presets
from ..directions import table_directions
from ..geometry.knit import KnitSpec, build_knit
from ..geometry.tube import cloth_mesh
from ..geometry.yarn import YarnSpec
from ..measure import meshgonio
from ..measure.brdf_reference import reference_brdf
from ..surfaces import prepare_mesh, sample_surface

#: Target: every grazing pair within 2 % + 3σ of the reference with the default rule.
TARGET_PERCENT = 2.0


#: The micro BRDF of the fixed knit: Lambert with jersey-wool's red (one entry per material id).
FIXED_KNIT_MATERIALS = [((0.5, 0.08, 0.07), 0.0, 1.0, "phong")] * 4


def fixed_knit(rows: int = 1, sides: int = 8, plies: int = 2):
    """The tests' fixed knit: one course of the two-ply jersey the presets shipped before the textile units.

    A 1.0 × 0.8 stitch (scene units), loop depth 0.3, yarn radius 0.12,
    built from the geometry API so it does not move with the presets.

    Returns
    -------
    MeshTile
        Prepared.
    """
    spec = KnitSpec(stitch="jersey", stitch_width=1.0, stitch_height=0.8, loop_depth=0.3, yarn_radius=0.12,
                    rows=rows)
    cloth = build_knit(spec, YarnSpec(plies=plies, ply_twist=4.0) if plies > 1 else None)
    return prepare_mesh(cloth_mesh(cloth, sides))[0]


def preset_tile(name: str):
    """(mesh, Lambert materials with the preset's albedos) of a shipped mesh preset."""
    p = presets.load(presets.find(name))
    mesh, _ = prepare_mesh(p.mesh())
    return mesh, [(tuple(m.albedo), 0.0, 1.0, "phong") for m in p.materials]


def grazing(mesh, mats, rules, *, res: int = 32, samples: int = 48) -> dict:
    """Errors of the BRDF at the table's grazing pairs for each rule (name, keywords of ``sample_surface``)."""
    d = table_directions(16, False)
    g_dirs = d[d[:, 2] < 0.35]
    t0 = time.perf_counter()
    ref = reference_brdf(mesh, mats, g_dirs, g_dirs, res=res, samples=samples, bounces=2, seed=0)
    ref_s = time.perf_counter() - t0
    sigma = ref.stderr.sum(axis=0)[..., 0] / ref.values[..., 0]
    out = {"vertices": int(mesh.n_vertices), "pairs": int(sigma.size), "reference_s": ref_s,
           "sigma_mean_percent": float(sigma.mean() * 100), "rules": {}}
    for name, kw in rules:
        t0 = time.perf_counter()
        s, rec = sample_surface(mesh, "vertices", **kw)
        g = meshgonio.MeshGonio(mesh, mats, surface=s, bounces=2, directions=128)
        b = meshgonio.mesh_brdf(mesh, None, g_dirs, g_dirs, res=res, gonio=g)
        secs = time.perf_counter() - t0
        e = b.values[..., 0] / ref.values[..., 0] - 1
        out["rules"][name] = {"samples": rec.samples, "bake_s": secs, "mean_abs_percent": float(np.abs(e).mean() * 100),
                              "max_abs_percent": float(np.abs(e).max() * 100),
                              "beyond": int((np.abs(e) > TARGET_PERCENT / 100 + 3 * sigma).sum()),
                              "describe": rec.describe()}
    return out


def run_sampling(repeat: int = 1) -> dict:
    """Figures of every tile (``repeat`` is not used: one run, the reference dominates)."""
    rules = [("mesh", {"rule": "mesh"}), ("auto", {"rule": "auto"})]
    tiles = {"fixed knit (tests)": (fixed_knit(), FIXED_KNIT_MATERIALS), "jersey-wool": preset_tile("jersey-wool"),
             "denim-twill": preset_tile("denim-twill")}
    res = {}
    for name, (mesh, mats) in tiles.items():
        extra = [("max_edge", {"rule": "auto", "max_edge": float(np.median(_edges(mesh))) / 2})]
        res[name] = grazing(mesh, mats, rules + extra)
    return res


def _edges(mesh) -> np.ndarray:
    """(3F,) edge lengths of a mesh."""
    v, f = mesh.vertices, mesh.faces
    return np.concatenate([np.linalg.norm(v[f[:, (k + 1) % 3]] - v[f[:, k]], axis=1) for k in range(3)])


def print_sampling(res: dict) -> None:
    """The figures as lines (docs/benchmarks.md, "Surface sampling")."""
    print("BRDF at grazing light and view (theta >= 70 deg, 6x6 table pairs) vs the path tracer; Lambert, 2 bounces, "
          "128 directions, 32^2 rays; beyond = pairs outside 2 % + 3 sigma")
    for tile, r in res.items():
        print(f"{tile}: {r['vertices']} mesh vertices, reference {r['reference_s']:.1f} s "
              f"(sigma {r['sigma_mean_percent']:.2f} % mean)")
        base = r["rules"]["mesh"]
        for name, x in r["rules"].items():
            print(f"  {name:8s} {x['samples']:7d} samples ({x['samples'] / base['samples']:.1f}x), bake "
                  f"{x['bake_s']:5.1f} s ({x['bake_s'] / base['bake_s']:.1f}x): mean |err| {x['mean_abs_percent']:.2f} %, "
                  f"max {x['max_abs_percent']:.2f} %, beyond {x['beyond']}/{r['pairs']}")
    met = all(r["rules"]["auto"]["beyond"] == 0 for r in res.values())
    print(f"target: every grazing pair within 2 % + 3 sigma with the default rule: {'met' if met else 'NOT met'}")

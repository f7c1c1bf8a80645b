"""Apply time of every cloth material kind on the draped garment (issue 16), printed per bundle and kind.

Usage (the PyPI ``bpy`` of ``.venv``)::

    .venv/bin/python tools/apply_time.py [--root TREE] [--kind KIND ...] [--cold] [--repeat N]
                                         [--runs N] [--profile N] BUNDLE [BUNDLE ...]

For each bundle and each material kind ``loomlight.apply_material``
offers (or those given with ``--kind``) that the bundle can make: a fresh
file with ``workers/garment_scene.py``'s draped panel (240 × 240 quads,
sun + area light), *Load Bundle*, then *Apply Cloth Material* ``--repeat``
times (default 2: the first apply and a re-apply), each timed as the
operator call. A kind the bundle cannot make (the operator reports an
error) is listed as skipped. ``--runs N`` measures each kind N times, each
in a fresh file (a first apply every time), and prints every run and the
fastest (on a shared machine the fastest run is the least disturbed one).

``--cold`` deletes the bundle's cache folder (``NAME.loom.cache``, the
derived images of bundles that lack a prepared product) before each
kind's first apply, so that apply shows what an old bundle costs the first
time. ``--profile N`` runs each first apply under ``cProfile`` and prints
its N most expensive calls (cumulative). ``--root`` imports the add-on
from another source tree (e.g. an export of an older commit, to measure
"before"); the garment scene always comes from this tree.
"""

from __future__ import annotations

import argparse
import cProfile
import importlib
import importlib.util
import io
import pstats
import shutil
import sys
import time
import types
from pathlib import Path

import bpy

HERE = Path(__file__).resolve().parents[1]


def load_addon(root: Path):
    """Import the tree at ``root`` as the package ``loomlight`` and register it."""
    spec = importlib.util.spec_from_file_location("loomlight", root / "__init__.py",
                                                  submodule_search_locations=[str(root)])
    module = importlib.util.module_from_spec(spec)
    sys.modules["loomlight"] = module
    spec.loader.exec_module(module)
    module.register()
    return module


def garment_module():
    """``workers/garment_scene.py`` of this tree (whatever tree the add-on comes from)."""
    pkg = types.ModuleType("_apply_time_workers")
    pkg.__path__ = [str(HERE / "workers")]
    sys.modules[pkg.__name__] = pkg
    return importlib.import_module(f"{pkg.__name__}.garment_scene")


def apply_kinds() -> list:
    """Every material kind ``loomlight.apply_material`` offers, but AUTO."""
    prop = bpy.ops.loomlight.apply_material.get_rna_type().properties["kind"]
    return [item.identifier for item in prop.enum_items if item.identifier != 'AUTO']


def group_nodes(mat) -> int:
    """Nodes of ``mat``'s node tree with its groups counted once each (what applying builds)."""
    seen, count = set(), 0
    stack = [mat.node_tree]
    while stack:
        tree = stack.pop()
        count += len(tree.nodes)
        for node in tree.nodes:
            if node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None \
                    and node.node_tree.name not in seen:
                seen.add(node.node_tree.name)
                stack.append(node.node_tree)
    return count


def measure(gs, bundle: str, kind: str, *, repeat: int = 2, cold: bool = False, profile: int = 0,
            resolution: int = 240) -> dict:
    """Seconds of Load Bundle and of ``repeat`` applies of ``kind``; the material's node count.

    Returns ``{"load_s", "apply_s": [...], "nodes", "profile"}``, or ``{"skipped": reason}`` where the
    operator refuses the kind.
    """
    bpy.ops.wm.read_homefile(use_empty=True)
    parts = gs.build_draped_panel(resolution=resolution, lights=2, size_px=64, samples=1)
    garment = parts["garment"]
    bpy.context.view_layer.objects.active = garment
    garment.select_set(True)
    if cold:
        shutil.rmtree(Path(bundle).resolve().parent / f"{Path(bundle).resolve().name}.cache", ignore_errors=True)
    t = time.perf_counter()
    bpy.ops.loomlight.load_bundle(filepath=bundle)
    out = {"load_s": time.perf_counter() - t, "apply_s": [], "profile": ""}
    for i in range(max(1, repeat)):
        prof = cProfile.Profile() if profile and i == 0 else None
        t = time.perf_counter()
        try:
            if prof is not None:
                prof.enable()
            bpy.ops.loomlight.apply_material(kind=kind)
        except RuntimeError as exc:  # the operator's error report
            return {"skipped": " ".join(str(exc).split())}
        finally:
            if prof is not None:
                prof.disable()
        out["apply_s"].append(time.perf_counter() - t)
        if prof is not None:
            s = io.StringIO()
            pstats.Stats(prof, stream=s).sort_stats("cumulative").print_stats(profile)
            out["profile"] = s.getvalue()
    out["nodes"] = group_nodes(garment.active_material)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bundles", nargs="+")
    p.add_argument("--root", type=Path, default=HERE, help="source tree of the add-on (default: this one)")
    p.add_argument("--kind", action="append", default=None, help="kinds to apply (default: every kind)")
    p.add_argument("--repeat", type=int, default=2, help="applies per kind (default 2: apply, re-apply)")
    p.add_argument("--runs", type=int, default=1, help="fresh files per kind (default 1); the fastest is kept")
    p.add_argument("--cold", action="store_true", help="delete NAME.loom.cache before each kind's first apply")
    p.add_argument("--profile", type=int, default=0, metavar="N", help="profile the first apply: top N calls")
    p.add_argument("--resolution", type=int, default=240, help="garment quads per side (default 240)")
    args = p.parse_args(argv)
    load_addon(args.root.resolve())
    gs = garment_module()
    kinds = args.kind or apply_kinds()
    worst = 0.0
    for bundle in args.bundles:
        skipped = []
        for kind in kinds:
            runs = [measure(gs, bundle, kind, repeat=args.repeat, cold=args.cold, profile=args.profile if i == 0
                            else 0, resolution=args.resolution) for i in range(max(1, args.runs))]
            if "skipped" in runs[0]:
                skipped.append(kind)
                continue
            for m in runs:
                applies = ", ".join(f"{s:.2f}" for s in m["apply_s"])
                print(f"{bundle} {kind}: load {m['load_s']:.2f} s, apply {applies} s (nodes {m['nodes']})", flush=True)
                if m["profile"]:
                    print(m["profile"], flush=True)
            best = min(runs, key=lambda m: m["apply_s"][0])
            worst = max(worst, max(best["apply_s"]))
            if len(runs) > 1:
                print(f"{bundle} {kind}: fastest of {len(runs)}: apply {best['apply_s'][0]:.2f} s, "
                      f"re-apply {min(best['apply_s'][1:], default=float('nan')):.2f} s", flush=True)
        if skipped:
            print(f"{bundle}: cannot make {', '.join(skipped)}", flush=True)
    print(f"slowest apply {worst:.2f} s (issue 16: <= 2 s){' (fastest run of each kind)' if args.runs > 1 else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

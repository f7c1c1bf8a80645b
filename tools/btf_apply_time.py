"""Apply time of the BTF cloth material on the draped garment (issue 16), printed per bundle.

Usage (the PyPI ``bpy`` of ``.venv``)::

    .venv/bin/python tools/btf_apply_time.py [--root TREE] BUNDLE [BUNDLE ...]

For each bundle: a fresh file with ``workers/garment_scene.py``'s draped
panel (240 × 240 quads, sun + area light), *Load Bundle*, then *Apply Cloth
Material* twice (the first apply and a re-apply), each timed as the
operator call. ``--root`` imports the add-on from another source tree (e.g.
an export of an older commit, to measure "before"); the garment scene
always comes from this tree.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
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


def measure(gs, bundle: str) -> dict:
    """Seconds of Load Bundle, the first apply and a re-apply, and the size of the material's group."""
    bpy.ops.wm.read_homefile(use_empty=True)
    parts = gs.build_draped_panel(resolution=240, lights=2, size_px=64, samples=1)
    garment = parts["garment"]
    bpy.context.view_layer.objects.active = garment
    garment.select_set(True)
    t = time.perf_counter()
    bpy.ops.loomlight.load_bundle(filepath=bundle)
    out = {"load_s": time.perf_counter() - t}
    for key in ("apply_s", "reapply_s"):
        t = time.perf_counter()
        bpy.ops.loomlight.apply_material()
        out[key] = time.perf_counter() - t
    groups = [n.node_tree for n in garment.active_material.node_tree.nodes if n.bl_idname == "ShaderNodeGroup"]
    out["nodes"] = sum(len(g.nodes) for g in groups)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bundles", nargs="+")
    p.add_argument("--root", type=Path, default=HERE, help="source tree of the add-on (default: this one)")
    args = p.parse_args(argv)
    load_addon(args.root.resolve())
    gs = garment_module()
    for bundle in args.bundles:
        m = measure(gs, bundle)
        print(f"{bundle}: load {m['load_s']:.2f} s, apply {m['apply_s']:.2f} s, re-apply {m['reapply_s']:.2f} s "
              f"(group nodes {m['nodes']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

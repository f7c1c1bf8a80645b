"""``precompute`` is the bpy-free backend: every module imports and a bake runs without Blender.

Checked twice: on the source (no ``import`` of a Blender module anywhere in
``precompute/``, inside functions included — the Blender-side code lives in
``workers/``), and in a fresh interpreter (so nothing the test session
imported counts) that also refuses any attempt to import Blender's modules:
a module that tries ``import bpy`` inside ``try/except ImportError`` is
caught too.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
#: Blender's Python modules, none of which ``precompute`` may import.
BLENDER_MODULES = frozenset({"bpy", "bmesh", "mathutils", "gpu", "bpy_extras", "gpu_extras"})


def blender_imports(source: str, filename: str = "<source>") -> list[tuple[int, str]]:
    """(line, module) of every import of a Blender module in ``source``, at any depth."""
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found += [(node.lineno, n) for n in names if n.split(".")[0] in BLENDER_MODULES]
    return sorted(found)


def test_no_source_file_of_precompute_imports_blender():
    offenders = [f"{p.relative_to(REPO)}:{line}: import {name}"
                 for p in sorted((REPO / "precompute").rglob("*.py"))
                 for line, name in blender_imports(p.read_text(encoding="utf-8"), str(p))]
    assert offenders == [], "\n".join(offenders)


def test_the_source_check_sees_imports_inside_functions():
    src = "def f():\n    import numpy\n    if True:\n        from mathutils import Vector\n    import bpy.ops as o\n"
    assert blender_imports(src) == [(4, "mathutils"), (5, "bpy.ops")]
    assert blender_imports("import bpy_like\nfrom .bpy import x\n") == []  # other names, relative imports

SCRIPT = textwrap.dedent(r"""
    import importlib, importlib.abc, json, pkgutil, sys, tempfile
    from pathlib import Path

    BLENDER = {"bpy", "bmesh", "mathutils", "gpu", "gpu_extras", "bpy_extras", "bl_math", "_bpy"}
    attempts = []

    class NoBlender(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLENDER:
                attempts.append(name)
                raise ImportError(f"{name} is not available here (test_no_bpy)")
            return None

    sys.meta_path.insert(0, NoBlender())

    import numpy as np
    import precompute

    modules = []
    def onerror(name):
        raise RuntimeError(f"cannot walk {name}")
    for info in pkgutil.walk_packages(precompute.__path__, "precompute.", onerror=onerror):
        if info.name.split(".")[-1] == "__main__":
            continue  # runs the CLI on import; covered by the bake below and test_cli
        importlib.import_module(info.name)
        modules.append(info.name)

    from precompute import bake as pipeline, presets, bundle
    from precompute.cli import main

    preset = presets.from_dict({
        "schema": 1, "name": "nobpy",
        "heightfield": {"generator": "sine", "resolution": [8, 8], "sine": {"amplitude": 0.1}},
        "materials": [{"name": "a", "albedo": [0.5, 0.5, 0.5]}],
        "bake": {"directions": 12, "bounces": 1, "brdf_lights": 2, "brdf_views": 2},
    })
    with tempfile.TemporaryDirectory() as d:
        path = pipeline.bake_preset(preset, Path(d) / "nobpy.loom")
        b = bundle.open(path)
        b.verify()
        products = sorted(b.products)
        status = main(["inspect", str(path), "--json"])
    print(json.dumps({
        "modules": modules, "products": products, "status": status, "attempts": attempts,
        "bpy_loaded": sorted(m for m in sys.modules if m.split(".")[0] in BLENDER),
    }))
""")


def test_precompute_imports_and_bakes_without_bpy():
    res = subprocess.run([sys.executable, "-c", SCRIPT], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout.splitlines()[-1])
    assert report["attempts"] == [], report["attempts"]
    assert report["bpy_loaded"] == []
    assert report["status"] == 0
    # Every module of the package was imported (the walk did not stop early).
    expected = {
        "precompute." + ".".join(p.relative_to(REPO / "precompute").with_suffix("").parts)
        for p in (REPO / "precompute").rglob("*.py")
        if p.name not in ("__init__.py", "__main__.py")
    } | {"precompute." + ".".join(p.parent.relative_to(REPO / "precompute").parts)
         for p in (REPO / "precompute").rglob("__init__.py") if p.parent != REPO / "precompute"}
    assert expected <= set(report["modules"]), expected - set(report["modules"])
    assert {"precompute.bake", "precompute.bundle", "precompute.cli",
            "precompute.geometry.heightfields"} <= set(report["modules"])
    assert {"height", "normals", "visibility", "shadow_ellipses", "brdf"} <= set(report["products"])

"""Golden layout of every bundle kind: manifest key paths and file names stay byte-for-byte.

The restructure of the backend (issue "One home per concern") moved every
module; the bundle format must not move with it.  Each bundle kind the CLI
writes is baked small and its *layout* — the key paths of ``bundle.json``
(values left out: they carry timings and hashes) and the names of the files
in the bundle directory — is compared with ``golden/bundle_layouts.json``.

Regenerate the golden file only for an intended format change:
``LOOMLIGHT_UPDATE_GOLDEN=1 python -m pytest tests/precompute/test_bundle_layout_golden.py``
and say so in ``docs/bundle-format.md``.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from precompute.core.images import write_image
from precompute.tilefiles import write_ply
from tests.precompute.tiles import sheet, weave_preset_text

REPO = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).with_name("golden") / "bundle_layouts.json"

HEIGHTFIELD_PRESET = """\
schema = 1
name = "golden-vgroove"

[heightfield]
generator = "vgroove"
resolution = [8, 16]
extent = [1.0, 0.5]
periodic = true

[heightfield.vgroove]
slope = 1.0

[[materials]]
name = "red"
albedo = [0.8, 0.05, 0.05]

[[materials]]
name = "white"
albedo = [0.8, 0.8, 0.8]

[bake]
directions = 16
bounces = 1
"""

MESH_PRESET = weave_preset_text("golden-weave", directions=16)


def _cli(*args):
    env = dict(os.environ)
    env.pop("LOOMLIGHT_MAX_MEMORY", None)
    r = subprocess.run([sys.executable, "-m", "precompute", *map(str, args), "--quiet"], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr


def _sheet(n=4):
    return sheet(n, amplitude=0.1)


def key_paths(value, prefix="") -> list:
    """Every key path of a JSON value; list items share one ``[]`` path."""
    out = []
    if isinstance(value, dict):
        for k, v in value.items():
            p = f"{prefix}.{k}" if prefix else k
            out.append(p)
            out += key_paths(v, p)
    elif isinstance(value, list):
        for v in value:
            out += key_paths(v, f"{prefix}[]")
    return sorted(set(out))


def layout(bundle_dir: Path) -> dict:
    manifest = json.loads((bundle_dir / "bundle.json").read_text())
    files = sorted(str(p.relative_to(bundle_dir)) for p in bundle_dir.rglob("*") if p.is_file())
    return {"keys": key_paths(manifest), "files": files}


@pytest.fixture(scope="module")
def layouts(tmp_path_factory):
    d = tmp_path_factory.mktemp("golden")
    (d / "hf.toml").write_text(HEIGHTFIELD_PRESET)
    (d / "weave.toml").write_text(MESH_PRESET)
    write_image(str(d / "h.exr"), np.add.outer(np.sin(np.linspace(0, 6.28, 8)), np.cos(np.linspace(0, 6.28, 12)))
                .astype(np.float32) * 0.1)
    write_ply(d / "sheet.ply", _sheet())
    runs = {
        "bake-heightfield": ("bake", d / "hf.toml"),
        "bake-mesh": ("bake", d / "weave.toml"),
        "visibility": ("visibility", "--heightfield", d / "h.exr", "--extent", 1, 1, "--directions", 16),
        "brdf-heightfield": ("brdf", "--heightfield", d / "h.exr", "--extent", 1, 1, "--directions", 16,
                             "--lights", 3, "--views", 3),
        "brdf-mesh": ("brdf", "--mesh", d / "sheet.ply", "--lights", 3, "--views", 3),
        "btf-mesh": ("btf", "--mesh", d / "sheet.ply", "--views", 2, "--lights", 2, "--res", 8,
                     "--directions", 16),
        # Chapters 8 and 9: a fit of the BTF bundle above, and a knit volume of the shipped jersey.
        "svbrdf": ("svbrdf", d / "btf-mesh.loom", "--resolution", 4),
        "volume-knit": ("volume", REPO / "presets" / "jersey-wool.toml", "--size", 8, 8, 4, "--shadow-directions", 4,
                        "--shadow-rays", 4),
    }
    out = {}
    for kind, args in runs.items():
        target = d / f"{kind}.loom"
        _cli(*args, "--out", target)
        out[kind] = layout(target)
    return out


def test_bundle_layouts_match_the_golden_file(layouts):
    if os.environ.get("LOOMLIGHT_UPDATE_GOLDEN"):
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps(layouts, indent=1, sort_keys=True) + "\n")
    golden = json.loads(GOLDEN.read_text())
    assert sorted(layouts) == sorted(golden)
    for kind in golden:
        assert layouts[kind]["files"] == golden[kind]["files"], kind
        missing = sorted(set(golden[kind]["keys"]) - set(layouts[kind]["keys"]))
        extra = sorted(set(layouts[kind]["keys"]) - set(golden[kind]["keys"]))
        assert (missing, extra) == ([], []), kind

"""``python -m precompute brdf --mesh …`` and ``btf`` as users call them, in a subprocess.

The contract (cli.py, ARCHITECTURE.md): a user error prints exactly one
line ``error: …`` on stderr, exits with 2 and writes nothing.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from precompute import bundle, tilefiles as meshio
from precompute.geometry.tile import MeshTile
from tests.precompute.progress_lines import cancel_once_working
from tests.precompute.tiles import sheet, weave_preset_text

REPO = Path(__file__).resolve().parents[2]


def run_cli(*args, timeout=120) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop("LOOMLIGHT_MAX_MEMORY", None)
    return subprocess.run([sys.executable, "-m", "precompute", *map(str, args)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


def sheet_mesh(n=6, period=(1.0, 1.0)):
    """The shared bumpy sheet, amplitude 0.1."""
    return sheet(n, amplitude=0.1, period=period)


@pytest.fixture(scope="module")
def tiles(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiles")
    meshio.write_ply(d / "sheet.ply", sheet_mesh())
    m = sheet_mesh()
    meshio.write_ply(d / "noperiod.ply", MeshTile(vertices=m.vertices, faces=m.faces, period=None))
    return d


def leftovers(out: Path) -> list:
    return [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")]


def one_line_error(r, out: Path, match: str):
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert match in lines[0], lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists() and leftovers(out) == []


def test_brdf_of_a_mesh_end_to_end(tiles, tmp_path):
    out = tmp_path / "m.loom"
    r = run_cli("brdf", "--mesh", tiles / "sheet.ply", "--period", 1, 1, "--lights", 5, "--views", 4,
                "--directions", 32, "--rays", 16, "--albedo", 0.5, 0.4, 0.3, "--out", out,
                "--progress-format", "none")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"wrote {out}")
    b = bundle.open(out)
    b.verify()
    assert b.manifest["kind"] == "mesh"
    assert b.brdf.lights.shape == (5, 3) and b.brdf.views.shape == (4, 3)
    assert b.brdf.values.shape == (5, 4, 3) and b.brdf.values.dtype == np.float32
    assert np.all(b.brdf.transparency == 0)
    assert b.brdf.values[..., 0].mean() > b.brdf.values[..., 2].mean() > 0
    assert b.manifest["provenance"]["mesh_file"].endswith("sheet.ply")


def test_bsdf_and_period_from_the_file(tiles, tmp_path):
    out = tmp_path / "s.loom"
    r = run_cli("brdf", "--mesh", tiles / "sheet.ply", "--sphere", "--lights", 6, "--views", 6, "--bounces", 0,
                "--rays", 8, "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    b = bundle.open(out)
    assert np.any(b.brdf.lights[:, 2] < 0) and np.any(b.brdf.views[:, 2] < 0)
    assert b.products["brdf"]["sphere"] is True


def test_btf_end_to_end(tiles, tmp_path):
    out = tmp_path / "t.loom"
    r = run_cli("btf", "--mesh", tiles / "sheet.ply", "--period", 1, 1, "--views", 3, "--lights", 4, "--res", 8,
                "--bounces", 1, "--directions", 32, "--discretization", "atlas", "--resolution", 16,
                "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    assert "BTF 3 views × 4 lights at 8²" in r.stdout
    b = bundle.open(out)
    assert b.btf.images.shape == (3, 4, 8, 8, 4)
    assert np.allclose(b.btf.images[..., 3], 1.0)
    assert b.manifest["tile"]["discretization"] == "atlas"


def test_several_materials_get_one_warning_line(tmp_path):
    m = sheet_mesh(4)
    mats = np.arange(m.n_faces) % 2
    path = tmp_path / "two.ply"
    meshio.write_ply(path, MeshTile(vertices=m.vertices, faces=m.faces, period=(1, 1), face_material=mats,
                                    material_names=("warp", "weft")))
    out = tmp_path / "two.loom"
    r = run_cli("brdf", "--mesh", path, "--lights", 3, "--views", 3, "--bounces", 0, "--rays", 8,
                "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    warn = [line for line in r.stderr.splitlines() if line.startswith("warning:")]
    assert len(warn) == 1 and "2 materials" in warn[0]


@pytest.mark.parametrize("case", ["missing", "bad-period", "open-border", "no-period", "budget", "both",
                                  "neither", "below"])
def test_user_errors_are_one_line_and_write_nothing(case, tiles, tmp_path):
    out = tmp_path / "e.loom"
    sheet = tiles / "sheet.ply"
    args, match = {
        "missing": (["brdf", "--mesh", tmp_path / "nope.ply", "--period", 1, 1], "no such file"),
        "bad-period": (["brdf", "--mesh", sheet, "--period", 1, -2], "period must be two positive numbers"),
        "open-border": (["brdf", "--mesh", sheet, "--period", 0.8, 1], "open at the tile border"),
        "no-period": (["btf", "--mesh", tiles / "noperiod.ply"], "give --period"),
        "budget": (["btf", "--mesh", sheet, "--max-memory", 0.01], "needs about"),
        "both": (["brdf", "--mesh", sheet, "--heightfield", sheet, "--extent", 1, 1], "mutually exclusive"),
        "neither": (["brdf"], "give a tile"),
        "below": (["brdf", "--mesh", sheet, "--lights", 0], "at least 1"),
    }[case]
    r = run_cli(*args, "--out", out)
    one_line_error(r, out, match)


def test_bake_accepts_a_mesh_preset(tmp_path):
    preset = tmp_path / "tiny-weave.toml"
    preset.write_text(weave_preset_text("tiny-weave", directions=32))
    out = tmp_path / "w.loom"
    r = run_cli("bake", preset, "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    b = bundle.open(out)
    assert b.manifest["kind"] == "mesh"
    assert b.brdf.values.shape == (3, 3, 3)
    assert b.btf.images.shape == (2, 2, 8, 8, 4)
    # A woven tile has gaps between the yarns at normal incidence.
    assert 0 < b.brdf.transparency.max() < 1
    assert b.manifest["provenance"]["preset"] == "tiny-weave"


def test_sigterm_cancels_a_btf_and_writes_nothing(tiles, tmp_path):
    out = tmp_path / "big.loom"
    status, _, stderr = cancel_once_working(["btf", "--mesh", tiles / "sheet.ply", "--views", "40", "--lights", "40",
                                             "--res", "64", "--out", out], REPO)
    assert status == 130, (status, stderr)
    assert stderr.splitlines()[-1] == "cancelled; nothing written"
    assert not out.exists() and leftovers(out) == []

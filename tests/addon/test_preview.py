"""Cycles previews of the bundled presets and the Blender-side workers (needs the PyPI ``bpy`` module).

``precompute.cli.preview.render`` and the mesh benchmark's Cycles comparison
run Blender in a worker subprocess (``python -m workers …``); the backend
process never imports ``bpy`` itself.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from precompute import presets
from precompute.bench import mesh_cycles
from precompute.cli import preview
from precompute.core.errors import InputError
from precompute.core.images import read_image
from precompute.geometry.tile import MeshTile

REPO = Path(__file__).resolve().parents[2]
ALL = presets.bundled()


def chromaticity_share(img: np.ndarray, albedo, tol: float = 0.03) -> float:
    """Fraction of pixels whose chromaticity is within ``tol`` of the (display-encoded) albedo's."""
    rgb = img[..., :3].reshape(-1, 3)
    chrom = rgb / np.maximum(rgb.sum(1, keepdims=True), 1e-6)
    a = np.asarray(albedo) ** (1 / 2.2)
    return float(np.mean(np.linalg.norm(chrom - a / a.sum(), axis=1) < tol))


@pytest.mark.parametrize("path", ALL, ids=[p.stem for p in ALL])
def test_each_preset_previews_in_its_colours(tmp_path, path):
    preset = presets.load(path)
    out = tmp_path / "p.png"
    assert preview.render(preset.mesh(), preset.materials, out, size=48, samples=2) == out.absolute()
    img = read_image(str(out))
    assert img.shape == (48, 48, 3)
    assert img.std() > 0.05  # not a constant picture
    for m in preset.materials:
        assert chromaticity_share(img, m.albedo) > 0.02, m.name
    assert [p.name for p in tmp_path.iterdir()] == ["p.png"]  # no temporary sibling left


def test_denim_shows_indigo_warp_and_white_weft(tmp_path):
    preset = presets.load(presets.find("denim-twill"))
    out = preview.render(preset.mesh(), preset.materials, tmp_path / "d.png", size=64, samples=4)
    rgb = read_image(str(out))[..., :3].reshape(-1, 3)
    indigo = (rgb[:, 2] > 1.5 * rgb[:, 0]) & (rgb.sum(1) < 1.2)
    white = (rgb.min(1) > 0.6) & (rgb.max(1) - rgb.min(1) < 0.15)
    assert indigo.mean() > 0.05 and white.mean() > 0.05


def test_non_periodic_mesh_and_bad_arguments(tmp_path):
    tri = MeshTile([[0, 0, 0], [1, 0, 0], [0, 1, 0.2]], [[0, 1, 2]], None)
    out, tiles = preview.render_tiles(tri, (), tmp_path / "t.png", size=16, samples=1)
    assert read_image(str(out)).shape == (16, 16, 3) and tiles == 1
    with pytest.raises(InputError, match="--size"):
        preview.render(tri, (), tmp_path / "x.png", size=8)
    with pytest.raises(InputError, match="cannot write"):
        preview.render(tri, (), tmp_path / "missing" / "x.png", size=16, samples=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.png"]


def test_preview_command(tmp_path):
    out = tmp_path / "g.png"
    r = subprocess.run([sys.executable, "-m", "precompute", "preview", "garter", "--out", str(out),
                        "--size", "32", "--samples", "2"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"wrote {out}: 32×32 Cycles preview of 'garter'")
    assert "× 9 tiles" in r.stdout and r.stderr == ""  # Blender's own logs stay in the worker's log
    assert read_image(str(out)).shape == (32, 32, 3)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_cancelled_preview_exits_130_and_writes_nothing(tmp_path, signum):
    temp = tmp_path / "tmp"
    temp.mkdir()
    out = tmp_path / "out" / "big.png"
    out.parent.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "precompute", "preview", "garter", "--out", str(out),
                             "--size", "1024", "--samples", "4096"], cwd=REPO, env={**os.environ, "TMPDIR": str(temp)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list(temp.glob("loomlight-preview-*/worker.log")):  # the worker is being started
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert stdout == "" and stderr.strip().splitlines()[-1] == "cancelled; nothing written"
    assert list(out.parent.iterdir()) == [] and list(temp.iterdir()) == []


def test_btf_render_worker_renders_each_pair_and_sample_count(tmp_path):
    """A tiny run of the mesh benchmark's Cycles worker (the comparison itself is ``make bench``)."""
    tile = MeshTile([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]], (1.0, 1.0),
                    normals=[[0.0, 0.0, 1.0]] * 4)
    grey = presets.load(presets.find("garter"))
    pairs = [(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]))]
    rep = mesh_cycles.run_cycles(grey, tile, pairs, (1, 4), tmp_path, res=8, bounces=1)
    assert [(r["pair"], r["samples"]) for r in rep["renders"]] == [(0, 1), (0, 4)]
    img = read_image(rep["renders"][-1]["file"])
    assert img.shape == (8, 8, 4)
    assert np.allclose(img[..., 3], 1.0)  # the flat tile covers every pixel
    albedo = np.asarray(grey.materials[0].albedo)
    assert np.allclose(img[..., :3].mean((0, 1)), albedo / np.pi, rtol=0.1)  # sun of 1 W/m² straight above

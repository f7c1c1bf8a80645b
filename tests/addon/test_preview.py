"""Cycles previews of the bundled presets (``precompute.cli.preview``, bpy in background mode)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from precompute import presets
from precompute.cli import preview
from precompute.geometry.tile import MeshTile
from precompute.core.images import read_image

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
    scenes, objects = len(bpy.data.scenes), len(bpy.data.objects)
    assert preview.render(preset.mesh(), preset.materials, out, size=48, samples=2) == out.absolute()
    img = read_image(str(out))
    assert img.shape == (48, 48, 3)
    assert img.std() > 0.05  # not a constant picture
    for m in preset.materials:
        assert chromaticity_share(img, m.albedo) > 0.02, m.name
    # the preview scene and its data are gone again
    assert (len(bpy.data.scenes), len(bpy.data.objects)) == (scenes, objects)
    assert not [b.name for b in (*bpy.data.meshes, *bpy.data.materials) if b.name.startswith("loomlight-preview")]
    assert [p.name for p in tmp_path.iterdir()] == ["p.png"]


def test_denim_shows_indigo_warp_and_white_weft(tmp_path):
    preset = presets.load(presets.find("denim-twill"))
    out = preview.render(preset.mesh(), preset.materials, tmp_path / "d.png", size=64, samples=4)
    rgb = read_image(str(out))[..., :3].reshape(-1, 3)
    indigo = (rgb[:, 2] > 1.5 * rgb[:, 0]) & (rgb.sum(1) < 1.2)
    white = (rgb.min(1) > 0.6) & (rgb.max(1) - rgb.min(1) < 0.15)
    assert indigo.mean() > 0.05 and white.mean() > 0.05


def test_non_periodic_mesh_and_bad_arguments(tmp_path):
    tri = MeshTile([[0, 0, 0], [1, 0, 0], [0, 1, 0.2]], [[0, 1, 2]], None)
    out = preview.render(tri, (), tmp_path / "t.png", size=16, samples=1)
    assert read_image(str(out)).shape == (16, 16, 3)
    from precompute.core.errors import InputError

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
    assert read_image(str(out)).shape == (32, 32, 3)

"""``python -m precompute model`` / ``preview`` and the bundled mesh presets.

Most runs call :func:`precompute.cli.main` in this process (no bpy is
imported: ``preview`` is only run where bpy is missing on purpose); the
error contract (one line ``error: …`` on stderr, exit status 2, nothing
written) is checked through a real subprocess too.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from precompute import cli, tilefiles as meshio, presets
from precompute.core.errors import InputError
from precompute.geometry.tile import ClothTile, MeshTile
from precompute.core.images import read_image

REPO = Path(__file__).resolve().parents[2]
ALL = presets.bundled()
MESH_PRESETS = tuple(p for p in ALL if presets.load(p).kind != "heightfield")


def run(*args):
    """The CLI in this process: (status, stdout, stderr)."""
    return cli.main([str(a) for a in args])


def run_subprocess(*args, env_extra=None):
    env = dict(os.environ)
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-m", "precompute", *map(str, args)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)


def one_line_error(capsys) -> str:
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


# --------------------------------------------------------------------------- presets


@pytest.mark.parametrize("path", ALL, ids=[p.stem for p in ALL])
def test_every_bundled_preset_loads_and_builds(path):
    p = presets.load(path)
    assert p.name == path.stem and p.kind in presets.KINDS
    for m in p.materials:
        assert all(a + m.specular <= 1.0 for a in m.albedo)
    assert presets.from_dict(p.to_dict(), str(path)) == p
    if p.kind == "heightfield":
        mesh = p.mesh()
    else:
        cloth = p.cloth()
        assert isinstance(cloth, ClothTile) and cloth.strands and cloth.material_names == p.material_names
        mesh = p.mesh(cloth)
        assert np.array_equal(mesh.period, cloth.period)
        with pytest.raises(InputError, match=r"mesh"):
            p.tile()
    assert isinstance(mesh, MeshTile) and mesh.n_faces > 0 and mesh.period is not None
    assert int(mesh.face_material.max()) < len(p.materials)
    assert mesh.material_names == p.material_names
    # one pattern repeat: the geometry spans (about) one period in x and y
    span = np.ptp(mesh.vertices[:, :2], axis=0)
    assert np.all(span >= 0.5 * mesh.period) and np.all(span <= 2.0 * mesh.period)


def test_the_shipped_weaves_and_knits_are_what_they_say():
    get = {p.stem: presets.load(p) for p in MESH_PRESETS}
    assert get["plain-weave-cotton"].weave.pattern == ((1, 0), (0, 1))
    denim = get["denim-twill"]
    assert denim.weave.pattern == ((1, 1, 1, 0), (0, 1, 1, 1), (1, 0, 1, 1), (1, 1, 0, 1))  # 3/1: warp-faced
    indigo, white = denim.materials
    assert indigo.albedo[2] > 2 * indigo.albedo[0] and min(white.albedo) > 0.7
    # Textile units: 26 ends/cm × 18 picks/cm of 70 / 50 tex cotton, in metres.
    assert denim.units == "m" and denim.weave.warp_spacing == pytest.approx(0.01 / 26, rel=1e-5)
    assert denim.weave.weft_spacing == pytest.approx(0.01 / 18, rel=1e-5)  # 6 significant digits
    assert denim.textile.family_tex("warp") == 70 and denim.textile.family_tex("weft") == 50
    satin = np.array(get["satin-5"].weave.pattern)
    assert satin.shape == (5, 5) and np.all(satin.sum(0) == 1) and np.all(satin.sum(1) == 1)
    assert {n: get[n].knit.stitch for n in ("jersey-wool", "rib-1x1", "purl", "garter", "chunky-knit",
                                            "fine-jersey")} == {
        "jersey-wool": "jersey", "rib-1x1": "rib1x1", "purl": "purl", "garter": "garter", "chunky-knit": "jersey",
        "fine-jersey": "jersey"}
    # Every shipped weave and knit is in textile units; the chunky knit's stitch is 5× the fine one's.
    assert all(p.units == "m" for p in get.values() if p.kind in ("weave", "knit"))
    assert get["chunky-knit"].knit.stitch_width > 5 * get["fine-jersey"].knit.stitch_width
    gauze = get["gauze"].weave
    assert 2 * gauze.warp_radius / gauze.warp_spacing < 0.2  # open: the yarns cover a fraction of the cloth


# --------------------------------------------------------------------------- model


@pytest.mark.parametrize("path", MESH_PRESETS, ids=[p.stem for p in MESH_PRESETS])
def test_model_writes_mesh_strands_and_heightfield(tmp_path, capsys, path):
    ply, js, exr = tmp_path / "t.ply", tmp_path / "t.json", tmp_path / "t.exr"
    assert run("model", path, "--out", ply, "--strands", js, "--heightfield", exr, "--res", 24) == 0
    out = capsys.readouterr().out.splitlines()
    preset = presets.load(path)
    cloth = preset.cloth()
    expected = preset.mesh(cloth)
    assert out[0].startswith(f"wrote {ply}: {preset.kind} tile {preset.name!r}, {expected.n_faces} triangles")
    assert f"{len(cloth.strands)} strands, period" in out[0]
    assert out[2].startswith(f"wrote {exr}: ") and "multi-crossing" in out[2]
    mesh = meshio.read_mesh(ply)
    assert np.array_equal(mesh.period, cloth.period) and mesh.material_names == preset.material_names
    assert np.array_equal(mesh.vertices, expected.vertices) and np.array_equal(mesh.faces, expected.faces)
    doc = json.loads(js.read_text())
    assert set(doc) == {"period", "strands"} and doc["period"] == cloth.period.tolist()
    assert len(doc["strands"]) == len(cloth.strands)
    for entry in doc["strands"]:
        assert set(entry) - {"section"} == {"points", "radius", "material", "yarn",
                                            "shift" if "shift" in entry else "closed"}
        assert np.array(entry["points"]).shape[1] == 3 and entry["radius"] > 0
        assert 0 <= entry["material"] < len(preset.materials)
    hf = read_image(str(exr))
    h = max(4, round(24 * cloth.period[1] / cloth.period[0]))
    assert hf.shape == (h, 24, 2) and np.all(np.isfinite(hf)) and np.ptp(hf[..., 0]) > 0
    assert set(np.unique(hf[..., 1]).tolist()) <= set(range(len(preset.materials)))
    spec = oiio.ImageInput.open(str(exr)).spec()
    assert list(spec.channelnames) == ["height", "material"] and str(spec.format) == "float"
    assert spec.getattribute("loomlight:extent") == " ".join(f"{p:g}" for p in cloth.period)


def test_model_obj_of_a_heightfield_preset_and_determinism(tmp_path, capsys):
    a, exr = tmp_path / "a.obj", tmp_path / "a.exr"
    assert run("model", "vgroove", "--out", a, "--heightfield", exr) == 0
    mesh = meshio.read_mesh(a)
    preset = presets.load(presets.find("vgroove"))
    tile = preset.tile()
    assert np.array_equal(mesh.period, tile.extent) and mesh.n_faces == 2 * 16 * 32
    assert json.loads((tmp_path / "a.obj.json").read_text()) == {"period": [1.0, 0.5], "materials": ["red", "white"]}
    hf = read_image(str(exr))
    assert np.allclose(hf[..., 0], tile.height) and np.array_equal(hf[..., 1], tile.material)
    b = tmp_path / "b.obj"
    assert run("model", "vgroove", "--out", b) == 0
    assert a.read_bytes() == b.read_bytes()  # same preset, same bytes
    assert "no strands" not in capsys.readouterr().out


def test_existing_outputs_are_refused_without_force(tmp_path, capsys):
    ply, js = tmp_path / "t.ply", tmp_path / "t.json"
    js.write_text("old")
    assert run("model", "garter", "--out", ply, "--strands", js) == 2
    assert one_line_error(capsys) == f"error: {js} already exists; use --force to replace"
    assert not ply.exists() and js.read_text() == "old"
    assert run("model", "garter", "--out", ply, "--strands", js, "--force") == 0
    assert meshio.read_strands_json(js).strands


@pytest.mark.parametrize("args,message", [
    (["--out", "{d}/t.stl"], "unknown mesh format '.stl'; use .ply or .obj"),
    (["--out", "{d}/t.ply", "--res", "64"], "--res needs --heightfield"),
    (["--out", "{d}/t.ply", "--heightfield", "{d}/h.exr", "--res", "2"], "--res must be in 4..4096, got 2"),
    (["--out", "{d}/t.ply", "--heightfield", "{d}/h.png"], "the heightfield file must end in .exr"),
    (["--out", "{d}/t.ply", "--strands", "{d}/t.ply"], "the strands file must end in .json"),
    (["--out", "{d}/nowhere/t.ply"], "no such folder"),
])
def test_model_argument_errors(tmp_path, capsys, args, message):
    assert run("model", "garter", *[a.format(d=tmp_path) for a in args]) == 2
    assert message in one_line_error(capsys)
    assert not any(tmp_path.iterdir())


def test_model_errors_for_heightfield_presets(tmp_path, capsys):
    assert run("model", "plain-weave", "--out", tmp_path / "t.ply", "--strands", tmp_path / "t.json") == 2
    assert "heightfield preset, it has no strands" in one_line_error(capsys)
    assert run("model", "plain-weave", "--out", tmp_path / "t.ply", "--heightfield", tmp_path / "h.exr",
               "--res", 64) == 2
    assert "its own resolution 128×128" in one_line_error(capsys)
    assert not any(tmp_path.iterdir())


BAD_PRESET = """\
    schema = 1
    name = "Bad"

    [weave]
    pattern = [[1, 0], [0]]
    warp_spacing = 0.5
    warp_radius = 0.3
    crimpp = 0.5

    [yarn]
    plies = 0

    [mesh]
    sides = 2

    [[materials]]
    name = "warp"
    albedo = [0.9, 0.9, 0.9]
    specular = 0.2
    """


def test_a_preset_with_several_mistakes_reports_them_all_on_one_line(tmp_path):
    preset = tmp_path / "bad.toml"
    preset.write_text(textwrap.dedent(BAD_PRESET))
    out = tmp_path / "t.ply"
    r = run_subprocess("model", preset, "--out", out, "--strands", tmp_path / "t.json")
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    line = lines[0]
    assert line.startswith(f"error: {preset}: 8 problems: ")
    for part in ("name: 'Bad' must match", "weave.crimpp: unknown key (did you mean 'crimp'?)",
                 "weave.pattern: rows differ in length", "weave.warp_radius: warp yarns of radius 0.3",
                 "yarn.plies: must be in [1, 64]", "mesh.sides: must be in [3, 64]",
                 "materials[0].specular: albedo + specular must be <= 1",
                 "materials: [weave] warp_materials/weft_materials uses material ids 0..1, so it needs 2"):
        assert part in line, part
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


# --------------------------------------------------------------------------- preview (no bpy here)


def test_preview_without_bpy_is_one_line_and_writes_nothing(tmp_path):
    fake = tmp_path / "nobpy"
    (fake / "bpy").mkdir(parents=True)
    (fake / "bpy" / "__init__.py").write_text("raise ImportError('no bpy in this test')\n")
    out = tmp_path / "p.png"
    r = run_subprocess("preview", "garter", "--out", out,
                       env_extra={"PYTHONPATH": os.pathsep.join([str(fake), str(REPO)])})
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == ["error: preview needs Blender's Python module bpy (pip install bpy, "
                                             "or run inside Blender): no bpy in this test"]
    assert not out.exists()


def test_preview_argument_errors(tmp_path, capsys):
    assert run("preview", "garter", "--out", tmp_path / "p.jpg") == 2
    assert "use a .png file name" in one_line_error(capsys)
    assert run("preview", "garter", "--out", tmp_path / "p.png", "--size", 8) == 2
    assert "--size must be in 16..2048, got 8" in one_line_error(capsys)
    assert run("preview", "garter", "--out", tmp_path / "p.png", "--samples", 0) == 2
    assert "--samples must be in 1..4096, got 0" in one_line_error(capsys)
    (tmp_path / "p.png").write_bytes(b"old")
    assert run("preview", "garter", "--out", tmp_path / "p.png") == 2
    assert "already exists; use --force" in one_line_error(capsys)

"""``[tile]`` presets: any periodic mesh file with per-material micro BRDFs."""

import numpy as np
import pytest

from precompute import bake, bundle, presets, tilefiles
from precompute.core.errors import InputError, PresetError

BASE = """
schema = 1
name = "my-tile"
[tile]
file = "{file}"
{extra}
[[materials]]
name = "warp"
albedo = [0.8, 0.7, 0.6]
[[materials]]
name = "weft"
albedo = [0.2, 0.3, 0.6]
specular = 0.1
"""


@pytest.fixture(scope="module")
def weave_mesh():
    return presets.load(presets.find("plain-weave-cotton")).mesh()


def write(tmp_path, mesh, text, name="tile.ply"):
    tilefiles.write_ply(tmp_path / name, mesh)
    p = tmp_path / "my.toml"
    p.write_text(text)
    return p


def test_tile_preset_reads_the_mesh_and_its_period(tmp_path, weave_mesh):
    p = write(tmp_path, weave_mesh, BASE.format(file="tile.ply", extra=""))
    preset = presets.load(p)
    assert preset.kind == "tile"
    mesh = preset.mesh()
    assert np.array_equal(mesh.vertices, weave_mesh.vertices) and np.array_equal(mesh.faces, weave_mesh.faces)
    assert np.array_equal(mesh.face_material, weave_mesh.face_material)
    assert tuple(mesh.period) == tuple(weave_mesh.period)
    assert mesh.material_names == ("warp", "weft") and mesh.name == "my-tile"
    assert presets.from_dict(preset.to_dict(), str(p)) == preset


def test_declared_period_overrides_the_file(tmp_path, weave_mesh):
    p = write(tmp_path, weave_mesh, BASE.format(file="tile.ply", extra="period = [2.0, 3.0]"))
    assert tuple(presets.load(p).mesh().period) == (2.0, 3.0)


def test_digest_follows_the_file_bytes_not_its_path(tmp_path, weave_mesh):
    a = tmp_path / "a"
    b = tmp_path / "b"
    a.mkdir()
    b.mkdir()
    pa = write(a, weave_mesh, BASE.format(file="tile.ply", extra=""))
    pb = write(b, weave_mesh, BASE.format(file="tile.ply", extra=""))
    assert presets.load(pa).digest() == presets.load(pb).digest()
    moved = weave_mesh.vertices.copy()
    moved[0, 2] += 0.01
    from dataclasses import replace

    tilefiles.write_ply(b / "tile.ply", replace(weave_mesh, vertices=moved))
    assert presets.load(pa).digest() != presets.load(pb).digest()


def test_every_problem_is_reported(tmp_path, weave_mesh):
    text = BASE.format(file="missing.ply", extra="periodd = 1\n[yarn]\nplies = 2")
    p = write(tmp_path, weave_mesh, text)
    with pytest.raises(PresetError) as e:
        presets.load(p)
    msg = str(e.value)
    assert "tile.file" in msg and "does not exist" in msg
    assert "tile.periodd: unknown key" in msg and "did you mean 'period'" in msg
    assert "yarn: a [yarn] table belongs to [weave] and [knit] presets, not to [tile] ones" in msg
    p.write_text(BASE.format(file="tile.stl", extra=""))
    with pytest.raises(PresetError, match="expected a .ply or .obj"):
        presets.load(p)


def test_too_few_materials_for_the_faces(tmp_path, weave_mesh):
    text = BASE.format(file="tile.ply", extra="").split("[[materials]]\nname = \"weft\"")[0]
    p = write(tmp_path, weave_mesh, text)
    with pytest.raises(InputError, match="material ids 0..1"):
        presets.load(p).mesh()


def test_bake_a_tile_preset(tmp_path, weave_mesh):
    text = BASE.format(file="tile.ply", extra="") + """
[bake]
directions = 16
bounces = 1
brdf_lights = 4
brdf_views = 4
btf_views = 4
btf_lights = 4
btf_resolution = 8
"""
    p = write(tmp_path, weave_mesh, text)
    out = bake.bake_preset(p, tmp_path / "my.loom")
    b = bundle.open(out)
    assert b.brdf.values.shape == (4, 4, 3) and b.btf.images.shape == (4, 4, 8, 8, 4)
    # The two materials differ (weft is blue): the BTF is not grey.
    rgb = b.btf.images[..., :3].reshape(-1, 3).mean(axis=0)
    assert rgb[2] > rgb[0] * 0.5 and np.all(np.isfinite(b.btf.images))

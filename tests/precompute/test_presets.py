"""Presets: bundled files, round trips, digests, and every kind of validation problem."""

from __future__ import annotations

import copy
import textwrap

import numpy as np
import pytest

from precompute import presets
from precompute.core.errors import InputError, LoomlightError, PresetError
from precompute.geometry import heightfields as hf
from precompute.geometry.knit import KnitSpec
from precompute.geometry.tile import ClothTile, MeshTile
from precompute.geometry.weave import WeaveSpec
from precompute.geometry.yarn import YarnSpec

BUNDLED = presets.bundled()
#: The bundled heightfield presets (the others are weave and knit mesh tiles, tested below).
HEIGHTFIELD_BUNDLED = tuple(p for p in BUNDLED if "[heightfield]" in p.read_text(encoding="utf-8"))


def minimal(**overrides) -> dict:
    """A valid preset document; keyword arguments replace top-level tables/keys."""
    data = {
        "schema": 1,
        "name": "test",
        "heightfield": {
            "generator": "weave",
            "resolution": [16, 16],
            "extent": [1.0, 1.0],
            "weave": {"pattern": [[1, 0], [0, 1]]},
        },
        "materials": [
            {"name": "warp", "albedo": [0.5, 0.5, 0.5]},
            {"name": "weft", "albedo": [0.2, 0.3, 0.4], "specular": 0.1, "exponent": 12.0, "lobe": "blinn-phong"},
        ],
    }
    data.update(overrides)
    return data


def problems_of(data) -> list:
    with pytest.raises(PresetError) as info:
        presets.from_dict(data, "t.toml")
    err = info.value
    assert err.path == "t.toml" and isinstance(err, LoomlightError)
    assert "\n" not in str(err)
    return err.problems


def only_problem(data) -> str:
    problems = problems_of(data)
    assert len(problems) == 1, problems
    return problems[0]


def set_in(data, path, value):
    d = copy.deepcopy(data)
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


def delete_in(data, path):
    d = copy.deepcopy(data)
    node = d
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    return d


# --------------------------------------------------------------------------- bundled presets


def test_the_bundled_presets_are_there():
    names = {p.stem for p in BUNDLED}
    assert {"plain-weave", "corduroy", "plaid", "weave-128", "vgroove"} <= names
    assert presets.DEFAULT_PRESET.is_file() and presets.DEFAULT_PRESET.stem == "plain-weave"


@pytest.mark.parametrize("path", HEIGHTFIELD_BUNDLED, ids=[p.stem for p in HEIGHTFIELD_BUNDLED])
def test_every_bundled_preset_loads_and_builds_its_tile(path):
    preset = presets.load(path)
    assert preset.name == path.stem and preset.schema == 1
    tile = preset.tile()
    assert isinstance(tile, hf.HeightfieldTile)
    assert tile.resolution == preset.heightfield.resolution
    assert tile.extent == preset.heightfield.extent and tile.name == preset.name
    assert len(preset.materials) >= hf.material_count(preset.heightfield.generator) > tile.material.max()
    assert preset.bake.directions == 128
    assert np.ptp(tile.height) > 0
    for m in preset.materials:
        assert all(a + m.specular <= 1.0 for a in m.albedo)
    assert presets.from_dict(preset.to_dict(), str(path)) == preset
    assert len(preset.digest()) == 64 and preset.digest() == presets.load(path).digest()


@pytest.mark.parametrize("stem,resolution,generator", [
    ("corduroy", (32, 32), "corduroy"), ("plaid", (64, 128), "plaid"), ("weave-128", (128, 128), "weave"),
])
def test_table_6_1_presets(stem, resolution, generator):
    preset = presets.load(presets.find(stem))
    assert preset.heightfield.resolution == resolution and preset.heightfield.generator == generator


def test_default_preset_is_a_two_coloured_slightly_specular_weave():
    preset = presets.load(presets.DEFAULT_PRESET)
    assert preset.heightfield.generator == "weave" and len(preset.materials) == 2
    assert preset.materials[0].albedo != preset.materials[1].albedo
    assert all(0 < m.specular <= 0.1 for m in preset.materials)


def test_find():
    assert presets.find("vgroove") == presets.PRESETS_DIR / "vgroove.toml"
    assert presets.find(presets.DEFAULT_PRESET) == presets.DEFAULT_PRESET
    with pytest.raises(PresetError, match="did you mean 'plaid'"):
        presets.find("plaiid")


# --------------------------------------------------------------------------- values and defaults


def test_defaults_are_filled_in():
    preset = presets.from_dict(minimal())
    assert preset.description == ""
    assert preset.heightfield.periodic is True
    assert preset.heightfield.params == hf.WeaveParams(pattern=((1, 0), (0, 1)))
    m = preset.materials[0]
    assert (m.specular, m.exponent, m.lobe) == (0.0, 20.0, "phong")
    assert preset.bake == presets.BakeSettings()
    b = preset.bake
    assert (b.directions, b.direction_domain, b.direction_method, b.bounces) == (128, "sphere", "fibonacci", 2)
    assert b.environment == (0.0, 0.0, 0.0) and b.view == (0.0, 0.0, 1.0)
    assert (b.brdf_lights, b.brdf_views, b.curvature_step, b.seed) == (16, 16, 0.05, 0)


def test_lights_are_normalized_and_ints_become_floats():
    preset = presets.from_dict(minimal(bake={"lights": [[1, 0, 1], [0, 0, 2]], "view": [0, 1, 1]}))
    (a, b) = preset.bake.lights
    assert a == pytest.approx((2 ** -0.5, 0.0, 2 ** -0.5)) and b == (0.0, 0.0, 1.0)
    assert np.linalg.norm(preset.bake.view) == pytest.approx(1.0)
    assert all(isinstance(c, float) for c in preset.heightfield.extent)
    default = presets.BakeSettings().lights[0]
    assert np.linalg.norm(default) == pytest.approx(1.0) and default[0] > default[1] > 0


def test_pattern_names_and_matrices_give_the_same_preset():
    by_name = presets.from_dict(set_in(minimal(), ["heightfield", "weave", "pattern"], "plain"))
    assert by_name == presets.from_dict(minimal())
    assert by_name.digest() == presets.from_dict(minimal()).digest()


def test_digest_follows_the_content():
    base = presets.from_dict(minimal())
    assert base.digest() == presets.from_dict(minimal()).digest()
    assert base.digest() != presets.from_dict(minimal(bake={"seed": 1})).digest()
    assert base.digest() != presets.from_dict(set_in(minimal(), ["materials", 0, "albedo"], [0.5, 0.5, 0.51])).digest()
    # spelling defaults out changes nothing
    explicit = set_in(minimal(), ["heightfield", "periodic"], True)
    assert presets.from_dict(explicit).digest() == base.digest()


def test_round_trip_through_to_dict():
    preset = presets.from_dict(minimal(description="x", bake={"lights": [[0.2, 0.1, 0.9]], "seed": 7}))
    again = presets.from_dict(preset.to_dict())
    assert again == preset and again.to_dict() == preset.to_dict()


def test_bake_settings_stand_alone_and_replace():
    b = presets.BakeSettings(directions=64, lights=[[0, 0, 3]])
    assert b.lights == ((0.0, 0.0, 1.0),) and b.directions == 64
    c = b.replace(seed=5, bounces=0)
    assert (c.seed, c.bounces, c.directions) == (5, 0, 64) and b.seed == 0
    with pytest.raises(InputError, match="did you mean 'bounces'"):
        b.replace(bounce=1)
    with pytest.raises(InputError, match=r"directions: must be in \[3, 65536\]"):
        b.replace(directions=2)
    with pytest.raises(InputError, match="expected an integer, got boolean"):
        presets.BakeSettings(seed=True)
    with pytest.raises(InputError, match="z > 0"):
        presets.BakeSettings(view=(0, 0, -1))


def test_material_spec_stands_alone():
    m = presets.MaterialSpec(name="a", albedo=[0.5, 0.5, 0.5], specular=0.5)
    assert m.albedo == (0.5, 0.5, 0.5)
    with pytest.raises(InputError, match="energy"):
        presets.MaterialSpec(name="a", albedo=(0.6, 0.5, 0.5), specular=0.5)


# --------------------------------------------------------------------------- files


def write(tmp_path, text, name="p.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def test_toml_syntax_error_has_line_information(tmp_path):
    path = write(tmp_path, """\
        schema = 1
        name = "x"
        [heightfield
        """)
    with pytest.raises(PresetError) as info:
        presets.load(path)
    assert info.value.path == str(path)
    assert len(info.value.problems) == 1 and "TOML syntax error" in info.value.problems[0]
    assert "line 3" in info.value.problems[0]


def test_unreadable_files(tmp_path):
    with pytest.raises(PresetError, match="cannot read the file"):
        presets.load(tmp_path / "missing.toml")
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(PresetError, match="not UTF-8"):
        presets.load(bad)


def write_exr(path, pixels):
    import OpenImageIO as oiio

    # (H, W, C): OpenImageIO misreads a 2-D array for a one-channel image
    pixels = np.ascontiguousarray(pixels, dtype=np.float32)[:, :, None]
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 1, "float"))
    assert out.write_image(pixels)
    out.close()


def image_preset(file, extra=""):
    return f"""\
        schema = 1
        name = "img"
        [heightfield]
        generator = "image"
        extent = [1.0, 2.0]
        {extra}
        [heightfield.image]
        file = "{file}"
        height_scale = 0.1
        [[materials]]
        name = "m"
        albedo = [0.5, 0.5, 0.5]
        """


def test_relative_image_paths_resolve_against_the_preset_folder(tmp_path, monkeypatch):
    folder = tmp_path / "fabrics"
    (folder / "maps").mkdir(parents=True)
    pixels = np.arange(20, dtype=np.float32).reshape(4, 5)
    write_exr(folder / "maps" / "hf.exr", pixels)
    path = write(folder, image_preset("maps/hf.exr"))
    monkeypatch.chdir(tmp_path)  # not the preset's folder
    preset = presets.load(path)
    assert preset.heightfield.params.file == str(folder / "maps" / "hf.exr")
    assert preset.heightfield.resolution is None
    tile = preset.tile()
    assert tile.resolution == (4, 5)
    np.testing.assert_allclose(tile.height, pixels[::-1] * 0.1)
    assert presets.from_dict(preset.to_dict()) == preset
    # the digest follows the image's bytes, not its path
    digest = preset.digest()
    write_exr(folder / "maps" / "hf.exr", pixels + 1)
    assert presets.load(path).digest() != digest


def test_image_preset_problems(tmp_path):
    write_exr(tmp_path / "hf.exr", np.zeros((4, 5), dtype=np.float32))
    problems = problems_of_file(tmp_path, image_preset("missing.exr"))
    assert len(problems) == 1 and "no such image file" in problems[0] and "missing.exr" in problems[0]
    problems = problems_of_file(tmp_path, image_preset("hf.exr", "resolution = [8, 8]"))
    assert len(problems) == 1 and "differs from the image's [4, 5]" in problems[0]
    problems = problems_of_file(tmp_path, image_preset("hf.exr").replace("height_scale = 0.1", "channel = 2"))
    assert len(problems) == 1 and "channel 2 does not exist" in problems[0]


def problems_of_file(tmp_path, text):
    with pytest.raises(PresetError) as info:
        presets.load(write(tmp_path, text))
    return info.value.problems


# --------------------------------------------------------------------------- every kind of problem


@pytest.mark.parametrize("data,expected", [
    # unknown keys, with hints
    (minimal(descripton="x"), "descripton: unknown key (did you mean 'description'?)"),
    (set_in(minimal(), ["heightfield", "resolutoin"], [8, 8]), "heightfield.resolutoin: unknown key (did you mean 'resolution'?)"),
    (set_in(minimal(), ["heightfield", "weave", "yarn_widht"], 0.5), "heightfield.weave.yarn_widht: unknown key (did you mean 'yarn_width'?)"),
    (set_in(minimal(), ["materials", 0, "albdeo"], [0, 0, 0]), "materials[0].albdeo: unknown key (did you mean 'albedo'?)"),
    (minimal(bake={"bounce": 1}), "bake.bounce: unknown key (did you mean 'bounces'?)"),
    # wrong types: a boolean is not an integer (nor a number)
    (minimal(schema=True), "schema: expected an integer, got boolean true"),
    (set_in(minimal(), ["heightfield", "resolution"], [16, True]), "heightfield.resolution[1]: expected an integer, got boolean true"),
    (minimal(bake={"directions": True}), "bake.directions: expected an integer, got boolean true"),
    (minimal(bake={"directions": 64.0}), "bake.directions: expected an integer, got number 64"),
    (set_in(minimal(), ["heightfield", "weave", "crimp"], False), "heightfield.weave.crimp: expected a number, got boolean false"),
    (set_in(minimal(), ["materials", 0, "specular"], "0.1"), "materials[0].specular: expected a number, got string '0.1'"),
    (set_in(minimal(), ["heightfield", "periodic"], 1), "heightfield.periodic: expected true or false, got integer 1"),
    (minimal(name=5), "name: expected a string, got integer 5"),
    (minimal(description=["x"]), "description: expected a string, got an array of 1"),
    (set_in(minimal(), ["heightfield", "extent"], 1.0), "heightfield.extent: expected an array of 2 numbers, got number 1"),
    (set_in(minimal(), ["heightfield", "resolution"], [16, 16, 1]), "heightfield.resolution: expected 2 integers, got 3"),
    (set_in(minimal(), ["materials", 0, "albedo"], [0.5, 0.5]), "materials[0].albedo: expected 3 numbers, got 2"),
    (minimal(bake=[1]), "bake: expected a table, got an array of 1"),
    (minimal(heightfield="weave"), "heightfield: expected a table, got string 'weave'"),
    (set_in(minimal(), ["heightfield", "weave"], 3), "heightfield.weave: expected a table of weave parameters, got integer 3"),
    # out of range
    (set_in(minimal(), ["heightfield", "resolution"], [2, 16]), "heightfield.resolution[0]: must be in [4, 4096], got 2"),
    (set_in(minimal(), ["heightfield", "resolution"], [16, 5000]), "heightfield.resolution[1]: must be in [4, 4096], got 5000"),
    (set_in(minimal(), ["heightfield", "extent"], [1.0, 0.0]), "heightfield.extent[1]: must be in [1e-06, 1e+06], got 0"),
    (set_in(minimal(), ["heightfield", "weave", "yarn_width"], 1.2), "heightfield.weave.yarn_width: must be in (0, 1], got 1.2"),
    (set_in(minimal(), ["heightfield", "weave", "crimp"], 1.0), "heightfield.weave.crimp: must be in [0, 1), got 1"),
    (set_in(minimal(), ["materials", 0, "albedo"], [0.5, 1.5, 0.5]), "materials[0].albedo[1]: must be in [0, 1], got 1.5"),
    (set_in(minimal(), ["materials", 0, "exponent"], 0), "materials[0].exponent: must be in (0, 1e+06], got 0"),
    (set_in(minimal(), ["materials", 0, "lobe"], "ward"), "materials[0].lobe: must be one of 'phong', 'blinn-phong', got string 'ward'"),
    (set_in(minimal(), ["materials", 0, "specular"], 0.6), "materials[0].specular: albedo + specular must be <= 1 in every channel (energy), got 0.5 + 0.6 = 1.1"),
    (minimal(bake={"directions": 2}), "bake.directions: must be in [3, 65536], got 2"),
    (minimal(bake={"bounces": -1}), "bake.bounces: must be in [0, 64], got -1"),
    (minimal(bake={"environment": [0, -1, 0]}), "bake.environment[1]: must be in [0, 1e+06], got -1"),
    (minimal(bake={"brdf_lights": 0}), "bake.brdf_lights: must be in [1, 65536], got 0"),
    (minimal(bake={"curvature_step": 0.0}), "bake.curvature_step: must be in (0, 1e+06], got 0"),
    (minimal(bake={"seed": -3}), "bake.seed: must be >= 0, got -3"),
    (minimal(bake={"direction_domain": "hemi"}), "bake.direction_domain: must be one of 'sphere', 'hemisphere', got string 'hemi'"),
    (minimal(bake={"direction_method": "hamersley"}), "bake.direction_method: must be one of 'fibonacci', 'hammersley', got string 'hamersley' (did you mean 'hammersley'?)"),
    (minimal(bake={"lights": []}), "bake.lights: expected a non-empty array of [x, y, z] directions, got an array of 0"),
    (minimal(bake={"lights": [[0, 0, 0]]}), "bake.lights[0]: must not be the zero vector"),
    (minimal(bake={"lights": [[0, 0, 1], [1, 0, -0.5]]}), "bake.lights[1]: must point above the surface (z > 0), got [1, 0, -0.5]"),
    (minimal(bake={"view": [0, 0, 0]}), "bake.view: must not be the zero vector"),
    (minimal(schema=2), "schema: unsupported version 2; this Loomlight reads schema 1"),
    (minimal(name="Plain Weave"), "name: 'Plain Weave' must match [a-z0-9][a-z0-9_-]* (lower case letters, digits, '_' and '-')"),
    (minimal(name="-x"), "name: '-x' must match [a-z0-9][a-z0-9_-]* (lower case letters, digits, '_' and '-')"),
    # pattern matrices
    (set_in(minimal(), ["heightfield", "weave", "pattern"], [[1, 0], [0]]), "heightfield.weave.pattern: rows differ in length (2, 1); the matrix must be rectangular"),
    (set_in(minimal(), ["heightfield", "weave", "pattern"], []), "heightfield.weave.pattern: must not be empty"),
    (set_in(minimal(), ["heightfield", "weave", "pattern"], [[]]), "heightfield.weave.pattern[0]: empty row"),
    (set_in(minimal(), ["heightfield", "weave", "pattern"], [[1, 2], [0, 1]]), "heightfield.weave.pattern[0][1]: must be 0 or 1, got integer 2"),
    (set_in(minimal(), ["heightfield", "weave", "pattern"], [[1, True], [0, 1]]), "heightfield.weave.pattern[0][1]: must be 0 or 1, got boolean true"),
    (set_in(minimal(), ["heightfield", "weave", "pattern"], [1, 0]), "heightfield.weave.pattern[0]: expected a row (an array of 0/1), got integer 1"),
    (set_in(minimal(), ["heightfield", "weave", "pattern"], "satin 6"), "heightfield.weave.pattern: there is no regular satin with 6 ends (try 5, 7 or 8)"),
    # missing required keys
    (delete_in(minimal(), ["schema"]), "schema: missing required key"),
    (delete_in(minimal(), ["name"]), "name: missing required key"),
    (delete_in(minimal(), ["heightfield"]), "heightfield: missing required table [heightfield]"),
    (delete_in(minimal(), ["heightfield", "resolution"]), "heightfield.resolution: missing required key ([H, W]: rows along y, columns along x)"),
    (delete_in(minimal(), ["heightfield", "weave"]), "heightfield.weave.pattern: missing required key"),
    (delete_in(minimal(), ["materials", 0, "albedo"]), "materials[0].albedo: missing required key"),
    (delete_in(minimal(), ["materials"]), "materials: missing required [[materials]] entries"),
    # generators and materials
    (set_in(minimal(), ["heightfield", "generator"], "weeve"), "heightfield.generator: must be one of 'weave', 'corduroy', 'plaid', 'vgroove', 'sine', 'flat', 'image', got string 'weeve' (did you mean 'weave'?)"),
    (set_in(minimal(), ["heightfield", "corduroy"], {"ridges": 2}), "heightfield.corduroy: parameters for generator 'corduroy', but the generator is 'weave'; give only [heightfield.weave]"),
    (set_in(minimal(), ["materials"], minimal()["materials"][:1]), "materials: generator 'weave' uses material ids 0..1, so it needs 2 [[materials]] entries; 1 defined"),
    (set_in(minimal(), ["materials"], []), "materials: at least one [[materials]] entry is required"),
    (set_in(minimal(), ["materials"], {"name": "x"}), "materials: expected an array of tables ([[materials]]), got a table"),
    (set_in(minimal(), ["materials", 1, "name"], "warp"), "materials[1].name: 'warp' is already the name of materials[0]"),
    (set_in(minimal(), ["materials", 1, "name"], " "), "materials[1].name: must not be empty"),
    (set_in(set_in(minimal(), ["heightfield", "generator"], "plaid"), ["heightfield", "weave"], {}),
     "heightfield.weave: parameters for generator 'weave', but the generator is 'plaid'; give only [heightfield.plaid]"),
    (set_in(set_in(delete_in(minimal(), ["heightfield", "weave"]), ["heightfield", "generator"], "plaid"),
            ["heightfield", "plaid"], {"stitches": [10, 8]}),
     "heightfield.plaid.stitches: must be multiples of the colours matrix size (4 columns, 4 rows) so the tile repeats exactly, got [10, 8]"),
    (set_in(delete_in(minimal(), ["heightfield", "weave"]), ["heightfield", "generator"], "vgroove"), "heightfield.vgroove.slope: missing required key"),
])
def test_each_kind_of_problem_is_reported(data, expected):
    assert only_problem(data) == expected


def test_not_a_table():
    assert problems_of([1, 2]) == ["a preset must be a table, got an array of 2"]


def test_every_problem_in_one_file_is_reported_together(tmp_path):
    path = write(tmp_path, """\
        schema = 1
        name = "Bad Name"
        descripton = "typo"

        [heightfield]
        generator = "weave"
        resolution = [128, true]
        extent = [1.0, -1.0]

        [heightfield.weave]
        pattern = [[1, 0], [0]]
        yarn_widht = 0.5

        [heightfield.corduroy]
        ridges = 2

        [[materials]]
        name = "warp"
        albedo = [0.9, 0.9, 0.9]
        specular = 0.2
        lobe = "ward"

        [bake]
        directions = 2
        seed = -1
        lights = [[0, 0, 0], [1, 0, -1]]
        direction_method = "fibonaci"
        """)
    with pytest.raises(PresetError) as info:
        presets.load(path)
    err = info.value
    expected = [
        "descripton: unknown key (did you mean 'description'?)",
        "name: 'Bad Name' must match",
        "heightfield.corduroy: parameters for generator 'corduroy'",
        "heightfield.resolution[1]: expected an integer, got boolean true",
        "heightfield.extent[1]: must be in [1e-06, 1e+06], got -1",
        "heightfield.weave.yarn_widht: unknown key (did you mean 'yarn_width'?)",
        "heightfield.weave.pattern: rows differ in length",
        "materials[0].lobe: must be one of",
        "materials[0].specular: albedo + specular must be <= 1",
        "materials: generator 'weave' uses material ids 0..1",
        "bake.directions: must be in [3, 65536], got 2",
        "bake.direction_method: must be one of 'fibonacci', 'hammersley', got string 'fibonaci' (did you mean 'fibonacci'?)",
        "bake.lights[0]: must not be the zero vector",
        "bake.lights[1]: must point above the surface",
        "bake.seed: must be >= 0, got -1",
    ]
    assert len(err.problems) == len(expected), err.problems
    for line, start in zip(err.problems, expected):
        assert line.startswith(start), (line, start)
    assert str(err).startswith(f"{path}: {len(expected)} problems: ")


# --------------------------------------------------------------------------- mesh presets: [weave], [knit], [yarn], [mesh]

MESH_PRESETS = ("plain-weave-cotton", "denim-twill", "satin-5", "gauze", "jersey-wool", "rib-1x1", "purl", "garter",
                "chunky-knit", "fine-jersey")


def weave_doc(**overrides) -> dict:
    """A valid weave preset document."""
    data = {
        "schema": 1,
        "name": "w",
        "weave": {"pattern": "plain", "warp_spacing": 0.5, "weft_spacing": 0.5,
                  "warp_radius": 0.12, "weft_radius": 0.12},
        "materials": [{"name": "warp", "albedo": [0.5, 0.5, 0.5]}, {"name": "weft", "albedo": [0.2, 0.3, 0.4]}],
    }
    data.update(overrides)
    return data


def knit_doc(**overrides) -> dict:
    """A valid knit preset document."""
    data = {
        "schema": 1,
        "name": "k",
        "knit": {"stitch": "jersey", "stitch_width": 1.0, "stitch_height": 0.8, "loop_depth": 0.2,
                 "yarn_radius": 0.06},
        "materials": [{"name": "legs", "albedo": [0.5, 0.5, 0.5]}, {"name": "loops", "albedo": [0.2, 0.3, 0.4]}],
    }
    data.update(overrides)
    return data


def test_the_mesh_presets_are_shipped_and_heightfield_ones_kept():
    names = {p.stem for p in BUNDLED}
    assert set(MESH_PRESETS) <= names
    kinds = {p.stem: presets.load(p).kind for p in BUNDLED}
    assert {kinds[n] for n in ("plain-weave", "weave-128", "corduroy", "plaid", "vgroove")} == {"heightfield"}
    assert {n for n in MESH_PRESETS if kinds[n] == "weave"} == {"plain-weave-cotton", "denim-twill", "satin-5", "gauze"}
    assert {n for n in MESH_PRESETS if kinds[n] == "knit"} == {"jersey-wool", "rib-1x1", "purl", "garter",
                                                                "chunky-knit", "fine-jersey"}


def test_weave_preset_defaults_round_trip_and_digest():
    p = presets.from_dict(weave_doc())
    assert p.kind == "weave" and p.heightfield is None and p.knit is None
    assert p.weave == WeaveSpec(pattern=((1, 0), (0, 1)), warp_spacing=0.5, weft_spacing=0.5,
                                warp_radius=0.12, weft_radius=0.12)
    assert p.yarn == YarnSpec() and p.mesh_settings == presets.MeshSettings()
    assert (p.mesh_settings.mesher, p.mesh_settings.sides) == ("tubes", 8)
    d = p.to_dict()
    assert set(d) == {"schema", "name", "description", "weave", "yarn", "mesh", "materials", "bake"}
    assert presets.from_dict(d) == p and presets.from_dict(d).digest() == p.digest()
    twill = presets.from_dict(set_in(weave_doc(), ["weave", "pattern"], "twill 2/2"))
    assert twill.digest() != p.digest()
    assert presets.from_dict(weave_doc(yarn={"plies": 2, "ply_twist": 3.0})).digest() != p.digest()


def test_heightfield_presets_keep_their_dictionary():
    d = presets.from_dict(minimal()).to_dict()
    assert set(d) == {"schema", "name", "description", "heightfield", "materials", "bake"}


def test_knit_preset_builds_cloth_and_mesh_with_the_preset_material_names():
    p = presets.from_dict(knit_doc(knit={**knit_doc()["knit"], "loop_material": 1}, mesh={"sides": 5}))
    assert p.kind == "knit" and isinstance(p.knit, KnitSpec)
    cloth = p.cloth()
    assert isinstance(cloth, ClothTile) and cloth.material_names == ("legs", "loops") and cloth.name == "k"
    mesh = p.mesh(cloth)
    assert isinstance(mesh, MeshTile) and mesh.material_names == ("legs", "loops")
    assert set(mesh.face_material.tolist()) == {0, 1}
    assert np.array_equal(mesh.period, cloth.period)
    assert mesh.n_faces % 5 == 0


def test_tile_of_a_mesh_preset_and_cloth_of_a_heightfield_preset_are_clear_errors():
    with pytest.raises(InputError, match=r"weave preset without a heightfield tile.*Preset\.mesh\(\)"):
        presets.from_dict(weave_doc()).tile()
    with pytest.raises(InputError, match="heightfield preset: it has no yarns"):
        presets.from_dict(minimal()).cloth()
    mesh = presets.from_dict(minimal()).mesh()  # heightfields have a mesh too
    assert mesh.n_faces == 2 * 16 * 16 and np.array_equal(mesh.period, (1.0, 1.0))
    assert mesh.material_names == ("warp", "weft") and mesh.uv.shape == (mesh.n_faces, 3, 2)


def test_implicit_mesher():
    p = presets.from_dict(weave_doc(mesh={"mesher": "implicit", "voxel": 0.6}))
    mesh = p.mesh()
    assert mesh.n_faces > 0 and np.array_equal(mesh.period, (1.0, 1.0)) and mesh.material_names == ("warp", "weft")


@pytest.mark.parametrize("data,expected", [
    (weave_doc(knit=knit_doc()["knit"]), "weave, knit: a preset has exactly one geometry table, got [weave] and [knit]"),
    (set_in(minimal(), ["weave"], weave_doc()["weave"]),
     "heightfield, weave: a preset has exactly one geometry table, got [heightfield] and [weave]"),
    (weave_doc(weave=[1]), "weave: expected a table, got an array of 1"),
    (set_in(weave_doc(), ["weave", "warp_spacng"], 0.5), "weave.warp_spacng: unknown key (did you mean 'warp_spacing'?)"),
    (set_in(weave_doc(), ["weave", "crimp"], True), "weave.crimp: expected a number, got boolean true"),
    (set_in(weave_doc(), ["weave", "crimp"], 1.5), "weave.crimp: must be in [0, 1], got 1.5"),
    (set_in(weave_doc(), ["weave", "pattern"], [[1, 0], [0]]),
     "weave.pattern: rows differ in length (2, 1); the matrix must be rectangular"),
    (set_in(weave_doc(), ["weave", "pattern"], []), "weave.pattern: must not be empty"),
    (set_in(weave_doc(), ["weave", "pattern"], [[1, 2], [0, 1]]), "weave.pattern[0][1]: must be 0 or 1, got integer 2"),
    (set_in(weave_doc(), ["weave", "warp_radius"], 0.3),
     "weave.warp_radius: warp yarns of radius 0.3 (diameter 0.6) do not fit their spacing 0.5; use radius <= 0.25"),
    (set_in(set_in(weave_doc(), ["weave", "warp_radius"], 0.2), ["weave", "weft_radius"], 0.2),
     "weave: warp and weft interpenetrate"),
    (set_in(weave_doc(), ["weave", "weft_materials"], [1, 2]),
     "materials: [weave] warp_materials/weft_materials uses material ids 0..2, so it needs 3 [[materials]] entries; 2 defined"),
    (set_in(weave_doc(), ["weave", "warp_materials"], [0, "x"]), "weave.warp_materials[1]: must be an integer >= 0, got string 'x'"),
    (weave_doc(yarn={"plies": 0}), "yarn.plies: must be in [1, 64], got 0"),
    (weave_doc(yarn={"fibre_twists": 1.0}), "yarn.fibre_twists: unknown key (did you mean 'fibre_twist'?)"),
    (weave_doc(yarn={"ply_twist": "S"}), "yarn.ply_twist: expected a number, got string 'S'"),
    (weave_doc(yarn={"fibre_layout": "bitmap"}), "yarn.cross_section: is required with fibre_layout 'bitmap'"),
    (weave_doc(yarn=3), "yarn: expected a table, got integer 3"),
    (weave_doc(mesh={"sides": 2}), "mesh.sides: must be in [3, 64], got 2"),
    (weave_doc(mesh={"mesher": "implict"}),
     "mesh.mesher: must be one of 'tubes', 'implicit', got string 'implict' (did you mean 'implicit'?)"),
    (weave_doc(mesh={"sied": 8}), "mesh.sied: unknown key (did you mean 'sides'?)"),
    (minimal(yarn={}), "yarn: a [yarn] table belongs to [weave] and [knit] presets, not to [heightfield] ones"),
    (minimal(mesh={"sides": 8}), "mesh: a [mesh] table belongs to [weave] and [knit] presets, not to [heightfield] ones"),
    (set_in(knit_doc(), ["knit", "stitch"], "jerzey"),
     "knit.stitch: must be one of 'jersey', 'purl', 'rib1x1', 'rib2x2', 'garter', got string 'jerzey' (did you mean 'jersey'?)"),
    (set_in(knit_doc(), ["knit", "rows"], True), "knit.rows: expected an integer, got boolean true"),
    (set_in(knit_doc(), ["knit", "yarn_radius"], 0.3), "knit.yarn_radius: yarn too thick for the stitch"),
    (set_in(knit_doc(), ["knit", "loop_material"], 3),
     "materials: [knit] leg_material/loop_material uses material ids 0..3, so it needs 4 [[materials]] entries; 2 defined"),
    (set_in(set_in(knit_doc(), ["knit", "stitch"], "garter"), ["knit", "row_materials"], [0, 1, 2, 1]),
     "materials: [knit] row_materials uses material ids 0..2, so it needs 3 [[materials]] entries; 2 defined"),
])
def test_each_kind_of_mesh_preset_problem_is_reported(data, expected):
    assert only_problem(data).startswith(expected)


def test_every_problem_of_a_knit_preset_is_reported_together(tmp_path):
    path = write(tmp_path, """\
        schema = 1
        name = "k"

        [knit]
        stitch = "rib1x1"
        stitches = 3
        yarn_radus = 0.05
        loop_material = 2

        [yarn]
        plies = 0
        twist = 3.0

        [mesh]
        sides = 100
        mesher = "marching"

        [[materials]]
        name = "a"
        albedo = [0.5, 0.5, 0.5]
        """)
    with pytest.raises(PresetError) as info:
        presets.load(path)
    expected = [
        "knit.yarn_radus: unknown key (did you mean 'yarn_radius'?)",
        "knit.stitches: rib1x1 repeats every 2 stitches",
        "yarn.twist: unknown key",
        "yarn.plies: must be in [1, 64], got 0",
        "mesh.mesher: must be one of 'tubes', 'implicit', got string 'marching'",
        "mesh.sides: must be in [3, 64], got 100",
        "materials: [knit] leg_material/loop_material uses material ids 0..2, so it needs 3",
    ]
    problems = info.value.problems
    assert len(problems) == len(expected), problems
    for line, start in zip(problems, expected):
        assert line.startswith(start), (line, start)

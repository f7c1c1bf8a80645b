"""The ``volume`` product, stitch charts, the ``[volume]`` preset table and the ``volume`` command.

The codec is checked by a round trip of every field of every level (and a
look at the files with OpenImageIO, as ``oiiotool`` sees them); charts by
images and TOML matrices written here; the command by running it, with
the one-line, exit-2, nothing-written contract for each bad input the
issue names.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from precompute import bundle as bundlemod
from precompute import presets
from precompute.bake.volume import bake_volume
from precompute.core.errors import CancelledError, InputError, PresetError
from precompute.volume import (ROLE_LEG, ROLE_LOOP, Chart, KnitMaterials, Volume, VolumeLevel, VolumeSettings,
                               chart_from_image, read_chart, shade)
from precompute.volume.chart import srgb_to_linear

REPO = Path(__file__).resolve().parents[2]
FAIR_ISLE = REPO / "presets" / "charts" / "fair-isle.toml"
FAIR_ISLE_PRESET = REPO / "presets" / "charts" / "fair-isle-jersey.toml"
SMALL = ["--size", "12", "10", "3", "--shadow-directions", "8", "--shadow-rays", "8"]


def run_cli(*args):
    env = dict(os.environ)
    env.pop("LOOMLIGHT_MAX_MEMORY", None)
    return subprocess.run([sys.executable, "-m", "precompute", *map(str, args)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)


def write_png(path, rgb8):
    a = np.asarray(rgb8, np.uint8)[::-1]  # row 0 of the array is the chart's bottom row
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(a.shape[1], a.shape[0], 3, "uint8"))
    out.write_image(a)
    out.close()
    return path


def random_volume(rng, shape=(4, 6, 10), s=6, scatter=True, chart=True):
    levels = []
    while True:
        z, y, x = shape
        d = rng.normal(size=shape + (3,))
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        levels.append(VolumeLevel(direction=d, opacity=rng.uniform(0, 1, shape), material=rng.integers(0, 3, shape),
                                  role=rng.integers(0, 2, shape), step=0.1 * (len(levels) + 1),
                                  shadow=rng.uniform(0, 1, shape + (s,)),
                                  scatter=rng.uniform(0, 1.5, shape + (s,)) if scatter else None))
        if shape == (1, 1, 1):
            break
        shape = tuple(max(1, -(-n // 2)) for n in shape)
    c = Chart(indices=rng.integers(0, 3, (5, 7)), palette=rng.uniform(0, 1, (3, 3)), names=("a", "b", "c"),
              source="x.png") if chart else None
    dirs = rng.normal(size=(s, 3))
    return Volume(levels=tuple(levels), bounds=[[0, 0, -0.3], [1.0, 1.6, 0.4]],
                  directions=dirs / np.linalg.norm(dirs, axis=1, keepdims=True), fibre_radius=0.01,
                  material_names=("a", "b", "c"), chart=c, stitches=(1, 2), parameters={"size": [10, 6, 4]})


def write(volume, out):
    with bundlemod.BundleWriter(out) as w:
        e = w.product("volume", volume)
        b = volume.bounds
        return w.commit({"name": "v", "kind": "mesh", "products": {"volume": e},
                         "tile": {"resolution": [0, 0], "extent": [1.0, 1.6], "periodic": True,
                                  "discretization": None, "vertices": 0, "faces": 0,
                                  "z_range": [float(b[0, 2]), float(b[1, 2])]}})


def test_every_level_round_trips_through_exr_atlases(tmp_path):
    vol = random_volume(np.random.default_rng(0))
    path = write(vol, tmp_path / "v.loom")
    back = bundlemod.open(path).volume
    assert len(back.levels) == len(vol.levels)
    np.testing.assert_array_equal(back.bounds, vol.bounds)
    np.testing.assert_allclose(back.directions, vol.directions)
    for a, b in zip(vol.levels, back.levels):
        assert a.shape == b.shape and a.step == b.step
        np.testing.assert_allclose(b.direction, a.direction, atol=1e-3)  # half floats
        np.testing.assert_allclose(b.opacity, a.opacity, atol=1e-3)
        np.testing.assert_allclose(b.shadow, a.shadow, atol=1e-3)
        np.testing.assert_allclose(b.scatter, a.scatter, atol=2e-3)
        np.testing.assert_array_equal(b.material, a.material)
        np.testing.assert_array_equal(b.role, a.role)
    np.testing.assert_array_equal(back.chart.indices, vol.chart.indices)
    np.testing.assert_allclose(back.chart.palette, vol.chart.palette)
    assert back.chart.names == ("a", "b", "c") and back.stitches == (1, 2)
    # the atlas as any EXR reader sees it: level 0, slice 2 is tile 2 (row 1, column 0 of a 2×2 grid)
    img = oiio.ImageBuf(str(path / "volume_0.exr"))
    spec = img.spec()
    assert (spec.width, spec.height, spec.nchannels) == (20, 12, 4)
    px = np.asarray(img.get_pixels(oiio.FLOAT))[::-1]  # bottom-up, as the bundle's arrays are
    np.testing.assert_allclose(px[6:12, 0:10, 3], vol.levels[0].opacity[2], atol=1e-3)
    # shadow groups: tile g·Z + z holds directions 4g … 4g+3 of slice z
    sh = np.asarray(oiio.ImageBuf(str(path / "volume_0_shadow.exr")).get_pixels(oiio.FLOAT))[::-1]
    cols = int(np.ceil(np.sqrt(8)))
    r, q = divmod(1 * 4 + 3, cols)  # group 1, slice 3
    np.testing.assert_allclose(sh[r * 6:(r + 1) * 6, q * 10:(q + 1) * 10, :2], vol.levels[0].shadow[3, ..., 4:6],
                               atol=1e-3)


def test_deep_check_reads_a_volume_bundle(tmp_path):
    path = write(random_volume(np.random.default_rng(1), scatter=False, chart=False), tmp_path / "v.loom")
    r = run_cli("inspect", path, "--deep")
    assert r.returncode == 0, r.stderr
    assert "volume" in r.stdout and "all finite and in range" in r.stdout


def test_the_shipped_fair_isle_chart_is_the_same_as_png_and_toml():
    p = presets.load(FAIR_ISLE_PRESET)
    palette = np.array([m.albedo for m in p.materials])
    names = tuple(m.name for m in p.materials)
    toml, png = read_chart(FAIR_ISLE, palette, names), read_chart(FAIR_ISLE.with_suffix(".png"), palette, names)
    np.testing.assert_array_equal(toml.indices, png.indices)
    assert set(np.unique(toml.indices)) == {0, 1, 2} and p.volume.chart == str(FAIR_ISLE)


def test_png_and_toml_charts_map_to_the_palette():
    palette = np.array([[0.8, 0.7, 0.5], [0.02, 0.04, 0.15], [0.5, 0.05, 0.04]])
    c = read_chart(FAIR_ISLE, palette, ("cream", "navy", "red"))
    assert c.indices.shape == (9, 12)
    assert (c.indices[0] == 1).all() and (c.indices[-1] == 1).all() and c.indices[4, 2] == 1
    assert c.indices[2, 2] == 2 and c.indices[3, 2] == 0 and c.indices[3, 1] == 2  # read bottom-up
    # an image in sRGB close to the palette colours, one pixel per stitch
    enc = lambda lin: np.round(255 * np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055))
    top_first = np.array([[enc(palette[2]), enc(palette[0])], [enc(palette[1]), enc(palette[1])]])
    img = chart_from_image(top_first[::-1] / 255.0, palette, ("cream", "navy", "red"))
    np.testing.assert_array_equal(img.indices, [[1, 1], [2, 0]])
    own = chart_from_image(top_first[::-1] / 255.0)  # its own colours: bottom row first
    assert len(own.palette) == 3 and own.indices[0, 0] == 0
    np.testing.assert_allclose(own.palette[0], srgb_to_linear(enc(palette[1]) / 255), atol=1e-12)
    # T_a / T_b: the loop keeps its row's colour, the legs take the next row's
    stripes = Chart(indices=[[0], [1]], palette=[[1, 0, 0], [0, 0, 1]])
    np.testing.assert_array_equal(stripes.stitch_colours([0, 0, 1, 1], 0, [ROLE_LOOP, ROLE_LEG, ROLE_LOOP, ROLE_LEG]),
                                  [[1, 0, 0], [0, 0, 1], [0, 0, 1], [1, 0, 0]])


BAD_CHARTS = {
    "many.png": ([[[255, 0, 0], [0, 255, 0], [0, 0, 255]]], "3 colours .* more than the 2 of the palette"),
    "same.png": ([[[250, 240, 220], [255, 250, 230]]], "both closest"),
    "fake.png": ("not a picture", "not an image"),
    "bad.toml": ("rows = [[0, 1], [2, 0]]\n", "palette index 2"),
    "ragged.toml": ("rows = [[0, 1], [1]]\n", "same number"),
    "keys.toml": ("rows = [[0]]\npalette = [0]\n", "holds 'rows'"),
    "chart.txt": ("x", "expected a PNG"),
}


@pytest.mark.parametrize("name", sorted(BAD_CHARTS))
def test_bad_charts_are_refused_with_one_line(tmp_path, name):
    content, words = BAD_CHARTS[name]
    path = tmp_path / name
    if isinstance(content, str):
        path.write_text(content)
    else:
        write_png(path, content)
    with pytest.raises(InputError, match=words) as err:
        read_chart(path, np.array([[0.8, 0.7, 0.5], [0.1, 0.1, 0.1]]))
    assert "\n" not in str(err.value)


def knit_preset_text(extra=""):
    return textwrap.dedent(f"""\
        schema = 1
        name = "tiny-knit"
        [knit]
        stitch = "jersey"
        stitch_width = 1.0
        stitch_height = 0.8
        loop_depth = 0.3
        yarn_radius = 0.12
        rows = 2
        [yarn]
        plies = 2
        ply_twist = 4.0
        {extra}
        [[materials]]
        name = "wool"
        albedo = [0.5, 0.1, 0.1]
        [[materials]]
        name = "navy"
        albedo = [0.05, 0.05, 0.2]
        """)


def test_the_volume_table_and_the_bake_flag(tmp_path):
    p = tmp_path / "k.toml"
    p.write_text(knit_preset_text('[volume]\nresolution = [8, 6]\nlayers = 2\nshadow_rays = 8\n'
                                  f'shadow_directions = 4\nchart = "{FAIR_ISLE.as_posix()}"\n'))
    with pytest.raises(PresetError, match="volume.chart: .*palette index 2"):
        bake_volume(p, tmp_path / "x.loom")  # the chart's third colour has no material: refused on loading
    assert not (tmp_path / "x.loom").exists()
    missing = tmp_path / "m.toml"
    missing.write_text(knit_preset_text('[volume]\nchart = "nowhere.png"\n'))
    with pytest.raises(PresetError, match="volume.chart: .*no such file"):
        presets.load(missing)
    two = tmp_path / "two.toml"
    two.write_text("rows = [[1, 0], [0, 1]]\n")
    p.write_text(knit_preset_text('[volume]\nresolution = [8, 6]\nlayers = 2\nshadow_rays = 8\n'
                                  'shadow_directions = 4\nchart = "two.toml"\n'))
    pre = presets.load(p)
    assert pre.volume == VolumeSettings(resolution=(8, 6), layers=2, shadow_rays=8, shadow_directions=4,
                                        chart=str(tmp_path / "two.toml"))
    out = bake_volume(p, tmp_path / "k.loom")
    b = bundlemod.open(out)
    v = b.volume
    assert v.shape == (2, 6, 8) and v.levels[0].shadow.shape == (2, 6, 8, 4) and v.directions.shape == (4, 3)
    np.testing.assert_array_equal(v.chart.indices, [[0, 1], [1, 0]])
    assert b.material["names"] == ["wool", "navy"]
    with pytest.raises(PresetError, match="unknown key"):
        presets.from_dict({**presets.load(p).to_dict(), "volume": {"layer": 3}})


def test_bake_with_volume_true_adds_the_product(tmp_path):
    p = tmp_path / "k.toml"
    p.write_text(knit_preset_text('[volume]\nresolution = [6, 6]\nlayers = 2\nshadow_rays = 4\nshadow_directions = 4\n'
                                  '[bake]\nvolume = true\ndirections = 8\nbounces = 0\nbrdf_lights = 2\n'
                                  'brdf_views = 2\nbtf_views = 1\nbtf_lights = 1\nbtf_resolution = 4\n'
                                  'shadow_regions = 2\n'))
    r = run_cli("bake", p, "--out", tmp_path / "k.loom", "--quiet")
    assert r.returncode == 0, r.stderr
    b = bundlemod.open(tmp_path / "k.loom")
    assert {"brdf", "btf", "volume"} <= set(b.products)
    assert b.volume.shape == (2, 6, 6) and b.volume.levels[-1].shape == (1, 1, 1)
    assert "volume" in b.manifest["provenance"]["timings"]


def test_the_volume_command_writes_a_bundle_with_every_level(tmp_path):
    r = run_cli("volume", "jersey-wool", "--out", tmp_path / "j.loom", *SMALL, "--scatter", "--scatter-rays", "4",
                "--progress-format", "json")
    assert r.returncode == 0, r.stderr
    assert '"fraction": 1.0' in r.stderr
    b = bundlemod.open(tmp_path / "j.loom")
    v = b.volume
    assert [lv.shape for lv in v.levels] == [(3, 10, 12), (2, 5, 6), (1, 3, 3), (1, 2, 2), (1, 1, 1)]
    assert all(lv.shadow.shape[-1] == 8 and lv.scatter is not None for lv in v.levels)
    period = presets.load(presets.find("jersey-wool")).cloth().period
    np.testing.assert_allclose(v.bounds[:, :2], [[0, 0], period])
    np.testing.assert_allclose(b.tile["extent"], period)
    # the same inputs give the same bytes
    r2 = run_cli("volume", "jersey-wool", "--out", tmp_path / "k.loom", *SMALL, "--scatter", "--scatter-rays", "4",
                 "--quiet")
    assert r2.returncode == 0
    for f in ("volume_0.exr", "volume_0_shadow.exr", "volume_1_scatter.exr"):
        assert (tmp_path / "j.loom" / f).read_bytes() == (tmp_path / "k.loom" / f).read_bytes()


@pytest.mark.parametrize("case", ["heightfield", "weave-chart", "colours", "not-image", "zero-size", "zero-rays",
                                  "memory"])
def test_bad_inputs_give_one_line_exit_2_and_nothing_written(tmp_path, case):
    out = tmp_path / "o.loom"
    many = write_png(tmp_path / "many.png", [[[255, 0, 0], [0, 255, 0], [0, 0, 255]]])
    fake = tmp_path / "fake.png"
    fake.write_bytes(b"GIF89a but not really")
    args, words = {
        "heightfield": (["corduroy"], "heightfield preset"),
        "weave-chart": (["satin-5", "--chart", FAIR_ISLE], "needs a knit preset; 'satin-5' is a weave"),
        "colours": (["jersey-wool", "--chart", many], "more than the 1 of the palette"),
        "not-image": (["jersey-wool", "--chart", fake], "not an image"),
        "zero-size": (["jersey-wool", "--size", "0", "8", "2"], "at least 1 voxel"),
        "zero-rays": (["jersey-wool", "--shadow-rays", "0"], "shadow_rays"),
        "memory": (["jersey-wool", "--max-memory", "0.01"], "more than the budget"),
    }[case]
    r = run_cli("volume", *args, "--out", out, *(["--size", "8", "8", "2"] if case != "zero-size" else []))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and words in lines[0], lines
    assert not out.exists() and not list(tmp_path.glob(".o.loom*"))


def test_a_cancel_during_the_build_leaves_nothing(tmp_path):
    seen = []

    def progress(fraction, message):
        seen.append((fraction, message))
        if "shadow rays" in message:
            raise CancelledError("cancelled")

    with pytest.raises(CancelledError):
        bake_volume(presets.find("jersey-wool"), tmp_path / "c.loom", progress=progress,
                    settings=VolumeSettings(resolution=(8, 8), layers=2, shadow_rays=8, shadow_directions=4))
    assert not list(tmp_path.iterdir())
    assert seen[0][0] == 0.0 and "MiB" in seen[0][1]  # the memory estimate comes first
    assert all(0.0 <= f <= 1.0 for f, _ in seen) and [f for f, _ in seen] == sorted(f for f, _ in seen)


def test_the_model_refuses_inconsistent_fields():
    ok = dict(direction=np.zeros((2, 3, 4, 3)), opacity=np.zeros((2, 3, 4)), material=np.zeros((2, 3, 4)),
              role=np.zeros((2, 3, 4)), step=0.1)
    VolumeLevel(**ok)
    for change, words in ((dict(opacity=np.zeros((2, 3, 5))), "opacity has shape"),
                          (dict(opacity=np.full((2, 3, 4), 1.5)), r"\[0, 1\]"),
                          (dict(step=0.0), "step"),
                          (dict(shadow=np.zeros((1, 3, 4, 8))), "shadow has shape")):
        with pytest.raises(InputError, match=words):
            VolumeLevel(**{**ok, **change})
    with pytest.raises(InputError, match="bounds"):
        Volume(levels=(VolumeLevel(**ok),), bounds=[[0, 0, 0], [1, 0, 1]], directions=[[0, 0, 1]])
    with pytest.raises(InputError, match="palette index"):
        Chart(indices=[[0, 3]], palette=[[1, 1, 1]])


def test_volume_settings_belong_to_yarn_presets(tmp_path):
    heightfield = presets.load(presets.find("corduroy")).to_dict()
    with pytest.raises(PresetError, match=r"bake.volume belongs to \[knit\] \(or \[weave\]\) presets, not to \[heightfield\]"):
        presets.from_dict({**heightfield, "bake": {**heightfield["bake"], "volume": True}})
    weave = presets.load(presets.find("satin-5"))
    with pytest.raises(PresetError, match=r"chart belongs to \[knit\] presets, not to \[weave\]"):
        presets.from_dict({**weave.to_dict(), "volume": {"chart": str(FAIR_ISLE)}})
    # a weave's volume: every voxel a loop (roles are a knit's), materials from the strands
    s = VolumeSettings(resolution=(16, 16), layers=2, shadow_rays=8, shadow_directions=4)
    out = bake_volume(weave, tmp_path / "w.loom", settings=s)
    v = bundlemod.open(out).volume
    assert (v.levels[0].role == ROLE_LOOP).all() and v.levels[0].opacity.max() > 0
    assert v.parameters["tile_kind"] == "weave" and v.stitches == (1, 1)


def test_a_baked_volume_shades_with_the_cpu_twin(tmp_path):
    # the bundle of the volume command feeds precompute.volume.shade (the Knit Volume material's twin)
    p = tmp_path / "k.toml"
    two = tmp_path / "two.toml"
    two.write_text("rows = [[1], [0]]\n")  # top row navy, bottom row wool
    p.write_text(knit_preset_text('[volume]\nresolution = [16, 16]\nlayers = 4\nshadow_rays = 16\n'
                                  'shadow_directions = 8\nchart = "two.toml"\n'))
    b = bundlemod.open(bake_volume(p, tmp_path / "k.loom"))
    v = b.volume
    rng = np.random.default_rng(0)
    pts = v.bounds[0] + rng.uniform(0, 1, (64, 3)) * v.size
    r = shade(v, pts, [0.3, 0.2, 0.93], [0.0, 0.0, 1.0], materials=KnitMaterials.from_bundle(b))
    assert np.isfinite(r.radiance).all() and (r.radiance >= 0).all() and r.radiance.max() > 0
    assert ((r.opacity >= 0) & (r.opacity <= 1)).all()

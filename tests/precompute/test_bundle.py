"""The bundle contract through the Python API: round trips, determinism, atomic writes, bad bundles, images.

A bundle is ``NAME.loom/`` with ``bundle.json`` and OpenEXR files (ARCHITECTURE.md,
Conventions): written to a temporary sibling and renamed at the end, never
replacing an existing bundle unless asked; same inputs + seed give the same
bytes; a bundle that cannot be read raises one :class:`BundleError` line.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from precompute import bundle as bundlemod
from precompute import directions as dirmod
from precompute.measure import gonio
from precompute.core import microbrdf
from precompute import bake as pipeline, presets, visibility
from precompute.visibility.shadows import ellipses as shadows
from precompute.bundle import BundleWriter, check_output, from_atlas, to_atlas
from precompute.core.errors import BundleError, BundleExistsError, CancelledError, InputError
from precompute.core.images import image_info, read_image, write_image


def preset_data(**bake) -> dict:
    """A small two-material weave on a non-square tile (rows ≠ columns catches transposes)."""
    settings = {"directions": 24, "bounces": 1, "brdf_lights": 3, "brdf_views": 2,
                "lights": [[0.4, 0.2, 0.9], [-0.5, 0.1, 0.6]]}
    settings.update(bake)
    return {
        "schema": 1,
        "name": "swatch",
        "heightfield": {"generator": "weave", "resolution": [12, 20], "extent": [1.0, 0.6],
                        "weave": {"pattern": "plain", "yarn_height": 0.3}},
        "materials": [
            {"name": "warp", "albedo": [0.7, 0.6, 0.5], "specular": 0.1, "exponent": 25.0},
            {"name": "weft", "albedo": [0.1, 0.2, 0.5], "lobe": "blinn-phong", "exponent": 8.0},
        ],
        "bake": settings,
    }


def leftovers(out: Path) -> list:
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}."))


def snapshot(directory: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    """(preset, bundle path) of one full bake through :func:`pipeline.bake_preset`."""
    preset = presets.from_dict(preset_data())
    out = tmp_path_factory.mktemp("bundle") / "swatch.loom"
    path = pipeline.bake_preset(preset, out)
    return preset, path


# -------------------------------------------------------------- round trip
def test_round_trip_matches_a_direct_computation(baked):
    preset, path = baked
    assert path == path.absolute() and path.name == "swatch.loom"
    b = bundlemod.open(path)
    b.verify()
    tile = preset.tile()
    s = preset.bake

    assert b.name == "swatch" and b.manifest["kind"] == "heightfield"
    assert b.tile == {"resolution": [12, 20], "extent": [1.0, 0.6], "periodic": True}

    # height: float EXR, exact in float32.
    assert b.height.shape == (12, 20) and b.height.dtype == np.float32
    np.testing.assert_array_equal(b.height, tile.height.astype(np.float32))

    # directions: the JSON floats are the set's float64 vectors exactly.
    dset = dirmod.make(s.directions, s.direction_domain, s.direction_method)
    np.testing.assert_array_equal(b.directions, dset.vectors)
    assert b.direction_set == dset

    # visibility: float EXR atlas, exact in float32 against a direct call.
    ref = visibility.heightfield(tile.height, tile.extent, dset, tile.periodic)
    vis = b.visibility
    assert vis.hit_uv.shape == (24, 12, 20, 2)
    np.testing.assert_array_equal(vis.escaped, ref.escaped)
    assert 0 < ref.escaped.sum() < ref.escaped.size
    np.testing.assert_array_equal(vis.hit_uv, ref.hit_uv)  # NaN where escaped on both sides
    assert np.isnan(vis.hit_uv[vis.escaped]).all()
    np.testing.assert_array_equal(vis.distance, ref.distance)
    # normals: half EXR, renormalized on reading.
    np.testing.assert_allclose(vis.normals, ref.normals, atol=2e-3)
    np.testing.assert_allclose(np.linalg.norm(b.normals, axis=-1), 1.0, atol=1e-6)

    # ellipses: half EXRs, so equal to the direct fit rounded to half precision.
    ell = shadows.ellipses(ref)
    got0, got1 = b.ellipses.packed()
    for got, want in zip((got0, got1), ell.packed()):
        np.testing.assert_array_equal(got, want.astype(np.float16).astype(np.float32))

    # materials: albedo/specular half, exponent and lobe flag float.
    brdf = microbrdf.from_materials(tile.material, preset.materials)
    m = b.material
    np.testing.assert_array_equal(m["albedo"], brdf.albedo.astype(np.float16).astype(np.float32))
    np.testing.assert_array_equal(m["specular"], brdf.specular.astype(np.float16).astype(np.float32))
    np.testing.assert_array_equal(m["exponent"], brdf.exponent)
    np.testing.assert_array_equal(m["blinn"], brdf.blinn)
    assert m["blinn"].any() and not m["blinn"].all()  # both materials are on the tile

    # BRDF table: light/view sets from the settings, values exact (float EXR).
    table = b.brdf
    lights = dirmod.hemisphere(3).vectors
    # Two views: the Fibonacci hemisphere construction, z_i = 1 - (i + 0.5) / n and
    # azimuth i × golden angle (a triangulated set would need 3).
    golden = np.pi * (3.0 - np.sqrt(5.0))
    views = np.array([[np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z]
                      for z, phi in ((0.75, 0.0), (0.25, golden))])
    np.testing.assert_allclose(table.lights, lights, rtol=0, atol=1e-15)
    np.testing.assert_allclose(table.views, views, rtol=0, atol=1e-12)
    want = gonio.heightfield_brdf(ref, brdf, table.lights, table.views, bounces=s.bounces)
    assert table.values.shape == (3, 2, 3)
    np.testing.assert_array_equal(table.values, want.values)
    np.testing.assert_array_equal(table.direct, want.direct)
    assert table.bounces == 1

    # illumination: one map pair per preset light.
    ill = b.illumination
    assert len(ill) == 2
    for entry, light in zip(ill, s.lights):
        np.testing.assert_allclose(entry["light"], np.asarray(light) / np.linalg.norm(light), atol=1e-12)
        assert entry["direct"].shape == entry["total"].shape == (12, 20, 3)

    # the manifest: files listed with their shapes, provenance of the preset.
    files = b.manifest["files"]
    assert sorted(files) == sorted(p.name for p in path.iterdir() if p.suffix == ".exr")
    assert files["visibility.exr"]["shape"] == [5 * 12, 5 * 20, 4]  # 24 tiles: 5 rows × 5 columns
    prov = b.manifest["provenance"]
    assert prov["preset_sha256"] == preset.digest()
    assert prov["seed"] == 0 and prov["tool"] == "loomlight"
    assert b.manifest["parameters"]["directions"] == 24


def test_visibility_only_job(tmp_path):
    """A job with fewer products writes only those (plus height, normals, material)."""
    preset = presets.from_dict(preset_data())
    job = pipeline.job_from_preset(preset, products=("visibility",))
    path = pipeline.run_job(job, tmp_path / "vis.loom")
    b = bundlemod.open(path)
    assert set(b.products) == {"height", "normals", "material", "visibility"}
    with pytest.raises(BundleError, match="no 'brdf' product"):
        b.brdf


# ------------------------------------------------------------- determinism
def test_same_preset_twice_gives_the_same_bytes(baked, tmp_path):
    preset, first = baked
    second = pipeline.bake_preset(preset, tmp_path / "swatch.loom")
    a, b = snapshot(first), snapshot(second)
    assert sorted(a) == sorted(b)
    for name in a:
        if name.endswith(".exr"):
            assert a[name] == b[name], name
    ma, mb = json.loads(a["bundle.json"]), json.loads(b["bundle.json"])
    # Timings are wall-clock measurements of this run (machine load, caches,
    # thread scheduling): the one part of a bundle that is not a function of
    # the inputs. Everything else must be equal.
    assert set(ma["provenance"].pop("timings")) == set(mb["provenance"].pop("timings"))
    assert ma == mb


# --------------------------------------------------------------- atomicity
def test_exception_inside_the_writer_leaves_nothing(tmp_path):
    out = tmp_path / "x.loom"
    with pytest.raises(RuntimeError, match="boom"):
        with BundleWriter(out) as w:
            w.image("a.exr", np.zeros((4, 4, 3), np.float32))
            assert w.tmp.is_dir() and w.tmp.parent == tmp_path and w.tmp.name.startswith(".x.loom.tmp-")
            raise RuntimeError("boom")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_writer_commit_moves_the_bundle_into_place(tmp_path):
    out = tmp_path / "x.loom"
    with BundleWriter(out) as w:
        w.image("a.exr", np.ones((4, 6, 3), np.float32), channels=["R", "G", "B"])
        path = w.commit({"name": "x", "tile": {"resolution": [4, 6], "extent": [1.0, 1.0], "periodic": True},
                         "products": {}})
    assert path == out.absolute()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.loom"]
    b = bundlemod.open(out)
    assert b.manifest["files"]["a.exr"] == {"shape": [4, 6, 3], "dtype": "half", "channels": ["R", "G", "B"]}
    b.verify()


class CancelMidway:
    """A progress callback that cancels once the bake is under way."""

    def __init__(self, at: float = 0.2):
        self.at = at
        self.calls = []

    def __call__(self, fraction, message):
        self.calls.append((fraction, message))
        if fraction > self.at:
            raise CancelledError("cancelled by the test")


def test_cancel_from_progress_leaves_nothing(tmp_path):
    out = tmp_path / "swatch.loom"
    cancel = CancelMidway()
    with pytest.raises(CancelledError):
        pipeline.bake_preset(presets.from_dict(preset_data()), out, progress=cancel)
    assert cancel.calls[-1][0] > 0.2 and cancel.calls[-1][0] < 1.0
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_cancel_at_the_last_report_before_writing_leaves_nothing(tmp_path):
    """Cancelled at the end of the last stage, when every product is computed."""
    out = tmp_path / "swatch.loom"
    cancel = CancelMidway(at=0.94)
    with pytest.raises(CancelledError):
        pipeline.bake_preset(presets.from_dict(preset_data()), out, progress=cancel)
    assert 0.94 < cancel.calls[-1][0] < 1.0
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_failed_forced_rebake_keeps_the_existing_bundle(baked, tmp_path):
    preset, src = baked
    out = tmp_path / "swatch.loom"
    pipeline.bake_preset(preset, out)
    before = snapshot(out)
    with pytest.raises(CancelledError):
        pipeline.bake_preset(presets.from_dict(preset_data(bounces=2)), out, force=True, progress=CancelMidway())
    assert snapshot(out) == before
    assert leftovers(out) == []
    # Bad input is refused before anything happens, too.
    with pytest.raises(InputError):
        pipeline.run_job(pipeline.job_from_preset(preset), out, force=True, max_memory=-1)
    assert snapshot(out) == before
    # Without force, the existing bundle is refused up front.
    with pytest.raises(BundleExistsError, match="--force"):
        pipeline.bake_preset(preset, out)
    with pytest.raises(BundleExistsError):
        BundleWriter(out)
    assert snapshot(out) == before and leftovers(out) == []


def test_forced_rebake_replaces_the_bundle(tmp_path):
    out = tmp_path / "swatch.loom"
    pipeline.bake_preset(presets.from_dict(preset_data()), out)
    (out / "stale.exr").write_bytes(b"old")
    preset = presets.from_dict(preset_data(directions=16))
    pipeline.run_job(pipeline.job_from_preset(preset, products=("visibility",)), out, force=True)
    b = bundlemod.open(out)
    assert b.manifest["directions"]["count"] == 16
    assert not (out / "stale.exr").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["swatch.loom"]


def test_check_output_refusals(tmp_path):
    with pytest.raises(InputError, match=r"must end in \.loom"):
        check_output(tmp_path / "x.bundle")
    with pytest.raises(InputError, match="does not exist"):
        check_output(tmp_path / "missing" / "x.loom")
    other = tmp_path / "photos.loom"
    other.mkdir()
    (other / "holiday.jpg").write_bytes(b"precious")
    # The first message already says that --force will not replace it either.
    with pytest.raises(InputError, match="not a Loomlight bundle; not replacing it, even with --force"):
        check_output(other)
    with pytest.raises(InputError, match="not a Loomlight bundle"):
        check_output(other, force=True)
    with pytest.raises(InputError, match="not a Loomlight bundle"):
        pipeline.bake_preset(presets.from_dict(preset_data()), other, force=True)
    assert (other / "holiday.jpg").read_bytes() == b"precious"
    a_file = tmp_path / "file.loom"
    a_file.write_text("x")
    with pytest.raises(InputError, match="not a bundle directory"):
        check_output(a_file, force=True)
    # An empty directory may be replaced when asked; the answer is absolute.
    empty = tmp_path / "empty.loom"
    empty.mkdir()
    assert check_output(empty, force=True) == empty.absolute()
    assert check_output(tmp_path / "new.loom") == (tmp_path / "new.loom").absolute()


# ------------------------------------------------------------ bad bundles
@pytest.fixture
def copy_of(baked, tmp_path):
    import shutil

    _, src = baked
    dst = tmp_path / "copy.loom"
    shutil.copytree(src, dst)
    return dst


def one_line_bundle_error(fn, *match) -> str:
    with pytest.raises(BundleError) as info:
        fn()
    msg = str(info.value)
    assert "\n" not in msg and msg.strip() == msg, msg
    for text in match:
        assert text in msg, (text, msg)
    return msg


def test_open_refuses_what_is_not_a_bundle(tmp_path, copy_of):
    one_line_bundle_error(lambda: bundlemod.open(tmp_path / "absent.loom"), "no such bundle")
    f = tmp_path / "file.loom"
    f.write_text("hello")
    one_line_bundle_error(lambda: bundlemod.open(f), "not a bundle directory")
    d = tmp_path / "empty.loom"
    d.mkdir()
    one_line_bundle_error(lambda: bundlemod.open(d), "no bundle.json")

    mf = copy_of / "bundle.json"
    good = json.loads(mf.read_text())
    mf.write_text(mf.read_text()[:100])
    one_line_bundle_error(lambda: bundlemod.open(copy_of), "bundle.json is corrupt")
    mf.write_bytes(b"\xff\xfe\x00garbage")
    one_line_bundle_error(lambda: bundlemod.open(copy_of), "bundle.json is corrupt")
    mf.write_text("[1, 2, 3]")
    one_line_bundle_error(lambda: bundlemod.open(copy_of), "not a Loomlight bundle manifest")
    mf.write_text(json.dumps(dict(good, format="something-else")))
    one_line_bundle_error(lambda: bundlemod.open(copy_of), "not a Loomlight bundle manifest")
    mf.write_text(json.dumps(dict(good, schema=99)))
    one_line_bundle_error(lambda: bundlemod.open(copy_of), "schema 99 is not supported")
    mf.write_text(json.dumps({k: v for k, v in good.items() if k != "schema"}))
    one_line_bundle_error(lambda: bundlemod.open(copy_of), "schema None")
    mf.write_text(json.dumps({k: v for k, v in good.items() if k != "tile"}))
    one_line_bundle_error(lambda: bundlemod.open(copy_of), "lacks 'tile'")
    mf.write_text(json.dumps(good))
    bundlemod.open(copy_of).verify()


def test_verify_finds_a_deleted_file(copy_of):
    (copy_of / "ellipse_1.exr").unlink()
    b = bundlemod.open(copy_of)  # opening reads the manifest only
    one_line_bundle_error(b.verify, "missing file ellipse_1.exr")
    one_line_bundle_error(lambda: b.ellipses, "missing file ellipse_1.exr")
    b.height  # the other products still read


def test_verify_finds_a_file_of_the_wrong_size(copy_of):
    write_image(str(copy_of / "height.exr"), np.zeros((5, 5), np.float32), dtype="float")
    one_line_bundle_error(bundlemod.open(copy_of).verify, "height.exr is 5×5, expected 20×12")


@pytest.mark.parametrize("cut", ["pixels", "header"])
def test_a_truncated_exr_is_a_bundle_error(copy_of, cut):
    p = copy_of / "visibility.exr"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2] if cut == "pixels" else data[:64])
    b = bundlemod.open(copy_of)
    one_line_bundle_error(lambda: b.visibility, "visibility.exr is unreadable")
    if cut == "header":  # verify reads headers only, so it sees a cut header (not cut pixels)
        one_line_bundle_error(b.verify, "visibility.exr is unreadable")


def test_an_atlas_of_the_wrong_size_is_a_bundle_error(copy_of):
    write_image(str(copy_of / "visibility.exr"), np.zeros((12, 20, 4), np.float32), dtype="float")
    # The file no longer matches the files table …
    one_line_bundle_error(lambda: bundlemod.open(copy_of).visibility, "entry 'files.visibility.exr.shape'")
    mf = copy_of / "bundle.json"
    doc = json.loads(mf.read_text())
    doc["files"]["visibility.exr"]["shape"] = [12, 20, 4]
    mf.write_text(json.dumps(doc))
    # … and with the table edited to match, it is still not an atlas of 24 tiles.
    one_line_bundle_error(lambda: bundlemod.open(copy_of).visibility, "does not hold 24 tiles")


@pytest.mark.parametrize("directions", [
    {"method": "fibonacci", "domain": "sphere", "count": "many"},  # not a count
    {"method": "fibonacci", "domain": "cube", "count": 24},  # no such domain
    {"method": "hammersley", "domain": "sphere"},  # no count
    {"method": "custom", "domain": "sphere", "vectors": [[0, 0, 1], [0, 0, 1], [0, 0, 1]]},  # no set
])
def test_a_bad_directions_entry_is_a_bundle_error(copy_of, directions):
    mf = copy_of / "bundle.json"
    good = json.loads(mf.read_text())
    vectors = good["directions"]["vectors"]
    mf.write_text(json.dumps(dict(good, directions={"vectors": vectors, **directions})))
    # Wrong types are found when the bundle is opened, a set that cannot be made when it is used.
    one_line_bundle_error(lambda: bundlemod.open(copy_of).direction_set, str(copy_of), "'directions")


def test_a_custom_direction_set_is_made_from_the_stored_vectors(copy_of):
    mf = copy_of / "bundle.json"
    good = json.loads(mf.read_text())
    mf.write_text(json.dumps(dict(good, directions={**good["directions"], "method": "custom"})))
    dset = bundlemod.open(copy_of).direction_set
    assert dset.method == "custom"
    np.testing.assert_allclose(dset.vectors, np.asarray(good["directions"]["vectors"]), rtol=0, atol=1e-15)


# ------------------------------------------------------------------ codecs
def test_every_product_is_read_by_the_codec_of_its_name(baked):
    from precompute.bundle import products

    b = bundlemod.open(baked[1])
    assert set(b.products) <= set(products.CODECS)
    for name, entry in b.products.items():
        codec = products.codec(name)
        assert codec.NAME == name
        assert b.product(name) is b.product(name)  # decoded once
        again = codec.read(b, entry)
        assert type(again) is type(b.product(name))
    assert b.visibility is b.product("visibility") and b.ellipses is b.product("shadow_ellipses")
    one_line_bundle_error(lambda: products.codec("sparkles"), "no codec for bundle product 'sparkles'")
    one_line_bundle_error(lambda: b.product("btf"), "bundle has no 'btf' product")


def test_the_writer_writes_a_product_by_name(baked, tmp_path):
    b = bundlemod.open(baked[1])
    with BundleWriter(tmp_path / "again.loom") as w:
        products = {"brdf": w.product("brdf", b.brdf, shadowing="interpolated"),
                    "illumination": w.product("illumination", [(m["light"], _Maps(m)) for m in b.illumination],
                                              view=(0, 0, 2), bounces=1, environment=(0, 0, 0))}
        path = w.commit({"tile": b.tile, "directions": b.manifest["directions"], "products": products})
    c = bundlemod.open(path)
    assert c.products["brdf"]["shadowing"] == "interpolated" and c.products["illumination"]["view"] == [0, 0, 1]
    np.testing.assert_array_equal(c.brdf.values, b.brdf.values)
    for got, want in zip(c.illumination, b.illumination):
        np.testing.assert_array_equal(got["total"], want["total"])
        np.testing.assert_array_equal(got["light"], want["light"])


class _Maps:
    """The ``direct`` and ``total`` maps of a read illumination entry, as a transport result has them."""

    def __init__(self, m):
        self.direct, self.total = m["direct"], m["total"]


def test_read_file_is_a_bundle_error_for_a_missing_file(copy_of):
    b = bundlemod.open(copy_of)
    assert b.read_file("height.exr").shape == (12, 20, 1)
    one_line_bundle_error(lambda: b.read_file("nothing.exr"), str(copy_of), "missing file nothing.exr")


# ------------------------------------------------------------------ images
def file_scanlines(path: str) -> np.ndarray:
    """The pixels as OpenImageIO reads them, first scanline first: (H,W,C) float32."""
    inp = oiio.ImageInput.open(path)
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    data = inp.read_image(0, 0, 0, spec.nchannels, "float")
    fmt = spec.format
    names = list(spec.channelnames)
    inp.close()
    return np.asarray(data).reshape(spec.height, spec.width, spec.nchannels), fmt, names


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("dtype", ["half", "float"])
def test_image_round_trip_and_orientation(tmp_path, channels, dtype):
    rng = np.random.default_rng(channels)
    a = rng.uniform(-4, 4, size=(5, 7, channels)).astype(np.float32)
    if dtype == "half":
        a = a.astype(np.float16).astype(np.float32)  # representable, so the round trip is exact
    path = str(tmp_path / f"img_{channels}_{dtype}.exr")
    names = {1: ["Y"], 3: ["R", "G", "B"], 4: ["R", "G", "B", "A"]}[channels]
    write_image(path, a, dtype=dtype, channels=names)
    back = read_image(path)
    assert back.shape == (5, 7, channels) and back.dtype == np.float32
    np.testing.assert_array_equal(back, a)
    raw, fmt, got_names = file_scanlines(path)
    assert str(fmt) == dtype and got_names == names
    # Row 0 is the bottom: the file's first scanline is the array's last row.
    np.testing.assert_array_equal(raw[0], a[-1])
    np.testing.assert_array_equal(raw[::-1], a)
    # Same data, same bytes (no time stamp in the header).
    again = str(tmp_path / "again.exr")
    write_image(again, a, dtype=dtype, channels=names)
    assert Path(again).read_bytes() == Path(path).read_bytes()


def test_two_dimensional_arrays_and_integer_files(tmp_path):
    a = np.arange(12, dtype=np.float32).reshape(3, 4) / 11.0
    p = str(tmp_path / "g.exr")
    write_image(p, a, dtype="float")
    np.testing.assert_array_equal(read_image(p)[..., 0], a)
    q = str(tmp_path / "g.png")
    write_image(q, a, dtype="uint8")
    np.testing.assert_allclose(read_image(q)[..., 0], np.round(a * 255) / 255, atol=1e-7)
    assert file_scanlines(q)[0][0, 0, 0] == pytest.approx(a[-1, 0], abs=1 / 255)


def test_reading_bad_images_is_one_line(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_image(str(tmp_path / "none.exr"))
    good = tmp_path / "good.exr"
    write_image(str(good), np.zeros((8, 8, 3), np.float32))
    bad = tmp_path / "bad.exr"
    bad.write_bytes(good.read_bytes()[:64])  # the header cut short: OpenImageIO reports several lines
    for fn in (read_image, image_info):
        with pytest.raises(InputError) as info:
            fn(str(bad))
        assert "\n" not in str(info.value) and str(bad) in str(info.value), str(info.value)


# ------------------------------------------------------------------ atlases
@pytest.mark.parametrize("n", [1, 2, 3, 5, 7, 10, 24])
def test_atlas_round_trip_and_tile_positions(n):
    h, w, c = 3, 5, 2
    stack = np.arange(n * h * w * c, dtype=np.float32).reshape(n, h, w, c)
    atlas = to_atlas(stack)
    rows, cols = bundlemod.atlas_layout(n)
    assert cols == int(np.ceil(np.sqrt(n))) and rows == int(np.ceil(n / cols))
    assert rows * cols >= n > (rows - 1) * cols
    assert atlas.shape == (rows * h, cols * w, c) and atlas.dtype == stack.dtype
    for k in range(n):
        r, q = k // cols, k % cols  # tile row k // C, column k % C, row 0 at the bottom (array row 0)
        np.testing.assert_array_equal(atlas[r * h:(r + 1) * h, q * w:(q + 1) * w], stack[k])
    # Unused slots are zero.
    used = np.zeros(atlas.shape[:2], bool)
    for k in range(n):
        r, q = divmod(k, cols)
        used[r * h:(r + 1) * h, q * w:(q + 1) * w] = True
    assert not atlas[~used].any()
    np.testing.assert_array_equal(from_atlas(atlas, n, (h, w)), stack)


def test_from_atlas_refuses_a_wrong_size():
    atlas = to_atlas(np.zeros((5, 3, 4, 1), np.float32))  # 2 rows × 3 columns of tiles
    with pytest.raises(BundleError, match="does not hold 10 tiles"):
        from_atlas(atlas, 10, (3, 4))
    with pytest.raises(BundleError):
        from_atlas(atlas, 5, (4, 3))

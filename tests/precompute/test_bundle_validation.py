"""Reading a bundle validates it: generated corruptions of real small bundles each end in one BundleError line.

Issue 10: a manifest with edited types, shapes or channel counts, a file
outside the bundle, a truncated EXR or NaN pixels must never give a
traceback or a silent success — ``bundle.open(...).<product>``, ``inspect``,
``inspect --deep`` and ``contact-sheet`` say what is wrong in one line and
exit 2. The manifest schema is written once (``precompute.bundle.schema``
and each codec's ``ENTRY``) and shown in ``docs/bundle-format.md``.
"""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from precompute import bake as pipeline, bundle as bundlemod, presets
from precompute.bundle import products, schema
from precompute.bundle.deep_check import deep_check
from precompute.cli.app import main
from precompute.core.errors import BundleError
from precompute.core.images import read_image, write_image
from precompute.geometry.tile import MeshTile
from tests.precompute.tiles import sheet

DOCS = Path(__file__).resolve().parents[2] / "docs" / "bundle-format.md"
FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


# ---------------------------------------------------------------- bundles
def heightfield_preset() -> dict:
    return {
        "schema": 1, "name": "tiny",
        "heightfield": {"generator": "weave", "resolution": [6, 10], "extent": [1.0, 0.6],
                        "weave": {"pattern": "plain", "yarn_height": 0.3}},
        "materials": [{"name": "warp", "albedo": [0.7, 0.6, 0.5], "specular": 0.1, "exponent": 25.0},
                      {"name": "weft", "albedo": [0.1, 0.2, 0.5], "lobe": "blinn-phong"}],
        "bake": {"directions": 12, "bounces": 1, "brdf_lights": 2, "brdf_views": 2, "lights": [[0.4, 0.2, 0.9]]},
    }


def mesh_bundle(out: Path, discretization: str) -> Path:
    m = sheet(4)
    tile = MeshTile(vertices=m.vertices, faces=m.faces, period=(1.0, 1.0), face_material=np.arange(m.n_faces) % 2,
                    material_names=("warp", "weft"), name="two")
    s = presets.BakeSettings().replace(directions=12, bounces=1, brdf_lights=2, brdf_views=2, btf_views=2,
                                       btf_lights=2, btf_resolution=4, shadow_regions=6)
    job = pipeline.MeshBakeJob(name=out.stem, mesh=tile, settings=s, products=("brdf", "btf"),
                               materials=[((0.7, 0.5, 0.3), 0.1, 15.0, "phong"), ((0.2, 0.3, 0.9), 0.0, 40.0,
                                                                                  "blinn-phong")],
                               discretization=discretization, resolution=8, rays=4)
    return pipeline.run_mesh_job(job, out)


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    """Kind → a freshly baked bundle (never modified)."""
    d = tmp_path_factory.mktemp("sources")
    return {
        "heightfield": pipeline.bake_preset(presets.from_dict(heightfield_preset()), d / "hf.loom"),
        "vertices": mesh_bundle(d / "vt.loom", "vertices"),
        "atlas": mesh_bundle(d / "at.loom", "atlas"),
    }


@pytest.fixture
def fresh(sources, tmp_path):
    """Kind → a copy of the source bundle that a test may corrupt."""
    def make(kind: str) -> Path:
        dst = tmp_path / f"{kind}-{len(list(tmp_path.iterdir()))}.loom"
        shutil.copytree(sources[kind], dst)
        return dst
    return make


def manifest(path: Path) -> dict:
    return json.loads((path / "bundle.json").read_text())


def write_manifest(path: Path, doc: dict) -> None:
    (path / "bundle.json").write_text(json.dumps(doc))


def draw_bundle(sources, fresh, data) -> tuple[str, Path, dict]:
    """(kind, path, manifest) of a fresh copy of a source bundle of a kind Hypothesis draws."""
    kind = data.draw(st.sampled_from(sorted(sources)))
    path = fresh(kind)
    return kind, path, manifest(path)


def one_line(fn) -> str:
    """The message of the BundleError ``fn()`` raises (one line, naming nothing but the problem)."""
    with pytest.raises(BundleError) as info:
        fn()
    msg = str(info.value)
    assert "\n" not in msg and msg == msg.strip(), msg
    return msg


def read_everything(path: Path) -> None:
    """What a user can do with a bundle through the Python API: open, verify, summary, every product."""
    b = bundlemod.open(path)
    b.verify()
    b.summary()
    for name in b.products:
        b.product(name)


def cli(capsys, *args) -> tuple[int, str, str]:
    """Exit status, stdout and stderr of ``python -m precompute ARGS`` run in this process (a traceback fails the test)."""
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


def the_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


# ------------------------------------------------------- every source is sound
@pytest.mark.parametrize("kind", ["heightfield", "vertices", "atlas"])
def test_baked_bundles_pass_every_check(sources, capsys, kind, tmp_path):
    read_everything(sources[kind])
    report = deep_check(bundlemod.open(sources[kind]))
    assert report.problems == [] and report.files == len(manifest(sources[kind])["files"]) and report.pixels > 0
    status, out, err = cli(capsys, "inspect", "--deep", sources[kind])
    assert (status, err) == (0, "") and "all finite and in range" in out
    status, _, err = cli(capsys, "contact-sheet", sources[kind], "--out", tmp_path / "s.png")
    assert status == 0, err


# ---------------------------------------------------- manifest corruptions
def schema_paths(doc: dict, mesh: bool):
    """(key path, Key) of every entry the schema describes in ``doc`` (list items by index)."""
    def walk(value, key, path):
        yield path, key
        if key.kind == "dict" and key.fields and isinstance(value, dict):
            for name, k in key.fields.items():
                if name in value:
                    yield from walk(value[name], k, path + (name,))
                elif k.required:
                    yield path + (name,), k
        if key.kind == "list" and key.item is not None and isinstance(value, list):
            for i, v in enumerate(value[:2]):
                yield from walk(v, key.item, path + (i,))

    tile = schema.MESH_TILE_KEYS if mesh else schema.TILE_KEYS
    top = schema.Key("dict", fields={**schema.MANIFEST_KEYS, "tile": schema.Key("dict", fields=tile)})
    for path, key in walk(doc, top, ()):
        if path:
            yield path, key
    for fname, meta in doc["files"].items():
        yield from walk(meta, schema.Key("dict", fields=schema.FILE_KEYS), ("files", fname))
    for name, entry in doc["products"].items():
        yield from walk(entry, schema.Key("dict", fields=products.entry_keys(name, mesh)), ("products", name))


def dotted(path) -> str:
    """``("products", "brdf", "maps", 0)`` as the reader names it: ``products.brdf.maps[0]``."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


#: Values of the wrong type for each kind of key.
WRONG = {
    "int": ["7", 2.5, [], {}, True],
    "number": ["x", [], {}, True, math.nan, math.inf],
    "bool": [0, "true", []],
    "str": [3, [], {}],
    "vector": [[1.0, 2.0], "v", [1, 2, "3"], [1, 2, math.nan]],
    "numbers": ["n", [None], {}, ["1"]],
    "ints": ["n", [None], [1.5, 2], {}],
    "vectors": [[], [[1.0, 2.0]], "v", [[1, 2, 3], [1]]],
    "strs": [[1], "s", {}],
    "dict": [[], "d", 3],
    "list": ["l", {}, 3],
    "file": ["../height.exr", "/etc/hostname", "sub/x.exr", "", 3, "not-listed.exr", "..", "C:x.exr"],
}


def wrong_values(key: schema.Key) -> list:
    out = list(WRONG.get(key.kind, []))
    if key.minimum is not None and key.kind in ("int", "number"):
        out.append(int(key.minimum) - 3)
    if key.choices:
        out.append("no-such-choice")
    if key.length is not None and key.kind in ("numbers", "ints", "strs", "list"):
        out.append([1] * 7)
    if not key.nullable:
        out.append(None)
    return out


def set_at(doc, path, value):
    for p in path[:-1]:
        doc = doc[p]
    if value is _DELETE:
        del doc[path[-1]]
    else:
        doc[path[-1]] = value


_DELETE = object()


def mutations(kind: str, doc: dict):
    """(path, new value or _DELETE) of every schema entry of ``doc``: wrong types, and missing required keys."""
    out = []
    for path, key in schema_paths(doc, kind != "heightfield"):
        if key.kind == "any":
            continue
        out += [(path, v) for v in wrong_values(key)]
        whole = len(path) == 2 and path[0] in ("products", "files")  # leaving out a whole product is allowed
        if key.required and isinstance(path[-1], str) and not whole:
            out.append((path, _DELETE))
    return out


@pytest.mark.parametrize("kind", ["heightfield", "vertices", "atlas"])
def test_every_manifest_entry_of_the_wrong_type_or_missing_is_one_bundle_error(sources, fresh, kind):
    path = fresh(kind)
    good = manifest(path)
    cases = mutations(kind, good)
    assert len(cases) > 150  # the schema reaches every product

    @FUZZ
    @given(st.sampled_from(cases))
    def check(case):
        where, value = case
        doc = copy.deepcopy(good)
        set_at(doc, where, value)
        write_manifest(path, doc)
        msg = one_line(lambda: bundlemod.open(path))
        assert msg.startswith(f"{path}: "), msg
        if where in (("format",), ("schema",)):
            return
        if value is _DELETE and where in (("tile",), ("products",)):
            assert f"lacks '{where[0]}'" in msg
            return
        assert f"bundle.json entry '{dotted(where)}" in msg, (msg, dotted(where), value)

    check()


@FUZZ
@given(data=st.data())
def test_any_edit_of_a_manifest_ends_well_or_in_one_bundle_error(sources, fresh, data):
    """Whatever a value becomes (also values of the right type), reading never raises anything but BundleError."""
    kind, path, doc = draw_bundle(sources, fresh, data)
    paths = [p for p, _ in schema_paths(doc, kind != "heightfield")]
    where = data.draw(st.sampled_from(paths))
    value = data.draw(st.one_of(
        st.none(), st.booleans(), st.integers(-3, 70000), st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=6), st.lists(st.integers(-2, 40), max_size=4),
        st.lists(st.lists(st.floats(-2, 2), min_size=3, max_size=3), min_size=1, max_size=3)))
    try:
        set_at(doc, where, value)
    except (KeyError, IndexError, TypeError):
        return
    write_manifest(path, doc)
    try:
        read_everything(path)
    except BundleError as e:
        assert "\n" not in str(e) and str(path) in str(e)


def test_unknown_products_and_json_nested_too_deep_are_bundle_errors(fresh):
    path = fresh("heightfield")
    doc = manifest(path)
    write_manifest(path, dict(doc, products={**doc["products"], "sparkles": {}}))
    assert "entry 'products.sparkles': expected a known product" in one_line(lambda: bundlemod.open(path))
    (path / "bundle.json").write_text("[" * 100000 + "]" * 100000)
    assert "bundle.json is corrupt" in one_line(lambda: bundlemod.open(path))


# --------------------------------------------------- files outside the bundle
@pytest.mark.parametrize("how", ["dotdot", "absolute", "symlink", "folder"])
def test_files_outside_the_bundle_are_refused(fresh, how, tmp_path, capsys):
    path = fresh("heightfield")
    outside = tmp_path / "outside.exr"
    shutil.copy(path / "height.exr", outside)
    doc = manifest(path)
    if how == "symlink":
        (path / "height.exr").unlink()
        os.symlink(outside, path / "height.exr")
        where = "files.height.exr"
    else:
        name = {"dotdot": "../outside.exr", "absolute": str(outside), "folder": "sub/height.exr"}[how]
        doc["files"][name] = doc["files"].pop("height.exr")
        doc["products"]["height"]["file"] = name
        write_manifest(path, doc)
        where = "files"
    msg = one_line(lambda: bundlemod.open(path).height)
    assert f"entry '{where}" in msg
    for command in (("inspect", path), ("inspect", "--deep", path), ("contact-sheet", path, "--out", tmp_path / "s.png")):
        status, _, err = cli(capsys, *command)
        assert status == 2 and the_error_line(err) == f"error: {msg}"
    assert not (tmp_path / "s.png").exists()


def test_a_symlink_inside_the_bundle_is_fine(fresh):
    path = fresh("heightfield")
    (path / "height.exr").rename(path / "h2.exr")
    os.symlink("h2.exr", path / "height.exr")
    assert bundlemod.open(path).height.shape == (6, 10)


# ------------------------------------------------------- corrupt image files
def rewrite(path: Path, name: str, array: np.ndarray, *, table: bool) -> None:
    """Replace one EXR of the bundle (and, with ``table``, its record in ``files``, so headers agree)."""
    doc = manifest(path)
    dtype = doc["files"][name]["dtype"]
    write_image(str(path / name), array, dtype=dtype)
    if table:
        doc["files"][name]["shape"] = list(array.shape)
        doc["files"][name]["channels"] = None
        write_manifest(path, doc)


CASES = {
    # name: (kind, file, product, corruption, what plain inspect sees)
    "one-channel normals": ("heightfield", "normals.exr", "normals", "channels1", True),
    "extra channel, table edited too": ("heightfield", "normals.exr", "normals", "channels4", False),
    "extra BTF channel": ("vertices", "btf.exr", "btf", "channels5", True),
    "truncated pixels": ("heightfield", "visibility.exr", "visibility", "truncate", False),
    "truncated header": ("vertices", "surface_position.exr", "surface", "header", True),
    "garbled header": ("heightfield", "normals.exr", "normals", "garble", True),
    "NaN heights": ("heightfield", "height.exr", "height", "nan", False),
    "inf radiance": ("heightfield", "light0_total.exr", "illumination", "inf", False),
    "NaN BRDF": ("atlas", "brdf.exr", "brdf", "nan", False),
    "wrong size": ("heightfield", "ellipse_0.exr", "shadow_ellipses", "size", True),
}


def corrupt(path: Path, name: str, how: str) -> None:
    p = path / name
    img = read_image(str(p))
    if how.startswith("channels"):
        c = int(how[-1])
        more = np.concatenate([img, np.ones(img.shape[:2] + (8,), np.float32)], axis=-1)
        rewrite(path, name, more[..., :c], table=how == "channels4")
    elif how == "truncate":
        data = p.read_bytes()
        p.write_bytes(data[: len(data) * 2 // 3])
    elif how == "header":
        p.write_bytes(p.read_bytes()[:40])
    elif how == "garble":  # bytes OpenImageIO's error text cannot even decode
        data = bytearray(p.read_bytes())
        data[100:140] = bytes(b ^ 0xFF for b in data[100:140])
        p.write_bytes(bytes(data))
    elif how in ("nan", "inf"):
        img[img.shape[0] // 2, 0, 0] = np.nan if how == "nan" else np.inf
        rewrite(path, name, img, table=False)
    elif how == "size":
        rewrite(path, name, img[:-1], table=False)


@pytest.mark.parametrize("case", sorted(CASES))
def test_corrupt_images_are_one_line_everywhere(fresh, tmp_path, capsys, case):
    kind, name, product, how, inspect_sees = CASES[case]
    path = fresh(kind)
    corrupt(path, name, how)
    msg = one_line(lambda: bundlemod.open(path).product(product))
    assert str(path) in msg and name in msg
    status, _, err = cli(capsys, "inspect", path)
    if inspect_sees:
        assert status == 2 and name in the_error_line(err)
    else:
        assert status == 0 and err == ""  # headers are fine; only the pixels are not
    status, out, err = cli(capsys, "inspect", "--deep", path)
    assert status == 2 and name in the_error_line(err)
    png = tmp_path / "sheet.png"
    status, _, err = cli(capsys, "contact-sheet", path, "--out", png)
    assert status == 2 and the_error_line(err) and not png.exists()


@FUZZ
@given(data=st.data())
def test_a_non_finite_pixel_in_any_file_is_found_by_deep_and_by_reading(sources, fresh, data):
    kind, path, doc = draw_bundle(sources, fresh, data)
    name = data.draw(st.sampled_from(sorted(doc["files"])))
    img = read_image(str(path / name))
    r, c, ch = (data.draw(st.integers(0, n - 1)) for n in img.shape)
    img[r, c, ch] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    rewrite(path, name, img, table=False)
    report = deep_check(bundlemod.open(path))
    assert len(report.problems) == 1 and name in report.problems[0] and "NaN or infinite" in report.problems[0]
    users = [p for p, e in doc["products"].items()
             if name in json.dumps(e) or (p == "visibility" and kind == "heightfield" and name in (
                 "height.exr", "normals.exr"))]
    for product in users:
        assert name in one_line(lambda: bundlemod.open(path).product(product))


@FUZZ
@given(st.sampled_from(["normals.exr", "material.exr", "btf.exr", "shadow_fractions_0.exr", "visibility.exr"]),
       st.floats(2.0, 60000.0))
def test_values_outside_the_documented_ranges_are_found_by_deep(sources, fresh, name, value):
    kind = "heightfield" if name in ("normals.exr", "material.exr", "visibility.exr") else "vertices"
    path = fresh(kind)
    img = read_image(str(path / name))
    img[0, 0, 0 if name in ("normals.exr", "material.exr") else -1] = value
    rewrite(path, name, img, table=False)
    problems = deep_check(bundlemod.open(path)).problems
    assert len(problems) == 1 and name in problems[0] and "expected" in problems[0], problems


# --------------------------------------------------------------- docs
def test_every_codec_schema_is_documented_as_its_table():
    doc = DOCS.read_text()
    tables = [schema.MANIFEST_KEYS, schema.TILE_KEYS, schema.MESH_TILE_KEYS, schema.FILE_KEYS]
    tables += [products.entry_keys(name, mesh) for name in products.CODECS for mesh in (False, True)]
    for keys in tables:
        assert schema.markdown_table(keys) in doc, schema.markdown_table(keys)
    for name in products.CODECS:
        assert f"Manifest entry `products.{name}`" in doc

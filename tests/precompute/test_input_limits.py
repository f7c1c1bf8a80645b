"""Inputs are bounded and checked before any work (issue 10): one line ``error: …``, exit 2, nothing written.

Each case a user can feed in (a preset nested hundreds of levels deep, odd
``--max-memory`` numbers, an OBJ sidecar with a text period, a material id of
2³¹−1, absurd PLY/OBJ counts, bad strands files, empty/huge/NaN height images,
generator parameters that overflow, a tiny extent) runs through the CLI:
most in-process through :func:`precompute.cli.app.main` (fast), a few as real
``python -m precompute`` processes. Hypothesis then generates presets and
mesh files with the invariant "exit 0 with a finite bundle, or exit 2 with
one error line and nothing written".
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from precompute import bundle as bundlemod
from precompute import presets
from precompute import tilefiles
from precompute.cli.app import main
from precompute.core import limits
from precompute.core.errors import InputError, PresetError
from precompute.core.images import read_image, write_image

REPO = Path(__file__).resolve().parents[2]
#: Bounded and repeatable in ``make test``; ``LOOMLIGHT_FUZZ_EXAMPLES=500`` explores further (random seeds).
_EXAMPLES = int(os.environ.get("LOOMLIGHT_FUZZ_EXAMPLES", "40"))
FUZZ = settings(max_examples=_EXAMPLES, deadline=None, derandomize="LOOMLIGHT_FUZZ_EXAMPLES" not in os.environ,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


# ----------------------------------------------------------------- helpers
def run_main(*argv) -> tuple:
    """``(exit status, stderr)`` of :func:`main` run in-process; argparse's SystemExit counts as a status."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
    return rc, err.getvalue()


def run_cli(*argv) -> tuple:
    """``(exit status, stderr)`` of a real ``python -m precompute ARGV`` process."""
    env = dict(os.environ)
    env.pop("LOOMLIGHT_MAX_MEMORY", None)
    p = subprocess.run([sys.executable, "-m", "precompute", *map(str, argv)], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=120)
    return p.returncode, p.stderr


def assert_refused(rc, err: str, *fragments, outputs=()) -> None:
    """Exit 2, exactly one stderr line ``error: …`` holding every fragment, no traceback, no outputs."""
    assert rc == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for f in fragments:
        assert str(f) in lines[0], (f, lines[0])
    for out in outputs:
        out = Path(out)
        assert not out.exists(), out
        assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")], list(out.parent.iterdir())


def preset_text(name="tiny", generator="sine", table="amplitude = 0.1\nperiods = [1, 1]", extent="[1.0, 1.0]",
                materials=1):
    """A small preset: a 16×16 heightfield, 8 directions, no bounces."""
    mats = "".join(f'\n[[materials]]\nname = "m{k}"\nalbedo = [0.5, 0.5, 0.5]\n' for k in range(materials))
    return textwrap.dedent(f"""\
        schema = 1
        name = "{name}"
        [heightfield]
        generator = "{generator}"
        resolution = [16, 16]
        extent = {extent}
        [heightfield.{generator}]
        """) + table + "\n" + mats + "\n[bake]\ndirections = 8\nbounces = 0\n"


def write_exr(path: Path, pixels) -> Path:
    """A one-channel float EXR of ``pixels`` (H, W)."""
    write_image(str(path), np.asarray(pixels, dtype=np.float32), dtype="float")
    return path


TRIANGLE_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0.1\nf 1 2 3\n"


def ply_text(body_faces="3 0 1 2", face_props="", comments="comment loomlight period 1 1\n", vertex_count=3,
             face_count=1) -> str:
    """An ASCII PLY triangle with overridable counts, comments and face properties."""
    return (f"ply\nformat ascii 1.0\n{comments}element vertex {vertex_count}\nproperty float x\n"
            f"property float y\nproperty float z\nelement face {face_count}\n"
            f"property list uchar int vertex_indices\n{face_props}end_header\n"
            f"0 0 0\n1 0 0\n0 1 0.1\n{body_faces}\n")


def brdf_mesh(mesh: Path, out: Path):
    """The quickest command that reads a mesh file: a tiny ``brdf --mesh``."""
    return run_main("brdf", "--mesh", mesh, "--rays", 4, "--directions", 8, "--bounces", 0, "--out", out, "--quiet")


# ----------------------------------------------------------------- presets
def test_deeply_nested_toml_is_refused_before_parsing(tmp_path):
    out = tmp_path / "deep.loom"
    for value in ("[" * 500 + "]" * 500, "{a = " * 400 + "1" + "}" * 400):
        p = tmp_path / "deep.toml"
        p.write_text(f'schema = 1\nname = "deep"\nx = {value}\n')
        rc, err = run_cli("bake", p, "--out", out, "--quiet")  # a real process: no RecursionError
        assert_refused(rc, err, str(p), f"limit of {limits.MAX_NESTING}", outputs=[out])


def test_deep_data_given_to_from_dict_is_refused():
    deep = {"schema": 1}
    node = deep
    for _ in range(limits.MAX_NESTING + 5):
        node["x"] = {}
        node = node["x"]
    with pytest.raises(PresetError, match="nested deeper"):
        presets.from_dict(deep)


def test_oversized_preset_file_is_refused(tmp_path):
    p = tmp_path / "big.toml"
    p.write_text('schema = 1\n#' + "x" * (limits.MAX_PRESET_BYTES + 1) + "\n")
    out = tmp_path / "big.loom"
    assert_refused(*run_main("bake", p, "--out", out, "--quiet"), str(p), "larger than the limit", outputs=[out])


@pytest.mark.parametrize("table", [
    # (the poplin's yarns are short: 4096 fibres per ply need a fine sampling to pass the limit)
    "[yarn]\nplies = 1000000", "[yarn]\nfibres_per_ply = 4096\nsamples_per_radius = 300", "[yarn]\nflyaways = 1e9",
    "[yarn]\nsamples_per_radius = 1e9", "[yarn]\nsamples_per_turn = 100000000",
])
def test_yarn_settings_that_would_exhaust_memory_are_refused(tmp_path, table):
    text = (REPO / "presets" / "plain-weave-cotton.toml").read_text().replace("[yarn]", table, 1)
    p = tmp_path / "yarn.toml"
    p.write_text(text)
    out = tmp_path / "yarn.ply"
    assert_refused(*run_main("model", p, "--out", out), "limit" if "4096" in table else str(p), outputs=[out])


@pytest.mark.parametrize("key, value", [("stitch_width", "1e-300"), ("stitch_width", "1e300"),
                                        ("yarn_radius", "1e-300"), ("loop_material", "2147483647")])
def test_knit_sizes_are_refused(tmp_path, key, value):
    lines = [line for line in (REPO / "presets" / "jersey-wool.toml").read_text().splitlines()
             if not line.startswith(f"{key} =")]
    p = tmp_path / "knit.toml"
    p.write_text("\n".join(lines).replace("[knit]", f"[knit]\n{key} = {value}", 1) + "\n")
    out = tmp_path / "knit.ply"
    assert_refused(*run_main("model", p, "--out", out), str(p), f"knit.{key}" if key != "loop_material" else "",
                   outputs=[out])


def test_too_many_materials_are_refused(tmp_path):
    p = tmp_path / "many.toml"
    p.write_text(preset_text(materials=limits.MAX_MATERIALS + 1))
    out = tmp_path / "many.loom"
    assert_refused(*run_main("bake", p, "--out", out, "--quiet"), str(p), f"limit of {limits.MAX_MATERIALS}",
                   outputs=[out])


@pytest.mark.parametrize("generator, table, key", [
    ("weave", "pattern = [[1, 0], [0, 1]]\nyarn_height = 1e308", "yarn_height"),
    ("corduroy", "depth = 1e200", "depth"),
    ("vgroove", "slope = 1e308", "slope"),
    ("sine", "amplitude = -1e308", "amplitude"),
    ("flat", "height = 1e300", "height"),
    ("plaid", "stitches = [1000000000, 8]", "stitches"),
])
def test_generator_parameters_that_overflow_heights_are_refused(tmp_path, generator, table, key):
    p = tmp_path / "gen.toml"
    p.write_text(preset_text(generator=generator, table=table, materials=8))
    out = tmp_path / "gen.loom"
    assert_refused(*run_main("bake", p, "--out", out, "--quiet"), str(p), f"heightfield.{generator}.{key}",
                   outputs=[out])


@pytest.mark.parametrize("line, key", [("environment = [1e308, 1e308, 1e308]", "bake.environment"),
                                       ("curvature_step = 1e308", "bake.curvature_step"),
                                       ("directions = 100000000", "bake.directions")])
def test_bake_settings_that_overflow_are_refused(tmp_path, line, key):
    p = tmp_path / "bake.toml"
    text = preset_text()
    if line.startswith("directions"):
        text = text.replace("directions = 8\n", "")
    p.write_text(text.replace("[bake]\n", f"[bake]\n{line}\n"))
    out = tmp_path / "bake.loom"
    assert_refused(*run_main("bake", p, "--out", out, "--quiet"), str(p), key, outputs=[out])


def test_tiny_and_huge_preset_extents_are_refused(tmp_path):
    for extent in ("[1e-300, 1e-300]", "[1e300, 1.0]"):
        p = tmp_path / "ext.toml"
        p.write_text(preset_text(extent=extent))
        out = tmp_path / "ext.loom"
        assert_refused(*run_main("bake", p, "--out", out, "--quiet"), str(p), "heightfield.extent", outputs=[out])


# ----------------------------------------------------------------- options
@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "-1", "0", "1e400", "1e300", "abc", ""])
def test_odd_max_memory_values_are_one_line_errors(tmp_path, value):
    p = tmp_path / "ok.toml"
    p.write_text(preset_text())
    out = tmp_path / "m.loom"
    assert_refused(*run_main("bake", p, "--out", out, "--quiet", "--max-memory", value), "--max-memory",
                   outputs=[out])


def test_max_memory_inf_in_a_real_process(tmp_path):
    p = tmp_path / "ok.toml"
    p.write_text(preset_text())
    out = tmp_path / "m.loom"
    assert_refused(*run_cli("bake", p, "--out", out, "--quiet", "--max-memory", "inf"), "--max-memory",
                   outputs=[out])


def test_odd_max_memory_in_the_environment(tmp_path, monkeypatch):
    p = tmp_path / "ok.toml"
    p.write_text(preset_text())
    out = tmp_path / "m.loom"
    monkeypatch.setenv("LOOMLIGHT_MAX_MEMORY", "inf")
    assert_refused(*run_main("bake", p, "--out", out, "--quiet"), "LOOMLIGHT_MAX_MEMORY", outputs=[out])


@pytest.mark.parametrize("flags, fragment", [
    (["--max-edge", "1e-200"], "max_edge"),      # ZeroDivisionError in the memory estimate before
    (["--max-edge", "1e-160"], "max_edge"),      # OverflowError before
    (["--resolution", "100000000", "--discretization", "atlas"], "resolution"),
    (["--rays", "100000"], "rays"),
    (["--directions", "100000000"], "directions"),
    (["--bounces", "1000000000"], "--bounces"),
    (["--exponent", "1e308"], "--exponent"),
    (["--period", "1e-300", "1e-300"], "period"),
])
def test_odd_mesh_bake_sizes_are_refused(tmp_path, flags, fragment):
    mesh = tmp_path / "tile.ply"
    mesh.write_text(ply_text())
    out = tmp_path / "b.loom"
    rc, err = run_main("brdf", "--mesh", mesh, "--rays", 4, "--directions", 8, "--bounces", 1, "--out", out,
                       "--quiet", *flags)
    assert_refused(rc, err, fragment, outputs=[out])


@pytest.mark.parametrize("extent", [("1e-300", "1e-300"), ("1e300", "1"), ("nan", "1"), ("-1", "1")])
def test_heightfield_extents_giving_nan_normals_are_refused(tmp_path, extent):
    img = write_exr(tmp_path / "h.exr", np.random.default_rng(0).random((8, 8)) * 0.1)
    out = tmp_path / "v.loom"
    rc, err = run_main("visibility", "--heightfield", img, "--extent", *extent, "--directions", 8, "--out", out,
                       "--quiet")
    assert_refused(rc, err, str(img), "extent", outputs=[out])


# ----------------------------------------------------------------- height images
@pytest.mark.parametrize("case", ["empty", "garbage", "huge", "one", "nan", "inf", "overflow", "scale"])
def test_bad_height_images_are_refused(tmp_path, case):
    path = tmp_path / f"{case}.exr"
    scale = "1"
    if case == "empty":
        path.write_bytes(b"")
    elif case == "garbage":
        path.write_bytes(b"\x76\x2f\x31\x01" + b"\xff" * 64)
    elif case == "huge":
        write_exr(path, np.zeros((2, limits.MAX_RESOLUTION + 1)))
    elif case == "one":
        write_exr(path, np.zeros((1, 1)))
    elif case in ("nan", "inf"):
        a = np.zeros((8, 8))
        a[3, 4] = np.nan if case == "nan" else np.inf
        write_exr(path, a)
    elif case == "overflow":
        write_exr(path, np.full((8, 8), 3e38))
    else:
        write_exr(path, np.full((8, 8), 0.5))
        scale = "1e300"
    out = tmp_path / "v.loom"
    rc, err = run_main("visibility", "--heightfield", path, "--extent", 1, 1, "--height-scale", scale,
                       "--directions", 8, "--out", out, "--quiet")
    assert_refused(rc, err, str(path), outputs=[out])


def test_the_memory_estimate_comes_from_the_image_header_before_the_pixels(tmp_path):
    """A truncated image whose header is intact: the budget is refused first, so its pixels were never read."""
    path = write_exr(tmp_path / "h.exr", np.random.default_rng(1).random((256, 256)))
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 4])
    out = tmp_path / "v.loom"
    rc, err = run_main("visibility", "--heightfield", path, "--extent", 1, 1, "--directions", 64, "--out", out,
                       "--quiet", "--max-memory", "0.01")
    assert_refused(rc, err, "more than the budget", outputs=[out])


# ----------------------------------------------------------------- mesh files
@pytest.mark.parametrize("sidecar, what", [
    ({"period": ["a", "b"], "materials": ["x"]}, "period"),
    ({"period": "abc", "materials": ["x"]}, "period"),
    ({"period": [1, 1], "materials": [["x"], None]}, "materials"),
    ({"period": [1, 1], "materials": ["m"] * (limits.MAX_MATERIALS + 1)}, "materials"),
    ("[" * 100000 + "]" * 100000, "JSON"),
])
def test_bad_obj_sidecars_are_refused(tmp_path, sidecar, what):
    mesh = tmp_path / "tile.obj"
    mesh.write_text(TRIANGLE_OBJ)
    (tmp_path / "tile.obj.json").write_text(sidecar if isinstance(sidecar, str) else json.dumps(sidecar))
    out = tmp_path / "b.loom"
    assert_refused(*brdf_mesh(mesh, out), str(mesh), "tile.obj.json", what, outputs=[out])


def test_obj_sidecar_with_a_text_period_in_a_real_process(tmp_path):
    mesh = tmp_path / "tile.obj"
    mesh.write_text(TRIANGLE_OBJ)
    (tmp_path / "tile.obj.json").write_text('{"period": ["a", "b"], "materials": []}')
    out = tmp_path / "b.loom"
    assert_refused(*run_cli("brdf", "--mesh", mesh, "--rays", 4, "--directions", 8, "--bounces", 0, "--out", out,
                            "--quiet"), str(mesh), "period", outputs=[out])


BIG_ID = 2**31 - 1


@pytest.mark.parametrize("name, text", [
    ("material_index.ply", ply_text(f"3 0 1 2 {BIG_ID}", "property int material_index\n")),
    ("material_float.ply", ply_text("3 0 1 2 1e30", "property float material_index\n")),
    ("material_comment.ply", ply_text(comments=f"comment loomlight period 1 1\ncomment loomlight material {BIG_ID} x\n")),
    ("usemtl.obj", f"v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl material_{BIG_ID}\nf 1 2 3\n"),
])
def test_a_material_id_of_2_31_is_refused(tmp_path, name, text):
    mesh = tmp_path / name
    mesh.write_text(text)
    if name.endswith(".obj"):
        (tmp_path / f"{name}.json").write_text('{"period": [1, 1], "materials": ["a"]}')
    out = tmp_path / "b.loom"
    assert_refused(*brdf_mesh(mesh, out), str(mesh), f"0..{limits.MAX_MATERIALS - 1}", outputs=[out])


@pytest.mark.parametrize("name, text", [
    ("vertices.ply", ply_text(vertex_count=10**14)),
    ("faces.ply", ply_text(face_count=10**14)),
    ("list.ply", ply_text("99999999999 0 1 2")),
    ("negative_list.ply", ply_text("-3 0 1 2")),
    ("index.ply", ply_text("3 0 1 1e300")),
    ("polygon.obj", "v 0 0 0\n" * 3 + "f " + "1 " * (limits.MAX_POLYGON_VERTICES + 1) + "\n"),
    ("index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999999\n"),
    ("far.obj", "v 0 0 1e300\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
])
def test_absurd_mesh_counts_and_values_are_refused(tmp_path, name, text):
    mesh = tmp_path / name
    mesh.write_text(text)
    out = tmp_path / "b.loom"
    assert_refused(*brdf_mesh(mesh, out), str(mesh), outputs=[out])


def test_binary_ply_with_a_huge_list_length_is_refused(tmp_path):
    header = ("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
              "property double z\nelement face 1\nproperty list int int vertex_indices\nend_header\n").encode()
    mesh = tmp_path / "list.ply"
    mesh.write_bytes(header + np.zeros(9).tobytes() + np.array([BIG_ID], "<i4").tobytes())
    with pytest.raises(InputError, match="list of 2147483647 values"):
        tilefiles.read_mesh(mesh)


# ----------------------------------------------------------------- strands files
STRAND = {"points": [[0, 0, 0], [1, 0, 0]], "radius": 0.1, "material": 0, "yarn": 0}


@pytest.mark.parametrize("change, fragment", [
    ({"material": BIG_ID}, "material id"),
    ({"material": -1}, "material id"),
    ({"material": 2**80, "yarn": 2**80}, "material id"),
    ({"radius": 1e308}, "radius"),
    ({"radius": -1}, "radius"),
    ({"points": [[0, 0, 1e300], [1, 0, 0]]}, "coordinates"),
    ({"points": "abc"}, r"strands\[0\]"),
])
def test_bad_strands_values_are_refused(tmp_path, change, fragment):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"period": [1, 1], "strands": [dict(STRAND, **change)]}))
    with pytest.raises(InputError, match=fragment) as exc:
        tilefiles.read_strands_json(path)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("text", [
    '{"period": [1, 1], "strands": [{"points": [[0, 0, NaN], [1, 0, 0]], "radius": 0.1, "material": 0, "yarn": 0}]}',
    '{"period": [1e400, 1], "strands": []}',
    '{"period": [1, 1], "strands": ' + "[" * 100000 + "]" * 100000 + "}",
])
def test_nan_huge_and_deep_strands_files_are_refused(tmp_path, text):
    path = tmp_path / "s.json"
    path.write_text(text)
    with pytest.raises(InputError) as exc:
        tilefiles.read_strands_json(path)
    assert str(path) in str(exc.value)


# ----------------------------------------------------------------- the limits are documented
def test_every_limit_is_stated_in_the_docs():
    """Each limit of :mod:`precompute.core.limits` has a table row ``| `NAME` | value |`` in the docs."""
    docs = (REPO / "docs" / "presets.md").read_text() + (REPO / "docs" / "tile-files.md").read_text()
    for name in (n for n in limits.__all__ if n.isupper()):
        value = getattr(limits, name)
        text = f"{value:g}" if isinstance(value, float) else str(value)
        assert f"| `{name}` | {text} |" in docs, f"{name} = {text} is not in docs/presets.md or docs/tile-files.md"


# ----------------------------------------------------------------- fuzz: presets
def finite_bundle(out: Path) -> bool:
    """The bundle at ``out`` opens and verifies, and every pixel of every file it lists is finite."""
    b = bundlemod.open(out)
    b.verify()
    return all(np.all(np.isfinite(read_image(str(out / name)))) for name in b.manifest["files"])


scalars = st.one_of(st.none(), st.booleans(), st.integers(-2**40, 2**40), st.sampled_from([2**31 - 1, -1, 0, 3]),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6))
toml_values = st.recursive(scalars.filter(lambda v: v is not None),
                           lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
                               st.sampled_from(["a", "pattern", "amplitude", "periods", "x"]), inner, max_size=3),
                           max_leaves=12)
wide_floats = st.floats(-1e7, 1e7) | st.sampled_from([1e-300, 1e300, -1e308, 0.0, 1e-7])
#: Key path → values near and beyond its limits; any key may also get random TOML (``toml_values``).
MUTATIONS = {
    ("heightfield", "resolution"): st.lists(st.integers(0, 5000), min_size=2, max_size=2),
    ("heightfield", "extent"): st.lists(wide_floats, min_size=2, max_size=2),
    ("heightfield", "generator"): st.sampled_from(["sine", "flat", "image", "x"]),
    ("heightfield", "sine", "amplitude"): wide_floats,
    ("heightfield", "sine", "periods"): st.lists(st.integers(-1, 10**7), min_size=2, max_size=2),
    ("heightfield", "flat", "height"): wide_floats,
    ("materials", 0, "exponent"): wide_floats,
    ("materials", 0, "albedo"): st.lists(wide_floats, min_size=3, max_size=3),
    ("bake", "directions"): st.integers(-1, 10**6),
    ("bake", "bounces"): st.integers(-1, 100),
    ("schema",): st.integers(0, 2),
    ("name",): st.text(max_size=8),
    ("extra",): st.integers(),
}
KEYS = sorted(MUTATIONS, key=str)


@st.composite
def preset_changes(draw):
    """Up to three (key path, value) edits of the small preset, mostly plausible, some random."""
    out = []
    for _ in range(draw(st.integers(0, 3))):
        path = draw(st.sampled_from(KEYS))
        out.append((path, draw(toml_values if draw(st.integers(0, 3)) == 0 else MUTATIONS[path])))
    return out


def toml_literal(v) -> str:
    """``v`` as TOML (inline tables and arrays)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v == float("inf") else "-inf" if v == float("-inf") else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_literal(x) for x in v if x is not None) + "]"
    return "{" + ", ".join(f"{k} = {toml_literal(x)}" for k, x in v.items() if x is not None) + "}"


def preset_document(changes) -> str:
    """The small preset with ``changes`` ((key path, value) pairs) applied, as TOML text."""
    doc = {"schema": 1, "name": "fuzz",
           "heightfield": {"generator": "sine", "resolution": [8, 8], "extent": [1.0, 1.0],
                           "sine": {"amplitude": 0.1, "periods": [1, 1]}},
           "materials": [{"name": "m", "albedo": [0.5, 0.5, 0.5]}], "bake": {"directions": 8, "bounces": 0}}
    for path, value in changes:
        node = doc
        for key in path[:-1]:
            if isinstance(node, dict):
                node = node.setdefault(key, {})
            elif isinstance(node, list) and isinstance(key, int) and key < len(node):
                node = node[key]
            else:
                node = None
                break
        if isinstance(node, dict):
            node[path[-1]] = value
    return "\n".join(f"{k} = {toml_literal(v)}" for k, v in doc.items())


@FUZZ
@given(changes=preset_changes())
def test_fuzzed_presets_give_a_finite_bundle_or_one_error_line(tmp_path_factory, changes):
    tmp = tmp_path_factory.mktemp("fuzz")
    p = tmp / "fuzz.toml"
    p.write_text(preset_document(changes))
    out = tmp / "f.loom"
    rc, err = run_main("bake", p, "--out", out, "--quiet", "--max-memory", 2)
    if rc == 0:
        assert finite_bundle(out), err
    else:
        assert_refused(rc, err, outputs=[out])


# ----------------------------------------------------------------- fuzz: mesh files
numbers = st.one_of(st.integers(-3, 2**40).map(str), st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.sampled_from(["x", "", "1e400", str(BIG_ID), "-1"]))


@st.composite
def ply_files(draw):
    """ASCII PLY text with random counts, comments and values."""
    nv = draw(st.sampled_from(["3", "0", "4", str(10**12), "-1", "x"]))
    nf = draw(st.sampled_from(["1", "0", "2", str(10**12)]))
    props = draw(st.sampled_from(["", "property int material_index\n", "property float material\n"]))
    comments = draw(st.sampled_from(["", "comment loomlight period 1 1\n", f"comment loomlight material {BIG_ID} x\n",
                                     "comment loomlight period nan x\n"]))
    verts = " ".join(draw(st.lists(numbers, min_size=0, max_size=12)))
    faces = " ".join(draw(st.lists(st.sampled_from(["3", "0", "1", "2", "255", "-2", "1e9"]) | numbers, max_size=10)))
    return (f"ply\nformat ascii 1.0\n{comments}element vertex {nv}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {nf}\nproperty list uchar int vertex_indices\n{props}end_header\n"
            f"{verts}\n{faces}\n")


@st.composite
def obj_files(draw):
    """OBJ text of random ``v``/``vt``/``vn``/``f``/``usemtl`` lines."""
    lines = []
    for _ in range(draw(st.integers(0, 8))):
        head = draw(st.sampled_from(["v", "v", "vt", "vn", "f", "f", "usemtl", "o"]))
        if head == "usemtl":
            lines.append(f"usemtl {draw(st.sampled_from(['a', 'material_3', f'material_{BIG_ID}']))}")
        elif head == "f":
            lines.append("f " + " ".join(draw(st.lists(st.sampled_from(["1", "2", "3", "-1", "0", "1/1", "2//2",
                                                                          "4/x", str(10**30)]), max_size=5))))
        else:
            lines.append(head + " " + " ".join(draw(st.lists(numbers, max_size=4))))
    return "\n".join(lines) + "\n"


@st.composite
def edited_triangles(draw):
    """A valid PLY or OBJ quad (two triangles) with up to two of its numbers replaced."""
    if draw(st.booleans()):
        text = ("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                "element face 1\nproperty list uchar int vertex_indices\nproperty int material_index\nend_header\n"
                "0 0 0\n1 0 0.1\n1 1 0\n0 1 0.1\n4 0 1 2 3 0\n")
    else:
        text = "v 0 0 0\nv 1 0 0.1\nv 1 1 0\nv 0 1 0.1\nusemtl a\nf 1 2 3 4\n"
    words = text.split(" ")
    for _ in range(draw(st.integers(0, 2))):
        k = draw(st.integers(1, len(words) - 1))
        tail = words[k][1:] if words[k][:1].isdigit() else words[k]
        words[k] = draw(numbers) + (tail if not tail[:1].isdigit() else "")
    return " ".join(words)


@FUZZ
@given(text=st.one_of(edited_triangles(), ply_files(), obj_files()))
def test_fuzzed_mesh_files_give_a_finite_bundle_or_one_error_line(tmp_path_factory, text):
    tmp = tmp_path_factory.mktemp("mesh")
    mesh = tmp / ("tile.ply" if text.startswith("ply") else "tile.obj")
    mesh.write_text(text)
    out = tmp / "m.loom"
    rc, err = run_main("brdf", "--mesh", mesh, "--period", 1, 1, "--rays", 4, "--directions", 8, "--bounces", 0,
                       "--out", out, "--quiet", "--max-memory", 2)
    if rc == 0:
        assert finite_bundle(out), err
    else:
        assert_refused(rc, err, str(mesh), outputs=[out])


@st.composite
def height_images(draw):
    """(suffix, pixels or raw bytes): small images with odd shapes, channels and values, or garbage bytes."""
    if draw(st.integers(0, 9)) == 0:  # not an image at all, or a cut-off one
        return draw(st.sampled_from([".exr", ".png"])), draw(st.binary(min_size=0, max_size=64))
    rows, cols = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    channels = draw(st.sampled_from([1, 2, 3, 4]))
    values = st.one_of(st.floats(-1e3, 1e3, width=32), st.sampled_from([0.0, np.nan, np.inf, -np.inf, 3e38]))
    pixels = np.array(draw(st.lists(values, min_size=rows * cols * channels, max_size=rows * cols * channels)),
                      dtype=np.float32).reshape(rows, cols, channels)
    suffix = draw(st.sampled_from([".exr", ".png"]))
    return suffix, pixels


@FUZZ
@given(image=height_images(), extent=st.sampled_from([("1", "1"), ("2", "0.5"), ("1e-3", "1e-3")]),
       scale=st.sampled_from(["1", "0.01", "1e5"]))
def test_fuzzed_height_images_give_a_finite_bundle_or_one_error_line(tmp_path_factory, image, extent, scale):
    tmp = tmp_path_factory.mktemp("height")
    suffix, data = image
    path = tmp / f"height{suffix}"
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        pixels = np.nan_to_num(np.clip(data, 0, 1)) if suffix == ".png" else data  # PNG stores [0, 1] only
        write_image(str(path), pixels, dtype="uint8" if suffix == ".png" else "float")
    out = tmp / "h.loom"
    rc, err = run_main("visibility", "--heightfield", path, "--extent", *extent, "--height-scale", scale,
                       "--directions", 8, "--out", out, "--quiet", "--max-memory", 2)
    if rc == 0:
        assert finite_bundle(out), err
    else:
        assert_refused(rc, err, outputs=[out])

"""The command line as users and the add-on call it: ``python -m precompute …`` in a subprocess.

Every test runs the real CLI (``sys.executable -m precompute`` from the
repository root) on tiny jobs. The contract pinned here (see
``precompute/cli.py`` and ARCHITECTURE.md, Conventions): a user error prints
exactly one line ``error: …`` on stderr, exits with status 2 and writes
nothing; a cancelled job exits with 130 and writes nothing; progress can be
read as JSON lines.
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

from precompute import bundle as bundlemod
from precompute import bake as pipeline
from precompute.core.errors import format_bytes
from tests.precompute.progress_lines import cancel_once_working

REPO = Path(__file__).resolve().parents[2]
TIMEOUT = 120


# ----------------------------------------------------------------- helpers
def run_cli(*args, timeout=TIMEOUT) -> subprocess.CompletedProcess:
    """Run ``python -m precompute ARGS`` from the repository root, capturing text output."""
    env = dict(os.environ)
    env.pop("LOOMLIGHT_MAX_MEMORY", None)  # the default budget, whatever the caller's shell says
    return subprocess.run(
        [sys.executable, "-m", "precompute", *map(str, args)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout,
    )


def preset_text(name="tiny", resolution=(16, 16), directions=16, bounces=1, extra_bake="", extra_top="",
                heightfield_extra=""):
    """A small valid preset (sine heightfield, one material) as TOML text."""
    return textwrap.dedent(f"""\
        schema = 1
        name = "{name}"
        {extra_top}
        [heightfield]
        generator = "sine"
        resolution = [{resolution[0]}, {resolution[1]}]
        extent = [1.0, 1.0]
        {heightfield_extra}

        [heightfield.sine]
        amplitude = 0.1
        periods = [1, 1]

        [[materials]]
        name = "cloth"
        albedo = [0.5, 0.45, 0.4]
        specular = 0.1
        exponent = 15.0

        [bake]
        directions = {directions}
        bounces = {bounces}
        brdf_lights = 2
        brdf_views = 2
        {extra_bake}
        """)


def write_preset(tmp_path: Path, text: str, filename="preset.toml") -> Path:
    p = tmp_path / filename
    p.write_text(text, encoding="utf-8")
    return p


def write_oiio(path: Path, array: np.ndarray, pixel_type="float") -> Path:
    """Write an (H,W,1) array with OpenImageIO directly (first array row = first scanline)."""
    a = np.ascontiguousarray(array)
    assert a.ndim == 3 and a.shape[2] == 1
    out = oiio.ImageOutput.create(str(path))
    assert out is not None, oiio.geterror()
    assert out.open(str(path), oiio.ImageSpec(a.shape[1], a.shape[0], a.shape[2], pixel_type)), out.geterror()
    assert out.write_image(a), out.geterror()
    out.close()
    return path


def heights(n=16, m=16) -> np.ndarray:
    """(n,m,1) float32 smooth periodic bumps, 0.05 scene units high."""
    y, x = np.mgrid[0:n, 0:m]
    h = 0.05 * np.sin(2 * np.pi * (x + 0.5) / m) * np.cos(2 * np.pi * (y + 0.5) / n)
    return h[..., None].astype(np.float32)


@pytest.fixture
def exr(tmp_path) -> Path:
    return write_oiio(tmp_path / "height.exr", heights())


@pytest.fixture
def png(tmp_path) -> Path:
    h = heights()
    q = np.round((h - h.min()) / (h.max() - h.min()) * 255).astype(np.uint8)
    return write_oiio(tmp_path / "height.png", q, "uint8")


def leftovers(out: Path) -> list:
    """Temporary or backup siblings a bake of ``out`` may have left next to it."""
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}."))


def snapshot(directory: Path) -> dict:
    """{file name: bytes} of a bundle directory."""
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def assert_user_error(res: subprocess.CompletedProcess, out: Path | None = None, *contains: str) -> str:
    """Exit 2, exactly one stderr line ``error: …`` (containing each of ``contains``), nothing written."""
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error:"), lines[0]
    assert res.stdout == "", res.stdout
    for text in contains:
        assert text in lines[0], (text, lines[0])
    if out is not None:
        assert not out.exists(), f"{out} was written"
        assert leftovers(out) == []
    return lines[0]


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    """One tiny bake through ``bake PRESET --out … --contact-sheet …``, shared by the read-only tests."""
    d = tmp_path_factory.mktemp("baked")
    preset = write_preset(d, preset_text())
    out = d / "tiny.loom"
    sheet = d / "sheet.png"
    res = run_cli("bake", preset, "--out", out, "--contact-sheet", sheet)
    return preset, out, sheet, res


# ------------------------------------------------------------------- bake
def test_bake_writes_a_bundle_and_prints_a_summary(baked):
    _, out, sheet, res = baked
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith(f"wrote {out}")
    assert "16×16 texels" in lines[0] and "16 directions" in lines[0]
    assert any(line.startswith("timings:") for line in lines)
    assert lines[-1] == f"wrote {sheet}"
    assert not leftovers(out)
    b = bundlemod.open(out)
    b.verify()
    assert b.name == "tiny"
    assert set(b.products) == {"height", "normals", "material", "visibility", "shadow_ellipses",
                               "curvature_ellipses", "illumination", "brdf", "scatter_regions"}
    assert b.height.shape == (16, 16)
    assert b.brdf.values.shape == (2, 2, 3)


def test_inspect_prints_text_and_json(baked):
    preset, out, _, _ = baked
    res = run_cli("inspect", out)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith(f"tiny (heightfield, schema {bundlemod.SCHEMA}) at {out}")
    assert "16×16 texels" in res.stdout and "directions: 16 over the sphere (fibonacci)" in res.stdout

    res = run_cli("inspect", out, "--json")
    assert res.returncode == 0, res.stderr
    s = json.loads(res.stdout)
    for key in ("name", "kind", "tile", "directions", "products", "provenance"):
        assert key in s, key
    assert s["name"] == "tiny" and s["kind"] == "heightfield"
    assert s["tile"] == {"resolution": [16, 16], "extent": [1.0, 1.0], "periodic": True}
    assert s["directions"]["count"] == 16 and "vectors" not in s["directions"]
    assert s["products"]["brdf"]["lights"] == 2 and s["products"]["brdf"]["views"] == 2
    assert s["products"]["visibility"]["file"] == "visibility.exr"
    prov = s["provenance"]
    assert prov["tool"] == "loomlight" and prov["preset"] == "tiny"
    assert prov["preset_file"] == str(preset.absolute())
    assert len(prov["preset_sha256"]) == 64
    assert s["bytes"] == sum(f.stat().st_size for f in out.iterdir())


def test_contact_sheet_is_a_png_of_sensible_size(baked, tmp_path):
    _, out, sheet, res = baked
    assert res.returncode == 0, res.stderr
    again = tmp_path / "again.png"
    r = run_cli("contact-sheet", out, "--out", again)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"wrote {again}"
    for path in (sheet, again):  # from `bake --contact-sheet` and from `contact-sheet`
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        inp = oiio.ImageInput.open(str(path))
        assert inp is not None, oiio.geterror()
        spec = inp.spec()
        pixels = inp.read_image(0, 0, 0, spec.nchannels, "float")
        inp.close()
        assert spec.format == oiio.TypeDesc("uint8") and spec.nchannels == 3
        # Five 160-px panels per row, at least three rows (maps, visibility, shadows, light).
        assert 400 <= spec.width <= 2000 and 400 <= spec.height <= 2000
        assert pixels.std() > 0.01  # not a blank canvas


# ------------------------------------------------------ image commands
def test_visibility_command(exr, tmp_path):
    out = tmp_path / "vis.loom"
    res = run_cli("visibility", "--heightfield", exr, "--extent", 2.0, 1.0, "--directions", 16,
                  "--no-periodic", "--out", out)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith(f"wrote {out}")
    b = bundlemod.open(out)
    b.verify()
    assert set(b.products) == {"height", "normals", "material", "visibility", "shadow_ellipses"}
    assert b.tile == {"resolution": [16, 16], "extent": [2.0, 1.0], "periodic": False}
    assert b.manifest["provenance"]["heightfield_file"] == str(exr.absolute())
    # The file's first scanline is the top of the tile: array row i is scanline H-1-i.
    np.testing.assert_array_equal(b.height, heights()[::-1, :, 0])
    assert b.visibility.hit_uv.shape == (16, 16, 16, 2)
    assert b.ellipses.center.shape == (16, 16, 2)
    assert not leftovers(out)


def test_brdf_command(png, tmp_path):
    out = tmp_path / "brdf.loom"
    res = run_cli("brdf", "--heightfield", png, "--extent", 1.0, 1.0, "--height-scale", 0.1,
                  "--directions", 16, "--lights", 2, "--views", 2, "--albedo", 0.6, 0.5, 0.4,
                  "--ks", 0.2, "--exponent", 12, "--bounces", 1, "--out", out)
    assert res.returncode == 0, res.stderr
    b = bundlemod.open(out)
    b.verify()
    assert set(b.products) == {"height", "normals", "material", "visibility", "shadow_ellipses", "brdf"}
    table = b.brdf
    assert table.lights.shape == (2, 3) and table.views.shape == (2, 3)
    assert table.values.shape == (2, 2, 3) and table.direct.shape == (2, 2, 3)
    assert table.bounces == 1
    assert np.all(np.isfinite(table.values)) and np.all(table.values >= table.direct - 1e-6)
    assert np.all(table.values > 0)
    # 8-bit heights scaled to [0, 0.1].
    assert b.height.min() == 0.0 and abs(b.height.max() - 0.1) < 1e-6
    m = b.material
    np.testing.assert_allclose(m["albedo"], np.broadcast_to([0.6, 0.5, 0.4], (16, 16, 3)), atol=1e-3)
    np.testing.assert_allclose(m["specular"], 0.2, atol=1e-3)
    assert np.all(m["exponent"] == 12)


# ---------------------------------------------------------------- progress
def test_progress_json_lines(tmp_path):
    preset = write_preset(tmp_path, preset_text(resolution=(48, 48), directions=128))
    out = tmp_path / "p.loom"
    res = run_cli("bake", preset, "--out", out, "--progress-format", "json")
    assert res.returncode == 0, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) >= 3, lines  # starting, something in between, done
    fractions = []
    for line in lines:
        msg = json.loads(line)  # every stderr line is a JSON object
        assert isinstance(msg, dict) and set(msg) == {"fraction", "message"}, line
        assert isinstance(msg["message"], str) and msg["message"]
        assert 0.0 <= msg["fraction"] <= 1.0
        fractions.append(msg["fraction"])
    assert fractions == sorted(fractions), fractions
    assert fractions[0] == 0.0 and fractions[-1] == 1.0
    assert 0.0 < fractions[1] < 1.0
    # The summary goes to stdout, not between the progress lines.
    assert res.stdout.startswith(f"wrote {out}")


def test_quiet_prints_no_progress(exr, tmp_path):
    out = tmp_path / "q.loom"
    res = run_cli("visibility", "--heightfield", exr, "--extent", 1, 1, "--directions", 16, "--quiet",
                  "--out", out)
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    assert len(res.stdout.splitlines()) == 1  # the summary line only, no timings
    assert res.stdout.startswith(f"wrote {out}")
    # Also with an explicit progress format: --quiet wins.
    out2 = tmp_path / "q2.loom"
    res = run_cli("visibility", "--heightfield", exr, "--extent", 1, 1, "--directions", 16, "--quiet",
                  "--progress-format", "json", "--out", out2)
    assert res.returncode == 0 and res.stderr == ""


# ------------------------------------------------------------- user errors
@pytest.fixture
def bad_images(tmp_path):
    garbage = tmp_path / "garbage.exr"
    garbage.write_bytes(b"\x00not an image\xff" * 64)
    h = heights()
    h_nan = h.copy()
    h_nan[3, 5, 0] = np.nan
    h_inf = h.copy()
    h_inf[7, 2, 0] = np.inf
    truncated = tmp_path / "truncated.exr"
    full = write_oiio(tmp_path / "full.exr", h).read_bytes()
    truncated.write_bytes(full[:200])  # header cut short
    return {
        "missing": tmp_path / "missing.exr",
        "garbage": garbage,
        "nan": write_oiio(tmp_path / "nan.exr", h_nan),
        "inf": write_oiio(tmp_path / "inf.exr", h_inf),
        "truncated": truncated,
        "good": write_oiio(tmp_path / "good.exr", h),
    }


@pytest.mark.parametrize("case, extra, expect", [
    ("missing", (), ("missing.exr", "no such")),
    ("garbage", (), ("garbage.exr",)),
    ("truncated", (), ("truncated.exr",)),
    ("nan", (), ("nan.exr", "NaN")),
    ("inf", (), ("inf.exr", "infinite")),
    ("good", ("--extent", 0, 1), ("extent",)),
    ("good", ("--extent", 1, -0.5), ("extent",)),
    ("good", ("--directions", 2), ("directions", "3")),
    ("good", ("--directions", 3), ("directions",)),  # a sphere set needs 4
    ("good", ("--directions", 5), ("above the base plane",)),  # 2 upper directions: no ellipses
    ("good", ("--max-memory", 0.001), ("needs about", "MiB", "--max-memory")),
    ("good", ("--height-scale", 0), ("height_scale",)),
    ("good", ("--threads", -2), ("threads",)),
    ("good", ("--threads", 0), ("threads",)),
])
def test_bad_heightfield_inputs_give_one_error_line(bad_images, tmp_path, case, extra, expect):
    out = tmp_path / "out.loom"
    args = ["visibility", "--heightfield", bad_images[case], "--directions", 16, "--extent", 1, 1]
    res = run_cli(*args, *extra, "--out", out)
    assert_user_error(res, out, *expect)


def test_bad_brdf_parameters(bad_images, tmp_path):
    out = tmp_path / "out.loom"
    base = ["brdf", "--heightfield", bad_images["good"], "--extent", 1, 1, "--directions", 16, "--out", out]
    assert_user_error(run_cli(*base, "--lights", 0), out, "--lights")
    assert_user_error(run_cli(*base, "--albedo", "nan", 0.5, 0.5), out, "--albedo")


def preset_case(tmp_path, case) -> Path:
    if case == "unknown key":
        return write_preset(tmp_path, preset_text(extra_bake="directons = 12"))
    if case == "directions string":
        return write_preset(tmp_path, preset_text().replace("directions = 16", 'directions = "many"'))
    if case == "periodic int":
        return write_preset(tmp_path, preset_text(heightfield_extra="periodic = 1"))
    if case == "syntax":
        return write_preset(tmp_path, preset_text().replace("bounces = 1", "bounces = = 1"))
    if case == "missing":
        return tmp_path / "nope.toml"
    raise AssertionError(case)


@pytest.mark.parametrize("case, expect", [
    ("unknown key", ("bake.directons", "unknown key", "did you mean 'directions'")),
    ("directions string", ("bake.directions", "integer", "many")),
    ("periodic int", ("heightfield.periodic", "expected true or false", "integer 1")),
    ("syntax", ("TOML syntax error", "line")),
    ("missing", ("nope.toml", "cannot read")),
])
def test_bad_presets_give_one_error_line(tmp_path, case, expect):
    preset = preset_case(tmp_path, case)
    out = tmp_path / "out.loom"
    line = assert_user_error(run_cli("bake", preset, "--out", out), out, *expect)
    assert str(preset) in line


def test_a_preset_with_several_problems_reports_them_all(tmp_path):
    text = preset_text(extra_top='colour = "red"', heightfield_extra="periodic = 1", extra_bake="seed = -1")
    text = text.replace("directions = 16", 'directions = "many"').replace("[16, 16]", "[16, 2]")
    preset = write_preset(tmp_path, text)
    out = tmp_path / "out.loom"
    line = assert_user_error(run_cli("bake", preset, "--out", out), out)
    assert "5 problems:" in line
    for part in ("colour: unknown key", "heightfield.periodic", "heightfield.resolution[1]",
                 "bake.directions", "bake.seed"):
        assert part in line, (part, line)


def test_memory_budget_of_a_preset_bake(tmp_path):
    preset = write_preset(tmp_path, preset_text())
    out = tmp_path / "out.loom"
    line = assert_user_error(run_cli("bake", preset, "--out", out, "--max-memory", 0.001), out,
                             "needs about", "budget of 1.0 MiB")
    assert "16×16 texels × 16 directions" in line
    # The estimate itself is stated (the specular material adds its scatter buffers).
    estimate = pipeline.estimate_memory(16, 16, 16, pipeline.PRODUCTS, 1, True)
    assert f"needs about {format_bytes(estimate)} of memory" in line


def test_output_path_errors(tmp_path, exr):
    base = ["visibility", "--heightfield", exr, "--extent", 1, 1, "--directions", 16]
    assert_user_error(run_cli(*base, "--out", tmp_path / "x.bundle"), tmp_path / "x.bundle", ".loom")
    assert_user_error(run_cli(*base, "--out", tmp_path / "no" / "x.loom"), None, "does not exist")
    assert not (tmp_path / "no").exists()


@pytest.mark.slow
def test_existing_output_is_not_replaced_without_force(baked, tmp_path, exr):
    preset, _, _, _ = baked
    out = tmp_path / "tiny.loom"
    assert run_cli("bake", preset, "--out", out, "--quiet").returncode == 0
    before = snapshot(out)
    for res in (run_cli("bake", preset, "--out", out),
                run_cli("visibility", "--heightfield", exr, "--extent", 1, 1, "--directions", 16,
                        "--out", out)):
        line = assert_user_error(res, None, "exists", "--force")
        assert str(out) in line
        assert snapshot(out) == before
        assert leftovers(out) == []


def test_force_replaces_an_existing_bundle(baked, tmp_path, exr):
    preset, _, _, _ = baked
    out = tmp_path / "tiny.loom"
    assert run_cli("bake", preset, "--out", out, "--quiet").returncode == 0
    assert bundlemod.open(out).tile["resolution"] == [16, 16]
    (out / "stale.txt").write_text("left over from before")
    res = run_cli("visibility", "--heightfield", write_oiio(tmp_path / "small.exr", heights(8, 12)),
                  "--extent", 1.5, 1, "--directions", 16, "--force", "--quiet", "--out", out)
    assert res.returncode == 0, res.stderr
    b = bundlemod.open(out)
    b.verify()
    assert b.tile["resolution"] == [8, 12] and b.tile["extent"] == [1.5, 1.0]
    assert set(b.products) == {"height", "normals", "material", "visibility", "shadow_ellipses"}
    # The old bundle is gone entirely, not merged into.
    assert sorted(p.name for p in out.iterdir()) == sorted(["bundle.json", *b.manifest["files"]])
    assert leftovers(out) == []


@pytest.mark.parametrize("args, expect", [
    (("visibility", "--heightfield", "h.exr", "--extent", "1", "1"), ("--out", "required")),
    (("bake", "p.toml", "--out", "x.loom", "--bogus"), ("--bogus",)),
    (("visibility", "--heightfield", "h.exr", "--extent", "a", "1", "--out", "x.loom"), ("--extent",)),
    (("bake",), ("PRESET",)),
    ((), ("command",)),
    (("inspect", "does-not-exist.loom"), ("no such bundle",)),
])
def test_argument_errors_are_one_line(args, expect):
    assert_user_error(run_cli(*args), None, *expect)
    assert not (REPO / "x.loom").exists()


# ------------------------------------------------------------------- cancel
def test_sigterm_cancels_and_writes_nothing(tmp_path):
    preset = write_preset(tmp_path, preset_text(resolution=(96, 96), directions=256, bounces=2))
    out = tmp_path / "big.loom"
    status, stdout, stderr = cancel_once_working(["bake", preset, "--out", out], REPO)
    assert status == 130, (status, stderr)
    assert "Traceback" not in stderr
    assert stderr.splitlines()[-1] == "cancelled; nothing written"
    for line in stderr.splitlines()[:-1]:
        json.loads(line)
    assert stdout == ""
    assert not out.exists()
    assert leftovers(out) == []


@pytest.mark.slow
def test_a_closed_pipe_is_not_an_error(tmp_path):
    """`inspect --json | head -1` must not end in a BrokenPipeError traceback."""
    bundle = tmp_path / "p.loom"
    run = run_cli("bake", write_preset(tmp_path, preset_text(resolution=(8, 8))), "--out", bundle, "--quiet")
    assert run.returncode == 0, run.stderr
    # The reader exits at once, long before Python starts writing.
    cmd = f'"{sys.executable}" -m precompute inspect "{bundle}" --json | true'
    piped = subprocess.run(cmd, shell=True, cwd=REPO, capture_output=True, text=True)
    assert "Traceback" not in piped.stderr
    assert piped.stderr == ""

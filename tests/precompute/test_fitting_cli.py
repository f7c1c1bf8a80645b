"""The ``svbrdf`` product, ``python -m precompute svbrdf`` and ``[bake] svbrdf = true`` (thesis 8, issue 12).

The CLI contract: a user error prints one line ``error: …`` on stderr, exits
2 and writes nothing.
"""

import json
import shutil

import numpy as np
import pytest

from precompute import bundle
from precompute.bake import bake_preset
from precompute.bundle import BundleWriter
from precompute.bundle.layout import from_atlas
from precompute.core.images import read_image
from precompute.presets import BakeSettings
from precompute.bundle.products import svbrdf as codec
from precompute.fitting import FitSettings, acquire, fit_svbrdf, level_errors
from tests.precompute.test_mesh_cli import leftovers, one_line_error, run_cli
from tests.precompute.tiles import GREY, heightfield_preset_text, sheet, weave_preset_text


@pytest.fixture(scope="module")
def weave(tmp_path_factory):
    """A tiny plain-weave mesh bundle (BTF 2 × 2 at 8²) baked from a preset file."""
    d = tmp_path_factory.mktemp("svbrdf")
    (d / "w.toml").write_text(weave_preset_text())
    return bake_preset(d / "w.toml", d / "w.loom")


def test_the_codec_writes_and_reads_every_level(tmp_path):
    acq = acquire(sheet(8, amplitude=0.1), GREY, 6, 5, resolution=4, supersample=2, bounces=0)
    sv = fit_svbrdf(acq, FitSettings(lobes=2))
    with BundleWriter(tmp_path / "s.loom") as w:
        entry = w.product("svbrdf", sv)
        got = codec.read(_Reader(w), entry)  # from the temporary folder, before it goes away
    assert [lv["resolution"] for lv in entry["levels"]] == [4, 2, 1]
    assert entry["tiles"] == codec.tile_names(2) and len(entry["tiles"]) == 12
    assert w.files["svbrdf_0_parameters.exr"]["dtype"] == "float" and w.files["svbrdf_0_table.exr"]["dtype"] == "half"
    for a, b in zip(sv.levels, got.levels):
        assert np.array_equal(a.rho, b.rho) and np.array_equal(a.lobes, b.lobes)
        assert np.array_equal(a.frames, b.frames)
        assert np.allclose(a.table, b.table, rtol=1e-3, atol=1e-4)  # half floats
        assert b.stats == a.stats
    assert np.allclose(got.views, sv.views) and np.allclose(got.lights, sv.lights)
    assert entry["lobes"] == 2


class _Reader:
    """The reader's file access on a writer's temporary folder (the codec needs only these)."""

    def __init__(self, writer):
        self.path = writer.tmp

    def read_file(self, name, **_):
        return read_image(str(self.path / name))

    def unpack_atlas(self, where, atlas, count, tile):
        return from_atlas(atlas, count, tuple(tile))

    def fail(self, where, expected, got):
        raise AssertionError((where, expected, got))


def test_svbrdf_of_a_mesh_bundle_end_to_end(weave, tmp_path):
    out = tmp_path / "s.loom"
    r = run_cli("svbrdf", weave, "--out", out, "--resolution", 4, "--views", 6, "--lights", 5, "--lobes", 1,
                "--threshold", 0.05, "--progress-format", "none", timeout=300)
    assert r.returncode == 0, r.stderr
    assert "SVBRDF 4² with 3 levels (21 entries), 1 lobe, 6 views × 5 lights" in r.stdout
    assert "level 2: 1x1" in r.stdout
    b = bundle.open(out)
    b.verify()
    src = bundle.open(weave)
    assert set(b.products) == set(src.products) | {"svbrdf", "svbrdf_grid"}  # + what the add-on samples
    assert np.array_equal(b.btf.images, src.btf.images)  # the input's products are kept as they were
    sv = b.svbrdf
    assert sv is b.product("svbrdf") and sv.n_lobes == 1 and sv.resolution == 4 and len(sv.levels) == 3
    assert b.manifest["provenance"]["svbrdf"]["threshold"] == 0.05
    stats = b.manifest["statistics"]["svbrdf_levels"]
    assert [s["resolution"] for s in stats] == [4, 2, 1] and all(s["rmse"] >= 0 for s in stats)
    r = run_cli("inspect", out, "--deep")
    assert r.returncode == 0 and "svbrdf" in r.stdout, r.stderr


def test_without_directions_the_bundles_btf_is_reused(weave, tmp_path):
    out = tmp_path / "r.loom"
    r = run_cli("svbrdf", weave, "--out", out, "--resolution", 8, "--quiet", timeout=300)
    assert r.returncode == 0, r.stderr
    b = bundle.open(out)
    sv, btf = b.product("svbrdf"), b.btf
    assert np.allclose(sv.views, btf.views) and np.allclose(sv.lights, btf.lights)
    errors = level_errors(sv, btf)  # the levels against the very BTF they were fitted to
    assert all(e == pytest.approx(lv.stats.rmse_fit, rel=1e-3, abs=1e-4) for e, lv in zip(errors, sv.levels))


def _without_source(src, dst):
    shutil.copytree(src, dst)
    m = json.loads((dst / "bundle.json").read_text())
    for k in ("preset", "preset_file", "preset_sha256", "mesh_file"):
        m["provenance"].pop(k, None)
    (dst / "bundle.json").write_text(json.dumps(m))
    return dst


def test_bad_inputs_are_one_line_errors_and_write_nothing(weave, tmp_path):
    hf = tmp_path / "h.toml"
    hf.write_text(heightfield_preset_text(resolution=8, directions=8))
    height = bake_preset(hf, tmp_path / "h.loom")
    corrupt = tmp_path / "c.loom"
    shutil.copytree(weave, corrupt)
    (corrupt / "bundle.json").write_text("{ not json")
    nosource = _without_source(weave, tmp_path / "n.loom")
    cases = {
        "heightfield": ([height], "heightfield bundle"),
        "corrupt": ([corrupt], "bundle.json"),
        "no source": ([nosource], "records no mesh source"),
        "missing": ([tmp_path / "nothing.loom"], "nothing.loom"),
        "0 views": ([weave, "--views", 0], "--views must be at least 1"),
        "0 lights": ([weave, "--lights", 0], "--lights must be at least 1"),
        "not a power of two": ([weave, "--resolution", 12], "power of two"),
        "threshold": ([weave, "--threshold", -1], "--threshold"),
        "lobes": ([weave, "--lobes", 3], "--lobes"),
        "budget": ([weave, "--max-memory", 0.01], "needs about"),
    }
    for name, (args, match) in cases.items():
        out = tmp_path / f"o-{name.replace(' ', '-')}.loom"
        r = run_cli("svbrdf", *args, "--out", out, "--quiet")
        one_line_error(r, out, match)
        assert leftovers(out) == []


@pytest.mark.slow  # the default 32² × 32 × 32 acquisition and fit of every level
def test_bake_flag_adds_the_product(tmp_path):
    text = weave_preset_text().replace("btf_resolution = 8\n", "btf_resolution = 8\nsvbrdf = true\n")
    (tmp_path / "s.toml").write_text(text)
    b = bundle.open(bake_preset(tmp_path / "s.toml", tmp_path / "s.loom"))
    sv = b.product("svbrdf")
    assert len(sv.levels) == 6 and sv.entries == 1365 and sv.n_lobes == 2
    assert len(sv.views) == 32 and len(sv.lights) == 32
    assert "svbrdf" in b.manifest["provenance"]["timings"]
    assert [s["resolution"] for s in b.manifest["statistics"]["svbrdf_levels"]] == [32, 16, 8, 4, 2, 1]


def test_default_bake_settings_keep_their_digest():
    assert "svbrdf" not in BakeSettings().to_dict()
    assert BakeSettings().replace(svbrdf=True).to_dict()["svbrdf"] is True


def test_a_heightfield_preset_refuses_the_flag(tmp_path):
    text = heightfield_preset_text(resolution=8, directions=8) + "svbrdf = true\n"  # [bake] is its last table
    (tmp_path / "h.toml").write_text(text)
    out = tmp_path / "h.loom"
    r = run_cli("bake", tmp_path / "h.toml", "--out", out, "--quiet")
    one_line_error(r, out, "bake.svbrdf: the SVBRDF is acquired from a mesh tile")

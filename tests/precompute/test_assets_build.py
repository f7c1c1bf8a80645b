"""Building the asset library: atomic outputs, clean failures, one-line CLI errors (the Blender worker stubbed).

The worker itself (and the real bake) run in ``tests/addon/test_asset_library.py``;
here :func:`precompute.library.build.run_worker` is replaced by a stand-in that
writes what the worker writes (or fails half-way), so every failure path is
checked quickly and without Blender.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from precompute.bake import bake_preset
from precompute.core.errors import CancelledError, InputError
from precompute.library import build as buildmod
from precompute.library import build_library, catalogs_text
from tests.precompute.cli_capture import run_main
from tests.precompute.tiles import heightfield_preset_text



@pytest.fixture
def baked(tmp_path):
    """Two tiny presets and their bundles in ``tmp/lib/bundles`` (baked locally: the worker is what is tested)."""
    (tmp_path / "lib" / "bundles").mkdir(parents=True)
    files = []
    for name in ("tiny-a", "tiny-b"):
        f = tmp_path / f"{name}.toml"
        f.write_text(heightfield_preset_text(name), encoding="utf-8")
        files.append(f)
        bake_preset(f, tmp_path / "lib" / "bundles" / f"{name}.loom")
    return files, tmp_path / "lib"


class FakeWorker:
    """Stands in for the Blender worker: records the job, writes the .blend (or fails after writing part of it)."""

    def __init__(self, fail=None):
        self.fail, self.jobs = fail, []

    def __call__(self, name, folder, params, arrays, *, what, timeout=None):
        assert name == "asset_library" and not arrays and timeout > 0
        self.jobs.append(json.loads(json.dumps(params)))
        Path(params["blend"]).write_bytes(b"BLENDER-v503 half")
        if self.fail is not None:
            raise self.fail
        Path(params["blend"]).write_bytes(b"BLENDER-v503 whole")
        if params["sheet"]:
            Path(params["sheet"]).write_bytes(b"\x89PNG")
        return {"status": "ok", "materials": [f"Loomlight {a['name']}" for a in params["assets"]]}


def listing(folder: Path) -> list:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if ".loom/" not in str(p.relative_to(folder)))


def test_the_library_is_written_with_its_catalogs_and_relative_bundles(baked, monkeypatch):
    files, lib = baked
    worker = FakeWorker()
    monkeypatch.setattr(buildmod, "run_worker", worker)
    result = build_library(files, lib, bake=False, preview_size=32, samples=2, sheet=lib.parent / "sheet.png")
    assert result.blend.read_bytes() == b"BLENDER-v503 whole"
    assert result.catalogs.read_text(encoding="utf-8") == catalogs_text()
    assert listing(lib) == ["Loomlight Cloth.blend", "blender_assets.cats.txt", "bundles", "bundles/tiny-a.loom",
                            "bundles/tiny-b.loom"]
    job = worker.jobs[0]
    assert Path(job["blend"]).parent == lib  # saved in the library folder: the relative paths stay right
    assert [a["bundle"] for a in job["assets"]] == ["bundles/tiny-a.loom", "bundles/tiny-b.loom"]
    assert {a["level"] for a in job["assets"]} == {"HEIGHTFIELD"}
    assert {a["catalog"] for a in job["assets"]} == {"Heightfield"}
    assert job["catalogs"]["Heightfield"] == job["assets"][0]["catalog_id"]
    assert [a["material"] for a in result.assets] == ["Loomlight tiny-a", "Loomlight tiny-b"]
    assert result.sheet.read_bytes() == b"\x89PNG"


@pytest.mark.parametrize("failure", [InputError("the job cannot be done"), CancelledError("cancelled"),
                                     RuntimeError("the Blender worker failed")])
def test_a_failed_worker_leaves_the_old_library_and_no_debris(baked, monkeypatch, failure):
    files, lib = baked
    monkeypatch.setattr(buildmod, "run_worker", FakeWorker())
    build_library(files, lib, bake=False)
    before = listing(lib)
    monkeypatch.setattr(buildmod, "run_worker", FakeWorker(fail=failure))
    with pytest.raises(type(failure)):
        build_library(files, lib, bake=False, scale=0.5)
    assert listing(lib) == before  # no temporary .blend, no work folder, old files untouched
    assert (lib / "Loomlight Cloth.blend").read_bytes() == b"BLENDER-v503 whole"


def test_a_missing_bundle_is_one_line_and_a_new_folder_is_removed(tmp_path, monkeypatch):
    f = tmp_path / "tiny-a.toml"
    f.write_text(heightfield_preset_text("tiny-a"), encoding="utf-8")
    monkeypatch.setattr(buildmod, "run_worker", FakeWorker())
    with pytest.raises(InputError, match=r"tiny-a: no usable bundle at .*bake it first"):
        build_library([f], tmp_path / "new-lib", bake=False)
    assert not (tmp_path / "new-lib").exists()


def test_argument_errors(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="exists and is not a folder"):
        build_library(["plain-weave"], tmp_path / "file", bake=False)
    with pytest.raises(InputError, match="does not exist"):
        build_library(["plain-weave"], tmp_path / "no" / "lib", bake=False)
    with pytest.raises(InputError, match="--preview-size"):
        build_library(["plain-weave"], tmp_path / "lib", bake=False, preview_size=8)
    with pytest.raises(InputError, match="--samples"):
        build_library(["plain-weave"], tmp_path / "lib", bake=False, samples=0)
    assert not (tmp_path / "lib").exists()


def test_the_cli_prints_one_line_exits_2_and_writes_nothing(tmp_path):
    rc, out, err = run_main("assets", "no-such-cloth", "--out-dir", tmp_path / "lib", "--no-bake")
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("error: ") and "no such preset" in err
    assert not (tmp_path / "lib").exists()
    rc, _, err = run_main("assets", "plain-weave", "--out-dir", tmp_path / "lib", "--scale", "0")
    assert rc == 2 and "--scale must be in (0, 1]" in err
    assert not (tmp_path / "lib").exists()


def test_the_cli_lists_the_materials(baked, monkeypatch):
    files, lib = baked
    monkeypatch.setattr(buildmod, "run_worker", FakeWorker())
    rc, out, err = run_main("assets", *files, "--out-dir", lib, "--no-bake", "--quiet")
    assert rc == 0 and err == ""
    lines = out.splitlines()
    assert lines[0].split()[:3] == ["Heightfield", "HEIGHTFIELD", "Loomlight"]
    assert lines[-1].startswith(f"wrote {lib / 'Loomlight Cloth.blend'}: 2 materials")


def test_the_extension_packs_a_built_library_and_none_of_its_work_files():
    """The manifest's ``paths_exclude_pattern`` as Blender's extension tool reads it (from the bpy wheel)."""
    import importlib.util
    import tomllib

    from tools import build_extension

    try:
        tool = build_extension.find_blender_ext()
    except build_extension.BuildError:
        pytest.skip("no bpy wheel (its blender_ext.py reads the patterns)")
    spec = importlib.util.spec_from_file_location("blender_ext_for_test", tool)
    ext = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ext)
    manifest = tomllib.loads((Path(build_extension.REPO) / "blender_manifest.toml").read_text(encoding="utf-8"))
    excluded = ext.PathPatternMatch(manifest["build"]["paths_exclude_pattern"]).test_path
    for packed in ("assets/", "assets/Loomlight Cloth.blend", "assets/blender_assets.cats.txt", "assets/bundles/",
                   "assets/bundles/denim-twill.loom/", "assets/bundles/denim-twill.loom/bundle.json",
                   "assets/bundles/plain-weave.loom.cache/"):
        assert not excluded(packed), packed
    for left_out in ("assets/.assets-work/", "assets/bundles/.batch-work/", "assets/Loomlight Cloth.blend1",
                     "assets/.Loomlight Cloth.blend.tmp-1-ab.blend", "out/plain-weave.loom/", "plain-weave.loom/",
                     "tests/x.loom/"):
        assert excluded(left_out), left_out


def test_a_preset_that_fails_to_bake_stops_the_library_with_its_error(baked, monkeypatch):
    from precompute.batch import Outcome

    files, lib = baked
    calls = []

    def fake_batch(presets, out_dir, **options):
        calls.append((list(presets), Path(out_dir), options))
        return [Outcome("tiny-a", status="baked", bundle=Path(out_dir) / "tiny-a.loom"),
                Outcome("tiny-b", status="failed", error="tiny-b: visibility: out of memory")]

    monkeypatch.setattr(buildmod, "run_batch", fake_batch)
    monkeypatch.setattr(buildmod, "run_worker", FakeWorker())
    with pytest.raises(InputError, match=r"1 of 2 presets did not bake, no library written; tiny-b: .*out of memory"):
        build_library(files, lib, workers=3, resume=True)
    (presets_given, out_dir, options) = calls[0]
    assert presets_given == [f.absolute() for f in files] and out_dir == lib / "bundles"
    assert options["workers"] == 3 and options["resume"] and not options["force"]
    assert not (lib / "Loomlight Cloth.blend").exists() and not (lib / ".assets-work").exists()

"""Build the linux-x64 zip, install it like a user would, enable/disable it, bake with it.

Uses ``tools/build_extension.py`` (wheels cached in ./wheels) and Blender's
own ``extensions.package_install_files`` into the session's temporary
BLENDER_USER_RESOURCES (see conftest.py).
"""

import importlib.util
import json
import os
import subprocess
import sys
import time
import tomllib
import zipfile
from pathlib import Path

import addon_utils
import bpy
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
ADDON = "bl_ext.user_default.loomlight"
OPERATOR = "loomlight.bake_heightfield"
MANIFEST = tomllib.loads((REPO / "blender_manifest.toml").read_text(encoding="utf-8"))
ZIP_NAME = f"{MANIFEST['id']}-{MANIFEST['version']}-linux_x64.zip"


def raise_error(ex):
    raise ex


@pytest.fixture(scope="module")
def build_tool():
    spec = importlib.util.spec_from_file_location("build_extension", REPO / "tools" / "build_extension.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def built_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    manifest_before = (REPO / "blender_manifest.toml").read_bytes()
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(REPO / "tools" / "build_extension.py"), "--platform", "linux-x64", "--output-dir", str(out)],
        capture_output=True, text=True, timeout=600,
    )
    print(f"zip build: {time.perf_counter() - t0:.1f} s")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == [str(out / ZIP_NAME)]
    # A one-platform build never rewrites the committed manifest's wheel list.
    assert (REPO / "blender_manifest.toml").read_bytes() == manifest_before
    return out / ZIP_NAME


@pytest.fixture(scope="module")
def installed(built_zip, state, user_resources):
    """The zip installed and enabled into user_default; uninstalled afterwards."""
    before = state.snapshot("bl_ext")
    t0 = time.perf_counter()
    result = bpy.ops.extensions.package_install_files(filepath=str(built_zip), repo="user_default", enable_on_install=True)
    print(f"install: {time.perf_counter() - t0:.1f} s")
    assert result == {'FINISHED'}
    yield before
    if ADDON in bpy.context.preferences.addons:
        addon_utils.disable(ADDON, default_set=True, handle_error=raise_error)
    repo_index = [r.module for r in bpy.context.preferences.extensions.repos].index("user_default")
    bpy.ops.extensions.package_uninstall(repo_index=repo_index, pkg_id=MANIFEST["id"])
    assert not (user_resources / "extensions" / "user_default" / MANIFEST["id"]).exists()


def test_zip_contents(built_zip, build_tool):
    names = set(zipfile.ZipFile(built_zip).namelist())
    assert {"blender_manifest.toml", "__init__.py", "addon/__init__.py", "addon/ops/jobs.py", "addon/ops/bake_heightfield.py",
            "precompute/__init__.py"} <= names
    wheels = sorted(n for n in names if n.endswith(".whl"))
    assert [w.split("/")[1].split("-")[0] + "-" + w.split("-")[2] for w in wheels] == [
        "embreex-cp311", "embreex-cp313", "xatlas-cp311", "xatlas-cp313"]
    assert all("manylinux" in w for w in wheels)
    for n in names:
        top = n.split("/")[0]
        assert top not in ("tests", "docs", "tools", ".ci", "dist", "out", "Makefile", "pytest.ini") and not top.startswith(".")
        assert "__pycache__" not in n and not n.endswith(".pyc") and not top.startswith("requirements")
        # Bundles only as the asset library's (assets/bundles/, packed where `make assets` was run).
        assert ".loom" not in n or n.startswith("assets/bundles/"), n
    # Blender's validator accepts it (the build ran it too; here it is asserted).
    tool = build_tool.find_blender_ext()
    proc = subprocess.run([sys.executable, str(tool), "validate", str(built_zip)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_installed_and_enabled(installed, user_resources, is_registered):
    assert ADDON in bpy.context.preferences.addons
    assert addon_utils.check(ADDON) == (True, True)
    assert is_registered(OPERATOR)
    assert bpy.types.LOOMLIGHT_OT_bake_heightfield.__module__ == ADDON + ".addon.ops.bake_heightfield"
    # The wheels were unpacked where Blender puts them, and that folder is on sys.path.
    site = next((user_resources / "extensions" / ".local" / "lib").glob("python3.*/site-packages"))
    assert (site / "embreex").is_dir() and any(site.glob("xatlas*.so"))
    assert str(site) in sys.path
    # The worker would see the installed copy of the backend, and these wheels.
    jobs = sys.modules[ADDON + ".addon.ops.jobs"]
    paths = jobs.backend_env()["PYTHONPATH"].split(os.pathsep)
    assert Path(paths[0]) == user_resources / "extensions" / "user_default" / "loomlight"
    assert str(site) in paths


def test_disable_enable_twice_leaves_nothing(installed, state, is_registered):
    before_install = installed
    for _ in range(2):
        addon_utils.disable(ADDON, default_set=True, handle_error=raise_error)
        assert ADDON not in bpy.context.preferences.addons
        assert not is_registered(OPERATOR)
        state.assert_same(before_install, state.snapshot("bl_ext"))
        module = addon_utils.enable(ADDON, default_set=True, handle_error=raise_error)
        assert module is not None and ADDON in bpy.context.preferences.addons
        assert is_registered(OPERATOR)
        funcs = bpy.types.IMAGE_MT_image.draw._draw_funcs
        assert sum(getattr(f, "__module__", "").startswith(ADDON) for f in funcs) == 1


def sine_image(size=16):
    image = bpy.data.images.new("sine", size, size, float_buffer=True)
    y, x = np.mgrid[0:size, 0:size] / size
    pixels = np.ones((size, size, 4), dtype=np.float32)
    pixels[..., :3] = (0.5 + 0.25 * np.sin(2 * np.pi * x) * np.cos(2 * np.pi * y))[..., None]
    image.pixels.foreach_set(pixels.ravel())
    return image


def test_bake_in_background(installed, user_resources, tmp_path):
    root = user_resources / "extensions" / "user_default" / "loomlight"
    assert (root / "precompute" / "bake" / "__init__.py").is_file()
    sine_image()
    out = tmp_path / "sine.loom"
    t0 = time.perf_counter()
    result = bpy.ops.loomlight.bake_heightfield(image="sine", output=str(out), directions=16, bounces=1)
    print(f"bake 16x16, 16 directions, 1 bounce: {time.perf_counter() - t0:.1f} s")
    assert result == {'FINISHED'}
    assert (out / "bundle.json").is_file()
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]
    manifest = importlib.import_module(ADDON + ".precompute.bundle").open(out).manifest
    assert isinstance(manifest, dict)
    assert (root / "precompute" / "__main__.py").is_file()
    jobs = sys.modules[ADDON + ".addon.ops.jobs"]
    proc = subprocess.run(jobs.backend_argv("inspect", str(out), "--json"), cwd=tmp_path, env=jobs.backend_env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert isinstance(json.loads(proc.stdout), dict)


def test_worker_bake_and_cancel(installed, user_resources, tmp_path):
    """The modal path's worker, with the installed extension's backend CLI."""
    root = user_resources / "extensions" / "user_default" / "loomlight"
    assert (root / "precompute" / "__main__.py").is_file()
    jobs = sys.modules[ADDON + ".addon.ops.jobs"]
    height_images = sys.modules[ADDON + ".addon.data.height_images"]
    job_presets = sys.modules[ADDON + ".addon.data.job_presets"]
    heights = sine_image(32)
    exr = tmp_path / "h.exr"
    height_images.write_height_exr(exr, height_images.image_heights(heights))
    preset = tmp_path / "job.toml"
    preset.write_text(job_presets.heightfield_preset_toml(
        image_file=exr, resolution=(32, 32), extent=(1.0, 1.0), periodic=True, height_scale=1.0, directions=16, bounces=1))

    out = tmp_path / "worker.loom"
    worker = jobs.Worker(jobs.backend_argv("bake", str(preset), "--out", str(out), "--progress-format", "json"),
                         cwd=tmp_path, env=jobs.backend_env())
    worker.start()
    status = worker.wait(300)
    assert status == 0, (worker.error, list(worker.tail))
    assert worker.fraction == pytest.approx(1.0) and (out / "bundle.json").is_file()

    # Cancel a bigger bake as soon as it reports progress: nothing may be written.
    big = tmp_path / "big.toml"
    big.write_text(preset.read_text().replace("directions = 16", "directions = 256").replace("bounces = 1", "bounces = 3"))
    out2 = tmp_path / "cancelled.loom"
    worker = jobs.Worker(jobs.backend_argv("bake", str(big), "--out", str(out2), "--progress-format", "json"),
                         cwd=tmp_path, env=jobs.backend_env())
    worker.start()
    # Into the work proper: a progress line past the start, while the worker still runs.
    end = time.monotonic() + 120
    while not any(isinstance(e, jobs.ProgressEvent) and e.fraction > 0 for e in worker.poll()):
        assert time.monotonic() < end and not worker.finished, ("no progress before the end", list(worker.tail))
        time.sleep(0.02)
    assert not worker.finished, "the bake finished before it could be cancelled"
    worker.cancel()
    assert worker.returncode != 0 and not worker.killed
    assert not out2.exists() and not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


def test_manifest_rewrite_touches_only_the_wheel_list(build_tool):
    text = (REPO / "blender_manifest.toml").read_text(encoding="utf-8")
    new = build_tool.replace_toml_list(text, "wheels", ["./wheels/a-1.0-cp311-cp311-win_amd64.whl"])
    before, after = tomllib.loads(text), tomllib.loads(new)
    assert after.pop("wheels") == ["./wheels/a-1.0-cp311-cp311-win_amd64.whl"]
    before.pop("wheels")
    assert after == before
    head, tail = text.split("wheels = [")[0], text.split("]\n\n[permissions]")[1]
    assert new.startswith(head) and new.endswith(tail)


def test_wheel_matching(build_tool):
    spec = build_tool.WheelSpec("embreex", "4.4.0.post1", "3.13", "linux-x64")
    assert spec.matches("embreex-4.4.0.post1-cp313-cp313-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl")
    assert not spec.matches("embreex-4.4.0.post1-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl")
    assert not spec.matches("embreex-4.4.0.post1-cp313-cp313-win_amd64.whl")
    assert not spec.matches("embreex-4.3.0-cp313-cp313-manylinux_2_28_x86_64.whl")
    mac = build_tool.WheelSpec("xatlas", "0.0.11", "3.11", "macos-arm64")
    assert mac.matches("xatlas-0.0.11-cp311-cp311-macosx_11_0_arm64.whl")
    assert not mac.matches("xatlas-0.0.11-cp311-cp311-macosx_11_0_x86_64.whl")

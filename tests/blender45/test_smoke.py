"""Blender 4.5 LTS smoke run: install the zip, register, bake, build both cloth node groups, one EEVEE render.

Blender 4.5 has no per-light shader nodes, so the cloth materials must come
up in the key-light mode; the render must show the lit cloth (not black, not
the pink of a failed shader).
"""

import subprocess
import sys
import time
import tomllib
from pathlib import Path

import bpy  # noqa: I001 - bpy first: it puts addon_utils on sys.path
import addon_utils
import numpy as np
import pytest

from tests.addon import _cloth

REPO = Path(__file__).resolve().parents[2]
MANIFEST = tomllib.loads((REPO / "blender_manifest.toml").read_text(encoding="utf-8"))
ADDON = "bl_ext.user_default." + MANIFEST["id"]


def _raise(ex):
    raise ex


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "build_extension.py"), "--platform", "linux-x64",
                           "--output-dir", str(out)], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    zip_path = Path(proc.stdout.split()[0])
    assert bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo="user_default", enable_on_install=True) == {'FINISHED'}
    assert ADDON in bpy.context.preferences.addons
    yield sys.modules[ADDON]
    addon_utils.disable(ADDON, default_set=True, handle_error=_raise)


def test_version_is_45():
    assert bpy.app.version[:2] == (4, 5)
    assert sys.version_info[:2] == (3, 11)


def test_register_unregister_twice(installed):
    for _ in range(2):
        addon_utils.disable(ADDON, default_set=True, handle_error=_raise)
        assert not hasattr(bpy.types, "LOOMLIGHT_OT_apply_material")
        addon_utils.enable(ADDON, default_set=True, handle_error=_raise)
        assert hasattr(bpy.types, "LOOMLIGHT_OT_apply_material")


def _scene(size=32):
    """Two 2×2 planes side by side under an orthographic camera and a sun."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    engines = {e.identifier for e in bpy.types.RenderSettings.bl_rna.properties['engine'].enum_items}
    scene.render.engine = 'BLENDER_EEVEE_NEXT' if 'BLENDER_EEVEE_NEXT' in engines else 'BLENDER_EEVEE'
    scene.render.resolution_x = 2 * size
    scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = 'Standard'
    scene.eevee.taa_render_samples = 1
    planes = []
    for x in (-1.0, 1.0):
        bpy.ops.mesh.primitive_plane_add(size=2, location=(x, 0.0, 0.0))
        planes.append(bpy.context.object)
    sun = _cloth.camera_and_sun(4.0, 3.0, (40.0, 0.0, 30.0))
    bpy.context.view_layer.update()
    return scene, planes, sun


def _bake(scene, preset_name, tmp_path):
    s = scene.loomlight
    preset = tmp_path / preset_name
    preset.write_text((REPO / "tests" / "blender45" / preset_name).read_text())
    s.preset_file = str(preset)
    s.output = str(tmp_path / preset.with_suffix(".loom").name)
    t0 = time.perf_counter()
    assert bpy.ops.loomlight.bake() == {'FINISHED'}
    print(f"bake {preset_name}: {time.perf_counter() - t0:.1f} s")
    assert (tmp_path / preset.with_suffix(".loom").name / "bundle.json").is_file()


def _apply_to(plane, kind='AUTO'):
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj is plane)
    bpy.context.view_layer.objects.active = plane
    assert bpy.ops.loomlight.apply_material(kind=kind) == {'FINISHED'}


def test_bake_build_groups_and_render(installed, tmp_path):
    scene, (left, right), sun = _scene()
    s = scene.loomlight
    if hasattr(s, "key_light"):
        s.key_light = sun
    # Heightfield cloth on the left plane.
    _bake(scene, "smoke.toml", tmp_path)
    _apply_to(left)
    n_groups = len(bpy.data.node_groups)
    _apply_to(left)  # idempotent
    assert len(bpy.data.node_groups) == n_groups
    _apply_to(left, 'BRDF')
    _apply_to(left)
    assert left.active_material.loomlight.kind == 'HEIGHTFIELD'
    # BTF cloth (a mesh bake) on the right plane.
    _bake(scene, "smoke-weave.toml", tmp_path)
    _apply_to(right)
    assert right.active_material.loomlight.kind == 'BTF'
    assert len(bpy.data.node_groups) > n_groups
    # One EEVEE render of both (key-light mode on 4.5).
    scene.render.filepath = str(tmp_path / "smoke.png")
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    print(f"EEVEE render: {time.perf_counter() - t0:.1f} s")
    img = bpy.data.images.load(str(tmp_path / "smoke.png"))
    px = np.array(img.pixels[:], dtype=np.float32).reshape(img.size[1], img.size[0], img.channels)[..., :3]
    w = px.shape[1] // 2
    for half, name in ((px[:, :w], "heightfield"), (px[:, w:], "BTF")):
        mean = half.reshape(-1, 3).mean(axis=0)
        assert half.max() > 0.05, f"{name} cloth renders black"
        assert not ((mean[0] > 0.8) & (mean[2] > 0.8) & (mean[1] < 0.2)), f"{name} shader failed (pink)"
        assert half.std() > 1e-3, f"{name} cloth renders flat"

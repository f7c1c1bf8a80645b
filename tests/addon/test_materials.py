"""The artist's workflow in background mode: registration, bundles, materials, bakes, Cycles."""

import json
import shutil
import time
from pathlib import Path

import bpy
import numpy as np
import pytest

from tests.addon import _cloth

OPERATORS = ("loomlight.bake", "loomlight.rebake", "loomlight.load_bundle", "loomlight.apply_material",
             "loomlight.remove_material")


@pytest.fixture(scope="module")
def tiny_bundle(source_addon, tmp_path_factory):
    return _cloth.bake_tiny(tmp_path_factory.mktemp("materials"))


@pytest.fixture
def bundle_copy(tiny_bundle, tmp_path):
    dst = tmp_path / "copy.loom"
    shutil.copytree(tiny_bundle, dst)
    return dst


def data_state():
    return {attr: sorted(i.name for i in getattr(bpy.data, attr))
            for attr in ("images", "objects", "meshes", "materials", "node_groups", "worlds")}


# -- registration --------------------------------------------------------------


def test_register_unregister_twice_leaves_nothing(source_package, state, is_registered):
    source_package.unregister()
    before = state.snapshot("loomlight")
    for _ in range(2):
        source_package.register()
        assert all(is_registered(op) for op in OPERATORS)
        assert hasattr(bpy.types.Scene, "loomlight") and hasattr(bpy.types.Material, "loomlight")
        assert "LOOMLIGHT_PT_sidebar" in dir(bpy.types) and "LOOMLIGHT_PT_material" in dir(bpy.types)
        source_package.unregister()
        assert not any(is_registered(op) for op in OPERATORS)
        state.assert_same(before, state.snapshot("loomlight"))
    source_package.register()  # the module fixture expects it registered


# -- node groups ---------------------------------------------------------------


def test_group_build_is_idempotent(tiny_bundle):
    from loomlight.addon.data import bundle_images
    from loomlight.addon.nodes import heightfield_cloth
    from loomlight.precompute import bundle

    b = bundle.open(tiny_bundle)
    images = bundle_images.heightfield_images(b)
    g1 = heightfield_cloth.build(b, images)
    n1 = len(g1.nodes)
    names = {n.name for n in g1.nodes}
    g2 = heightfield_cloth.build(b, bundle_images.heightfield_images(b))
    assert g1 == g2 and len(g2.nodes) == n1 and {n.name for n in g2.nodes} == names
    assert [t.name for t in bpy.data.node_groups] == [heightfield_cloth.group_name(b.name)]
    assert len(bundle_images.bundle_images()) == len(images), "images are loaded once"
    inputs = [s.name for s in g2.interface.items_tree if s.item_type == 'SOCKET' and s.in_out == 'INPUT']
    assert inputs[:4] == ["UV", "Tiling", "Strength", "Tint"]


def test_failed_build_removes_the_half_built_group(tiny_bundle, monkeypatch):
    from loomlight.addon.data import bundle_images
    from loomlight.addon.nodes import heightfield_cloth
    from loomlight.precompute import bundle

    b = bundle.open(tiny_bundle)
    images = bundle_images.heightfield_images(b)
    heightfield_cloth.build(b, images)

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(heightfield_cloth, "_radiance", broken)
    with pytest.raises(RuntimeError):
        heightfield_cloth.build(b, images)
    assert len(bpy.data.node_groups) == 0


# -- load / apply / remove -----------------------------------------------------


def test_load_apply_remove(tiny_bundle):
    bpy.ops.mesh.primitive_plane_add()
    plane = bpy.context.object
    assert bpy.ops.loomlight.load_bundle(filepath=str(tiny_bundle)) == {'FINISHED'}
    scene = bpy.context.scene
    assert Path(bpy.path.abspath(scene.loomlight.bundle_path)) == tiny_bundle
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    mat = plane.active_material
    assert mat.loomlight.kind == 'HEIGHTFIELD'
    expected = 'PER_LIGHT' if hasattr(bpy.types, "ShaderNodeLightAccumulation") else 'KEY_LIGHT'
    assert mat.loomlight.light_mode == expected
    targets = {n.target for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial"}
    assert targets == {'EEVEE', 'CYCLES'}
    n_images = len(bpy.data.images)
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}  # again: reused, nothing new
    assert len(bpy.data.images) == n_images and len(bpy.data.materials) == 1
    assert bpy.ops.loomlight.apply_material(kind='BRDF') == {'FINISHED'}
    assert plane.active_material.loomlight.kind == 'BRDF'
    assert bpy.ops.loomlight.remove_material() == {'FINISHED'}
    assert len(plane.data.materials) == 0
    assert len(bpy.data.materials) == 0 and len(bpy.data.node_groups) == 0
    assert not any(img.get("loomlight_file") for img in bpy.data.images)


def test_distance_blend_material(tiny_bundle):
    bpy.ops.mesh.primitive_plane_add()
    scene = bpy.context.scene
    scene.loomlight.use_lod = True
    bpy.ops.loomlight.load_bundle(filepath=str(tiny_bundle))
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    tree = bpy.context.object.active_material.node_tree
    assert any(n.bl_idname == "ShaderNodeMixShader" for n in tree.nodes)
    assert any(n.bl_idname == "ShaderNodeCameraData" for n in tree.nodes)


@pytest.mark.parametrize("damage", ["missing", "corrupt_json", "missing_exr", "not_a_bundle"])
def test_bad_bundle_is_reported_and_changes_nothing(bundle_copy, tmp_path, damage):
    path = bundle_copy
    if damage == "missing":
        path = tmp_path / "nope.loom"
    elif damage == "corrupt_json":
        (path / "bundle.json").write_text("{ not json")
    elif damage == "missing_exr":
        (path / "ellipse_0.exr").unlink()
    else:
        path = tmp_path / "plain"
        path.mkdir()
    bpy.ops.mesh.primitive_plane_add()
    before = data_state()
    with pytest.raises(RuntimeError) as info:
        bpy.ops.loomlight.load_bundle(filepath=str(path))
    assert "Traceback" not in str(info.value)
    assert bpy.context.scene.loomlight.bundle_path == ""
    assert data_state() == before


def test_apply_with_damaged_bundle_changes_nothing(bundle_copy):
    bpy.ops.mesh.primitive_plane_add()
    assert bpy.ops.loomlight.load_bundle(filepath=str(bundle_copy)) == {'FINISHED'}
    (bundle_copy / "scatter_regions.exr").write_bytes(b"garbage")
    before = data_state()
    with pytest.raises(RuntimeError, match="scatter_regions.exr"):
        bpy.ops.loomlight.apply_material()
    assert data_state() == before


def test_apply_needs_selection_and_bundle(tiny_bundle):
    with pytest.raises(RuntimeError, match="select the objects"):
        bpy.ops.loomlight.apply_material()
    bpy.ops.mesh.primitive_plane_add()
    with pytest.raises(RuntimeError, match="load or bake a bundle"):
        bpy.ops.loomlight.apply_material()


# -- bakes ---------------------------------------------------------------------


def test_bake_and_rebake_reload_images(source_addon, tmp_path):
    scene = bpy.context.scene
    s = scene.loomlight
    s.preset_file = str(_cloth.write_tiny_preset(tmp_path))
    s.output = str(tmp_path / "baked.loom")
    assert bpy.ops.loomlight.bake() == {'FINISHED'}
    out = tmp_path / "baked.loom"
    assert (out / "bundle.json").is_file() and "scatter_regions" in json.loads((out / "bundle.json").read_text())["products"]
    assert Path(bpy.path.abspath(s.bundle_path)) == out
    bpy.ops.mesh.primitive_plane_add()
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    stamps = {img.name: img["loomlight_stamp"] for img in bpy.data.images if img.get("loomlight_file")}
    s.use_preset_settings = False
    s.bounces = 1
    s.directions = 40
    s.resolution = 16
    assert bpy.ops.loomlight.rebake(use_panel_settings=True) == {'FINISHED'}
    manifest = json.loads((out / "bundle.json").read_text())
    assert manifest["parameters"]["bounces"] == 1
    new = {img.name: img["loomlight_stamp"] for img in bpy.data.images if img.get("loomlight_file")}
    assert new.keys() == stamps.keys() and all(new[k] != stamps[k] for k in new), "images reloaded"
    assert len(bpy.data.materials) == 1


def test_failed_bake_leaves_nothing(source_addon, tmp_path):
    s = bpy.context.scene.loomlight
    bad = tmp_path / "bad.toml"
    bad.write_text(_cloth.TINY_PRESET.replace("bounces = 2", "bounces = -1"))
    s.preset_file = str(bad)
    s.output = str(tmp_path / "bad.loom")
    before = data_state()
    with pytest.raises(RuntimeError, match="bounces"):
        bpy.ops.loomlight.bake()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]
    assert data_state() == before and s.bundle_path == ""


def test_tile_object_source_is_reported(source_addon, tmp_path):
    s = bpy.context.scene.loomlight
    s.source = 'TILE_OBJECT'
    s.output = str(tmp_path / "tile.loom")
    with pytest.raises(RuntimeError, match="tile object"):
        bpy.ops.loomlight.bake()
    assert not (tmp_path / "tile.loom").exists()


def test_cancelled_bake_leaves_no_bundle(source_addon, tmp_path):
    """The worker the modal operator runs, cancelled after its first progress line."""
    from loomlight.addon.ops import bake, jobs

    s = bpy.context.scene.loomlight
    preset = tmp_path / "big.toml"
    preset.write_text(_cloth.TINY_PRESET.replace("[16, 16]", "[96, 96]").replace("directions = 48", "directions = 256"))
    s.preset_file = str(preset)
    out = tmp_path / "cancelled.loom"
    job = bake.bake_job(s, out, force=False)
    worker = jobs.Worker(jobs.backend_argv(*job.cli_args), cwd=job.workdir, env=jobs.backend_env())
    worker.start()
    deadline = time.monotonic() + 60
    while not any(isinstance(e, jobs.ProgressEvent) for e in worker.poll()):
        assert time.monotonic() < deadline and worker.returncode is None, list(worker.tail)
        time.sleep(0.05)
    worker.cancel()
    job.cleanup(killed_pid=worker.pid if worker.killed else None)
    assert worker.returncode != 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.toml"]
    assert not job.workdir.exists()


# -- Cycles --------------------------------------------------------------------


def test_cycles_renders_the_material(tiny_bundle, tmp_path):
    from loomlight.addon.nodes import materials
    from loomlight.precompute import bundle

    plane, sun = _cloth.plane_scene(16, engine='CYCLES')
    scene = bpy.context.scene
    b = bundle.open(tiny_bundle)
    plane.data.materials.append(materials.build_heightfield_material(b, scene, use_lod=True))
    pixels = _cloth.render_png(tmp_path / "cycles.png")
    assert np.isfinite(pixels).all() and pixels.mean() > 0.05, "the key light lights the cloth in Cycles"


# -- panels --------------------------------------------------------------------


class _FakeLayout:
    """Stands in for UILayout: records the properties drawn (panels cannot draw headless)."""

    def __init__(self, log):
        self.log = log
        self.enabled = True

    def _sub(self, *args, **kwargs):
        return _FakeLayout(self.log)

    box = row = column = _sub

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, name
        self.log.append(name)

    def label(self, **kwargs):
        self.log.append(kwargs.get("text", ""))

    def operator(self, idname, **kwargs):
        from tests.addon.conftest import operator_registered

        assert operator_registered(idname), idname
        self.log.append(idname)
        return type("Props", (), {})()

    def separator(self):
        pass


def test_panel_draws_every_setting_and_the_mode(tiny_bundle):
    from loomlight.addon.ui import panels

    bpy.ops.mesh.primitive_plane_add()
    bpy.ops.loomlight.load_bundle(filepath=str(tiny_bundle))
    bpy.ops.loomlight.apply_material()
    log = []
    panels.draw_settings(_FakeLayout(log), bpy.context)
    for name in ("preset", "use_real_scale", "key_light", "bundle_path", "directions", "bounces", "btf_directions",
                 "loomlight.bake", "loomlight.apply_material", "loomlight.remove_material"):
        assert name in log
    assert any(text.startswith("EEVEE") for text in log), "the light mode is shown"


@pytest.mark.slow
def test_heightfield_brdf_level_casts_opaque_shadows_as_its_transparent_ones(tiny_bundle, tmp_path):
    """The heightfield's BRDF level is opaque, so it skips EEVEE's transparent-shadow evaluation (issue 16:
    0.4× a Principled BSDF's render time with 4 lights); the shadow it casts must be the same."""
    from loomlight.addon.nodes import materials
    from loomlight.precompute import bundle

    scene = bpy.context.scene
    _cloth.plane_scene(24, sun_rotation=(30.0, 0.0, 0.0), strength=3.0)
    caster = bpy.context.object
    caster.scale = (0.4, 0.4, 1.0)
    caster.location.z = 0.5
    bpy.ops.mesh.primitive_plane_add(size=4)  # the ground the shadow falls on
    ground = bpy.context.object
    ground.data.materials.append(bpy.data.materials.new("ground"))
    mat = materials.build_brdf_material(bundle.open(tiny_bundle), scene)
    caster.data.materials.append(mat)
    assert mat.use_transparent_shadow is False
    opaque = _cloth.render_png(tmp_path / "opaque.png")
    mat.use_transparent_shadow = True
    transparent = _cloth.render_png(tmp_path / "transparent.png")
    caster.visible_shadow = False
    unshadowed = _cloth.render_png(tmp_path / "none.png")
    assert (np.abs(unshadowed - opaque).max(axis=-1) > 0.05).mean() > 0.02, "the shadow should be in the picture"
    assert np.abs(opaque - transparent).max() <= 1.0 / 255.0 + 1e-6

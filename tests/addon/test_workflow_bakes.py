"""The bake side of the artist's workflow (issue 17): rebake, honest bake settings, moved bundles, key light.

Each test failed on the code before the issue: a rebake of a bake made with
*Preset Settings* off, panel counts the bake ignored, moved bundles rendering
pink, a bake_heightfield bundle apply_material could not find, hidden and
deleted key lights, a mesh without UVs, object-linked slots.
"""

import json
import os
import shutil
import tomllib
from pathlib import Path

import bpy
import numpy as np
import pytest

from tests.addon import _cloth
from tests.precompute.tiles import weave_preset_text


def resolved(path: str) -> Path:
    """A stored path (``//…``) as a normalized absolute path."""
    return Path(os.path.normpath(bpy.path.abspath(path)))


def manifest(path: Path) -> dict:
    return json.loads((Path(path) / "bundle.json").read_text())


def plane(name="Cloth"):
    bpy.ops.mesh.primitive_plane_add()
    obj = bpy.context.view_layer.objects.active
    obj.name = name
    return obj


def select_only(*objects):
    for o in bpy.context.scene.objects:
        o.select_set(False)
    for o in objects:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objects[0]


def cloth_group(mat):
    return next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup" and "Key Color" in n.inputs)


def bundle_images():
    return sorted(img.name for img in bpy.data.images if img.get("loomlight_file"))


# -- 4. rebake ---------------------------------------------------------------------


def test_rebake_of_a_bake_without_preset_settings(source_addon, tmp_path):
    """The job preset was temporary and the user's preset is gone: the copy stored in the bundle bakes."""
    s = bpy.context.scene.loomlight
    preset = _cloth.write_tiny_preset(tmp_path)
    s.preset_file = str(preset)
    s.use_preset_settings = False
    s.directions, s.bounces, s.resolution, s.scatter_regions = 16, 1, 8, 4
    out = tmp_path / "panel.loom"
    s.output = str(out)
    assert bpy.ops.loomlight.bake() == {'FINISHED'}
    assert (out / "source" / "preset.toml").is_file()
    preset.unlink()
    s.preset_file = ""
    s.directions = 24  # not used: the rebake bakes what was baked
    assert bpy.ops.loomlight.rebake() == {'FINISHED'}
    m = manifest(out)
    assert m["directions"]["count"] == 16 and m["tile"]["resolution"] == [8, 8]
    assert len(m["products"]["scatter_regions"]["centres"]) == 4
    assert (out / "source" / "preset.toml").is_file(), "the rebaked bundle keeps its source"
    # With the panel's settings, the stored preset is baked with the panel's counts.
    assert bpy.ops.loomlight.rebake(use_panel_settings=True) == {'FINISHED'}
    assert manifest(out)["directions"]["count"] == 24


def test_rebake_falls_back_to_the_bundled_preset(source_addon, tmp_path):
    """A bundle without a stored source whose preset file is gone rebakes its bundled preset by name."""
    from loomlight.addon.ops import bake
    from loomlight.precompute import bundle as bundlemod
    from loomlight.precompute.core.errors import InputError

    out = _cloth.bake_tiny(tmp_path)
    b = bundlemod.open(out)
    b.manifest["provenance"]["preset"] = "vgroove"
    b.manifest["provenance"]["preset_file"] = str(tmp_path / "loomlight-job-x" / "vgroove.toml")
    workdir = tmp_path / "work"
    workdir.mkdir()
    assert bake.rebake_preset(b, workdir).name == "vgroove.toml"
    b.manifest["provenance"]["preset"] = "no-such-preset"
    with pytest.raises(InputError, match="bake it again from a preset"):
        bake.rebake_preset(b, workdir)


# -- 5. panel settings reach the bake --------------------------------------------------


def test_panel_counts_reach_a_mesh_bake(source_addon, tmp_path):
    s = bpy.context.scene.loomlight
    preset = tmp_path / "mesh.toml"
    preset.write_text(weave_preset_text("mesh-weave", directions=16))
    s.preset_file = str(preset)
    s.use_preset_settings = False
    s.directions, s.bounces, s.btf_directions, s.btf_resolution, s.shadow_regions = 16, 1, 3, 8, 4
    s.output = str(tmp_path / "mesh.loom")
    assert bpy.ops.loomlight.bake() == {'FINISHED'}
    btf = manifest(tmp_path / "mesh.loom")["products"]["btf"]
    assert len(btf["lights"]) == 3 and len(btf["views"]) == 3


def test_panel_defaults_and_tile_object_field(source_addon):
    from loomlight.addon.data import job_presets

    s = bpy.context.scene.loomlight
    assert s.preset == "plain-weave", "the documented default preset"
    assert bpy.ops.loomlight.add_weave(preset="plain-weave-cotton", sides=4) == {'FINISHED'}
    mesh = next(o for o in bpy.context.scene.objects if o.type == 'MESH' and o.get("loomlight_period") is not None)
    empty = mesh.parent
    assert empty is not None and empty.type == 'EMPTY'
    assert job_presets.tile_mesh_object(empty) == mesh, "the tile's empty bakes its mesh child"
    lonely = bpy.data.objects.new("Lonely", None)
    bpy.context.scene.collection.objects.link(lonely)
    from loomlight.addon.data import settings  # the field's poll: what the UI offers
    assert settings.is_tile_object(s, empty) and settings.is_tile_object(s, mesh)
    assert not settings.is_tile_object(s, lonely)


# -- 6. moved bundles ---------------------------------------------------------------


@pytest.fixture
def saved_cloth(source_addon, tmp_path):
    """A saved .blend whose plane wears the material of ``bundles/tiny-weave.loom`` beside it."""
    folder = tmp_path / "project"
    (folder / "bundles").mkdir(parents=True)
    bundle = _cloth.bake_tiny(folder / "bundles")
    blend = folder / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    obj = plane()
    select_only(obj)
    assert bpy.ops.loomlight.load_bundle(filepath=str(bundle)) == {'FINISHED'}
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    images = bundle_images()
    bpy.ops.wm.save_mainfile()
    return blend, bundle, images


def test_moved_bundle_is_found_next_to_the_blend(saved_cloth):
    blend, bundle, images = saved_cloth
    moved = blend.parent / bundle.name
    shutil.move(str(bundle), str(moved))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    mat = bpy.data.objects["Cloth"].active_material
    assert resolved(mat.loomlight.bundle_path) == moved
    assert bundle_images() == images, "repaired in place: no *.001 copies"
    for img in bpy.data.images:
        if img.get("loomlight_file") and img.packed_file is None:
            assert resolved(img.filepath).is_file() and img.size[0] > 0, img.name
    assert resolved(bpy.context.scene.loomlight.bundle_path) == moved


def test_moved_bundle_is_reported_then_repaired_by_loading_it(saved_cloth, tmp_path, capfd):
    blend, bundle, images = saved_cloth
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    moved = elsewhere / bundle.name
    shutil.move(str(bundle), str(moved))
    capfd.readouterr()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if "not found" in line and bundle.name in line]
    assert len(lines) == 1, err
    # The search path finds it too (checked without reopening).
    from loomlight.addon.data import relocate
    assert [m.path.name for m in relocate.missing_bundles()] == [bundle.name]
    obj = bpy.data.objects["Cloth"]
    select_only(obj)
    assert bpy.ops.loomlight.load_bundle(filepath=str(moved)) == {'FINISHED'}
    assert resolved(obj.active_material.loomlight.bundle_path) == moved
    assert bundle_images() == images, "no *.001 copies, no broken images left"
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    assert bundle_images() == images
    assert relocate.missing_bundles() == []


def test_search_path_finds_a_moved_bundle(saved_cloth, tmp_path):
    from loomlight.addon.data import relocate

    blend, bundle, _ = saved_cloth
    library = tmp_path / "library"
    library.mkdir()
    shutil.move(str(bundle), str(library / bundle.name))
    bpy.context.scene.loomlight.bundle_search_path = f"{tmp_path / 'nothing'};{library}"
    found, still = relocate.relocate_missing(bpy.context.scene)
    assert (found, still) == (1, [])
    mat = bpy.data.objects["Cloth"].active_material
    assert resolved(mat.loomlight.bundle_path) == library / bundle.name


# -- 8. small operator gaps ---------------------------------------------------------


def height_image(name="denim.png", n=16):
    img = bpy.data.images.new(name, n, n, float_buffer=True)
    x = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    h = 0.5 + 0.5 * np.sin(x)[None, :] * np.cos(x)[:, None]
    px = np.ones((n, n, 4), dtype=np.float32)
    px[..., 0] = px[..., 1] = px[..., 2] = h
    img.pixels.foreach_set(px.ravel())
    return img


def test_bake_heightfield_then_apply_material(source_addon, tmp_path):
    from loomlight.addon.ops import bake_heightfield

    image = height_image()
    out = tmp_path / "denim.loom"
    assert bpy.ops.loomlight.bake_heightfield(image=image.name, output=str(out), directions=16, bounces=1,
                                              extent=(2.0, 1.0)) == {'FINISHED'}
    s = bpy.context.scene.loomlight
    assert resolved(s.bundle_path) == out
    m = manifest(out)
    assert m["name"] == "denim", "named after the image"
    heights = np.asarray(bake_heightfield.image_heights(image))
    expected = bake_heightfield.AUTO_RELIEF * 1.0 / float(heights.max() - heights.min())
    source = tomllib.loads((out / "source" / "preset.toml").read_text())
    assert source["heightfield"]["image"]["height_scale"] == pytest.approx(expected, rel=1e-6)
    select_only(plane())
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    assert "denim" in bpy.context.view_layer.objects.active.active_material.name
    assert (out / "source" / "preset.toml").is_file()
    assert bpy.ops.loomlight.rebake() == {'FINISHED'}, "the heightfield bundle rebakes from its stored image"


def test_apply_to_a_mesh_without_uvs_warns(source_addon, tmp_path, capfd):
    bundle = _cloth.bake_tiny(tmp_path)
    obj = plane()
    obj.data.uv_layers.remove(obj.data.uv_layers[0])
    select_only(obj)
    assert bpy.ops.loomlight.load_bundle(filepath=str(bundle)) == {'FINISHED'}
    capfd.readouterr()
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    out = capfd.readouterr()
    assert "UV" in out.out + out.err and "Cloth" in out.out + out.err
    bpy.ops.curve.primitive_bezier_curve_add()
    curve = bpy.context.view_layer.objects.active
    curve.name = "Hem"
    select_only(curve)
    capfd.readouterr()
    bpy.ops.loomlight.apply_material()
    out = capfd.readouterr()
    assert "UV" in out.out + out.err and "Hem" in out.out + out.err, "a curve has no UV map to tile along"


def test_remove_material_from_object_linked_slots(source_addon, tmp_path):
    bundle = _cloth.bake_tiny(tmp_path)
    obj = plane()
    select_only(obj)
    assert bpy.ops.loomlight.load_bundle(filepath=str(bundle)) == {'FINISHED'}
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    mat = obj.active_material
    obj.material_slots[0].link = 'OBJECT'
    obj.material_slots[0].material = mat
    obj.data.materials[0] = None
    assert bpy.ops.loomlight.remove_material() == {'FINISHED'}
    assert obj.material_slots[0].material is None


# -- 9. the Cycles key light ---------------------------------------------------------


def light(name, kind, energy, location=(0.0, 0.0, 3.0)):
    data = bpy.data.lights.new(name, kind)
    data.energy = energy
    obj = bpy.data.objects.new(name, data)
    obj.location = location
    bpy.context.scene.collection.objects.link(obj)
    return obj


def evaluate():
    scene = bpy.context.scene
    scene.frame_set(scene.frame_current)


def test_key_light_follows_visibility(source_addon, tmp_path):
    from loomlight.addon.nodes import light_drivers

    bundle = _cloth.bake_tiny(tmp_path)
    dim = light("Dim Sun", 'SUN', 1.0)
    bright = light("Bright Sun", 'SUN', 5.0)
    bright.hide_render = True
    scene = bpy.context.scene
    assert light_drivers.default_key_light(scene) == dim, "the strongest light that renders"
    bright.hide_render = False
    assert light_drivers.default_key_light(scene) == bright
    obj = plane()
    select_only(obj)
    assert bpy.ops.loomlight.load_bundle(filepath=str(bundle)) == {'FINISHED'}
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    mat = obj.active_material
    node = cloth_group(mat)
    evaluate()
    assert tuple(node.inputs["Key Color"].default_value)[:3] == pytest.approx((5.0, 5.0, 5.0))
    # A sun's Key Position is far along its axis, not at the sun object (the dark spot).
    assert np.linalg.norm(np.array(node.inputs["Key Position"].default_value) - np.array(bright.location)) > 1e5
    bright.hide_render = True
    evaluate()
    assert tuple(node.inputs["Key Color"].default_value)[:3] == pytest.approx((0.0, 0.0, 0.0))
    assert "hidden" in light_drivers.key_light_problem(mat, scene)
    bpy.data.objects.remove(bright)
    assert "gone" in light_drivers.key_light_problem(mat, scene)
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    assert obj.active_material.loomlight.key_light == "Dim Sun"
    assert light_drivers.key_light_problem(obj.active_material, scene) is None


def test_every_panel_count_reaches_the_job_preset(source_addon, tmp_path):
    """No bake count on the panel is ignored: each one changes the preset the job bakes."""
    from loomlight.addon.data import job_presets, settings

    s = bpy.context.scene.loomlight
    s.preset_file = str(_cloth.write_tiny_preset(tmp_path))
    s.use_preset_settings = False

    def baked(workdir_name):
        workdir = tmp_path / workdir_name
        workdir.mkdir()
        return tomllib.loads(job_presets.job_preset(s, job_presets.preset_path(s), workdir).read_text())

    before = baked("before")
    for prop, *_ in settings.BAKE_COUNTS:
        setattr(s, prop, getattr(s, prop) + 1)
    after = baked("after")
    for prop, *_ in settings.BAKE_COUNTS:
        if prop == "resolution":
            assert after["heightfield"]["resolution"] != before["heightfield"]["resolution"]
        else:
            for field in job_presets.PANEL_BAKE_FIELDS[prop]:
                assert after["bake"][field] == before["bake"][field] + 1, prop

"""The artist's material workflow: materials per object, edits that stick, real scale, external images.

Also the panel's draw calls, recorded by a fake layout: every property the
panel draws is one that the code behind it reads.
"""

import ast
import shutil
from pathlib import Path

import bpy
import pytest

from tests.addon import _cloth

ADDON = _cloth.REPO / "addon"


@pytest.fixture(scope="module")
def tiny_bundle(source_addon, tmp_path_factory):
    return _cloth.bake_tiny(tmp_path_factory.mktemp("workflow"))


@pytest.fixture(scope="module")
def tall_bundle(source_addon, tmp_path_factory):
    """A heightfield tile 1.0 × 1.6 (a jersey stitch's aspect)."""
    from loomlight.precompute import bake as pipeline

    folder = tmp_path_factory.mktemp("tall")
    preset = folder / "tall.toml"
    preset.write_text(_cloth.TINY_PRESET.replace("extent = [1.0, 1.0]", "extent = [1.0, 1.6]")
                      .replace('name = "tiny-weave"', 'name = "tall-weave"'))
    return pipeline.bake_preset(preset, folder / "tall.loom")


@pytest.fixture(scope="module")
def btf_bundle(source_addon, tmp_path_factory):
    """A tiny BTF bundle of a mesh tile (8 × 8 directions, 16² images)."""
    return _cloth.bake_tiny_btf(tmp_path_factory.mktemp("btf"))


def plane(size=2.0, x=0.0):
    bpy.ops.mesh.primitive_plane_add(size=size, location=(x, 0.0, 0.0))
    return bpy.context.object


def apply(*objects, **kwargs):
    bpy.ops.object.select_all(action='DESELECT')
    for obj in objects:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = objects[0]
    assert bpy.ops.loomlight.apply_material(**kwargs) == {'FINISHED'}
    return objects[0].active_material


def tiling(mat):
    from loomlight.addon.data.cloth_scale import cloth_nodes

    return tuple(round(v, 3) for v in tuple(cloth_nodes(mat)[0].inputs["Tiling"].default_value)[:2])


def set_inputs(mat, **values):
    from loomlight.addon.data.cloth_scale import cloth_nodes

    node = cloth_nodes(mat)[0]
    for name, value in values.items():
        node.inputs[name].default_value = value


def inputs(mat):
    from loomlight.addon.data.cloth_scale import cloth_nodes

    node = cloth_nodes(mat)[0]
    return (tiling(mat), round(node.inputs["Strength"].default_value, 4),
            tuple(round(v, 4) for v in node.inputs["Tint"].default_value))


# -- 1. one material per (bundle, object settings) ------------------------------


def test_two_objects_with_one_bundle_keep_their_own_settings(tiny_bundle):
    small, big = plane(1.0), plane(4.0, x=3.0)
    assert bpy.ops.loomlight.load_bundle(filepath=str(tiny_bundle)) == {'FINISHED'}
    first = apply(small)
    first.loomlight.use_real_scale = False
    set_inputs(first, Tiling=(40.0, 40.0, 1.0), Strength=2.0, Tint=(0.5, 0.2, 0.1, 1.0))
    before = inputs(first)
    second = apply(big)
    assert second != first and small.active_material == first
    assert inputs(first) == before, "applying to the second object left the first alone"
    set_inputs(second, Strength=0.5)
    second.loomlight.use_real_scale = False
    set_inputs(second, Tiling=(7.0, 7.0, 1.0))
    assert inputs(first) == before
    twin = plane(4.0, x=-3.0)
    twin2 = plane(4.0, x=-6.0)
    assert apply(twin, twin2) == twin2.active_material, "objects of one UV scale share a material"


def test_two_bakes_of_one_preset_do_not_share_a_material(tiny_bundle, tmp_path):
    from loomlight.addon.data.cloth_scale import cloth_nodes

    copies = []
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        copies.append(Path(shutil.copytree(tiny_bundle, tmp_path / folder / tiny_bundle.name)))
    objs = [plane(2.0), plane(2.0, x=3.0)]
    for obj, path in zip(objs, copies):
        assert bpy.ops.loomlight.load_bundle(filepath=str(path)) == {'FINISHED'}
        apply(obj)
    mats = [o.active_material for o in objs]
    assert mats[0] != mats[1]
    for mat, path in zip(mats, copies):
        assert Path(bpy.path.abspath(mat.loomlight.bundle_path)) == path
        group = cloth_nodes(mat)[0].node_tree
        assert group["loomlight_bundle"] == str(path), "each material keeps its own bundle's group"
        files = {n.image["loomlight_file"] for n in group.nodes if n.bl_idname == "ShaderNodeTexImage"}
        assert files and all(f.startswith(str(path)) for f in files)


# -- 2. edits stick -----------------------------------------------------------


def test_edits_survive_save_reload_load_rebuild_and_reapply(tiny_bundle, tmp_path):
    from loomlight.addon.nodes import materials
    from loomlight.precompute import bundle

    obj = plane(2.0)
    obj.name = "sleeve"
    bpy.ops.loomlight.load_bundle(filepath=str(tiny_bundle))
    mat = apply(obj)
    mat.loomlight.use_real_scale = False
    set_inputs(mat, Tiling=(333.0, 333.0, 1.0), Strength=2.5, Tint=(0.9, 0.5, 0.25, 1.0))
    edited = inputs(mat)
    blend = tmp_path / "edits.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    obj = bpy.data.objects["sleeve"]
    assert inputs(obj.active_material) == edited, "saved and reopened"
    assert bpy.ops.loomlight.load_bundle(filepath=str(tiny_bundle)) == {'FINISHED'}
    assert inputs(obj.active_material) == edited, "load_bundle refreshes without resetting"
    assert materials.refresh_materials(bundle.open(tiny_bundle), bpy.context.scene) == 1
    assert inputs(obj.active_material) == edited, "a rebake's refresh keeps the values"
    assert apply(obj) == obj.active_material and inputs(obj.active_material) == edited, "re-applied"
    assert len([m for m in bpy.data.materials if m.loomlight.kind != 'NONE']) == 1


# -- 3. real scale ------------------------------------------------------------


def test_non_square_tile_keeps_its_aspect_at_real_scale(tall_bundle):
    bpy.ops.loomlight.load_bundle(filepath=str(tall_bundle))
    square = plane(2.0)
    mat = apply(square)
    s = mat.loomlight
    assert s.use_real_scale
    assert tuple(round(v, 7) for v in s.tile_size) == (0.001, 0.0016), "extent read as millimetres"
    assert tuple(round(v, 6) for v in s.uv_scale) == (2.0, 2.0)
    assert tiling(mat) == (2000.0, 1250.0), "one tile is 1 mm × 1.6 mm on the garment"
    wide = plane(1.0, x=3.0)
    wide.scale = (3.0, 1.0, 1.0)  # UV 0..1 over 3 m × 1 m
    bpy.context.view_layer.update()
    mat2 = apply(wide)
    assert mat2 != mat and tiling(mat) == (2000.0, 1250.0)
    tx, ty = tiling(mat2)
    assert (tx, ty) == (3000.0, 625.0)
    assert abs((3.0 / tx) / (1.0 / ty) - 1.0 / 1.6) < 1e-6, "world tile aspect 1 : 1.6"
    s.tile_size = (0.0016, 0.0016)  # the measured fabric
    assert tiling(mat) == (1250.0, 1250.0)


def test_tiling_range_covers_realistic_garments(tiny_bundle):
    from loomlight.addon.data.cloth_scale import cloth_nodes

    bpy.ops.loomlight.load_bundle(filepath=str(tiny_bundle))
    mat = apply(plane(2.0))
    group = cloth_nodes(mat)[0].node_tree
    socket = next(s for s in group.interface.items_tree if s.item_type == 'SOCKET' and s.name == "Tiling")
    assert socket.max_value >= 1000.0
    mat.loomlight.use_real_scale = False
    set_inputs(mat, Tiling=(625.0, 625.0, 1.0))
    assert tiling(mat) == (625.0, 625.0)


# -- 7. heavy files -----------------------------------------------------------


@pytest.mark.slow
def test_saved_blend_does_not_hold_the_btf_pixels(btf_bundle, tmp_path):
    from loomlight.addon.data import bundle_images

    obj = plane(2.0)
    name = obj.name
    bpy.ops.loomlight.load_bundle(filepath=str(btf_bundle))
    mat = apply(obj)
    assert mat.loomlight.kind == 'BTF'
    images = bundle_images.bundle_images()
    btf = [img for img in images if "btf" in img.name]
    assert btf and all(img.packed_file is None for img in images)
    assert all(Path(bpy.path.abspath(img.filepath)).is_file() for img in images)
    pixels = sum(img.size[0] * img.size[1] * 4 * 4 for img in btf)
    blend = tmp_path / "light.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    small = blend.stat().st_size
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    assert all(img.packed_file is None for img in bundle_images.bundle_images())
    assert all(Path(bpy.path.abspath(img.filepath)).is_file() for img in bundle_images.bundle_images())
    apply(bpy.data.objects[name], pack_images=True)
    assert all(img.packed_file is not None for img in bundle_images.bundle_images())
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "packed.blend"))
    # The prepared BTF atlas is a zip-compressed half EXR: packed, it holds well over 1 byte per 8 float bytes.
    assert (tmp_path / "packed.blend").stat().st_size - small > pixels / 8, "packing is there when asked for"


def test_heightfield_images_stay_external(tiny_bundle, tmp_path):
    from loomlight.addon.data import bundle_images

    bpy.ops.loomlight.load_bundle(filepath=str(tiny_bundle))
    apply(plane(2.0))
    images = bundle_images.bundle_images()
    assert images and all(img.packed_file is None for img in images)
    derived = [img for img in images if img["loomlight_file"].endswith("#derived")]
    assert derived, "the lobe map is derived"
    for img in derived:
        path = Path(bpy.path.abspath(img.filepath))
        assert path.parent == bundle_images.cache_dir(_open(tiny_bundle)) and path.is_file()
    assert not any(p.name.endswith(".exr") and p.parent != tiny_bundle for p in tiny_bundle.rglob("*")), \
        "nothing is written inside the bundle"


def _open(path):
    from loomlight.precompute import bundle

    return bundle.open(path)


# -- the panel ----------------------------------------------------------------


class RecordingLayout:
    """Stands in for UILayout: records every (data, property) the panel draws, in sub-layouts too."""

    def __init__(self, log, enabled=True):
        self.log = log
        self.enabled = enabled

    def _sub(self, *args, **kwargs):
        return RecordingLayout(self.log)

    box = row = column = split = _sub

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, f"{data!r} has no property {name!r}"
        self.log.append((data, name))

    def label(self, **kwargs):
        self.log.append(("label", kwargs.get("text", "")))

    def operator(self, idname, **kwargs):
        self.log.append(("operator", idname))
        return type("Props", (), {})()

    def separator(self, **kwargs):
        pass


def _names_read_outside_the_ui() -> set:
    """Attribute names loaded and string constants in the add-on's modules, except the UI and the settings."""
    names = set()
    for path in ADDON.rglob("*.py"):
        if path.parent.name == "ui" or path.name == "settings.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Load):
                names.add(node.attr)
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                names.add(node.value)
    return names


def test_every_property_the_panel_draws_is_read_by_its_code(tiny_bundle):
    from loomlight.addon.ui import panels

    bpy.ops.loomlight.load_bundle(filepath=str(tiny_bundle))
    bpy.context.scene.loomlight.use_lod = True
    mat = apply(plane(2.0))
    for source in ('PRESET', 'TILE_OBJECT'):
        bpy.context.scene.loomlight.source = source
        log = []
        panels.draw_settings(RecordingLayout(log), bpy.context)
        drawn = [(d, n) for d, n in log if d not in ("label", "operator")]
        read = _names_read_outside_the_ui()
        scene = bpy.context.scene.loomlight
        for data, name in drawn:
            if data == scene:
                assert name in read, f"the panel draws Scene.loomlight.{name}, which no code reads"
            elif data == bpy.context.scene.loomlight_knit:
                assert name in read, f"the panel draws Scene.loomlight_knit.{name}, which no code reads"
            elif data == mat.loomlight:
                assert name in {"use_real_scale", "tile_size", "uv_scale"}
            else:  # a node socket of the active material: drawn values must reach the shader
                assert isinstance(data, bpy.types.NodeSocket) and name == "default_value"
                assert data.node.id_data == mat.node_tree and not data.is_linked, \
                    f"{data.node.name}.{data.name} is linked: its value would be ignored"
    shown = {n for d, n in drawn if d == mat.loomlight}
    shown |= {d.name for d, n in drawn if isinstance(d, bpy.types.NodeSocket)}
    assert {"use_real_scale", "tile_size", "Tiling", "Strength", "Tint", "From Min", "From Max"} <= shown
    texts = [t for d, t in log if d == "label"]
    assert any(t.startswith("Tile 1 mm × 1 mm, aspect 1") for t in texts), texts
    assert any(t.startswith("Tiling 2000 × 2000") for t in texts), texts


def test_panel_scale_fields_drive_the_tiling(tiny_bundle):
    bpy.ops.loomlight.load_bundle(filepath=str(tiny_bundle))
    mat = apply(plane(2.0))
    mat.loomlight.uv_scale = (1.0, 0.5)
    assert tiling(mat) == (1000.0, 500.0)
    mat.loomlight.use_real_scale = False
    mat.loomlight.uv_scale = (4.0, 4.0)
    assert tiling(mat) == (1000.0, 500.0), "manual tiling is left alone"
    mat.loomlight.use_real_scale = True
    assert tiling(mat) == (4000.0, 4000.0)

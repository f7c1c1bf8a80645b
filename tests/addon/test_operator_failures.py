"""Every operator of the extension, driven with bad input, fails cleanly.

The promise (``docs/reliability.md``, "In Blender"): an operator that cannot
do its work returns ``{'CANCELLED'}``, reports exactly one ``ERROR`` line that
names the bundle or file at fault, and leaves the file as it was: the names
of the data-blocks (materials, node groups, images, objects, meshes, curves,
collections, texts), the Loomlight materials' node trees and object slots,
and every value of ``Scene.loomlight``. In background mode an ``ERROR``
report makes ``bpy.ops`` raise ``RuntimeError`` whose text is one
``Error: …`` line per report; the return value is recorded by wrapping each
operator class's ``execute``.

Each case starts from a scene that has something to lose: a good bundle
loaded, its material on a plane, garment settings off their defaults.
"""

import json
import shutil
from pathlib import Path

import bpy
import pytest

from tests.addon import _cloth

#: ``bpy.data`` collections whose names are compared before and after.
DATA = ("materials", "node_groups", "images", "objects", "meshes", "curves", "collections", "texts")


# -- fixtures ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_bundle(source_addon, tmp_path_factory):
    return _cloth.bake_tiny(tmp_path_factory.mktemp("failures"))


@pytest.fixture(scope="module")
def operator_classes(source_addon):
    """bl_idname → class of every operator the extension registers."""
    return {cls.bl_idname: cls for module in source_addon.addon.MODULES for cls in module.classes
            if issubclass(cls, bpy.types.Operator)}


@pytest.fixture
def results(operator_classes, monkeypatch):
    """Return values of the extension's operators in this test, in call order (each ``execute`` wrapped)."""
    got = []

    def recorder(execute):
        def recorded(self, context):  # exactly two parameters: Blender passes as many as the code names
            result = execute(self, context)
            got.append(set(result))
            return result
        return recorded

    for cls in operator_classes.values():
        monkeypatch.setattr(cls, "execute", recorder(cls.execute))
    return got


@pytest.fixture
def loaded_scene(tiny_bundle, tmp_path):
    """A scene with the bundle ``good.loom`` loaded, a selected plane with a material, non-default settings."""
    good = tmp_path / "good.loom"
    shutil.copytree(tiny_bundle, good)
    bpy.ops.mesh.primitive_plane_add()
    plane = bpy.context.active_object
    plane.select_set(True)
    plane.data.materials.append(bpy.data.materials.new("Painted"))
    assert bpy.ops.loomlight.load_bundle(filepath=str(good)) == {'FINISHED'}
    s = bpy.context.scene.loomlight
    s.output, s.use_preset_settings, s.lod_near, s.resolution = str(tmp_path / "out.loom"), False, 4.5, 32
    bpy.data.texts.new("notes")
    return good


@pytest.fixture
def cloth_scene(loaded_scene):
    """:func:`loaded_scene` with the bundle's cloth material on the plane (it has groups and images to lose)."""
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    return loaded_scene


def file_state() -> dict:
    """What a failing operator must not change, as comparable values (independent of the add-on's code)."""
    settings = {}
    s = bpy.context.scene.loomlight
    for prop in s.bl_rna.properties:
        name = prop.identifier
        if name == "rna_type":
            continue
        value = getattr(s, name)
        if prop.type == 'POINTER':
            value = None if value is None else value.name
        elif prop.type in {'BOOLEAN', 'INT', 'FLOAT'} and prop.is_array:
            value = tuple(round(v, 6) for v in value)
        settings[name] = value
    materials = {m.name: ([(n.bl_idname, n.name) for n in m.node_tree.nodes] if m.node_tree else None,
                          m.loomlight.kind, m.loomlight.bundle_path) for m in bpy.data.materials}
    return {
        "names": {attr: sorted(block.name for block in getattr(bpy.data, attr)) for attr in DATA},
        "settings": settings,
        "materials": materials,
        "slots": {o.name: [slot.material.name if slot.material else None for slot in o.material_slots]
                  for o in bpy.data.objects},
        "images": sorted((i.name, i.filepath) for i in bpy.data.images),
    }


def fails(results, operator: str, *args, **props) -> str:
    """Run ``bpy.ops.loomlight.<operator>``; check the clean failure; return the one error line."""
    before = file_state()
    calls = len(results)
    with pytest.raises(RuntimeError) as info:
        getattr(bpy.ops.loomlight, operator)(*args, **props)
    text = str(info.value)
    lines = text.splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), f"not one error line: {text!r}"
    message = lines[0][len("Error: "):]
    assert "Traceback" not in message and "a bug" not in message, message
    assert results[calls:] == [{'CANCELLED'}], results[calls:]
    after = file_state()
    changed = {key: (before[key], after[key]) for key in before if before[key] != after[key]}
    assert not changed, f"{operator} changed the file: {changed}"
    return message


# -- bad bundles ------------------------------------------------------------------------


def edit_manifest(change):
    def corrupt(path: Path) -> None:
        manifest = json.loads((path / "bundle.json").read_text())
        change(manifest)
        (path / "bundle.json").write_text(json.dumps(manifest))
    return corrupt


def truncate(name):
    def corrupt(path: Path) -> None:
        data = (path / name).read_bytes()
        (path / name).write_bytes(data[: len(data) // 2])
    return corrupt


def replace_with(name, other):
    def corrupt(path: Path) -> None:
        shutil.copyfile(path / other, path / name)
    return corrupt


def set_in(*keys, value):
    def change(manifest):
        node = manifest
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value
    return edit_manifest(change)


def delete_in(*keys):
    def change(manifest):
        node = manifest
        for key in keys[:-1]:
            node = node[key]
        del node[keys[-1]]
    return edit_manifest(change)


def unlink(name):
    return lambda path: (path / name).unlink()


#: Bad bundles: id → (corrupt(bundle_dir), what the error line must name besides the bundle).
#: The manifest cases come first; "manifest" marks those every bundle-reading operator meets.
BAD_BUNDLES = {
    "no-manifest": (unlink("bundle.json"), "bundle.json"),
    "truncated-manifest": (lambda p: (p / "bundle.json").write_text((p / "bundle.json").read_text()[:200]),
                           "bundle.json"),
    "manifest-a-list": (lambda p: (p / "bundle.json").write_text("[]"), "bundle.json"),
    "wrong-schema": (set_in("schema", value=99), "schema"),
    "no-products": (delete_in("products"), "products"),
    "products-a-list": (set_in("products", value=[]), "products"),
    "tile-resolution-a-string": (set_in("tile", "resolution", value="big"), "tile.resolution"),
    "normals-file-a-number": (set_in("products", "normals", "file", value=7), "products.normals.file"),
    "normals-file-outside": (set_in("products", "normals", "file", value="../normals.exr"), "normals"),
    "ellipse-files-a-string": (set_in("products", "shadow_ellipses", "files", value="ellipse_0.exr"),
                               "shadow_ellipses"),
    "scatter-centres-empty": (set_in("products", "scatter_regions", "centres", value=[]), "scatter_regions"),
    # -- the files themselves, and the manifest against them
    "normals-shape-wrong": (set_in("files", "normals.exr", "shape", value=[8, 8, 3]), "normals.exr"),
    "normals-one-channel": (set_in("files", "normals.exr", "shape", value=[16, 16, 1]), "normals.exr"),
    "no-normals-product": (delete_in("products", "normals"), "normals"),
    "normals-missing": (unlink("normals.exr"), "normals.exr"),
    "normals-truncated": (truncate("normals.exr"), "normals.exr"),
    "material-truncated": (truncate("material.exr"), "material.exr"),
    "ellipse-truncated": (truncate("ellipse_1.exr"), "ellipse_1.exr"),
    "material-wrong-image": (replace_with("material.exr", "visibility.exr"), "material.exr"),
    "lobe-wrong-image": (replace_with("material_lobe.exr", "normals.exr"), "material_lobe.exr"),
}
#: Cases ``bundle.open`` refuses (the manifest alone); the others need a file read.
MANIFEST_CASES = list(BAD_BUNDLES)[:list(BAD_BUNDLES).index("normals-shape-wrong")]
#: Every bundle reader goes through ``bundle.open``: the other operators get a sample of each kind.
SAMPLE = ["no-manifest", "truncated-manifest", "wrong-schema", "products-a-list", "normals-file-outside",
          "ellipse-files-a-string"]


def bad_bundle(tiny_bundle, tmp_path, case) -> tuple[Path, str]:
    path = tmp_path / f"{case}.loom"
    shutil.copytree(tiny_bundle, path)
    corrupt, names = BAD_BUNDLES[case]
    corrupt(path)
    return path, names


def assert_names(message, bundle: Path, what: str) -> None:
    assert bundle.name in message and what in message, f"{message!r} should name {bundle.name} and {what}"


@pytest.mark.parametrize("case", BAD_BUNDLES)
def test_load_bundle_refuses_a_bad_bundle(loaded_scene, tiny_bundle, tmp_path, results, case):
    path, what = bad_bundle(tiny_bundle, tmp_path, case)
    message = fails(results, "load_bundle", filepath=str(path))
    assert_names(message, path, what)
    assert bpy.context.scene.loomlight.bundle_path == str(loaded_scene)  # the broken path is never stored


@pytest.mark.parametrize("kind, case", [
    *(("AUTO", case) for case in SAMPLE + list(BAD_BUNDLES)[len(MANIFEST_CASES):]),
    *(("BRDF", case) for case in SAMPLE[::2]),  # the BRDF level reads no heightfield maps
])
def test_apply_material_refuses_a_bad_bundle(loaded_scene, tiny_bundle, tmp_path, results, kind, case):
    path, what = bad_bundle(tiny_bundle, tmp_path, case)
    bpy.context.scene.loomlight.bundle_path = str(path)
    assert_names(fails(results, "apply_material", kind=kind), path, what)


@pytest.mark.parametrize("case", SAMPLE)
def test_rebake_refuses_a_bad_bundle(loaded_scene, tiny_bundle, tmp_path, results, case):
    path, what = bad_bundle(tiny_bundle, tmp_path, case)
    bpy.context.scene.loomlight.bundle_path = str(path)
    assert_names(fails(results, "rebake"), path, what)


@pytest.mark.parametrize("damage", ["normals-truncated", "lobe-wrong-image", "no-normals-product"])
def test_reloading_a_bundle_damaged_in_place_keeps_its_material(cloth_scene, results, damage):
    """The loaded bundle breaks on disk; loading it again (which rebuilds its materials) changes nothing."""
    BAD_BUNDLES[damage][0](cloth_scene)
    message = fails(results, "load_bundle", filepath=str(cloth_scene))
    assert_names(message, cloth_scene, BAD_BUNDLES[damage][1])


@pytest.mark.parametrize("kind, change, what", [
    ("BTF", None, "btf"),
    ("BRDF", delete_in("products", "brdf"), "brdf"),
    ("BRDF", set_in("products", "brdf", "lights", value=[]), "products.brdf.lights"),
    ("BRDF", truncate("brdf.exr"), "brdf.exr"),
])
def test_apply_material_refuses_a_bundle_without_the_level(cloth_scene, tiny_bundle, tmp_path, results, kind,
                                                           change, what):
    path = tmp_path / "level.loom"
    shutil.copytree(tiny_bundle, path)
    if change is not None:
        change(path)
    bpy.context.scene.loomlight.bundle_path = str(path)
    assert_names(fails(results, "apply_material", kind=kind), path, what)


# -- bad paths, selections and settings ---------------------------------------------------


def test_load_bundle_refuses_paths_that_are_not_bundles(loaded_scene, tmp_path, results):
    folder = tmp_path / "just-a-folder"
    folder.mkdir()
    (tmp_path / "file.loom").write_text("not a folder")
    for path, what in ((tmp_path / "gone.loom", "gone.loom"), (folder, "just-a-folder"),
                       (tmp_path / "file.loom", "file.loom"), (folder / "bundle.json", "just-a-folder")):
        assert what in fails(results, "load_bundle", filepath=str(path))
    assert "choose a bundle" in fails(results, "load_bundle", filepath="  ")
    assert "not saved" in fails(results, "load_bundle", filepath="//relative.loom")


def test_apply_and_remove_material_need_a_selection_and_a_bundle(cloth_scene, tmp_path, results):
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    assert "select" in fails(results, "apply_material")
    assert "select" in fails(results, "remove_material")
    bpy.data.objects["Plane"].select_set(True)
    s = bpy.context.scene.loomlight
    s.bundle_path = ""
    assert "load or bake a bundle" in fails(results, "apply_material")
    s.bundle_path = "//relative.loom"
    assert "relative.loom" in fails(results, "apply_material")
    s.bundle_path = str(tmp_path / "moved-away.loom")
    assert "moved-away.loom" in fails(results, "apply_material")


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("setting, value, what", [
    ("output", "", "output"),
    ("output", "//relative.loom", "relative.loom"),
    ("output", "{tmp}/no-such-folder/x.loom", "no-such-folder"),
    ("output", "{tmp}/good.loom", "good.loom"),  # exists, Overwrite off
    ("output", "{tmp}/a-file.loom", "a-file.loom"),
    ("preset_file", "{tmp}/missing.toml", "missing.toml"),
    ("preset_file", "{tmp}/broken.toml", "broken.toml"),
    ("preset_file", "{tmp}/wrong-types.toml", "wrong-types.toml"),
    ("source", "TILE_OBJECT", "tile object"),  # and none chosen
])
def test_bake_refuses_bad_settings(loaded_scene, tmp_path, results, setting, value, what):
    write(tmp_path / "a-file.loom", "not a bundle")
    write(tmp_path / "broken.toml", "schema = 1\n[heightfield\n")
    write(tmp_path / "wrong-types.toml", _cloth.TINY_PRESET.replace("resolution = [16, 16]", 'resolution = "big"'))
    setattr(bpy.context.scene.loomlight, setting, value.format(tmp=tmp_path))
    assert what in fails(results, "bake").lower()
    assert not (tmp_path / "out.loom").exists()


def test_bake_refuses_a_tile_object_that_is_no_tile(loaded_scene, tmp_path, results):
    s = bpy.context.scene.loomlight
    s.source, s.tile_object = 'TILE_OBJECT', bpy.data.objects["Plane"]
    assert "Plane" in fails(results, "bake")


def test_rebake_needs_a_bundle_with_its_preset(loaded_scene, tmp_path, results):
    s = bpy.context.scene.loomlight
    s.bundle_path = ""
    assert "load or bake a bundle" in fails(results, "rebake")
    s.bundle_path = str(loaded_scene)
    set_in("provenance", "preset_file", value=str(tmp_path / "deleted.toml"))(loaded_scene)
    set_in("provenance", "preset", value="no-such-preset")(loaded_scene)
    assert loaded_scene.name in fails(results, "rebake")


def image_with_pixels(name, values, size=8):
    image = bpy.data.images.new(name, size, size, float_buffer=True)
    image.pixels.foreach_set([values] * (size * size * 4))
    return image


@pytest.mark.parametrize("make, props, what", [
    (None, {}, "choose an image"),
    (None, dict(image="no such image"), "no such image"),
    (None, dict(filepath="{tmp}/missing.png"), "missing.png"),
    (lambda tmp: write(tmp / "garbage.png", "not an image"), dict(filepath="{tmp}/garbage.png"), "garbage.png"),
    (lambda tmp: image_with_pixels("heights", 0.5), dict(image="heights", extent=(0.0, 1.0)), "extent"),
    (lambda tmp: image_with_pixels("heights", float("nan")), dict(image="heights"), "heights"),
    (lambda tmp: image_with_pixels("heights", 0.5), dict(image="heights", output="{tmp}/good.loom"), "good.loom"),
])
def test_bake_heightfield_refuses_bad_images(loaded_scene, tmp_path, results, make, props, what):
    if make is not None:
        make(tmp_path)
    props = {key: value.format(tmp=tmp_path) if isinstance(value, str) else value for key, value in props.items()}
    props.setdefault("output", str(tmp_path / "heights.loom"))
    assert what in fails(results, "bake_heightfield", **props)
    assert not (tmp_path / "heights.loom").exists()


def test_bake_heightfield_refuses_an_image_without_pixels(loaded_scene, tmp_path, results):
    image = bpy.data.images.new("lost", 8, 8)
    image.source, image.filepath = 'FILE', str(tmp_path / "lost.png")
    assert "lost" in fails(results, "bake_heightfield", image="lost", output=str(tmp_path / "lost.loom"))


@pytest.mark.parametrize("operator, props, what", [
    ("add_heightfield", dict(generator="image", image_file="{tmp}/missing.exr"), "missing.exr"),
    ("add_heightfield", dict(generator="image", image_file="{tmp}/garbage.png"), "garbage.png"),
    ("add_heightfield", dict(generator="weave", weave_pattern="zigzag"), "zigzag"),
    ("add_weave", dict(warp_radius=0.75), "do not fit their spacing"),
    ("add_knit", dict(yarn_radius=0.5), "yarn too thick"),
])
def test_add_tile_refuses_bad_parameters(loaded_scene, tmp_path, results, operator, props, what):
    write(tmp_path / "garbage.png", "not an image")
    props = {key: value.format(tmp=tmp_path) if isinstance(value, str) else value for key, value in props.items()}
    assert what in fails(results, operator, preset="CUSTOM", **props)


@pytest.mark.parametrize("source, content, what", [
    ('NPY', None, "no volume file"),
    ('NPY', "not a numpy file", "not a readable .npy"),
    ('VDB', "not a vdb", "OpenVDB"),
    ('BUNDLE', "bundle", "no 'volume' product"),
])
def test_volume_operators_refuse_bad_volumes(loaded_scene, tmp_path, results, source, content, what):
    plane = bpy.context.active_object
    s = plane.loomlight_volume
    s.source = source
    if content == "bundle":
        s.filepath = str(loaded_scene)           # a good bundle, but of a heightfield: no knit volume
    elif content is not None:
        s.filepath = str(write(tmp_path / f"volume.{source.lower()}", content))
    assert what in fails(results, "check_volume")
    s.enabled = True
    bpy.ops.object.camera_add(location=(0, 0, 3))
    bpy.context.scene.camera = bpy.context.active_object
    bpy.context.view_layer.objects.active = plane
    assert what in fails(results, "render_slices", filepath=str(tmp_path / "out.exr"))
    assert not list(tmp_path.glob("out*")) and not list(tmp_path.glob(".out*"))
    s.enabled = False


def test_render_slices_needs_a_volume_object(loaded_scene, tmp_path, results):
    assert "Draw Volume" in fails(results, "render_slices", filepath=str(tmp_path / "out.exr"))


def test_set_knit_chart_refuses_a_bundle_without_a_knit_volume(cloth_scene, results):
    mat = bpy.context.active_object.active_material
    mat.loomlight.kind = 'VOLUME'                 # claims to be a knit volume; its bundle has none
    assert "volume" in fails(results, "set_knit_chart").lower()


def test_fit_cloth_asset_refuses_without_garments_or_library_materials(cloth_scene, results):
    plane = bpy.context.active_object
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    assert "select the garments" in fails(results, "fit_cloth_asset")
    plane.select_set(True)                        # a material of apply_material: already fitted, not from the library
    assert "no material from the Loomlight Cloth asset library" in fails(results, "fit_cloth_asset")


def test_every_operator_has_failure_cases(operator_classes):
    tried = {"loomlight.load_bundle", "loomlight.apply_material", "loomlight.remove_material", "loomlight.bake",
             "loomlight.rebake", "loomlight.bake_heightfield", "loomlight.add_heightfield", "loomlight.add_weave",
             "loomlight.add_knit", "loomlight.check_volume", "loomlight.render_slices", "loomlight.set_knit_chart",
             "loomlight.fit_cloth_asset"}
    assert set(operator_classes) <= tried, f"no failure cases for {sorted(set(operator_classes) - tried)}"


# -- the guard itself, and property getters -------------------------------------------------


class LOOMLIGHT_OT_test_fails_midway(bpy.types.Operator):
    """Adds data, changes settings, then fails the way ``mode`` says."""

    bl_idname = "loomlight.test_fails_midway"
    bl_label = "Fails Midway"
    mode: bpy.props.StringProperty()

    def execute(self, context):
        bpy.data.materials.new("half-made")
        bpy.data.node_groups.new("half-made group", "ShaderNodeTree")
        bpy.data.images.new("half-made image", 4, 4)
        bpy.data.objects.new("half-made object", bpy.data.meshes.new("half-made mesh"))
        context.scene.loomlight.bundle_path = "/somewhere/else.loom"
        context.scene.loomlight.lod_near = 99.0
        if self.mode == "bundle":
            raise self.errors.BundleError("/x/broken.loom: bundle.json lacks 'tile'\nsecond line")
        if self.mode == "bug":
            {}["missing key"]  # noqa: B018
        self.report({'ERROR'}, "reported by the operator")
        return {'CANCELLED'}


@pytest.fixture
def fails_midway(source_addon):
    from loomlight.addon.ops import safety
    from loomlight.precompute.core import errors

    cls = type("LOOMLIGHT_OT_test_fails_midway", (LOOMLIGHT_OT_test_fails_midway,),
               {"execute": safety.guarded(LOOMLIGHT_OT_test_fails_midway.execute), "errors": errors})
    bpy.utils.register_class(cls)
    yield cls
    bpy.utils.unregister_class(cls)


@pytest.mark.parametrize("mode, expected", [
    ("bundle", "/x/broken.loom: bundle.json lacks 'tile' second line"),
    ("bug", "Fails Midway failed: KeyError: 'missing key' (a bug: the console has the details)"),
    ("report", "reported by the operator"),
], ids=["bundle-error", "bug", "reported"])
def test_the_guard_takes_back_what_a_failing_operator_did(loaded_scene, fails_midway, capfd, mode, expected):
    before = file_state()
    with pytest.raises(RuntimeError) as info:
        bpy.ops.loomlight.test_fails_midway(mode=mode)
    assert str(info.value) == f"Error: {expected}\n"
    assert file_state() == before
    assert ("Traceback" in capfd.readouterr().err) == (mode == "bug")  # a bug keeps its traceback, on the console


def test_settings_and_panels_read_a_corrupt_bundle_without_raising(cloth_scene, source_addon):
    """Every property of the Loomlight settings (getters included) and the panels, with a bundle gone bad."""
    from loomlight.addon.ui import panels

    (cloth_scene / "bundle.json").write_text("{ broken")
    owners = [bpy.context.scene.loomlight, bpy.data.objects["Plane"].active_material.loomlight]
    for settings in owners:
        for prop in settings.bl_rna.properties:
            value = getattr(settings, prop.identifier)
            if prop.identifier.endswith("_str"):
                assert isinstance(value, str) and value, prop.identifier
                assert "unreadable bundle" in value or cloth_scene.name not in value, (prop.identifier, value)
    bpy.context.view_layer.objects.active = bpy.data.objects["Plane"]
    panels.draw_settings(RecordingLayout(), bpy.context)


class RecordingLayout:
    """A stand-in ``UILayout``: every call returns another one, labels are kept."""

    def __init__(self):
        self.labels = []

    def __getattr__(self, name):
        def call(*args, **kwargs):
            if "text" in kwargs:
                self.labels.append(kwargs["text"])
            return self
        return call

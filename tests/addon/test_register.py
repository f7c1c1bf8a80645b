"""Registration from the source tree, and the bake operator's user errors.

The repository root is imported as the package ``loomlight`` (as Blender
would import ``bl_ext.<repo>.loomlight``). User mistakes must end in
``{'CANCELLED'}`` with an error report (``bpy.ops`` raises it as a
RuntimeError carrying the message, never a traceback), write no bundle, leave
no temporary files and not touch the file's data.
"""

import bpy
import numpy as np
import pytest

OPERATOR = "loomlight.bake_heightfield"


def test_register_unregister_twice_leaves_nothing(source_package, state, is_registered):
    before = state.snapshot("loomlight")
    assert not is_registered(OPERATOR)
    for _ in range(2):
        source_package.register()
        assert is_registered(OPERATOR)
        during = state.snapshot("loomlight")
        added = {name for _menu, module, name in during["draw_funcs"] - before["draw_funcs"]}
        assert {"draw_image_menu", "draw_add_menu"} <= added
        source_package.unregister()
        assert not is_registered(OPERATOR)
        state.assert_same(before, state.snapshot("loomlight"))
    source_package.unregister()  # a second unregister is a no-op
    state.assert_same(before, state.snapshot("loomlight"))


def test_register_failure_is_raised_and_rolled_back(source_package, state, monkeypatch):
    from loomlight import addon
    from loomlight.addon.ops import bake_heightfield

    class LOOMLIGHT_OT_broken(bpy.types.Operator):
        bl_idname = "not a valid idname"
        bl_label = "Broken"

    before = state.snapshot("loomlight")
    monkeypatch.setattr(bake_heightfield, "classes", (*bake_heightfield.classes, LOOMLIGHT_OT_broken))
    with pytest.raises(RuntimeError, match="invalid bl_idname 'not a valid idname'"):
        addon.register()
    state.assert_same(before, state.snapshot("loomlight"))


def test_the_asset_library_is_registered_only_where_built_and_exactly_it_removed(source_package, tmp_path,
                                                                                monkeypatch):
    from loomlight.addon.data import asset_library

    libs = bpy.context.preferences.filepaths.asset_libraries

    def entries():
        return [(lib.name, lib.path) for lib in libs]

    before = entries()
    folder = tmp_path / "assets"
    monkeypatch.setattr(asset_library, "library_folder", lambda: folder)
    source_package.register()  # not built: nothing registered, the panel says how to build it
    assert entries() == before
    assert "make assets" in asset_library.status()[0]
    source_package.unregister()
    folder.mkdir()
    (folder / "Loomlight Cloth.blend").write_bytes(b"")
    for _ in range(2):
        source_package.register()
        added = [e for e in entries() if e not in before]
        assert added == [("Loomlight Cloth", str(folder))]
        assert asset_library.library_entry().import_method == 'APPEND'
        assert "Asset Browser" in asset_library.status()[0]
        source_package.unregister()
        assert entries() == before
    mine = libs.new(name="My cloth", directory=str(folder))  # the user's own entry for the folder stays theirs
    try:
        source_package.register()
        source_package.unregister()
        assert [e for e in entries() if e not in before] == [("My cloth", str(folder))]
    finally:
        libs.remove(mine)
    assert entries() == before


# -- operator errors -----------------------------------------------------------


def height_image(name="heights", width=8, height=4):
    image = bpy.data.images.new(name, width, height, float_buffer=True)
    pixels = np.zeros((height, width, 4), dtype=np.float32)
    pixels[..., 0] = np.linspace(0.0, 1.0, width)[None, :]
    pixels[..., 3] = 1.0
    image.pixels.foreach_set(pixels.ravel())
    return image


def data_names():
    return {attr: sorted(id.name for id in getattr(bpy.data, attr))
            for attr in ("images", "objects", "meshes", "materials", "node_groups", "texts")}


def assert_cancelled(match, private_tmp, **props):
    before = data_names()
    with pytest.raises(RuntimeError) as info:
        bpy.ops.loomlight.bake_heightfield(**props)
    message = str(info.value)
    assert "Traceback" not in message, message
    assert match in message, message
    assert list(private_tmp.iterdir()) == [], "temporary files left behind"
    assert data_names() == before, "the file's data changed"


def test_missing_image_file(source_addon, tmp_path, private_tmp):
    out = tmp_path / "hf.loom"
    assert_cancelled("not found", private_tmp, filepath=str(tmp_path / "nope.exr"), output=str(out))
    assert not out.exists()


def test_missing_datablock(source_addon, tmp_path, private_tmp):
    out = tmp_path / "hf.loom"
    assert_cancelled("no image data-block named 'nope'", private_tmp, image="nope", output=str(out))
    assert not out.exists()


@pytest.mark.parametrize("extent", [(0.0, 1.0), (1.0, 0.0)])
def test_bad_extent(source_addon, tmp_path, private_tmp, extent):
    height_image()
    out = tmp_path / "hf.loom"
    assert_cancelled("extent must be two positive sizes", private_tmp, image="heights", extent=extent, output=str(out))
    assert not out.exists()


def test_no_heights_given(source_addon, tmp_path, private_tmp):
    assert_cancelled("choose an image", private_tmp, output=str(tmp_path / "hf.loom"))


def test_image_without_pixels(source_addon, tmp_path, private_tmp):
    image = bpy.data.images.new("gone", 4, 4)
    image.source = 'FILE'
    image.filepath = str(tmp_path / "missing.png")
    assert_cancelled("has no pixels", private_tmp, image="gone", output=str(tmp_path / "hf.loom"))


def test_relative_output_needs_saved_file(source_addon, private_tmp):
    height_image()
    assert not bpy.data.filepath
    assert_cancelled("not saved", private_tmp, image="heights", output="//heightfield.loom")


def test_output_folder_must_exist(source_addon, tmp_path, private_tmp):
    height_image()
    assert_cancelled("does not exist", private_tmp, image="heights", output=str(tmp_path / "no" / "hf.loom"))


def test_existing_bundle_without_overwrite(source_addon, tmp_path, private_tmp):
    height_image()
    out = tmp_path / "hf.loom"
    out.mkdir()
    (out / "bundle.json").write_text('{"schema": 1}')
    stamp = (out / "bundle.json").stat().st_mtime_ns
    assert_cancelled("exists; enable Overwrite", private_tmp, image="heights", output=str(out))
    assert sorted(p.name for p in out.iterdir()) == ["bundle.json"]
    assert (out / "bundle.json").read_text() == '{"schema": 1}'
    assert (out / "bundle.json").stat().st_mtime_ns == stamp


def test_output_suffix_is_added(source_addon, tmp_path, private_tmp):
    height_image()
    (tmp_path / "hf.loom").mkdir()  # "hf" means hf.loom, which exists
    assert_cancelled("hf.loom exists", private_tmp, image="heights", output=str(tmp_path / "hf"))


def test_operator_reachable_from_image_menu(source_addon):
    funcs = bpy.types.IMAGE_MT_image.draw._draw_funcs
    assert sum(getattr(f, "__module__", "") == "loomlight.addon.ui.menus" for f in funcs) == 1

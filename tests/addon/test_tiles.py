"""Add > Loomlight Cloth Tile: the add_* operators, tiles as objects and back.

Counts are compared with the backend called directly for the same
parameters. Undo runs for real in background mode: an operator called as
``bpy.ops.…('EXEC_DEFAULT', True)`` (the positional ``undo`` flag) pushes an
undo step when its ``bl_options`` has UNDO, exactly as from the UI, and
``bpy.ops.ed.undo()`` / ``redo()`` then work on the file's data.
"""

import json

import bmesh
import bpy
import numpy as np
import pytest

TILE_OPERATORS = ("loomlight.add_heightfield", "loomlight.add_weave", "loomlight.add_knit")


def data_names():
    return {attr: sorted(id.name for id in getattr(bpy.data, attr))
            for attr in ("objects", "meshes", "curves", "materials", "collections")}


def tile_objects_of(name):
    empty = bpy.data.objects[name]
    children = {child.type: child for child in empty.children}
    return empty, children.get('MESH'), children.get('CURVE')


def stored_params(obj):
    return json.loads(obj["loomlight_params"])


# -- registration ---------------------------------------------------------------
# First in the module: runs before the module-scoped ``source_addon`` registers.


def test_register_unregister_twice_leaves_nothing(source_package, state, is_registered):
    before = state.snapshot("loomlight")
    for _ in range(2):
        source_package.register()
        assert all(is_registered(op) for op in TILE_OPERATORS)
        assert hasattr(bpy.types, "LOOMLIGHT_MT_add_tile")
        funcs = bpy.types.VIEW3D_MT_add.draw._draw_funcs
        assert sum(getattr(f, "__qualname__", "") == "draw_add_menu" for f in funcs) == 1
        source_package.unregister()
        assert not any(is_registered(op) for op in TILE_OPERATORS)
        assert not hasattr(bpy.types, "LOOMLIGHT_MT_add_tile")
        state.assert_same(before, state.snapshot("loomlight"))


def test_add_menu_lists_the_operators(source_addon):
    from loomlight.addon.ops import add_tile

    assert {cls.bl_idname for cls in add_tile.OPERATORS} == set(TILE_OPERATORS)
    for cls in add_tile.OPERATORS:
        assert cls.bl_options == {'REGISTER', 'UNDO'}


# -- heightfields -------------------------------------------------------------------


def backend_heightfield(generator, params, resolution, extent, periodic=True):
    from loomlight.precompute.geometry.heightfields import tile_from_generator
    from loomlight.precompute.visibility import heightfield_mesh

    tile = tile_from_generator(generator, params, resolution, extent, periodic)
    vertices, faces = heightfield_mesh(tile.height, tile.extent, tile.periodic)
    return tile, vertices, faces


@pytest.mark.parametrize("generator, props, params", [
    ("weave", dict(weave_pattern="twill 2/2", weave_crimp=0.25), dict(pattern="twill 2/2", crimp=0.25)),
    ("weave", dict(weave_pattern="10,01"), dict(pattern=[[1, 0], [0, 1]])),
    ("corduroy", dict(corduroy_ridges=3), dict(ridges=3)),
    ("plaid", dict(plaid_stitches=(4, 4)), dict(stitches=(4, 4))),
    ("vgroove", dict(vgroove_slope=0.5), dict(slope=0.5)),
    ("sine", dict(sine_amplitude=0.25, sine_periods=(2, 1)), dict(amplitude=0.25, periods=(2, 1))),
    ("flat", dict(), dict()),
])
@pytest.mark.parametrize("periodic", [True, False])
def test_heightfield_matches_backend(source_addon, generator, props, params, periodic):
    from loomlight.precompute.geometry.heightfields import GENERATORS

    resolution, extent = (8, 12), (1.5, 1.0)
    result = bpy.ops.loomlight.add_heightfield(preset="CUSTOM", generator=generator, resolution=resolution,
                                               extent=extent, periodic=periodic, **props)
    assert result == {'FINISHED'}
    tile, vertices, faces = backend_heightfield(generator, params, resolution, extent, periodic)
    empty, mesh_obj, curve_obj = tile_objects_of("heightfield")
    assert curve_obj is None  # a heightfield has no yarns
    assert mesh_obj.parent is empty
    mesh = mesh_obj.data
    assert len(mesh.vertices) == len(vertices) and len(mesh.polygons) == len(faces)
    co = np.empty(3 * len(mesh.vertices), np.float32)
    mesh.vertices.foreach_get("co", co)
    np.testing.assert_allclose(co.reshape(-1, 3), vertices, atol=1e-6)
    for obj in (empty, mesh_obj):
        if periodic:
            assert tuple(obj["loomlight_period"]) == pytest.approx(extent)
        else:
            assert "loomlight_period" not in obj  # a tile that does not repeat has no period
        assert obj["loomlight_kind"] == "heightfield"
    back = mesh_tile_from(mesh_obj)
    assert (back.period is None) == (not periodic) and back.n_faces == len(faces)
    assert len(mesh_obj.material_slots) == GENERATORS[generator].materials
    assert {s.material.name for s in mesh_obj.material_slots} == {
        f"Loomlight heightfield material {k}" for k in range(GENERATORS[generator].materials)}
    used = np.empty(len(mesh.polygons), np.int32)
    mesh.polygons.foreach_get("material_index", used)
    assert set(used.tolist()) == set(np.unique(tile.material).tolist())
    assert mesh.uv_layers.active is not None and mesh.uv_layers.active.name == "UVMap"
    stored = stored_params(mesh_obj)
    assert stored["generator"] == generator and stored["periodic"] is periodic
    assert stored["resolution"] == list(resolution) and stored["extent"] == list(extent)
    assert bpy.context.view_layer.objects.active is mesh_obj


def test_objects_are_placed_at_the_cursor(source_addon):
    bpy.context.scene.cursor.location = (1.0, 2.0, 3.0)
    assert bpy.ops.loomlight.add_heightfield(preset="CUSTOM", generator="flat", resolution=(4, 4)) == {'FINISHED'}
    empty, mesh_obj, _ = tile_objects_of("heightfield")
    assert tuple(empty.location) == (1.0, 2.0, 3.0)
    assert tuple(mesh_obj.location) == (0.0, 0.0, 0.0)  # tile space under the empty


def heightfield_presets():
    from loomlight.addon.data import tile_presets

    return sorted(tile_presets.presets_of_kind("heightfield"))


def test_heightfield_presets_are_offered(source_addon):
    from loomlight.precompute import presets

    stems = {p.stem for p in presets.bundled() if "[heightfield]" in p.read_text()}
    assert stems and stems <= set(heightfield_presets())
    assert "CUSTOM" not in heightfield_presets()


@pytest.mark.parametrize("stem", ["vgroove", "corduroy", "plaid", "plain-weave"])
def test_preset_fills_parameters(source_addon, stem):
    from loomlight.precompute import presets

    preset = presets.load(presets.find(stem))
    assert bpy.ops.loomlight.add_heightfield(preset=stem) == {'FINISHED'}
    empty, mesh_obj, _ = tile_objects_of(stem)
    stored = stored_params(empty)
    expected = preset.heightfield.to_dict()
    assert stored["preset"] == stem
    for key in ("generator", "resolution", "extent", "periodic"):
        assert stored[key] == expected[key]
    gen = expected["generator"]
    for key, value in expected[gen].items():
        assert stored[gen][key] == (pytest.approx(value) if isinstance(value, float) else value)
    # One slot per preset material, with the preset's colours.
    assert [s.material.name for s in mesh_obj.material_slots] == [f"Loomlight {stem} {m.name}" for m in preset.materials]
    for slot, spec in zip(mesh_obj.material_slots, preset.materials):
        assert tuple(slot.material.diffuse_color)[:3] == pytest.approx(spec.albedo, abs=1e-6)
    # Same mesh as the backend's tile for the preset.
    _tile, vertices, faces = backend_heightfield(gen, preset.heightfield.params, preset.heightfield.resolution,
                                                 preset.heightfield.extent, preset.heightfield.periodic)
    assert len(mesh_obj.data.vertices) == len(vertices) and len(mesh_obj.data.polygons) == len(faces)


def test_explicit_parameters_win_over_the_preset(source_addon):
    assert bpy.ops.loomlight.add_heightfield(preset="vgroove", vgroove_slope=0.5, resolution=(4, 8)) == {'FINISHED'}
    stored = stored_params(bpy.data.objects["vgroove"])
    assert stored["vgroove"]["slope"] == 0.5 and stored["resolution"] == [4, 8]
    assert stored["extent"] == [1.0, 0.5]  # from the preset


def test_choosing_a_preset_in_the_redo_panel_fills_parameters(source_addon):
    # The redo panel sets the property through RNA, which runs its update callback.
    props = bpy.context.window_manager.operator_properties_last("loomlight.add_heightfield")
    props.preset = "plaid"
    assert props.preset_applied == "plaid"
    assert props.generator == "plaid" and tuple(props.resolution) == (64, 128)
    assert tuple(props.extent) == (2.0, 1.0) and props.plaid_colours == "1111,1000,1000,1000"
    props.preset = "vgroove"
    assert props.generator == "vgroove" and props.vgroove_slope == 1.0


def test_reused_materials(source_addon):
    assert bpy.ops.loomlight.add_heightfield(preset="vgroove") == {'FINISHED'}
    assert bpy.ops.loomlight.add_heightfield(preset="vgroove") == {'FINISHED'}
    assert sorted(m.name for m in bpy.data.materials) == ["Loomlight vgroove red", "Loomlight vgroove white"]
    assert len(bpy.data.meshes) == 2


# -- errors -------------------------------------------------------------------------


@pytest.mark.parametrize("props, match", [
    (dict(generator="weave", weave_pattern="twill 0/2"), "heightfield.weave.pattern: twill"),
    (dict(generator="weave", weave_pattern="10,0"), "rows differ in length"),
    (dict(generator="weave", weave_pattern="zigzag"), "unknown weave pattern"),
    (dict(generator="weave", weave_yarn_width=0.0), "heightfield.weave.yarn_width: must be in (0, 1]"),
    (dict(generator="plaid", plaid_stitches=(5, 8)), "must be multiples of the colours matrix size"),
    (dict(generator="flat", extent=(0.0, 1.0)), "extent"),
    (dict(generator="image"), "heightfield.image.file: expected a file path"),
    (dict(generator="image", image_file="/nonexistent/heights.exr"), "heights.exr"),
])
def test_invalid_parameters_report_and_create_nothing(source_addon, props, match):
    before = data_names()
    with pytest.raises(RuntimeError) as info:
        bpy.ops.loomlight.add_heightfield(preset="CUSTOM", resolution=(8, 8), **props)
    message = str(info.value)
    assert "Traceback" not in message and match in message, message
    assert data_names() == before


# -- undo / redo ----------------------------------------------------------------------


def test_undo_removes_the_tile_and_redo_brings_it_back(source_addon):
    assert bpy.context.preferences.edit.undo_steps > 0
    bpy.ops.ed.undo_push(message="before the tile")
    before = data_names()
    assert bpy.ops.loomlight.add_heightfield('EXEC_DEFAULT', True, preset="vgroove") == {'FINISHED'}
    with_tile = data_names()
    assert "vgroove" in with_tile["objects"] and "vgroove Mesh" in with_tile["objects"]
    assert bpy.ops.ed.undo() == {'FINISHED'}
    assert data_names() == before
    assert bpy.ops.ed.redo() == {'FINISHED'}
    assert data_names() == with_tile
    empty, mesh_obj, _ = tile_objects_of("vgroove")
    assert tuple(mesh_obj["loomlight_period"]) == (1.0, 0.5)
    assert mesh_obj.parent is empty and len(mesh_obj.material_slots) == 2


# -- objects <-> MeshTile --------------------------------------------------------------


def test_mesh_tile_round_trip(source_addon):
    from loomlight.addon.data.tile_objects import mesh_tile_from_object
    from loomlight.precompute import presets

    assert bpy.ops.loomlight.add_heightfield(preset="vgroove") == {'FINISHED'}
    _, mesh_obj, _ = tile_objects_of("vgroove")
    got = mesh_tile_from_object(mesh_obj)
    expected = presets.load(presets.find("vgroove")).mesh()  # the backend's mesh of the same preset
    np.testing.assert_allclose(got.vertices, expected.vertices, atol=1e-6)
    np.testing.assert_array_equal(got.faces, expected.faces)
    np.testing.assert_array_equal(got.face_material, expected.face_material)
    np.testing.assert_allclose(got.uv, expected.uv, atol=1e-6)
    assert tuple(got.period) == (1.0, 0.5)
    assert got.material_names == ("red", "white")
    assert got.name == "vgroove Mesh"


def test_mesh_tile_after_a_hand_edit(source_addon):
    from loomlight.addon.data.tile_objects import mesh_tile_from_object

    assert bpy.ops.loomlight.add_heightfield(preset="CUSTOM", generator="flat", resolution=(4, 4)) == {'FINISHED'}
    _, mesh_obj, _ = tile_objects_of("heightfield")
    before = mesh_tile_from_object(mesh_obj)
    mesh = mesh_obj.data
    mesh.vertices[0].co.z = 0.5
    bm = bmesh.new()
    bm.from_mesh(mesh)
    new = [bm.verts.new(p) for p in ((0, 0, 1), (1, 0, 1), (1, 1, 1), (0.5, 1.5, 1), (0, 1, 1))]
    pentagon = bm.faces.new(new)
    pentagon.material_index = 0
    bm.to_mesh(mesh)
    bm.free()
    mesh.update()
    after = mesh_tile_from_object(mesh_obj)
    assert after.n_vertices == before.n_vertices + 5
    assert after.n_faces == before.n_faces + 3  # the pentagon is triangulated
    assert after.vertices[0, 2] == pytest.approx(0.5)
    assert tuple(after.period) == tuple(before.period) == (1.0, 1.0)
    assert after.uv.shape == (after.n_faces, 3, 2)
    assert set(after.faces[-3:].ravel().tolist()) == set(range(before.n_vertices, before.n_vertices + 5))


def test_mesh_tile_reads_edit_mode_changes(source_addon):
    from loomlight.addon.data.tile_objects import mesh_tile_from_object

    assert bpy.ops.loomlight.add_heightfield(preset="CUSTOM", generator="flat", resolution=(4, 4)) == {'FINISHED'}
    _, mesh_obj, _ = tile_objects_of("heightfield")
    n_faces = len(mesh_obj.data.polygons)
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        bm = bmesh.from_edit_mesh(mesh_obj.data)
        bm.faces.ensure_lookup_table()
        bmesh.ops.delete(bm, geom=[bm.faces[0]], context='FACES_ONLY')
        bmesh.update_edit_mesh(mesh_obj.data)
        tile = mesh_tile_from_object(mesh_obj)
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')
    assert tile.n_faces == n_faces - 1


def test_mesh_tile_without_period_is_an_error(source_addon):
    from loomlight.addon.data.tile_objects import mesh_tile_from_object
    from loomlight.precompute.core.errors import InputError

    bpy.ops.mesh.primitive_plane_add()
    with pytest.raises(InputError, match="has no tile period.*loomlight_period"):
        mesh_tile_from_object(bpy.context.active_object)
    bpy.context.active_object["loomlight_period"] = (1.0, -1.0)
    with pytest.raises(InputError, match="two positive numbers"):
        mesh_tile_from_object(bpy.context.active_object)
    bpy.context.active_object["loomlight_period"] = (2.0, 1.0)
    tile = mesh_tile_from_object(bpy.context.active_object)
    assert tuple(tile.period) == (2.0, 1.0) and tile.n_faces == 2 and tile.material_names == ()
    empty = bpy.data.objects.new("empty", None)
    with pytest.raises(InputError, match="must be a mesh object"):
        mesh_tile_from_object(empty)


def test_modifiers_are_applied_with_a_depsgraph(source_addon):
    from loomlight.addon.data.tile_objects import mesh_tile_from_object

    assert bpy.ops.loomlight.add_heightfield(preset="CUSTOM", generator="flat", resolution=(4, 4)) == {'FINISHED'}
    _, mesh_obj, _ = tile_objects_of("heightfield")
    mod = mesh_obj.modifiers.new("sub", 'SUBSURF')
    mod.levels = 1
    plain = mesh_tile_from_object(mesh_obj)
    evaluated = mesh_tile_from_object(mesh_obj, depsgraph=bpy.context.evaluated_depsgraph_get())
    assert evaluated.n_faces > plain.n_faces and tuple(evaluated.period) == (1.0, 1.0)


# -- hand-made cloth tiles as objects -------------------------------------------------


def hand_made_cloth():
    from loomlight.precompute.geometry.tile import ClothTile, MeshTile, Strand, YarnCurve

    line = np.array([[0.0, 0.0, 0.0], [1 / 3, 0.0, 0.1], [2 / 3, 0.0, -0.1], [1.0, 0.0, 0.0]])
    warp = YarnCurve(np.stack([line, line + [1.0, 0.0, 0.0]]), radius=0.1, yarn=0, materials=[0, 0],
                     shift=(2.0, 0.0, 0.0))
    weft = YarnCurve(line[None, :, [1, 0, 2]] + [0.5, 0.0, 0.0], radius=0.05, yarn=1, materials=[1])
    strands = (Strand(np.array([[0, 0, 0], [1, 0, 0.0]]), 0.1, 0, 0), Strand(np.array([[0, 0, 0], [0, 1, 0.0]]), 0.05, 1, 1))
    cloth = ClothTile("weave", (2.0, 1.0), (warp, weft), strands, ("warp", "weft"), name="hand")
    mesh = MeshTile(
        vertices=[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], faces=[[0, 1, 2], [0, 2, 3]], period=(2.0, 1.0),
        face_material=[0, 1], uv=np.zeros((2, 3, 2)), material_names=("warp", "weft"), name="hand",
    )
    return cloth, mesh


def test_link_tile_with_yarn_curves(source_addon):
    from loomlight.addon.data import tile_materials, tile_objects

    cloth, mesh = hand_made_cloth()
    mats = [tile_materials.ensure_material("hand", n, (0.5, 0.25, 0.125)) for n in cloth.material_names]
    empty, mesh_obj, curve_obj = tile_objects.link_tile(
        bpy.context, name="hand", kind="weave", mesh_tile=mesh, period=cloth.period, params={"a": 1},
        materials=mats, yarns=cloth.yarns, strands=cloth.strands,
    )
    assert mesh_obj.parent is empty and curve_obj.parent is empty
    assert curve_obj.hide_render and not mesh_obj.hide_render
    curve = curve_obj.data
    assert curve.bevel_depth == 1.0 and curve.dimensions == '3D'
    assert [len(s.bezier_points) for s in curve.splines] == [3, 2]
    assert [s.material_index for s in curve.splines] == [0, 1]
    first = curve.splines[0].bezier_points
    assert [p.radius for p in first] == pytest.approx([0.1] * 3)
    assert tuple(first[1].co) == pytest.approx((1.0, 0.0, 0.0))
    assert tuple(first[0].handle_right) == pytest.approx((1 / 3, 0.0, 0.1))
    assert tuple(first[1].handle_left) == pytest.approx((2 / 3, 0.0, -0.1))
    assert tuple(first[2].co) == pytest.approx((2.0, 0.0, 0.0))
    for obj in (empty, mesh_obj, curve_obj):
        assert tuple(obj["loomlight_period"]) == (2.0, 1.0) and json.loads(obj["loomlight_params"]) == {"a": 1}
    assert [s.material.name for s in curve_obj.material_slots] == ["Loomlight hand warp", "Loomlight hand weft"]
    assert tuple(mats[0].diffuse_color) == pytest.approx((0.5, 0.25, 0.125, 1.0))
    back = tile_objects.mesh_tile_from_object(mesh_obj)
    np.testing.assert_array_equal(back.faces, mesh.faces)
    np.testing.assert_array_equal(back.face_material, [0, 1])
    assert back.material_names == ("warp", "weft")


def test_link_tile_strands_without_yarns(source_addon):
    from loomlight.addon.data import tile_materials, tile_objects

    cloth, mesh = hand_made_cloth()
    _, _, curve_obj = tile_objects.link_tile(
        bpy.context, name="strands", kind="weave", mesh_tile=mesh, period=cloth.period, params={},
        materials=[], yarns=(), strands=cloth.strands,
    )
    assert [s.type for s in curve_obj.data.splines] == ['POLY', 'POLY']
    assert [p.radius for p in curve_obj.data.splines[1].points] == pytest.approx([0.05, 0.05])


# -- weaves and knits -------------------------------------------------------------------


def backend_cloth(kind, spec_values, yarn_values=None, sides=8):
    from loomlight.precompute.geometry import knit, tube, weave, yarn

    yarn_spec = yarn.YarnSpec(**(yarn_values or {}))  # a preset without [yarn] has the defaults too
    if kind == "weave":
        cloth = weave.build_weave(weave.WeaveSpec(**spec_values), yarn_spec, name=kind)
    else:
        cloth = knit.build_knit(knit.KnitSpec(**spec_values), yarn_spec, name=kind)
    return cloth, tube.cloth_mesh(cloth, sides=sides)


CLOTH_CASES = [
    ("weave", dict(pattern="plain"), dict(pattern="plain"), None),
    ("weave", dict(pattern="twill 2/2", crimp=0.375, weft_radius=0.125, warp_materials="0, 0, 2", sides=6),
     dict(pattern="twill 2/2", crimp=0.375, weft_radius=0.125, warp_materials=(0, 0, 2)), None),
    ("weave", dict(pattern="110,011,101", warp_spacing=1.5), dict(pattern=[[1, 1, 0], [0, 1, 1], [1, 0, 1]], warp_spacing=1.5), None),
    ("weave", dict(pattern="plain", yarn_plies=3, yarn_ply_twist=0.5),
     dict(pattern="plain"), dict(plies=3, ply_twist=0.5)),
    ("knit", dict(stitch="jersey"), dict(stitch="jersey"), None),
    ("knit", dict(stitch="rib1x1", stitches=4, rows=2), dict(stitch="rib1x1", stitches=4, rows=2), None),
    ("knit", dict(stitch="garter", row_materials="0, 2"), dict(stitch="garter", row_materials=(0, 2)), None),
    ("knit", dict(stitch="purl", yarn_plies=2), dict(stitch="purl"), dict(plies=2)),
]


@pytest.mark.parametrize("kind, props, spec_values, yarn_values", CLOTH_CASES)
def test_cloth_tile_matches_backend(source_addon, kind, props, spec_values, yarn_values):
    sides = props.get("sides", 8)
    result = getattr(bpy.ops.loomlight, f"add_{kind}")(preset="CUSTOM", **props)
    assert result == {'FINISHED'}
    cloth, mesh_tile = backend_cloth(kind, spec_values, yarn_values, sides)
    empty, mesh_obj, curve_obj = tile_objects_of(kind)
    assert mesh_obj.parent is empty and curve_obj.parent is empty
    mesh = mesh_obj.data
    assert (len(mesh.vertices), len(mesh.polygons)) == (mesh_tile.n_vertices, mesh_tile.n_faces)
    for obj in (empty, mesh_obj, curve_obj):
        assert tuple(obj["loomlight_period"]) == pytest.approx(tuple(cloth.period))
        assert obj["loomlight_kind"] == kind
    n_materials = mesh_tile.material_count
    assert len(mesh_obj.material_slots) == len(curve_obj.material_slots) == n_materials
    assert [s.material.get("loomlight_material") for s in mesh_obj.material_slots] == list(cloth.material_names)
    used = np.empty(len(mesh.polygons), np.int32)
    mesh.polygons.foreach_get("material_index", used)
    np.testing.assert_array_equal(used, mesh_tile.face_material)
    curve = curve_obj.data
    assert len(curve.splines) == len(cloth.yarns) and curve.bevel_depth == 1.0
    for spline, yarn in zip(curve.splines, cloth.yarns):
        assert len(spline.bezier_points) == yarn.n_segments + 1
        assert spline.bezier_points[0].radius == pytest.approx(yarn.radius)
        assert tuple(spline.bezier_points[-1].co) == pytest.approx(tuple(yarn.control[-1, 3]), abs=1e-6)
    stored = stored_params(mesh_obj)
    assert stored["kind"] == kind and stored["mesh"]["sides"] == sides
    assert stored["yarn"]["plies"] == (yarn_values or {}).get("plies", 1)
    back = mesh_tile_from(mesh_obj)
    np.testing.assert_allclose(back.vertices, mesh_tile.vertices, atol=1e-5)
    np.testing.assert_array_equal(back.faces, mesh_tile.faces)
    np.testing.assert_allclose(back.uv, mesh_tile.uv, atol=1e-6)
    np.testing.assert_array_equal(back.face_material, mesh_tile.face_material)
    assert back.material_names == tuple(cloth.material_names)
    assert tuple(back.period) == pytest.approx(tuple(mesh_tile.period))


def mesh_tile_from(obj):
    from loomlight.addon.data.tile_objects import mesh_tile_from_object

    return mesh_tile_from_object(obj)


@pytest.mark.parametrize("kind, props, match", [
    ("weave", dict(pattern="twill 0/2"), "weave: pattern: twill"),
    ("weave", dict(pattern="10,0"), "rows differ in length"),
    ("weave", dict(warp_radius=0.75), "do not fit their spacing"),
    ("weave", dict(warp_materials="0, x"), "warp_materials"),
    ("weave", dict(yarn_fibre_layout="bitmap"), "cross_section"),
    ("knit", dict(stitch="rib1x1", stitches=3), "use a multiple of 2"),
    ("knit", dict(yarn_radius=0.5), "yarn too thick"),
])
def test_invalid_cloth_parameters_report_and_create_nothing(source_addon, kind, props, match):
    before = data_names()
    with pytest.raises(RuntimeError) as info:
        getattr(bpy.ops.loomlight, f"add_{kind}")(preset="CUSTOM", **props)
    message = str(info.value)
    assert "Traceback" not in message and match in message, message
    assert data_names() == before


@pytest.mark.parametrize("kind", ["weave", "knit"])
def test_cloth_presets_fill_parameters(source_addon, kind):
    from loomlight.addon.data import tile_presets

    found = tile_presets.presets_of_kind(kind)
    assert found, f"no bundled {kind} presets found in presets/"
    for stem, preset in found.items():
        assert getattr(bpy.ops.loomlight, f"add_{kind}")(preset=stem) == {'FINISHED'}
        empty, mesh_obj, curve_obj = tile_objects_of(stem)
        cloth, mesh_tile = preset.cloth(), preset.mesh()
        assert tuple(empty["loomlight_period"]) == pytest.approx(tuple(cloth.period))
        stored = stored_params(empty)
        assert stored[kind] == getattr(preset, kind).to_dict()  # float properties give the decimals back
        assert stored["yarn"] == preset.yarn.to_dict() and stored["mesh"] == preset.mesh_settings.to_dict()
        assert len(curve_obj.data.splines) == len(cloth.yarns)
        assert (len(mesh_obj.data.vertices), len(mesh_obj.data.polygons)) == (mesh_tile.n_vertices, mesh_tile.n_faces)
        assert len(mesh_obj.material_slots) == mesh_tile.material_count
        assert [s.material.name for s in mesh_obj.material_slots][:len(preset.materials)] == [
            f"Loomlight {stem} {m.name}" for m in preset.materials]


def test_undo_and_redo_of_a_weave(source_addon):
    bpy.ops.ed.undo_push(message="before the weave")
    before = data_names()
    assert bpy.ops.loomlight.add_weave('EXEC_DEFAULT', True, preset="CUSTOM", pattern="twill 2/2") == {'FINISHED'}
    with_tile = data_names()
    assert {"weave", "weave Mesh", "weave Yarns"} <= set(with_tile["objects"]) and with_tile["curves"] == ["weave Yarns"]
    bpy.ops.ed.undo()
    assert data_names() == before
    bpy.ops.ed.redo()
    assert data_names() == with_tile
    _, mesh_obj, curve_obj = tile_objects_of("weave")
    assert tuple(mesh_obj["loomlight_period"]) == (4.0, 4.0) and len(curve_obj.data.splines) == 8


def test_without_the_undo_option_there_is_nothing_to_undo(source_addon):
    """The check above is real: an operator without UNDO in bl_options pushes no step."""

    class LOOMLIGHT_OT_no_undo_probe(bpy.types.Operator):
        bl_idname = "loomlight.no_undo_probe"
        bl_label = "Probe"
        bl_options = {'REGISTER'}

        def execute(self, context):
            context.collection.objects.link(bpy.data.objects.new("probe", None))
            return {'FINISHED'}

    bpy.utils.register_class(LOOMLIGHT_OT_no_undo_probe)
    try:
        bpy.ops.ed.undo_push(message="before")
        bpy.ops.ed.undo_push(message="before, 2")
        bpy.ops.loomlight.no_undo_probe('EXEC_DEFAULT', True)
        bpy.ops.ed.undo()  # goes back to "before": the probe was never a step of its own
        assert "probe" not in bpy.data.objects
        bpy.ops.ed.redo()
        assert "probe" not in bpy.data.objects  # and redo cannot bring it back
    finally:
        bpy.utils.unregister_class(LOOMLIGHT_OT_no_undo_probe)


def test_default_is_the_demo_preset(source_addon):
    from loomlight.precompute import presets

    assert bpy.ops.loomlight.add_heightfield() == {'FINISHED'}
    assert presets.DEFAULT_PRESET.stem in bpy.data.objects


@pytest.mark.parametrize("kind", ["weave", "knit"])
def test_cloth_preset_choice_in_the_redo_panel(source_addon, kind):
    from loomlight.addon.data import tile_presets
    from loomlight.addon.ops import add_tile
    from loomlight.addon.ops.param_groups import matrix_text
    from loomlight.precompute import presets

    bundled = {p.stem for p in presets.bundled() if f"[{kind}]" in p.read_text()}
    assert bundled and set(tile_presets.presets_of_kind(kind)) == bundled
    items = [i[0] for i in add_tile.preset_items(kind)]
    assert set(items) == bundled | {"CUSTOM"}
    props = bpy.context.window_manager.operator_properties_last(f"loomlight.add_{kind}")
    for stem in sorted(bundled):
        props.preset = stem
        preset = tile_presets.presets_of_kind(kind)[stem]
        spec = getattr(preset, kind)
        if kind == "weave":
            assert props.pattern == matrix_text(spec.pattern)
            assert props.warp_radius == pytest.approx(spec.warp_radius)
        else:
            assert props.stitch == spec.stitch and props.stitches == spec.stitches
        assert props.yarn_plies == preset.yarn.plies and props.sides == preset.mesh_settings.sides


class RecordingLayout:
    """Stands in for a UILayout: records the properties drawn."""

    def __init__(self, drawn):
        self.drawn = drawn
        self.enabled = True
        self.use_property_split = self.use_property_decorate = False

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, name
        self.drawn.append(name)

    def column(self, **kwargs):
        return self

    def separator(self, **kwargs):
        pass

    def label(self, **kwargs):
        pass


@pytest.mark.parametrize("idname, expected", [
    ("loomlight.add_weave", {"preset", "pattern", "warp_radius", "mesher", "sides", "yarn_plies", "warp_materials"}),
    ("loomlight.add_knit", {"preset", "stitch", "rows", "row_materials", "sides", "yarn_fibre_twist"}),
    ("loomlight.add_heightfield", {"preset", "generator", "resolution", "extent", "periodic", "weave_pattern"}),
])
def test_redo_panel_draws_existing_properties(source_addon, idname, expected):
    from loomlight.addon.ops import add_tile

    cls = next(c for c in add_tile.OPERATORS if c.bl_idname == idname)
    props = bpy.context.window_manager.operator_properties_last(idname)
    drawn = []
    fake = type("Fake", (), {})()
    fake.layout, fake.builder = RecordingLayout(drawn), cls.builder
    for name in props.bl_rna.properties.keys():
        if name != "rna_type":
            setattr(fake, name, getattr(props, name))
    fake.bl_rna = props.bl_rna
    add_tile.AddTileMixin.draw(fake, bpy.context)
    assert expected <= set(drawn)
    if idname == "loomlight.add_heightfield":
        assert not any(name.startswith("corduroy_") for name in drawn)  # only the chosen generator's


def test_implicit_mesher(source_addon):
    from loomlight.precompute.geometry import implicit, weave, yarn

    assert bpy.ops.loomlight.add_weave(preset="CUSTOM", mesher="implicit", voxel=1.0) == {'FINISHED'}
    cloth = weave.build_weave(weave.WeaveSpec(), yarn.YarnSpec(), name="weave")
    # voxel is a fraction of the thinnest yarn radius, as in presets.
    expected = implicit.implicit_mesh(cloth, voxel=1.0 * min(y.radius for y in cloth.yarns))
    _, mesh_obj, curve_obj = tile_objects_of("weave")
    assert (len(mesh_obj.data.vertices), len(mesh_obj.data.polygons)) == (expected.n_vertices, expected.n_faces)
    assert stored_params(mesh_obj)["mesh"]["mesher"] == "implicit" and len(curve_obj.data.splines) == 4
    back = mesh_tile_from(mesh_obj)
    assert back.uv is None if expected.uv is None else back.uv.shape == expected.uv.shape

"""Knit Volume in Blender (thesis 9.2.2–9.3): the shells modifier, the material, apply/remove, EEVEE vs the CPU twin.

The volumes are synthetic (``tests.precompute.knit_volumes``: known fields,
written with the ``volume`` codec), so the tests do not wait for a
voxelizer bake. The renders are 32×32: a 2×2 plane with Tiling 2 under an
orthographic camera puts every pixel centre on a texel centre of a 16×16
slice (Closest reads: no sub-pixel jitter matters), one pixel is one
level-0 voxel (footprint 1: level 0), one sun, black world, view transform
Standard: the 8-bit pixels must be within 2/255 of the twin's sRGB values.
"""

import importlib
import math

import bpy
import numpy as np
import pytest
from mathutils import Matrix

from tests.addon import _cloth
from tests.precompute import knit_volumes as kv

SIZE = 32
TILING = 2.0
LAYERS = 4
TOLERANCE = 2.0 / 255.0


@pytest.fixture(scope="module")
def knit_bundle(source_addon, tmp_path_factory):
    return kv.write_bundle(kv.stitch_like(shape=(4, 16, 16)), tmp_path_factory.mktemp("knit") / "knit.loom")


@pytest.fixture(scope="module")
def chart_bundle(source_addon, tmp_path_factory):
    vol = kv.stitch_like(shape=(4, 16, 16), chart=kv.stripe_chart())
    return kv.write_bundle(vol, tmp_path_factory.mktemp("chart") / "chart.loom", name="knit-chart")


def apply_volume(bundle_path, obj):
    bpy.context.scene.loomlight.bundle_path = str(bundle_path)
    for o in bpy.context.selected_objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return bpy.ops.loomlight.apply_material(kind='VOLUME')


def test_apply_adds_modifier_and_material_idempotently_and_remove_takes_both(knit_bundle):
    from loomlight.addon.nodes import knit_shells, knit_volume

    bpy.ops.mesh.primitive_plane_add(size=2)
    plane = bpy.context.object
    assert apply_volume(knit_bundle, plane) == {'FINISHED'}
    mat = plane.active_material
    assert mat.name == "Knit Volume (knit-test)" and mat.loomlight.kind == 'VOLUME'
    mod = knit_shells.shells_modifier(plane)
    # Layers As = Marched (the default): one surface, the material marches the panel's 8 layers
    assert mod is not None and knit_shells.modifier_input(mod, "Layers") == 1
    assert knit_volume.marched_steps(mat) == 8
    groups = sorted(g.name for g in bpy.data.node_groups)
    counts = (len(bpy.data.materials), len(bpy.data.images), len(plane.modifiers))
    assert apply_volume(knit_bundle, plane) == {'FINISHED'}
    assert plane.active_material == mat and len(plane.material_slots) == 1
    assert sorted(g.name for g in bpy.data.node_groups) == groups
    assert (len(bpy.data.materials), len(bpy.data.images), len(plane.modifiers)) == counts
    # Layers As = Shells: K copies of the mesh, depth attribute inside first, the material marches none
    bpy.context.scene.loomlight_knit.method = 'SHELLS'
    try:
        assert apply_volume(knit_bundle, plane) == {'FINISHED'}
    finally:
        bpy.context.scene.loomlight_knit.method = 'MARCH'
    assert knit_volume.marched_steps(plane.active_material) == 1
    dg = bpy.context.evaluated_depsgraph_get()
    mesh = plane.evaluated_get(dg).to_mesh()
    depth = np.array([d.value for d in mesh.attributes["loomlight_depth"].data])
    thickness = np.array([d.value for d in mesh.attributes["loomlight_thickness"].data])
    assert len(mesh.polygons) == 8 and np.all(np.diff(depth) >= 0) and depth[0] == pytest.approx(1 / 16)
    assert np.allclose(thickness, knit_shells.modifier_input(mod, "Thickness"))
    plane.evaluated_get(dg).to_mesh_clear()
    assert bpy.ops.loomlight.remove_material() == {'FINISHED'}
    assert knit_shells.shells_modifier(plane) is None and len(plane.data.materials) == 0
    assert not [m for m in bpy.data.materials if m.loomlight.kind == 'VOLUME']
    assert not [g for g in bpy.data.node_groups if g.get("loomlight_builder")]


def test_bad_bundle_is_one_line_and_changes_nothing(tmp_path, source_addon):
    bpy.ops.mesh.primitive_plane_add(size=2)
    plane = bpy.context.object
    bad = tmp_path / "nothing.loom"
    bad.mkdir()
    before = (len(bpy.data.materials), len(plane.modifiers), len(bpy.data.node_groups))
    with pytest.raises(RuntimeError, match="nothing.loom"):
        apply_volume(bad, plane)
    assert (len(bpy.data.materials), len(plane.modifiers), len(bpy.data.node_groups)) == before


def test_register_unregister_leave_nothing_behind(source_addon, state):
    source_package = source_addon
    source_package.unregister()  # the module fixture registered it
    before = state.snapshot("loomlight")
    source_package.register()
    assert hasattr(bpy.types.Scene, "loomlight_knit")
    source_package.unregister()
    state.assert_same(before, state.snapshot("loomlight"))
    source_package.register()  # the module fixture's state for the tests after this one


def scene_with_volume(bundle_path, sun_rotation, *, per_light=True, method="MARCH", tilt=0.0, thickness=0.05):
    """The knit volume on the test plane: LAYERS layers marched on one surface (MARCH; BARE: on the plane
    itself, no Knit Shells modifier) or as LAYERS meshes (SHELLS).

    ``tilt`` (degrees) turns the plane about x, its length stretched by 1 / cos so that it still fills
    the view with one pixel per texel row: the view then crosses the layers obliquely (parallax).
    """
    from loomlight.addon.nodes import knit_shells, knit_volume
    from loomlight.precompute import bundle

    plane, sun = _cloth.plane_scene(SIZE, sun_rotation=sun_rotation, strength=3.0)
    length = 2.0 / math.cos(math.radians(tilt))
    if tilt:
        plane.data.transform(Matrix.Diagonal((1.0, length / 2.0, 1.0, 1.0)))
        plane.rotation_euler = (math.radians(tilt), 0.0, 0.0)
    b = bundle.open(bundle_path)
    marched = method in ("MARCH", "BARE")
    mat = knit_volume.build_volume_material(b, bpy.context.scene, tiling=TILING, interpolation='Closest',
                                            uv_scale=(2.0, length), steps=LAYERS if marched else 1)
    plane.data.materials.append(mat)
    if method != "BARE":  # BARE: the marched material on the mesh alone (an asset dropped before Fit)
        knit_shells.ensure_modifier(plane, layers=1 if marched else LAYERS, thickness=thickness)
    node = mat.node_tree.nodes[knit_volume.GROUP_NODE]
    node.inputs["Shadow Casting"].default_value = 0.0  # the plane's own shadow map stays out of the comparison
    if not per_light:
        mat.node_tree.links.new(node.outputs["Key Light"], mat.node_tree.nodes["EEVEE Output"].inputs["Surface"])
    bpy.context.view_layer.update()
    return b, sun, mat


def twin(b, sun, plane=None, thickness=0.0):
    """The CPU twin's sRGB image of the scene (:func:`scene_with_volume`; ``plane``: its tangent frame)."""
    from loomlight.precompute import shading

    volshade = importlib.import_module("loomlight.precompute.volume.shade")
    frame = np.eye(3) if plane is None else np.array(plane.matrix_world.to_3x3())  # columns T, B, N
    light = frame.T @ np.array(sun.matrix_world.to_3x3().col[2])
    view = frame.T @ np.array([0.0, 0.0, 1.0])
    length = 2.0 / max(float(frame[2, 2]), 1e-9)  # the plane's length along v (2 / cos tilt)
    uv = shading.pixel_uvs(SIZE, SIZE)
    # where each pixel's ray crosses the middle of the volume: half the thickness up the normal
    uv = uv + np.array([0.0, 0.5 * thickness * view[1] / view[2] / length])
    e = sun.data.energy * np.array(sun.data.color)
    colour, _ = volshade.shells(b.volume, uv, light, view, layers=LAYERS, tiling=TILING,
                                height=(thickness / 2.0, thickness / length),
                                materials=volshade.KnitMaterials.from_bundle(b), irradiance=e,
                                interpolation="closest", footprint=1.0)
    return np.round(shading.to_srgb(colour) * 255.0) / 255.0


@pytest.mark.slow
@pytest.mark.parametrize("method", ["MARCH", "SHELLS", "BARE"])
def test_eevee_render_of_a_flat_patch_matches_the_cpu_twin(knit_bundle, tmp_path, method):
    b, sun, mat = scene_with_volume(knit_bundle, (40.0, 0.0, 30.0), method=method)
    assert mat.loomlight.light_mode == 'PER_LIGHT'
    ref = twin(b, sun)
    _gpu, diff = _cloth.render_against(tmp_path / "knit.png", ref, f"knit volume per-light, {method}")
    assert ref.max() > 0.2 and ref.std() > 0.02, "the patch should show its structure"
    assert diff.max() <= TOLERANCE + 1e-6


#: Tilt and thickness that put every layer's read of every pixel on a texel centre of the 16² slices:
#: at height h the ray is h · tan(tilt) further along the plane, 16 · h · sin(tilt) texel rows
#: (the plane's texels are 1 / (16 cos) long): 2 rows per layer, 4 from the base to the middle.
TILT = 45.0
TILTED_THICKNESS = 2.0 * LAYERS / (16.0 * math.sin(math.radians(TILT)))


@pytest.mark.slow
@pytest.mark.parametrize("method", ["MARCH", "SHELLS"])
def test_oblique_view_reads_each_layer_where_the_ray_crosses_it(knit_bundle, tmp_path, method):
    """Parallax: the marched layers and the shell meshes against the twin, seen at 45° (both must shift)."""
    b, sun, mat = scene_with_volume(knit_bundle, (40.0, 0.0, 30.0), method=method, tilt=TILT,
                                    thickness=TILTED_THICKNESS)
    ref = twin(b, sun, bpy.data.objects["Plane"], TILTED_THICKNESS)
    flat = twin(b, sun, bpy.data.objects["Plane"], 0.0)  # what a read without parallax would give
    gpu, diff = _cloth.render_against(tmp_path / "oblique.png", ref, f"knit volume at 45°, {method}")
    rows = slice(8, SIZE - 8)  # the layers' projections end up to 7 rows apart near the plane's edges
    assert np.abs(flat - ref)[rows].mean() > 5 * TOLERANCE, "the test should see the parallax"
    assert diff[rows].max() <= TOLERANCE + 1e-6


@pytest.mark.slow
def test_stripe_chart_in_eevee_colours_loops_by_their_row_and_legs_by_the_next(chart_bundle, tmp_path):
    b, sun, _mat = scene_with_volume(chart_bundle, (20.0, 0.0, 10.0), per_light=False)
    ref = twin(b, sun)
    gpu, diff = _cloth.render_against(tmp_path / "chart.png", ref, "knit chart key light")
    assert diff.max() <= TOLERANCE + 1e-6
    # known positions: stitch rows are 16 pixels tall; loops in the lower half, legs in the upper half
    loop0, legs0 = gpu[4, 4], gpu[12, 4]      # stitch row 0 (red), its legs: row 1 (blue)
    loop1, legs1 = gpu[20, 4], gpu[28, 4]     # stitch row 1 (blue), its legs: row 2 = row 0 (red)
    assert loop0[0] > loop0[2] and legs0[2] > legs0[0]
    assert loop1[2] > loop1[0] and legs1[0] > legs1[2]


def evaluated_layers(obj):
    """(depth, cull, z of the first vertex) per evaluated face of ``obj``, in face order."""
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    mesh = ev.to_mesh()
    try:
        depth = [d.value for d in mesh.attributes["loomlight_depth"].data]
        cull = [c.value for c in mesh.attributes["loomlight_cull"].data]
        out = [(depth[p.vertices[0]], cull[p.vertices[0]], mesh.vertices[p.vertices[0]].co.z) for p in mesh.polygons]
    finally:
        ev.to_mesh_clear()
    return out


def test_shells_layers_two_pass_and_thickness_group(source_addon):
    from loomlight.addon.nodes import knit_shells

    bpy.ops.mesh.primitive_plane_add(size=2)
    plane = bpy.context.object
    mod = knit_shells.ensure_modifier(plane, layers=3, thickness=0.3)
    layers = evaluated_layers(plane)
    assert [round(d, 6) for d, _, _ in layers] == [round((i + 0.5) / 3, 6) for i in range(3)]
    assert [round(z, 6) for _, _, z in layers] == [0.05, 0.15, 0.25] and {c for _, c, _ in layers} == {0.0}
    knit_shells.set_modifier_input(mod, "Two Pass", True)
    plane.data.update()
    layers = evaluated_layers(plane)
    # outside-in with front faces culled (+1), then inside-out with back faces culled (-1)
    assert [(round(d * 6), c) for d, c, _ in layers] == [(5, 1.0), (3, 1.0), (1, 1.0), (1, -1.0), (3, -1.0), (5, -1.0)]
    # a vertex group scales the thickness per vertex
    knit_shells.set_modifier_input(mod, "Two Pass", False)
    group = plane.vertex_groups.new(name="cuff")
    group.add([0, 1, 2, 3], 0.5, 'REPLACE')
    knit_shells.ensure_modifier(plane, thickness_group="cuff")
    assert [round(z, 6) for _, _, z in evaluated_layers(plane)] == [0.025, 0.075, 0.125]
    assert knit_shells.modifier_input(mod, "Layers") == 3  # inputs not passed stay
    assert len(plane.modifiers) == 1 and len([g for g in bpy.data.node_groups if g.name == knit_shells.GROUP_NAME]) == 1


def test_default_thickness_follows_the_tile(knit_bundle):
    from loomlight.addon.nodes import knit_shells

    bpy.ops.mesh.primitive_plane_add(size=2)
    plane = bpy.context.object
    assert apply_volume(knit_bundle, plane) == {'FINISHED'}
    mat = plane.active_material
    tile_world_u = mat.loomlight.uv_scale[0] / mat.node_tree.nodes["Knit Volume"].inputs["Tiling"].default_value[0]
    mod = knit_shells.shells_modifier(plane)
    # the synthetic tile is 1 × 1 × 0.5 (tile units): the shells are half a tile's width thick
    assert knit_shells.modifier_input(mod, "Thickness") == pytest.approx(0.5 * tile_world_u, rel=1e-6)
    assert mat.loomlight.use_real_scale and tile_world_u == pytest.approx(0.001, rel=1e-6)


def test_set_knit_chart_reads_the_file_or_reports_one_line(knit_bundle, tmp_path):
    from loomlight.addon.nodes import knit_volume

    bpy.ops.mesh.primitive_plane_add(size=2)
    plane = bpy.context.object
    assert apply_volume(knit_bundle, plane) == {'FINISHED'}
    nodes = plane.active_material.node_tree.nodes
    assert nodes[knit_volume.LOOP_NODE].image is None and nodes["Knit Volume"].inputs["Use Chart"].default_value == 0
    chart = tmp_path / "stripes.toml"
    chart.write_text("rows = [[1, 1, 0], [0, 0, 1]]\n", encoding="utf-8")  # top row first
    bpy.context.scene.loomlight_knit.chart = str(chart)
    assert bpy.ops.loomlight.set_knit_chart() == {'FINISHED'}
    img = nodes[knit_volume.LOOP_NODE].image
    assert img is not None and nodes[knit_volume.LEGS_NODE].image == img and tuple(img.size) == (3, 2)
    assert tuple(nodes[knit_volume.CHART_NODE].inputs["Chart Size"].default_value)[:2] == (3.0, 2.0)
    assert nodes["Knit Volume"].inputs["Use Chart"].default_value == 1.0
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    bpy.context.scene.loomlight_knit.chart = str(bad)
    with pytest.raises(RuntimeError, match="bad.png"):
        bpy.ops.loomlight.set_knit_chart()
    assert nodes[knit_volume.LOOP_NODE].image == img  # nothing changed


@pytest.mark.slow
def test_eevee_reads_the_mip_level_of_the_footprint(knit_bundle, tmp_path):
    from loomlight.precompute import shading

    size = SIZE // 2  # one pixel = 2 level-0 voxels: level 1 exactly, its texel centres at the pixel centres
    b, sun, _mat = scene_with_volume(knit_bundle, (30.0, 0.0, -60.0), per_light=False)
    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = size
    volshade = importlib.import_module("loomlight.precompute.volume.shade")
    light = np.array(sun.matrix_world.to_3x3().col[2])
    colour, _ = volshade.shells(b.volume, shading.pixel_uvs(size, size), light, (0.0, 0.0, 1.0), layers=LAYERS,
                                tiling=TILING, materials=volshade.KnitMaterials.from_bundle(b),
                                irradiance=sun.data.energy * np.array(sun.data.color), interpolation="closest",
                                footprint=2.0)
    ref = np.round(shading.to_srgb(colour) * 255.0) / 255.0
    level0, _ = volshade.shells(b.volume, shading.pixel_uvs(size, size), light, (0.0, 0.0, 1.0), layers=LAYERS,
                                tiling=TILING, materials=volshade.KnitMaterials.from_bundle(b),
                                irradiance=sun.data.energy * np.array(sun.data.color), interpolation="closest")
    assert np.abs(shading.to_srgb(level0) - ref).max() > 4 * TOLERANCE, "level 1 should differ from level 0"
    _gpu, diff = _cloth.render_against(tmp_path / "mip.png", ref, "knit volume level 1")
    assert diff.max() <= TOLERANCE + 1e-6


def test_load_bundle_takes_a_volume_bundle_and_auto_picks_the_knit_volume(knit_bundle):
    from loomlight.addon.nodes import materials
    from loomlight.precompute import bundle

    assert materials.material_kind(bundle.open(knit_bundle)) == 'VOLUME'
    assert bpy.ops.loomlight.load_bundle(filepath=str(knit_bundle)) == {'FINISHED'}
    bpy.ops.mesh.primitive_plane_add(size=2)
    plane = bpy.context.object
    assert bpy.ops.loomlight.apply_material(kind='AUTO') == {'FINISHED'}
    assert plane.active_material.loomlight.kind == 'VOLUME' and len(plane.modifiers) == 1
    # a rebake's refresh rebuilds it in place, keeping its edits
    node = plane.active_material.node_tree.nodes["Knit Volume"]
    node.inputs["Strength"].default_value = 0.5
    assert materials.refresh_materials(bundle.open(knit_bundle), bpy.context.scene) == 1
    assert plane.active_material.node_tree.nodes["Knit Volume"].inputs["Strength"].default_value == 0.5


class _Layout:
    """Records what a panel draws: (data, property) pairs and labels, in sub-layouts too."""

    def __init__(self, log):
        self.log = log

    def _sub(self, *args, **kwargs):
        return _Layout(self.log)

    box = row = column = _sub

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, f"{data!r} has no property {name!r}"
        self.log.append((data, name, kwargs.get("text")))

    def label(self, **kwargs):
        self.log.append(("label", kwargs.get("text", ""), None))

    def operator(self, idname, **kwargs):
        self.log.append(("operator", idname, None))
        return type("Props", (), {})()


def test_the_panel_section_edits_the_active_objects_shells(knit_bundle):
    from loomlight.addon.nodes import knit_shells
    from loomlight.addon.ui import knit_panel

    bpy.ops.mesh.primitive_plane_add(size=2)
    plane = bpy.context.object
    assert apply_volume(knit_bundle, plane) == {'FINISHED'}
    log = []
    knit_panel.draw_knit(_Layout(log), bpy.context)
    knit = bpy.context.scene.loomlight_knit
    assert {n for d, n, _ in log if d == knit} == {"layers", "method", "thickness", "thickness_group", "two_pass",
                                                   "chart", "diffuse"}
    assert ("operator", "loomlight.set_knit_chart", None) in log
    mod = knit_shells.shells_modifier(plane)
    # a marching material: the modifier's Layers are the drawn surfaces, the marched layers are said
    texts = {"Surfaces", *knit_panel.SHELL_INPUTS[1:]}
    shown = {text: (d, n) for d, n, text in log if text in texts}
    assert set(shown) == texts
    assert any(d == "label" and n == "8 layers marched per surface" for d, n, _ in log)
    data, name = shown["Surfaces"]
    setattr(data, name, 5)  # what the panel's field writes reaches the modifier
    assert knit_shells.modifier_input(mod, "Layers") == 5
    assert any(d == "label" and n.startswith("Chart: none") for d, n, _ in log)

"""The BTF cloth material (thesis 7.4.2): node group, EEVEE vs the CPU model, holes, Cycles, continuity.

A tiny BTF (8 views × 8 lights at 16², 1 bounce) of the plain-weave-cotton
mesh tile (which has holes between the yarns) is baked once per module with
the CLI. As in ``test_cloth_gpu.py`` a 2×2 plane fills an orthographic
camera looking down; Tiling 2 on 16² images puts every pixel centre of the
32×32 render on a texel centre and the atlas is sampled Closest, so each
pixel is one texel of the CPU model (``precompute.shading.BTFCloth``). The light
and view grids are 4×4: the view from the zenith lies in the middle of a
grid cell, so the view blend uses all four nodes. Two EEVEE renders (the
per-light and the key-light mode), one tiny Cycles render. The distance
blend to the BRDF level needs a bundle with a brdf product too: a small
mesh bake of the plain-weave-cotton preset; one EEVEE render of the far
level against its CPU twin (``BTFCloth.from_brdf``), one tiny Cycles render
of the blended material.
"""

import shutil
import subprocess
import sys
import time

import bpy
import numpy as np
import pytest

from tests.addon import _cloth

SIZE = 32
TILING = 2.0
GRID = 4
TOLERANCE = 2.0 / 255.0
WORLD = (0.03, 0.06, 0.12)


@pytest.fixture(scope="module")
def lod_bundle(source_addon, tmp_path_factory):
    """A mesh bake of the plain-weave-cotton preset, small: it has both a brdf and a btf product."""
    folder = tmp_path_factory.mktemp("btf_lod")
    text = (_cloth.REPO / "presets/plain-weave-cotton.toml").read_text()
    text += ("\n[bake]\ndirections = 32\nbounces = 1\nbrdf_lights = 16\nbrdf_views = 16\n"
             "btf_lights = 16\nbtf_views = 16\nbtf_resolution = 16\n")
    (folder / "cotton.toml").write_text(text)
    out = folder / "cotton.loom"
    subprocess.run([sys.executable, "-m", "precompute", "bake", str(folder / "cotton.toml"), "--out", str(out),
                    "--quiet"], cwd=_cloth.REPO, check=True, capture_output=True, text=True, timeout=300)
    return out


@pytest.fixture(scope="module")
def btf_bundle(source_addon, tmp_path_factory):
    return _cloth.bake_tiny_btf(tmp_path_factory.mktemp("btf"))


def open_model(path):
    from loomlight.precompute import bundle
    from loomlight.precompute import shading

    return shading.BTFCloth.from_bundle(bundle.open(path), GRID)


def data_state():
    return {attr: sorted(i.name for i in getattr(bpy.data, attr))
            for attr in ("images", "objects", "meshes", "materials", "node_groups", "worlds")}


# -- node group ------------------------------------------------------------------


@pytest.mark.slow
def test_group_build_is_idempotent_and_failure_leaves_nothing(btf_bundle, monkeypatch):
    from loomlight.addon.data import bundle_images
    from loomlight.addon.nodes import btf_cloth
    from loomlight.precompute import bundle

    b = bundle.open(btf_bundle)
    image, model = bundle_images.btf_image(b, GRID)
    g1 = btf_cloth.build(b, image, model)
    n1, names = len(g1.nodes), {n.name for n in g1.nodes}
    image2, model2 = bundle_images.btf_image(b, GRID)
    g2 = btf_cloth.build(b, image2, model2)
    assert image2 == image, "the atlas image is reused"
    assert g1 == g2 and len(g2.nodes) == n1 and {n.name for n in g2.nodes} == names
    main = btf_cloth.group_name(b.name)
    assert sorted(t.name for t in bpy.data.node_groups) == [main, f"{main} · levels", f"{main} · taps"]
    taps = bpy.data.node_groups[f"{main} · taps"]
    height, width = model.shape
    assert tuple(image.size) == (width, height) and model.levels == 5  # 16², 8², 4², 2², 1²
    assert image.filepath.endswith("btf_grid.exr"), "the bundle's prepared atlas, not a derived image"
    inputs = [s.name for s in g2.interface.items_tree if s.item_type == 'SOCKET' and s.in_out == 'INPUT']
    assert inputs[:8] == ["UV", "Tiling", "Strength", "Tint", "UV Scale", "Pixel Size", "Pixel Angle", "Filter Bias"]
    outputs = [s.name for s in g2.interface.items_tree if s.in_out == 'OUTPUT']
    # One shared taps group (4 view taps on the one dithered level) used once for the ambient column and 4 times
    # per light output.
    textures = [n for n in taps.nodes if n.bl_idname == "ShaderNodeTexImage"]
    assert len(textures) == 4 and not any(n.bl_idname == "ShaderNodeTexImage" for n in g2.nodes)
    assert {n.interpolation for n in textures} == {'Closest'}, "no hardware mip level from the fract jumps"
    uses = [n for n in g2.nodes if n.bl_idname == "ShaderNodeGroup" and n.node_tree == taps]
    assert len(uses) == 1 + 4 * (2 if "Per-Light" in outputs else 1)
    closest = btf_cloth.build(b, image, model, name="closest", interpolation='Closest')
    assert sum(n.bl_idname == "ShaderNodeTexImage" for n in bpy.data.node_groups["closest · taps"].nodes) == 4
    assert "closest · levels" not in bpy.data.node_groups
    bpy.data.node_groups.remove(closest)
    bpy.data.node_groups.remove(bpy.data.node_groups["closest · taps"])

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(btf_cloth, "_grid_taps", broken)
    with pytest.raises(RuntimeError):
        btf_cloth.build(b, image, model)
    assert len(bpy.data.node_groups) == 0


@pytest.mark.slow
def test_apply_picks_btf_and_remove_cleans_up(btf_bundle):
    from loomlight.addon.ui import panels
    from tests.addon.test_materials import _FakeLayout

    bpy.ops.mesh.primitive_plane_add()
    plane = bpy.context.object
    assert bpy.ops.loomlight.load_bundle(filepath=str(btf_bundle)) == {'FINISHED'}
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    mat = plane.active_material
    assert mat.loomlight.kind == 'BTF' and mat.name.endswith("(BTF)")
    targets = {n.target for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial"}
    assert targets == {'EEVEE', 'CYCLES'}
    if hasattr(mat, "surface_render_method"):
        assert mat.surface_render_method == 'DITHERED'
    n_images = len(bpy.data.images)
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    assert len(bpy.data.images) == n_images and len(bpy.data.materials) == 1
    log = []
    panels.draw_settings(_FakeLayout(log), bpy.context)
    assert any("BTF Cloth" in text for text in log), "the panel shows the material's kind"
    with pytest.raises(RuntimeError, match="heightfield|normals"):
        bpy.ops.loomlight.apply_material(kind='HEIGHTFIELD')
    assert bpy.ops.loomlight.remove_material() == {'FINISHED'}
    assert len(bpy.data.materials) == 0 and len(bpy.data.node_groups) == 0
    assert not any(img.get("loomlight_file") for img in bpy.data.images)


@pytest.mark.parametrize("damage", ["garbage_exr", "missing_exr", "wrong_levels", "old_garbage_exr",
                                    "old_missing_exr", "old_wrong_tiles"])
def test_corrupt_bundle_is_reported_and_changes_nothing(btf_bundle, tmp_path, damage):
    import json

    copy = tmp_path / "copy.loom"
    shutil.copytree(btf_bundle, copy)
    bpy.ops.mesh.primitive_plane_add()
    assert bpy.ops.loomlight.load_bundle(filepath=str(copy)) == {'FINISHED'}
    manifest = json.loads((copy / "bundle.json").read_text())
    if damage.startswith("old_"):  # a bundle baked before the prepared atlas: the btf is resampled
        del manifest["products"]["btf_grid"]
        (copy / "bundle.json").write_text(json.dumps(manifest))
    exr = "btf.exr" if damage.startswith("old_") else "btf_grid.exr"
    if damage.endswith("garbage_exr"):
        (copy / exr).write_bytes(b"garbage")
    elif damage.endswith("missing_exr"):
        (copy / exr).unlink()
    elif damage == "old_wrong_tiles":
        manifest["products"]["btf"]["views"] = manifest["products"]["btf"]["views"][:3]
        (copy / "bundle.json").write_text(json.dumps(manifest))
    else:
        manifest["products"]["btf_grid"]["levels"] = 2
        (copy / "bundle.json").write_text(json.dumps(manifest))
    before = data_state()
    with pytest.raises(RuntimeError) as info:
        bpy.ops.loomlight.apply_material()
    print(f"{damage}: {info.value}")
    assert "Traceback" not in str(info.value) and str(copy) in str(info.value)
    assert data_state() == before


def test_a_bundle_without_the_prepared_atlas_is_resampled_once_and_cached(btf_bundle, tmp_path, monkeypatch):
    """An old bundle (no btf_grid): the first apply resamples and caches atomically; later applies only load."""
    import json

    from loomlight.addon.data import bundle_images
    from loomlight.addon.nodes import materials
    from loomlight.precompute import bundle
    from loomlight.precompute.shading import BTFCloth

    old = tmp_path / "old.loom"
    shutil.copytree(btf_bundle, old)
    manifest = json.loads((old / "bundle.json").read_text())
    del manifest["products"]["btf_grid"]
    (old / "bundle.json").write_text(json.dumps(manifest))
    (old / "btf_grid.exr").unlink()
    b = bundle.open(old)
    mat = materials.build_btf_material(b, bpy.context.scene)
    cache = sorted((tmp_path / "old.loom.cache").iterdir())
    assert [p.name for p in cache] == [bundle_images.btf_cache_file(b, GRID, GRID).name]
    assert not list((tmp_path / "old.loom.cache").glob(".*")), "no temporary files left"
    fresh = BTFCloth.from_btf(b.btf)
    cached = bundle_images.btf_model(b)
    for got, want in zip(cached.levels, fresh.levels):
        np.testing.assert_allclose(got, want, rtol=2e-3, atol=1e-4)
    # A new file (a new session): the cache is loaded, nothing is resampled.
    bpy.data.materials.remove(mat)
    bpy.ops.wm.read_homefile(use_empty=True)
    monkeypatch.setattr(BTFCloth, "from_btf", classmethod(lambda *a, **k: pytest.fail("resampled again")))
    img, layout = bundle_images.btf_image(bundle.open(old))
    assert img.filepath.endswith(cache[0].name) and layout.levels == 5
    materials.build_btf_material(bundle.open(old), bpy.context.scene)
    # A rebake (another manifest): a new cache file replaces the old one.
    monkeypatch.undo()
    (old / "bundle.json").write_text(json.dumps(manifest, indent=1))
    materials.build_btf_material(bundle.open(old), bpy.context.scene)
    again = sorted((tmp_path / "old.loom.cache").iterdir())
    assert len(again) == 1 and again[0] != cache[0]


# -- CPU reference -----------------------------------------------------------------


def test_interpolation_is_continuous_as_the_light_rotates(btf_bundle):
    """Rotating the light by 0.25° steps: no jump above the bilinear bound of the grid data."""
    from loomlight.precompute import shading

    model = open_model(btf_bundle)
    uv = shading.pixel_uvs(16, 16)
    # A ring at 50° from the normal, then a meridian through the zenith (where p has no pole).
    az = np.radians(np.arange(0.0, 360.0, 0.25))
    ring = np.stack([np.sin(np.radians(50)) * np.cos(az), np.sin(np.radians(50)) * np.sin(az),
                     np.full_like(az, np.cos(np.radians(50)))], -1)
    th = np.radians(np.arange(-80.0, 80.0, 0.25))
    meridian = np.stack([np.sin(th) * np.cos(0.3), np.sin(th) * np.sin(0.3), np.cos(th)], -1)
    rgb = model.tiles[:, :-1, ..., :3]
    # Largest difference between neighbouring light nodes (same view node, same texel).
    g = model.grid_lights
    nodes = rgb.reshape(rgb.shape[0], g, g, *rgb.shape[2:])
    d_max = max(np.abs(np.diff(nodes, axis=1)).max(), np.abs(np.diff(nodes, axis=2)).max())
    view = np.array([0.2, -0.1, 0.97])
    for path in (ring, meridian):
        vals = np.stack([model.lookup(uv, l, view)[..., :3] for l in path])
        jumps = np.abs(np.diff(vals, axis=0)).max(axis=(1, 2, 3))
        c = (shading.hemisphere_to_grid(path) + 1) * 0.5 * (g - 1)
        step = np.abs(np.diff(c, axis=0)).sum(axis=1)  # |Δc_x| + |Δc_y| per step
        bound = step * d_max + 1e-6
        assert np.all(jumps <= bound), f"jump {jumps.max():.4f} above the bilinear bound"
        # Popping (nearest node) would jump by up to d_max at once; here every step is a small fraction of it.
        assert jumps.max() < 0.05 * d_max
    assert d_max > 0.05, "the BTF should vary with the light"


def test_cpu_reference_matches_the_btf_at_grid_nodes(btf_bundle):
    """At a grid node the blend is the resampled BTF itself (precompute.measure.btf.sample there)."""
    from loomlight.precompute import bundle
    from loomlight.precompute.measure import btf
    from loomlight.precompute import shading

    model = open_model(btf_bundle)
    b = bundle.open(btf_bundle)
    uv = shading.pixel_uvs(16, 16)
    dirs = shading.grid_directions(GRID)
    l, v = dirs[5], dirs[10]  # interior nodes
    got = model.lookup(uv, l, v)
    want = btf.sample(b.btf, uv, l, v)
    assert np.abs(got[..., :3] - want[..., :3]).max() < 1e-3 * max(1.0, want.max())


# -- renders -----------------------------------------------------------------------


def btf_material(bundle_path, plane, *, per_light: bool):
    from loomlight.addon.nodes import btf_cloth, materials
    from loomlight.precompute import bundle

    b = bundle.open(bundle_path)
    mat = materials.build_btf_material(b, bpy.context.scene, interpolation='Closest', tiling=TILING, grid=GRID)
    # Blended composites the holes exactly in one sample (the formula is checked); the materials are Dithered.
    mat.surface_render_method = 'BLENDED'
    plane.data.materials.append(mat)
    if not per_light:
        group = mat.node_tree.nodes[btf_cloth.group_name(b.name)]
        mat.node_tree.links.new(group.outputs["Key Light"], mat.node_tree.nodes["EEVEE Output"].inputs["Surface"])
    return mat


def world_colour(colour):
    bpy.context.scene.world.node_tree.nodes["Background"].inputs[0].default_value = (*colour, 1.0)


def reference(model, sun, *, strength=1.0):
    from loomlight.precompute import shading

    light = np.array(sun.matrix_world.to_3x3().col[2])
    e = sun.data.energy * np.array(sun.data.color)
    lin = model.shade(shading.pixel_uvs(SIZE, SIZE), light, (0.0, 0.0, 1.0), e, tiling=TILING,
                      ambient=WORLD, background=WORLD, strength=strength)
    return np.round(shading.to_srgb(lin) * 255.0) / 255.0


@pytest.mark.slow
def test_per_light_eevee_matches_cpu_model_and_shows_the_holes(btf_bundle, tmp_path):
    from loomlight.precompute import shading

    plane, sun = _cloth.plane_scene(SIZE, sun_rotation=(50.0, 0.0, 30.0), strength=2.5)
    world_colour(WORLD)
    mat = btf_material(btf_bundle, plane, per_light=True)
    assert mat.loomlight.light_mode == 'PER_LIGHT'
    model = open_model(btf_bundle)
    ref = reference(model, sun)
    gpu, diff = _cloth.render_against(tmp_path / "btf_per_light.png", ref, "BTF per-light")
    assert ref.max() > 0.3, "the test scene should be lit"
    assert diff.max() <= TOLERANCE + 1e-6
    # Holes: where the coverage is low the background shows through (and closing them changes those pixels).
    alpha = model.lookup(shading.pixel_uvs(SIZE, SIZE), (0, 0, 1), (0, 0, 1), tiling=TILING)[..., 3]
    holes = alpha < 0.2
    print(f"coverage from the zenith: min {alpha.min():.3f}, {holes.sum()} hole pixels (< 0.2)")
    assert holes.sum() >= 8, "the plain weave has holes between the yarns"
    bg = shading.to_srgb(np.asarray(WORLD))
    assert np.all(gpu[holes][:, 2] > gpu[holes][:, 0]), "blue background through the holes"
    closed = reference(model, sun, strength=0.0)  # holes closed: the yarn colour there
    assert np.all(np.abs(closed[holes] - bg).max(axis=-1) > np.abs(gpu[holes] - bg).max(axis=-1))
    # Dithered (the materials' mode): opaque texels exact, partly covered ones converge to the blend.
    mat.surface_render_method = 'DITHERED'
    bpy.context.scene.eevee.taa_render_samples = 32
    bpy.context.scene.render.filter_size = 0.0  # the samples of each pixel only (texel = pixel here)
    dithered, ddiff = _cloth.render_against(tmp_path / "btf_dithered.png", ref, "BTF per-light, dithered, 32 samples")
    full = alpha > 1.0 - 1e-3
    print(f"dithered: {full.sum()} opaque pixels max {ddiff[full].max() * 255:.2f}/255; "
          f"partly covered mean {ddiff[~full].mean() * 255:.2f}/255")
    assert full.sum() >= 16 and ddiff[full].max() <= TOLERANCE + 1e-6
    assert ddiff[~full].mean() <= 6.0 / 255.0


@pytest.mark.slow
def test_key_light_eevee_matches_cpu_model(btf_bundle, tmp_path):
    plane, sun = _cloth.plane_scene(SIZE, sun_rotation=(35.0, 0.0, -110.0), strength=3.0)
    world_colour(WORLD)
    sun.data.color = (1.0, 0.9, 0.8)
    btf_material(btf_bundle, plane, per_light=False)
    _gpu, diff = _cloth.render_against(tmp_path / "btf_key_light.png", reference(open_model(btf_bundle), sun),
                                       "BTF key light")
    assert diff.max() <= TOLERANCE + 1e-6


@pytest.mark.slow
def test_mipmap_levels_on_a_flat_plane_match_the_cpu_model(btf_bundle, tmp_path):
    """Tiling 6 on 32 px: λ = log2(3) ≈ 1.58 from the ortho camera's driven Pixel Size: levels 1 and 2 blended."""
    from loomlight.addon.nodes import btf_cloth, materials
    from loomlight.precompute import bundle
    from loomlight.precompute import shading

    plane, sun = _cloth.plane_scene(SIZE, sun_rotation=(40.0, 0.0, 20.0), strength=2.5)
    world_colour(WORLD)
    b = bundle.open(btf_bundle)
    mat = materials.build_btf_material(b, bpy.context.scene, tiling=6.0, uv_scale=(2.0, 2.0))
    mat.surface_render_method = 'BLENDED'
    plane.data.materials.append(mat)
    node = mat.node_tree.nodes[btf_cloth.group_name(b.name)]
    bpy.context.view_layer.update()
    assert node.inputs["Pixel Size"].default_value == pytest.approx(2.0 / SIZE)
    assert node.inputs["Pixel Angle"].default_value == 0.0
    model = shading.BTFCloth.from_bundle(b)
    lod = shading.footprint_lod(model.resolution, 5.0, 1.0, 6.0 / 2.0, pixel_size=2.0 / SIZE)
    assert 1.0 < lod < 2.0
    light = np.array(sun.matrix_world.to_3x3().col[2])
    lin = model.shade(shading.pixel_uvs(SIZE, SIZE), light, (0.0, 0.0, 1.0), sun.data.energy * np.ones(3),
                      tiling=6.0, ambient=WORLD, background=WORLD, interpolation="mipmap", lod=lod)
    ref = np.round(shading.to_srgb(lin) * 255.0) / 255.0
    _gpu, diff = _cloth.render_against(tmp_path / "btf_mipmap.png", ref, "BTF mipmap levels (per-light)")
    assert diff.max() <= TOLERANCE + 1e-6


def test_cycles_renders_the_btf_material(btf_bundle, tmp_path):
    from loomlight.addon.nodes import materials
    from loomlight.precompute import bundle

    plane, sun = _cloth.plane_scene(16, engine='CYCLES')
    scene = bpy.context.scene
    plane.data.materials.append(materials.build_btf_material(bundle.open(btf_bundle), scene))
    t0 = time.perf_counter()
    pixels = _cloth.render_png(tmp_path / "btf_cycles.png")
    print(f"BTF Cycles: render {time.perf_counter() - t0:.1f} s")
    assert np.isfinite(pixels).all() and pixels.mean() > 0.05, "the key light lights the cloth in Cycles"


# -- levels of detail: the distance blend to the BRDF level of the same bundle ---------------------------------------


def lod_material(bundle_path, *, near=5.0, far=20.0, grid=GRID):
    from loomlight.addon.nodes import materials
    from loomlight.precompute import bundle

    scene = bpy.context.scene
    scene.loomlight.use_lod = True
    scene.loomlight.lod_near, scene.loomlight.lod_far = near, far
    return materials.build_btf_material(bundle.open(bundle_path), scene, interpolation='Closest', tiling=TILING,
                                        grid=grid)


@pytest.mark.slow
def test_distance_blend_is_built_idempotently_from_the_same_bundle(lod_bundle):
    from loomlight.addon.nodes import brdf_level, btf_cloth, materials
    from loomlight.addon.ui import panels
    from loomlight.precompute import bundle
    from tests.addon.test_materials import _FakeLayout

    b = bundle.open(lod_bundle)
    assert {"brdf", "btf"} <= set(b.products)
    bpy.ops.mesh.primitive_plane_add()
    mat = lod_material(lod_bundle)
    bpy.context.object.data.materials.append(mat)
    tree = mat.node_tree
    groups = {n.node_tree.name: n.node_tree for n in tree.nodes if n.bl_idname == "ShaderNodeGroup"}
    assert set(groups) == {btf_cloth.group_name(b.name), brdf_level.group_name(b.name)}
    far = groups[brdf_level.group_name(b.name)]
    assert far["loomlight_builder"] == brdf_level.BUILDER and list(far["loomlight_btf_grid"]) == [GRID, GRID]
    assert sum(n.bl_idname == "ShaderNodeMixShader" and n.inputs[0].is_linked
               and n.inputs[0].links[0].from_node.bl_idname == "ShaderNodeMapRange" for n in tree.nodes) == 2
    assert materials.level_blend(mat) == (5.0, 20.0)
    log = []
    panels.draw_settings(_FakeLayout(log), bpy.context)
    assert any(text.startswith("Distance blend") for text in log)
    state = data_state()
    counts = (len(tree.nodes), len(far.nodes), len(bpy.data.images))
    again = lod_material(lod_bundle)
    assert again == mat and data_state() == state
    assert (len(mat.node_tree.nodes), len(far.nodes), len(bpy.data.images)) == counts
    # The BRDF-level material of the same bundle is that group (the BTF grids, holes: blended).
    brdf = materials.build_brdf_material(b, bpy.context.scene)
    assert brdf.loomlight.kind == 'BRDF'
    assert brdf_level.group_name(b.name) in {n.name for n in brdf.node_tree.nodes}
    assert list(far["loomlight_btf_grid"]) == [GRID, GRID], "the BTF material's grids are kept"
    if hasattr(brdf, "surface_render_method"):
        assert brdf.surface_render_method == 'DITHERED'


def test_distance_blend_needs_the_brdf_and_changes_nothing_without_it(btf_bundle):
    """The CLI's btf bundle has no brdf product: reported before any data-block changes."""
    from loomlight.precompute.core.errors import BundleError

    before = data_state()
    with pytest.raises(BundleError, match="brdf"):
        lod_material(btf_bundle)
    assert data_state() == before


@pytest.mark.slow
def test_far_level_eevee_matches_the_cpu_model(lod_bundle, tmp_path):
    """Beyond Far (the camera is 5 away): the BRDF level alone, against ``BTFCloth.from_brdf``'s shading."""
    from loomlight.addon.nodes import brdf_level
    from loomlight.precompute import bundle

    plane, sun = _cloth.plane_scene(SIZE, sun_rotation=(45.0, 0.0, 60.0), strength=2.5)
    world_colour(WORLD)
    mat = lod_material(lod_bundle, near=0.5, far=1.0)
    mat.surface_render_method = 'BLENDED'  # the exact compositing of the holes in one sample
    plane.data.materials.append(mat)
    ref = reference(brdf_level.level_model(bundle.open(lod_bundle), (GRID, GRID)), sun)
    _gpu, diff = _cloth.render_against(tmp_path / "btf_far.png", ref, "BTF far level (per-light)")
    assert ref.max() > 0.2
    assert diff.max() <= TOLERANCE + 1e-6


def test_cycles_renders_the_btf_material_with_distance_blend(lod_bundle, tmp_path):
    plane, sun = _cloth.plane_scene(16, engine='CYCLES')
    plane.data.materials.append(lod_material(lod_bundle, near=4.0, far=6.0))  # the camera is in between
    t0 = time.perf_counter()
    pixels = _cloth.render_png(tmp_path / "btf_lod_cycles.png")
    print(f"BTF + distance blend, Cycles: render {time.perf_counter() - t0:.1f} s")
    assert np.isfinite(pixels).all() and pixels.mean() > 0.05

"""The SVBRDF cloth material (thesis 8.5): node group, EEVEE vs the CPU twin, levels per pixel, holes, Cycles.

A synthetic SVBRDF with known parameters (8² points, 2 lobes, 16 stored
views, all 4 levels; ``tests/precompute/_svbrdf.py``) is written into a
bundle with the ``svbrdf`` codec. The view grid is 4×4, so the view from
the zenith lies in the middle of a grid cell and every view tap counts.

Renders (32 px, one sample, ``Standard`` view transform) of a plane under
a perspective camera looking straight down, at two distances:

* **near** (2 above a 2×2 plane that fills the image, 2 tiles per unit):
  a pixel covers one level-0 point at the centre, λ rises to ≈ 0.6 at the
  corners (the footprint divides by cos² of the angle off the axis) — levels
  0 and 1 blended per pixel;
* **far** (8 above an 8.5×8.5 plane, the same 2 tiles per unit): a pixel
  covers 4 points, λ ∈ [2, 2.6] — levels 2 and 3.

Pixel centres lie at least 0.15 of a point away from every point
border at the levels used (checked), so the Closest reads are the twin's.
Each render is compared with ``precompute.shading.SVBRDFCloth.shade`` given
the pixel's own UV, view direction, distance and λ, within 2/255, in the
per-light mode (near: a sun and a point light) and the key-light mode (far). A third render at the
far distance with Filter Bias −8 (level 0 only, no mip-mapping) aliases:
against the ground truth — the level-0 twin super-sampled 8×8 per pixel and
box-filtered — it is far off where the mip-mapped render is close (Fig. 8.7).
"""

import math
import time

import bpy
import numpy as np
import pytest

from tests.addon import _cloth
from tests.precompute import _svbrdf

SIZE = 32
GRID = 4
TOLERANCE = 2.0 / 255.0
WORLD = (0.03, 0.06, 0.12)
LENS = 36.0  # mm, sensor 36 mm: a 90° field of view... half-width = distance · 18 / 36
TILES_PER_UNIT = 2.0
#: (camera height, plane size, plane offset): see the module docstring.
NEAR = (2.0, 2.0, 0.0)
FAR = (8.0, 8.5, 1.0 / 32.0)


@pytest.fixture(scope="module")
def svbrdf_bundle(source_addon, tmp_path_factory):
    from loomlight.precompute import bundle, directions, fitting

    sv = _svbrdf.synthetic(fitting, directions, resolution=8, n_lobes=2, n_views=16, n_lights=24, seed=3)
    return _svbrdf.write_bundle(bundle, sv, tmp_path_factory.mktemp("svbrdf") / "synthetic.loom")


def open_model(path):
    from loomlight.precompute import bundle, shading

    return shading.SVBRDFCloth.from_bundle(bundle.open(path), GRID)


def data_state():
    return {attr: sorted(i.name for i in getattr(bpy.data, attr))
            for attr in ("images", "objects", "meshes", "materials", "node_groups", "worlds")}


# -- node group and operators ------------------------------------------------------


def test_group_build_is_idempotent_and_failure_leaves_nothing(svbrdf_bundle, monkeypatch):
    from loomlight.addon.data import svbrdf_images
    from loomlight.addon.nodes import svbrdf_cloth
    from loomlight.precompute import bundle

    b = bundle.open(svbrdf_bundle)
    model = open_model(svbrdf_bundle)
    image, layout = svbrdf_images.svbrdf_image(b, GRID)
    assert layout == model.layout and tuple(image.size) == layout.size
    pixels = np.empty(layout.size[0] * layout.size[1] * 4, np.float32)
    image.pixels.foreach_get(pixels)
    np.testing.assert_allclose(pixels.reshape(layout.size[1], layout.size[0], 4), model.atlas(), atol=1e-6)
    g1 = svbrdf_cloth.build(b, image, layout)
    n1, names = len(g1.nodes), {n.name for n in g1.nodes}
    image2, _ = svbrdf_images.svbrdf_image(bundle.open(svbrdf_bundle), GRID)
    g2 = svbrdf_cloth.build(b, image2, model)
    assert image2 == image, "the atlas image is reused"
    assert g1 == g2 and len(g2.nodes) == n1 and {n.name for n in g2.nodes} == names
    assert [t.name for t in bpy.data.node_groups] == [svbrdf_cloth.group_name(b.name)]
    inputs = [s.name for s in g2.interface.items_tree if s.item_type == 'SOCKET' and s.in_out == 'INPUT']
    assert inputs[:8] == ["UV", "Tiling", "Strength", "Tint", "UV Scale", "Pixel Size", "Pixel Angle", "Filter Bias"]
    textures = [n for n in g2.nodes if n.bl_idname == "ShaderNodeTexImage"]
    # 4 table + 4 ambient taps, ρ, 3 frame axes, 4 parameters per lobe of the one (dithered) level, shared by both
    # outputs.
    assert len(textures) == 8 + 4 + 4 * 2
    assert {n.interpolation for n in textures} == {'Closest'}, "never Blender's (mipmapped) Linear sampling"

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(svbrdf_cloth, "_lafortune", broken)
    with pytest.raises(RuntimeError):
        svbrdf_cloth.build(b, image, model)
    assert len(bpy.data.node_groups) == 0
    # A build that fails leaves no group and no atlas image it made.
    bpy.data.images.remove(image)
    with pytest.raises(RuntimeError):
        svbrdf_cloth.build_for_bundle(b, b.name, GRID)
    assert len(bpy.data.node_groups) == 0 and len(bpy.data.images) == 0


def test_apply_picks_svbrdf_reapply_is_idempotent_and_remove_cleans_up(svbrdf_bundle):
    from loomlight.addon.nodes import btf_cloth
    from loomlight.addon.ui import panels
    from tests.addon.test_materials import _FakeLayout

    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    bpy.context.scene.collection.objects.link(cam)
    bpy.context.scene.camera = cam
    bpy.ops.mesh.primitive_plane_add()
    plane = bpy.context.object
    assert bpy.ops.loomlight.load_bundle(filepath=str(svbrdf_bundle)) == {'FINISHED'}
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    mat = plane.active_material
    assert mat.loomlight.kind == 'SVBRDF' and mat.name.endswith("(SVBRDF)")
    targets = {n.target for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial"}
    assert targets == {'EEVEE', 'CYCLES'}
    if hasattr(mat, "surface_render_method"):
        assert mat.surface_render_method == btf_cloth.RENDER_METHOD, "rendered like the BTF cloth"
    group = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup")
    driven = {fc.data_path for fc in mat.node_tree.animation_data.drivers}
    for name in ("UV Scale", "Pixel Angle"):
        index = list(group.inputs.keys()).index(name)
        assert any(f'nodes["{group.name}"].inputs[{index}]' in p for p in driven), f"{name} is driven"
    state = data_state()
    counts = (len(mat.node_tree.nodes), len(group.node_tree.nodes))
    group.inputs["Tint"].default_value = (0.5, 0.6, 0.7, 1.0)
    assert bpy.ops.loomlight.apply_material() == {'FINISHED'}
    assert data_state() == state and plane.active_material == mat
    group = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup")
    assert (len(mat.node_tree.nodes), len(group.node_tree.nodes)) == counts
    assert tuple(group.inputs["Tint"].default_value)[:3] == pytest.approx((0.5, 0.6, 0.7)), "settings kept"
    log = []
    panels.draw_settings(_FakeLayout(log), bpy.context)
    assert any("SVBRDF Cloth" in text for text in log), "the panel shows the material's kind"
    assert any(text.startswith("SVBRDF: 8² points, 2 lobe(s), 4 fitted level(s)") for text in log)
    assert bpy.ops.loomlight.apply_material(kind='SVBRDF') == {'FINISHED'}
    assert bpy.ops.loomlight.remove_material() == {'FINISHED'}
    assert len(bpy.data.materials) == 0 and len(bpy.data.node_groups) == 0
    assert not any(img.get("loomlight_file") for img in bpy.data.images)


def test_a_single_level_svbrdf_builds_without_footprint_inputs(source_addon, tmp_path):
    """A 1×1 SVBRDF (one level: the tile's BRDF) reads one level and has no level-of-detail inputs."""
    from loomlight.addon.nodes import svbrdf_cloth
    from loomlight.precompute import bundle, directions, fitting, shading

    sv = _svbrdf.synthetic(fitting, directions, resolution=1, n_lobes=1, n_views=8, n_lights=8)
    b = bundle.open(_svbrdf.write_bundle(bundle, sv, tmp_path / "one.loom"))
    tree = svbrdf_cloth.build_for_bundle(b, b.name)
    inputs = [s.name for s in tree.interface.items_tree if s.item_type == 'SOCKET' and s.in_out == 'INPUT']
    assert "Filter Bias" not in inputs and "Pixel Angle" not in inputs
    assert sum(n.bl_idname == "ShaderNodeTexImage" for n in tree.nodes) == 8 + 4 + 4
    assert list(tree["loomlight_svbrdf"]) == [1, shading.view_grid(8), 1, 1]


def test_auto_prefers_the_svbrdf(source_addon):
    """Cloth (AUTO) picks the fitted SVBRDF over the BTF it came from and over heightfield maps."""
    from types import SimpleNamespace

    from loomlight.addon.nodes import materials

    def kind(*products):
        return materials.material_kind(SimpleNamespace(products=dict.fromkeys(products, {})))

    assert kind("brdf", "btf", "svbrdf") == 'SVBRDF'
    assert kind("brdf", "btf") == 'BTF'
    assert kind("normals", "material", "shadow_ellipses") == 'HEIGHTFIELD'
    assert kind("brdf", "btf", "svbrdf") == materials.material_kind(SimpleNamespace(products={"svbrdf": {}}))


@pytest.mark.parametrize("damage", ["garbage_exr", "missing_exr", "wrong_views"])
def test_corrupt_bundle_is_reported_and_changes_nothing(svbrdf_bundle, tmp_path, damage):
    import json
    import shutil

    copy = tmp_path / "copy.loom"
    shutil.copytree(svbrdf_bundle, copy)
    bpy.ops.mesh.primitive_plane_add()
    assert bpy.ops.loomlight.load_bundle(filepath=str(copy)) == {'FINISHED'}
    manifest = json.loads((copy / "bundle.json").read_text())
    table = manifest["products"]["svbrdf"]["levels"][0]["table"]
    if damage == "garbage_exr":
        (copy / table).write_bytes(b"garbage")
    elif damage == "missing_exr":
        (copy / table).unlink()
    else:
        manifest["products"]["svbrdf"]["views"] = manifest["products"]["svbrdf"]["views"][:3]
        (copy / "bundle.json").write_text(json.dumps(manifest))
    before = data_state()
    with pytest.raises(RuntimeError) as info:
        bpy.ops.loomlight.apply_material()
    print(f"{damage}: {info.value}")
    assert "Traceback" not in str(info.value) and str(copy) in str(info.value)
    assert data_state() == before


# -- renders -------------------------------------------------------------------------


def scene_at(setup, *, engine='BLENDER_EEVEE', size=SIZE):
    """A plane under a perspective camera looking straight down (see the module docstring), a sun, a world."""
    height, plane_size, offset = setup
    scene = bpy.context.scene
    plane, sun = _cloth.plane_scene(size, sun_rotation=(40.0, 0.0, 30.0), strength=2.5, engine=engine)
    plane.scale = (plane_size / 2.0, plane_size / 2.0, 1.0)
    plane.location = (offset, offset, 0.0)
    cam = scene.camera
    cam.data.type = 'PERSP'
    cam.data.lens = LENS
    cam.data.sensor_width = 36.0
    cam.data.sensor_fit = 'AUTO'
    cam.location = (0.0, 0.0, height)
    scene.world.node_tree.nodes["Background"].inputs[0].default_value = (*WORLD, 1.0)
    bpy.context.view_layer.update()
    return plane, sun


def svbrdf_material(bundle_path, plane, setup, *, per_light: bool, bias: float = 0.0):
    from loomlight.addon.nodes import materials, svbrdf_cloth
    from loomlight.precompute import bundle

    b = bundle.open(bundle_path)
    tiling = TILES_PER_UNIT * setup[1]
    mat = materials.build_svbrdf_material(b, bpy.context.scene, tiling=tiling, grid=GRID,
                                          uv_scale=(setup[1], setup[1]))
    # Blended composites the holes exactly in one sample (the formula is checked); the material is made with
    # the BTF cloth's render method (Dithered), which converges to the same over samples.
    mat.surface_render_method = 'BLENDED'
    plane.data.materials.append(mat)
    group = mat.node_tree.nodes[svbrdf_cloth.group_name(b.name)]
    group.inputs["Filter Bias"].default_value = bias
    if not per_light:
        mat.node_tree.links.new(group.outputs["Key Light"], mat.node_tree.nodes["EEVEE Output"].inputs["Surface"])
    bpy.context.view_layer.update()
    return mat, group


def pixel_geometry(setup, size=SIZE, samples=1):
    """Per pixel (or per sub-pixel sample): UV, direction to the camera, distance, in the plane's frame.

    Returns uv (n,n,2), view (n,n,3), distance (n,n) with n = size · samples, row 0 at the bottom.
    """
    height, plane_size, offset = setup
    n = size * samples
    half = height * 18.0 / LENS  # half-width of the view at the plane
    c = ((np.arange(n) + 0.5) / n * 2.0 - 1.0) * half
    x, y = np.meshgrid(c, c)
    uv = np.stack([(x - offset) / plane_size + 0.5, (y - offset) / plane_size + 0.5], axis=-1)
    to_cam = np.stack([-x, -y, np.full_like(x, height)], axis=-1)
    dist = np.linalg.norm(to_cam, axis=-1)
    return uv, to_cam / dist[..., None], dist


def footprint_lambda(model, setup, group, view, dist):
    from loomlight.precompute import shading

    pixel_angle = group.inputs["Pixel Angle"].default_value
    assert pixel_angle == pytest.approx(36.0 / (LENS * SIZE)), "the driver reads the camera"
    assert group.inputs["Pixel Size"].default_value == 0.0
    assert tuple(group.inputs["UV Scale"].default_value)[:2] == pytest.approx((setup[1], setup[1]))
    return shading.footprint_lod(model.resolution, dist, view[..., 2], TILES_PER_UNIT, pixel_angle=pixel_angle,
                                 bias=group.inputs["Filter Bias"].default_value)


def reference(model, sun, setup, group, *, lam=None, point=None):
    """The twin's sRGB image of the scene: the sun (and the point light ``point``, per pixel), world ambient."""
    from loomlight.precompute import shading

    uv, view, dist = pixel_geometry(setup)
    lam = footprint_lambda(model, setup, group, view, dist) if lam is None else lam
    light = np.array(sun.matrix_world.to_3x3().col[2])
    e = sun.data.energy * np.array(sun.data.color)
    kw = dict(lam=lam, tiling=TILES_PER_UNIT * setup[1])
    lin = model.shade(uv, light, view, e, ambient=WORLD, background=WORLD, **kw)
    if point is not None:  # radiance is linear in the lights: the point light's part over no background
        world = np.concatenate([(uv - 0.5) * setup[1] + setup[2], np.zeros(uv.shape[:-1] + (1,))], axis=-1)
        l, e_p = shading.local_light('POINT', point.data.energy, point.data.color, point.location, (0, 0, 1), world)
        lin = lin + model.shade(uv, l, view, e_p, **kw)
    return np.round(shading.to_srgb(lin) * 255.0) / 255.0, lam, uv


def border_margin(model, uv, lam, setup):
    """Smallest distance (in points) of a pixel centre to a point border, over the levels the pixel reads."""
    from loomlight.precompute import shading

    t = shading.tile_coordinates(uv, TILES_PER_UNIT * setup[1])
    k0, _ = shading.level_weights(lam, model.n_levels)
    margin = np.inf
    for k in (k0, k0 + 1):
        rk = model.resolution >> np.minimum(k, model.n_levels - 1)
        p = t * rk[..., None]
        margin = np.minimum(margin, np.abs(p - np.round(p)).min(axis=-1))
    return margin.min()


def render_at(bundle_path, tmp_path, setup, *, per_light: bool, lam_range, label: str, point: bool = True):
    """Render the plane at ``setup`` and compare it with the twin: (render, model, sun, λ); checks λ's range.

    Per-light: a sun and (``point``) a point light (radius 0) of another colour, both through the material;
    key light: the sun alone (the key light).
    """
    plane, sun = scene_at(setup)
    sun.data.color = (1.0, 1.0, 1.0) if per_light else (1.0, 0.9, 0.8)
    if per_light and point:
        point = bpy.data.objects.new("point", bpy.data.lights.new("point", 'POINT'))
        bpy.context.scene.collection.objects.link(point)
        point.data.energy, point.data.color, point.data.shadow_soft_size = 30.0, (0.6, 0.8, 1.0), 0.0
        point.location = (0.6, -0.4, 1.2)
        bpy.context.view_layer.update()
    else:
        point = None
    mat, group = svbrdf_material(bundle_path, plane, setup, per_light=per_light)
    assert mat.loomlight.light_mode == 'PER_LIGHT'
    model = open_model(bundle_path)
    ref, lam, uv = reference(model, sun, setup, group, point=point)
    print(f"{label}: λ from {lam.min():.3f} to {lam.max():.3f}")
    assert lam.min() == pytest.approx(lam_range[0], abs=0.01) and lam_range[1] - 0.1 < lam.max() < lam_range[1] + 0.1
    assert border_margin(model, uv, lam, setup) > 0.15
    gpu, diff = _cloth.render_against(tmp_path / "svbrdf.png", ref, f"SVBRDF {label}")
    assert ref.max() > 0.3, "the test scene should be lit"
    assert diff.max() <= TOLERANCE + 1e-6
    return gpu, model, sun, group, lam


@pytest.mark.slow
def test_near_per_light_eevee_matches_the_twin_blending_levels_0_and_1(svbrdf_bundle, tmp_path):
    gpu, model, sun, group, lam = render_at(svbrdf_bundle, tmp_path, NEAR, per_light=True, lam_range=(0.0, 0.6),
                                            label="near, per-light")
    # The level blend matters: level 0 alone differs where λ > 0.
    level0, _, _ = reference(model, sun, NEAR, group, lam=np.zeros_like(lam),
                             point=bpy.context.scene.objects["point"])
    assert np.abs(level0 - gpu).max() > 4 * TOLERANCE
    # Both lights count: the sun alone is far off.
    sun_only, _, _ = reference(model, sun, NEAR, group)
    assert np.abs(sun_only - gpu).mean() > 4 * TOLERANCE


@pytest.mark.slow
def test_far_key_light_eevee_matches_the_twin_and_does_not_alias(svbrdf_bundle, tmp_path):
    from loomlight.precompute import shading

    mipped, model, sun, group, _ = render_at(svbrdf_bundle, tmp_path, FAR, per_light=False, lam_range=(2.0, 2.6),
                                             label="far, key light")
    # Fig. 8.7: level 0 only (Filter Bias −8) against the super-sampled ground truth.
    group.inputs["Filter Bias"].default_value = -8.0
    t0 = time.perf_counter()
    aliased = _cloth.render_png(tmp_path / "svbrdf_far_level0.png")
    print(f"far, level 0 only: render {time.perf_counter() - t0:.1f} s")
    s = 8
    uv_s, view_s, _ = pixel_geometry(FAR, samples=s)
    light = np.array(sun.matrix_world.to_3x3().col[2])
    e = sun.data.energy * np.array(sun.data.color)
    fine = model.shade(uv_s, light, view_s, e, lam=0.0, tiling=TILES_PER_UNIT * FAR[1], ambient=WORLD,
                       background=WORLD)
    truth = shading.to_srgb(fine.reshape(SIZE, s, SIZE, s, 3).mean(axis=(1, 3)))
    err_mip = np.sqrt(np.mean((mipped - truth) ** 2))
    err_aliased = np.sqrt(np.mean((aliased - truth) ** 2))
    print(f"RMS error against the super-sampled truth: mip-mapped {err_mip * 255:.2f}/255, "
          f"level 0 only {err_aliased * 255:.2f}/255")
    assert err_mip < 0.4 * err_aliased


@pytest.fixture(scope="module")
def fitted_bundle(source_addon, tmp_path_factory):
    """A real fit: a small mesh bake of the plain-weave-cotton preset, then ``precompute svbrdf`` (8² points)."""
    import subprocess
    import sys

    folder = tmp_path_factory.mktemp("svbrdf_fit")
    text = (_cloth.REPO / "presets/plain-weave-cotton.toml").read_text()
    text += "\n[bake]\ndirections = 32\nbounces = 1\nbrdf_lights = 8\nbrdf_views = 8\n"
    (folder / "cotton.toml").write_text(text)
    run = dict(cwd=_cloth.REPO, check=True, capture_output=True, text=True, timeout=600)
    subprocess.run([sys.executable, "-m", "precompute", "bake", str(folder / "cotton.toml"), "--out",
                    str(folder / "cotton.loom"), "--quiet"], **run)
    subprocess.run([sys.executable, "-m", "precompute", "svbrdf", str(folder / "cotton.loom"), "--out",
                    str(folder / "fit.loom"), "--resolution", "8", "--views", "16", "--lights", "16", "--quiet"],
                   **run)
    return folder / "fit.loom"


@pytest.mark.slow
def test_a_real_fit_renders_as_its_twin(fitted_bundle, tmp_path):
    """From the fit to the render: the fitted plain weave (exponents up to N_MAX) in EEVEE equals the twin.

    Under the sun only: a lobe of N = 1000 turns the last bits of a point light's per-pixel direction
    (EEVEE's shading position against the twin's pixel centre) into a few /255 at single pixels.
    """
    from loomlight.precompute import bundle

    sv = bundle.open(fitted_bundle).product("svbrdf")
    print(f"fitted: {sv.resolution}² points, {sv.n_lobes} lobes, N from {sv.levels[0].lobes[..., 3].min():.1f} "
          f"to {sv.levels[0].lobes[..., 3].max():.1f}")
    render_at(fitted_bundle, tmp_path, NEAR, per_light=True, lam_range=(0.0, 0.6), label="fitted, near, per-light",
              point=False)


def test_cycles_renders_the_svbrdf_material(svbrdf_bundle, tmp_path):
    plane, sun = scene_at(NEAR, engine='CYCLES', size=16)
    svbrdf_material(svbrdf_bundle, plane, NEAR, per_light=False)
    t0 = time.perf_counter()
    pixels = _cloth.render_png(tmp_path / "svbrdf_cycles.png")
    print(f"SVBRDF Cycles: render {time.perf_counter() - t0:.1f} s")
    assert np.isfinite(pixels).all() and pixels.mean() > 0.05, "the key light lights the cloth in Cycles"
    assert math.isfinite(float(pixels.std()))

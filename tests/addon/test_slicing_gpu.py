"""Slicing on the GPU (thesis 10.3–10.5) through Blender's gpu module, headless (software GL).

* The three algorithms draw a semi-transparent volume over a sheet; each image
  must match a CPU ray-marched reference of the same shell
  (``precompute.slicing.reference``, exact closed-form mapping, no prisms)
  within 2/255 on average, and the algorithms must agree with each other.
* Coverage: one opaque plane, drawn by each algorithm, covers exactly the
  pixels whose centres lie inside the CPU slicer's polygons.
* The viewport handler comes and goes with the setting and with unregister;
  ``loomlight.render_slices`` composites over EEVEE with the scene's depth.
"""

import bpy
import gpu
import numpy as np
import pytest
from mathutils import Matrix, Vector

SIZE = 40
THICKNESS = 0.2
TOLERANCE = 2.0 / 255.0


@pytest.fixture(scope="module")
def gpu_modules(source_addon):
    from loomlight.addon.gpu import render, slicer
    from loomlight.precompute import slicing
    from loomlight.precompute.slicing import reference
    render.ensure_gpu()
    return slicer, slicing, reference


def _sheet(n=6):
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def _volume():
    z, y, x = 8, 16, 16
    zz, yy, xx = np.meshgrid((np.arange(z) + .5) / z, (np.arange(y) + .5) / y, (np.arange(x) + .5) / x, indexing="ij")
    alpha = 0.35 * (0.5 + 0.5 * np.sin(2 * np.pi * xx) * np.cos(2 * np.pi * yy)) * (zz < 0.8)
    return np.stack([0.2 + 0.6 * xx, 0.3 + 0.5 * yy, 0.8 - 0.6 * zz, alpha], -1).astype(np.float32)


def _view(direction):
    """Orthographic view looking along ``direction`` at the sheet: (view-projection, near, far)."""
    fwd = Vector(direction).normalized()
    right = fwd.cross(Vector((0, 1, 0))).normalized()
    up = right.cross(fwd)
    eye = Vector((0.5, 0.5, 0.1)) - fwd * 3
    view = Matrix(((*right, -right.dot(eye)), (*up, -up.dot(eye)), (*(-fwd), fwd.dot(eye)), (0, 0, 0, 1)))
    half, near, far = 0.8, 0.1, 6.0
    proj = Matrix(((1 / half, 0, 0, 0), (0, 1 / half, 0, 0), (0, 0, -2 / (far - near), -(far + near) / (far - near)),
                   (0, 0, 0, 1)))
    return proj @ view, near, far


def _draw(volume, vp, direction, settings, size=SIZE):
    off = gpu.types.GPUOffScreen(size, size, format='RGBA32F')
    try:
        with off.bind():
            fb = gpu.state.active_framebuffer_get()
            fb.clear(color=(0, 0, 0, 0))
            volume.draw(vp, direction, settings)
            return np.array(fb.read_color(0, 0, size, size, 4, 0, 'FLOAT').to_list()).reshape(size, size, 4)
    finally:
        off.free()


def _pixel_rays(vp, size=SIZE, sub=1):
    """Origins (size·sub)² × 3 of rays through the pixel centres, ``sub`` × ``sub`` per pixel, on the near plane."""
    ndc = (np.arange(size * sub) + 0.5) / (size * sub) * 2 - 1
    nx, ny = np.meshgrid(ndc, ndc)
    n = nx.size
    pts = np.stack([nx.ravel(), ny.ravel(), -np.ones(n), np.ones(n)], 1) @ np.array(vp.inverted()).T
    return pts[:, :3] / pts[:, 3:4]


def sheet_footprint(vp, tiling, size, pixels=SIZE):
    """Level-0 voxels per pixel on the sheet's planes under an orthographic view (``precompute.slicing.mips``)."""
    from loomlight.precompute.slicing import mips
    inv = np.array(vp.inverted())
    step = [(inv @ np.array([2.0 / pixels * (i == 0), 2.0 / pixels * (i == 1), 0.0, 0.0]))[:2] for i in (0, 1)]
    return float(mips.footprint(step[0] * tiling, step[1] * tiling, size))


@pytest.fixture(scope="module")
def scene_data(gpu_modules):
    slicer, slicing, reference = gpu_modules
    v, f = _sheet()
    prisms = slicing.Prisms.from_mesh(v, f, np.tile([0, 0, 1.0], (len(v), 1)), THICKNESS, uvs=v[:, :2],
                                      tiling=(2.0, 2.0))
    rgba = _volume()
    direction = np.array([-0.3, -0.2, -1.0]) / np.linalg.norm([-0.3, -0.2, -1.0])
    vp, near, far = _view(direction)
    # The reference reads the mip levels the shader picks: λ from the (constant) footprint of a pixel.
    levels = slicing.mips.rgba_levels(rgba)
    lam = slicing.mips.level_of(sheet_footprint(vp, (2.0, 2.0), rgba.shape[2:0:-1]), len(levels))
    assert 0.0 < lam < 1.0                                   # levels 0 and 1 are mixed here
    ref = reference.march_levels(levels, reference.sheet_mapping((1, 1), THICKNESS, (2, 2)), _pixel_rays(vp),
                                 direction, 0.0, far - near, 2400, THICKNESS, lam).reshape(SIZE, SIZE, 4)
    return slicer.SlicedVolume(prisms, rgba), vp, direction, ref, prisms


@pytest.mark.parametrize("algorithm", ["SOFTWARE", "HYBRID", "HARDWARE"])
def test_each_algorithm_matches_the_ray_marched_reference(gpu_modules, scene_data, algorithm):
    slicer = gpu_modules[0]
    volume, vp, direction, ref, _ = scene_data
    image = _draw(volume, vp, direction, slicer.DrawSettings(planes=300, algorithm=algorithm))
    assert ref[..., 3].mean() > 0.1                         # the volume really covers the view
    diff = np.abs(image - ref)
    assert diff.mean() <= TOLERANCE, f"{algorithm}: mean |Δ| {diff.mean():.5f}"
    assert np.percentile(diff, 99) <= 4 * TOLERANCE


def test_the_algorithms_and_the_trivial_reject_agree(gpu_modules, scene_data):
    slicer = gpu_modules[0]
    volume, vp, direction, _, _ = scene_data
    images = {(alg, rej): _draw(volume, vp, direction, slicer.DrawSettings(planes=120, algorithm=alg, reject=rej))
              for alg, rej in (("SOFTWARE", True), ("HYBRID", True), ("HARDWARE", True), ("HARDWARE", False))}
    base = images[("SOFTWARE", True)]
    for key, image in images.items():
        assert np.abs(image - base).max() < 1e-4, key


def _inside(points2d, polygon2d):
    """Pixel centres strictly inside a convex counter-clockwise polygon."""
    inside = np.ones(len(points2d), dtype=bool)
    for a, b in zip(polygon2d, np.roll(polygon2d, -1, axis=0)):
        inside &= (b[0] - a[0]) * (points2d[:, 1] - a[1]) - (b[1] - a[1]) * (points2d[:, 0] - a[0]) > 1e-9
    return inside


def test_one_opaque_plane_covers_the_cpu_polygons(gpu_modules, scene_data):
    slicer, slicing, _ = gpu_modules
    _, vp, direction, _, prisms = scene_data
    opaque = np.ones((4, 4, 4, 4), dtype=np.float32)
    volume = slicer.SlicedVolume(prisms, opaque)
    stack = slicing.view_planes(prisms, direction, 1)
    poly = slicing.slice(prisms, stack.normal, stack.offsets[0])
    # CPU: which pixel centres fall inside a polygon (projected to the screen).
    m = np.array(vp)
    clip = np.c_[poly.points, np.ones(len(poly.points))] @ m.T
    screen = (clip[:, :2] / clip[:, 3:4] + 1) / 2 * SIZE
    centres = np.stack(np.meshgrid(np.arange(SIZE) + 0.5, np.arange(SIZE) + 0.5), -1).reshape(-1, 2)
    covered = np.zeros(len(centres), dtype=bool)
    sure = np.ones(len(centres), dtype=bool)
    for start, size in zip(poly.starts, poly.sizes):
        tri = screen[start:start + size]
        if np.dot(tri[:, 0], np.roll(tri[:, 1], -1)) - np.dot(tri[:, 1], np.roll(tri[:, 0], -1)) < 0:
            tri = tri[::-1]
        covered |= _inside(centres, tri)
        # Pixels within a hair of an edge may go either way in the rasterizer's fill rule.
        for a, b in zip(tri, np.roll(tri, -1, axis=0)):
            t = np.clip(((centres - a) @ (b - a)) / max((b - a) @ (b - a), 1e-12), 0, 1)
            sure &= np.linalg.norm(centres - (a + t[:, None] * (b - a)), axis=1) > 1e-3
    for algorithm in ("SOFTWARE", "HYBRID", "HARDWARE"):
        image = _draw(volume, vp, direction, slicer.DrawSettings(planes=1, algorithm=algorithm))
        got = image[..., 3].reshape(-1) > 0.5
        assert covered.sum() > 100
        np.testing.assert_array_equal(got[sure], covered[sure], err_msg=algorithm)


def _garment_scene(tmp_path, rgba):
    """A UV'd 2×2 grid garment with a volume, a cube occluding part of it, an orthographic camera."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=4, size=2.0)
    garment = bpy.context.active_object
    np.save(tmp_path / "vol.npy", rgba)
    s = garment.loomlight_volume
    s.source, s.filepath, s.thickness, s.planes = 'NPY', str(tmp_path / "vol.npy"), 0.3, 64
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0.6, 0.6, 0.8))
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.data.type, cam.data.ortho_scale = 'ORTHO', 2.4
    cam.location = (0, 0, 4)
    scene.camera = cam
    scene.render.engine = 'BLENDER_EEVEE'
    scene.render.resolution_x = scene.render.resolution_y = 32
    scene.eevee.taa_render_samples = 1
    return garment


def test_the_viewport_handler_follows_the_setting_and_unregister(source_addon):
    from loomlight.addon.gpu import viewport
    bpy.ops.mesh.primitive_plane_add()
    obj = bpy.context.active_object
    assert not viewport.is_active()
    obj.loomlight_volume.enabled = True
    assert viewport.is_active()
    obj.loomlight_volume.enabled = False
    assert not viewport.is_active()
    obj.loomlight_volume.enabled = True
    source_addon.unregister()
    try:
        assert not viewport.is_active()
    finally:
        source_addon.register()


def test_render_slices_composites_over_eevee_with_depth(source_addon, tmp_path):
    rgba = np.zeros((4, 4, 4, 4), dtype=np.float32)
    rgba[...] = (1.0, 0.1, 0.1, 0.5)
    garment = _garment_scene(tmp_path, rgba)
    garment.loomlight_volume.enabled = True
    out = tmp_path / "slices.exr"
    assert bpy.ops.loomlight.render_slices(filepath=str(out), algorithm='HARDWARE') == {'FINISHED'}
    assert out.is_file() and not list(tmp_path.glob(".slices*"))
    import OpenImageIO as oiio
    img = oiio.ImageBuf(str(out)).get_pixels(oiio.FLOAT)
    red = img[..., 0] - img[..., 1]
    # Pixel of the cube (in front of the shell, upper right), of the bare shell (lower left).
    assert red[8, 24] < 0.05                                   # the cube hides the volume
    assert red[24, 8] > 0.3                                    # the volume shows over the garment
    assert img[..., 3].min() > 0.0


def test_bad_volume_settings_are_one_error(source_addon, tmp_path):
    bpy.ops.mesh.primitive_plane_add()
    obj = bpy.context.active_object
    obj.data.uv_layers.remove(obj.data.uv_layers[0])
    obj.data.update()
    s = obj.loomlight_volume
    np.save(tmp_path / "vol.npy", np.ones((2, 2, 2, 4), dtype=np.float32))
    s.source, s.filepath = 'NPY', str(tmp_path / "vol.npy")
    with pytest.raises(RuntimeError, match="no UV map"):
        bpy.ops.loomlight.check_volume()
    bpy.ops.mesh.primitive_plane_add()
    s = bpy.context.active_object.loomlight_volume
    np.save(tmp_path / "bad.npy", np.ones((2, 2, 4), dtype=np.float32))
    s.source, s.filepath = 'NPY', str(tmp_path / "bad.npy")
    with pytest.raises(RuntimeError, match=r"\(Z, Y, X, 4\)"):
        bpy.ops.loomlight.check_volume()
    with pytest.raises(RuntimeError, match="Draw Volume"):
        bpy.ops.loomlight.render_slices(filepath=str(tmp_path / "x.exr"))
    assert not (tmp_path / "x.exr").exists()


def _knit_volume(thickness):
    """A small synthetic knit volume with two materials, leg/loop roles, 8 shadow directions and a chart."""
    import importlib
    model = importlib.import_module("loomlight.precompute.volume.model")
    shade = importlib.import_module("loomlight.precompute.volume.shade")
    z, y, x, s = 6, 12, 12, 8
    zz, yy, xx = np.meshgrid((np.arange(z) + .5) / z, (np.arange(y) + .5) / y, (np.arange(x) + .5) / x, indexing="ij")
    ang = 2 * np.pi * xx
    direction = np.stack([np.cos(ang), 0.6 * np.sin(ang), 0.3 + 0 * xx], -1)
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    dirs = np.random.default_rng(2).normal(size=(s, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    level = model.VolumeLevel(
        direction=direction, opacity=(0.3 * (0.5 + 0.5 * np.sin(2 * np.pi * yy)) * (zz < 0.85)).astype(np.float32),
        material=(xx > 0.5).astype(np.int32), role=(yy > 0.5).astype(np.int8), step=thickness / z,
        shadow=np.clip(0.5 + 0.5 * np.sin(3 * zz[..., None] + np.arange(s)), 0, 1).astype(np.float32))
    chart = model.Chart(indices=np.array([[0, 1], [2, 0]]),
                        palette=np.array([[0.9, 0.2, 0.1], [0.1, 0.7, 0.2], [0.2, 0.3, 0.9]]))
    volume = model.Volume(levels=(level,), bounds=np.array([[0, 0, 0], [1, 1, thickness]]), directions=dirs,
                          chart=chart, stitches=(1, 2))
    materials = shade.KnitMaterials([[0.8, 0.6, 0.4], [0.3, 0.5, 0.8]], [0.3, 0.1], [20.0, 8.0])
    return volume, materials, shade


#: Light of the knitwear checks (toward the light, the sheet's tile frame) and the look it gives the GPU too.
LIGHT = np.array([0.4, 0.2, 0.9]) / np.linalg.norm([0.4, 0.2, 0.9])
KNIT_LOOK = {"irradiance": 2.0, "ambient": 0.2}


def _knit_look():
    from loomlight.addon.gpu import knit_textures
    return knit_textures.KnitLook(irradiance=(KNIT_LOOK["irradiance"],) * 3, ambient=KNIT_LOOK["ambient"])


def test_the_knitwear_model_matches_the_cpu_twin_marched_through_the_shell(gpu_modules, scene_data):
    """Banks shading, shadow weights per light, chart T_a/T_b: the GPU slices against precompute.volume.shade."""
    slicer, slicing, reference = gpu_modules
    from loomlight.addon.gpu import knit_textures
    _, vp, direction, _, _ = scene_data
    volume, materials, shade = _knit_volume(THICKNESS)
    v, f = _sheet()
    prisms = slicing.Prisms.from_mesh(v, f, np.tile([0, 0, 1.0], (len(v), 1)), THICKNESS, uvs=v[:, :2],
                                      tiling=(2.0, 2.0))
    knit = slicer.SlicedVolume(prisms, knit=knit_textures.knit_textures(volume, materials, _knit_look()),
                               depth_voxels=6)
    image = _draw(knit, vp, direction, slicer.DrawSettings(planes=300, light_direction=tuple(LIGHT)))
    # Reference: march the rays, shading each sample with the CPU twin (level 0, the same path length).
    mapping = reference.sheet_mapping((1, 1), THICKNESS, (2, 2))
    ref = _march_knit(shade, volume, materials, mapping, _pixel_rays(vp), direction, 5.9, 1200).reshape(SIZE, SIZE, 4)
    assert ref[..., 3].mean() > 0.1 and ref[..., :3].max() > 0.05
    diff = np.abs(image - ref)
    assert diff.mean() <= TOLERANCE, f"mean |Δ| {diff.mean():.5f}"
    assert np.percentile(diff, 95) <= 2 * TOLERANCE


def _march_knit(shade, volume, materials, mapping, origins, direction, far, steps, **options):
    """Front-to-back march of parallel rays from ``origins`` over [0, far], each sample in the shell shaded by
    the CPU twin (``precompute.volume.shade.shade``, ``options`` passed on) over the sample's path: (R, 4)."""
    ds = far / steps
    fields = shade.level_fields(volume, materials)
    colour, trans = np.zeros((len(origins), 3)), np.ones(len(origins))
    for i in range(steps):
        uvw, inside = mapping(origins + (i + 0.5) * ds * direction)
        if not inside.any():
            continue
        points = volume.bounds[0] + uvw[inside] * volume.size
        r = shade.shade(volume, points, LIGHT, -direction, materials=materials, fields=fields,
                        spacing=ds / THICKNESS, **KNIT_LOOK, **options)
        a = np.zeros(len(origins))
        a[inside] = r.opacity
        rad = np.zeros((len(origins), 3))
        rad[inside] = r.radiance
        colour += (trans * a)[:, None] * rad
        trans *= 1 - a
    return np.concatenate([colour, (1 - trans)[:, None]], 1)


@pytest.fixture(scope="module")
def knit_bundle(source_addon, tmp_path_factory):
    """`python -m precompute volume` on the jersey-wool preset: a 32 × 32 × 4 knit volume in 6 levels, 8 shadow
    directions (two RGBA groups), its own chart."""
    from tests.addon.conftest import bake_jersey_volume
    return bake_jersey_volume(tmp_path_factory.mktemp("knit") / "knit.loom", size=(32, 32, 4))


def test_a_baked_knit_volume_bundle_slices_with_the_knitwear_model(gpu_modules, knit_bundle):
    """`python -m precompute volume` → a bundle → Loomlight Volume (Knitwear) on a sphere, drawn by each algorithm."""
    from loomlight.addon.gpu import viewport
    out = knit_bundle
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, segments=16, ring_count=8)
    obj = bpy.context.active_object
    s = obj.loomlight_volume
    s.source, s.filepath, s.shading, s.thickness, s.tiling = 'BUNDLE', str(out), 'KNIT', 0.1, (12.0, 6.0)
    # Volume shading takes the bundle's own mip levels (not levels rebuilt from level 0).
    from loomlight.addon.gpu import volume_sources
    from loomlight.precompute import bundle
    own = bundle.open(out).volume.levels
    levels = volume_sources.bundle_levels(out)
    assert [lv.shape[:3] for lv in levels] == [lv.shape for lv in own] and len(levels) > 2
    for lv, mine in zip(own, levels):
        np.testing.assert_allclose(mine[..., 3], lv.opacity)
    s.shading = 'VOLUME'
    assert len(viewport.prepared(obj, bpy.context.evaluated_depsgraph_get()).levels) == min(len(own), 8)
    s.shading = 'KNIT'
    volume = viewport.prepared(obj, bpy.context.evaluated_depsgraph_get())
    assert volume.fragment == 'KNIT' and volume.depth_voxels == 4 and volume.level_count == len(own)
    assert bpy.ops.loomlight.check_volume() == {'FINISHED'}
    vp, _, _ = _view((0.0, 0.3, -1.0))
    images = [_draw(volume, vp, (0.0, 0.3, -1.0), gpu_modules[0].DrawSettings(planes=60, algorithm=a))
              for a in ("SOFTWARE", "HARDWARE")]
    assert images[0][..., 3].max() > 0.2 and np.isfinite(images[0]).all()
    # Same polygons, but the hardware fans its six vertices from another corner than the software polygon:
    # where the prisms' normals diverge, (u, v, w) is not affine across a polygon, so the two triangulations
    # interpolate it differently inside — a difference of a few levels on average, none on parallel prisms.
    diff = np.abs(images[0] - images[1])
    print(f"software vs hardware on the sphere: mean {diff.mean() * 255:.2f}/255, max {diff.max() * 255:.1f}/255")
    assert diff.mean() <= TOLERANCE


def _onto_top(origins, direction, thickness):
    """Move parallel rays' origins to where they enter the shell's top (z = thickness): march 0 → T / |d_z|."""
    return origins + ((thickness - origins[:, 2]) / direction[2])[:, None] * direction


def test_minified_volumes_read_their_mip_levels_and_alias_less(gpu_modules):
    """Far away (≈ 12 voxels per pixel) the mipped slicer matches the CPU march through the same levels and is
    far closer to the supersampled truth (level 0, 6 × 6 rays per pixel) than the slicer reading level 0 only."""
    slicer, slicing, reference = gpu_modules
    size, tiling, sub = 48, (8.0, 8.0), 6
    rng = np.random.default_rng(7)
    z, y, x = 8, 64, 64
    rgba = np.concatenate([rng.uniform(0.1, 0.9, (z, y, x, 3)), rng.uniform(0.0, 0.5, (z, y, x, 1))], -1)
    rgba = rgba.astype(np.float32)
    v, f = _sheet()
    prisms = slicing.Prisms.from_mesh(v, f, np.tile([0, 0, 1.0], (len(v), 1)), THICKNESS, uvs=v[:, :2], tiling=tiling)
    volume = slicer.SlicedVolume(prisms, rgba)
    assert len(volume.levels) == 7 and volume.levels[-1].shape == (1, 1, 1, 4)
    direction = np.array([-0.3, -0.2, -1.0]) / np.linalg.norm([-0.3, -0.2, -1.0])
    vp, _, _ = _view(direction)
    lam = float(slicing.mips.level_of(sheet_footprint(vp, tiling, (x, y), size), len(volume.levels)))
    assert 3.0 < lam < 4.5
    images = {m: _draw(volume, vp, direction, slicer.DrawSettings(planes=300, mipmaps=m), size) for m in (True, False)}
    mapping = reference.sheet_mapping((1, 1), THICKNESS, tiling)
    far, steps = THICKNESS / abs(direction[2]), 96
    same = reference.march_levels(volume.levels, mapping, _onto_top(_pixel_rays(vp, size), direction, THICKNESS),
                                  direction, 0.0, far, steps, THICKNESS, lam).reshape(size, size, 4)
    fine = reference.march_levels((rgba,), mapping, _onto_top(_pixel_rays(vp, size, sub), direction, THICKNESS),
                                  direction, 0.0, far, steps, THICKNESS, 0.0)
    truth = fine.reshape(size, sub, size, sub, 4).mean(axis=(1, 3))
    inside = same[..., 3] > 0.05
    assert inside.mean() > 0.3                               # the sheet fills 40 % of the view
    diff = np.abs(images[True] - same)[inside]
    assert diff.mean() <= TOLERANCE, f"mipped slicer vs the march through its levels: {diff.mean() * 255:.2f}/255"
    err_mip = np.abs(images[True] - truth)[inside].mean()
    err_l0 = np.abs(images[False] - truth)[inside].mean()
    print(f"λ {lam:.2f}: vs same levels {diff.mean() * 255:.2f}/255; vs supersampled: mipped {err_mip * 255:.2f}/255, "
          f"level 0 only {err_l0 * 255:.2f}/255")
    assert err_mip < 0.65 * err_l0                           # measured 0.51: shading is not linear in the fields


def test_knit_levels_pack_into_one_texture_that_wraps_inside_each_box(gpu_modules):
    """pack_levels + packed_coordinates (what knit.frag.glsl reads) against a trilinear read of each level itself:
    the periodic gutters make the hand-wrapped read of any (u, v), edges included, that of the repeating level."""
    from loomlight.addon.gpu import knit_textures
    reference = gpu_modules[2]
    rng = np.random.default_rng(5)
    shapes = [(5, 12, 10), (3, 6, 5), (2, 3, 3), (1, 2, 2), (1, 1, 1)]
    levels = [rng.uniform(size=shape + (8,)).astype(np.float32) for shape in shapes]
    packed, table = knit_textures.pack_levels(levels, groups=2)
    assert packed.shape == (2 * 5, 14, sum(x + 2 for _, _, x in shapes), 4)
    np.testing.assert_array_equal(table[:, 1:], [s[::-1] for s in shapes])
    uvw = np.concatenate([rng.uniform(-2.0, 3.0, (3000, 3)),
                          np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.999999, 1e-7, 0.5], [-1e-7, 2.0, 0.97]])])
    uvw[:3000, 2] = rng.uniform(-0.1, 1.1, 3000)
    for k, level in enumerate(levels):
        for group in (0, 1):
            coords = knit_textures.packed_coordinates(uvw, table[k], 5, group, packed.shape[:3])
            got = reference.sample_trilinear(packed, coords)
            want = reference.sample_trilinear(level[..., 4 * group:4 * group + 4], uvw)
            np.testing.assert_allclose(got, want, atol=1e-5, err_msg=f"level {k}, group {group}")
    with pytest.raises(ValueError):
        knit_textures.pack_levels([levels[1], levels[0]], groups=2)


def test_minified_knitwear_reads_the_knit_volumes_mip_levels_and_aliases_less(gpu_modules, knit_bundle):
    """Far away (≈ 6 voxels per pixel) the knitwear slicer matches the CPU twin at the same footprint (levels
    mixed, ``level_dither=False``), and is closer to the supersampled truth (level 0, 6 × 6 rays per pixel) than
    with Mip Levels off, which reads level 0 as the twin at footprint 1 does."""
    from loomlight.addon.gpu import knit_textures
    import importlib
    from loomlight.precompute import bundle
    shade = importlib.import_module("loomlight.precompute.volume.shade")  # the package re-exports shade()
    slicer, slicing, reference = gpu_modules
    b = bundle.open(knit_bundle)
    volume, materials = b.volume, shade.KnitMaterials.from_bundle(b)
    assert len(volume.levels) == 6 and len(volume.directions) == 8
    size, tiling, sub = 48, (6.0, 6.0), 6
    v, f = _sheet()
    prisms = slicing.Prisms.from_mesh(v, f, np.tile([0, 0, 1.0], (len(v), 1)), THICKNESS, uvs=v[:, :2], tiling=tiling)
    knit = slicer.SlicedVolume(prisms, knit=knit_textures.knit_textures(volume, materials, _knit_look()),
                               depth_voxels=volume.shape[0])
    assert knit.level_count == 6
    direction = np.array([-0.3, -0.2, -1.0]) / np.linalg.norm([-0.3, -0.2, -1.0])
    vp, _, _ = _view(direction)
    fp = sheet_footprint(vp, tiling, volume.shape[:0:-1], size)
    lam = float(shade.mip_level(volume, fp))
    assert 2.5 < lam < 4.5 and lam % 1.0 > 0.1
    images = {m: _draw(knit, vp, direction, slicer.DrawSettings(planes=300, mipmaps=m, light_direction=tuple(LIGHT)),
                       size) for m in (True, False)}
    mapping = reference.sheet_mapping((1, 1), THICKNESS, tiling)
    far, steps = THICKNESS / abs(direction[2]), 96
    rays = _onto_top(_pixel_rays(vp, size), direction, THICKNESS)
    same = _march_knit(shade, volume, materials, mapping, rays, direction, far, steps, footprint=fp,
                       level_dither=False).reshape(size, size, 4)
    level0 = _march_knit(shade, volume, materials, mapping, rays, direction, far, steps).reshape(size, size, 4)
    fine = _march_knit(shade, volume, materials, mapping, _onto_top(_pixel_rays(vp, size, sub), direction, THICKNESS),
                       direction, far, steps)
    truth = fine.reshape(size, sub, size, sub, 4).mean(axis=(1, 3))
    inside = same[..., 3] > 0.05
    assert inside.mean() > 0.3                               # the sheet fills 40 % of the view
    diff = np.abs(images[True] - same)[inside]
    diff0 = np.abs(images[False] - level0)[inside]
    err_mip = np.abs(images[True] - truth)[inside].mean()
    err_l0 = np.abs(images[False] - truth)[inside].mean()
    print(f"knitwear λ {lam:.2f}: vs the twin at the same footprint {diff.mean() * 255:.2f}/255 (Mip Levels off vs "
          f"level 0: {diff0.mean() * 255:.2f}/255); vs supersampled: mipped {err_mip * 255:.2f}/255, "
          f"level 0 only {err_l0 * 255:.2f}/255")
    assert diff.mean() <= TOLERANCE and diff0.mean() <= TOLERANCE
    assert err_mip < 0.65 * err_l0                           # measured 0.51: shading is not linear in the fields

"""Cycles and Blender's light units: the key-light mode against the CPU model, per light type.

Blender's radiometric conventions, measured here with Cycles (a white Diffuse
BSDF has radiance E/π; ``docs/blender-light-units.md``): a sun of strength S
gives irradiance E = S, a point or spot light of power P gives
E = P/(4π d²) on a surface facing it (inside a spot's cone, with Blender's
smoothstep blend), a small area light E = P·cos θ_e/(π d²).
``precompute.shading.local_light`` states them, the materials' key-light drivers and
``nodes.lights.key_light_terms`` apply them; the tests check all three.

Scene: the 2×2 plane of ``_cloth.plane_scene`` (UVs 0..1) filling an
orthographic camera; Tiling 2 on the 16×16 tile puts every pixel centre on a
texel centre and the maps are sampled Closest. Cycles renders 1 sample per
pixel with pixel jitter off (Blender 5.x's ``use_pixel_jitter``, off by
default), which lands within 0.001 px of the pixel centre: the key-light
output is an emission that samples no light, so one sample is the exact value
at the pixel centre, also for point lights whose direction changes across a
pixel. The image is written as 32-bit float EXR, so no 8-bit rounding enters.

Tolerance: 0.5/255 in sRGB-encoded values (half an 8-bit step, so an 8-bit
render gives the CPU model's code value up to ties). What remains is float32
(Cycles) against float64 (numpy) and the 0.001 px sample offset; measured
≤ 0.05/255. The Diffuse-BSDF unit checks need 0.5 % in linear radiance
(Cycles samples one point on the 1 mm area light; point and spot lights of
radius 0 are exact).

The per-light EEVEE mode under a point light (Light Info Power = P/(4π²),
so π·Power·Falloff = P/(4π d²), the sun's normalization) is checked with one
EEVEE render, against the same CPU model, within the 2/255 of the sun test.
"""

import math
import time

import bpy
import numpy as np
import pytest

from tests.addon import _cloth

SIZE = 32
TILING = 2.0
TOLERANCE = 0.5 / 255.0
EEVEE_TOLERANCE = 2.0 / 255.0
LIGHT_COLOR = (1.0, 0.9, 0.8)


@pytest.fixture(scope="module")
def tiny_bundle(source_addon, tmp_path_factory):
    return _cloth.bake_tiny(tmp_path_factory.mktemp("cycles"))


def cycles_scene(size=SIZE):
    plane, sun = _cloth.plane_scene(size, engine='CYCLES')
    scene = bpy.context.scene
    c = scene.cycles
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.max_bounces = 0
    if hasattr(c, "use_pixel_jitter"):
        c.use_pixel_jitter = False
    scene.render.threads_mode = 'FIXED'
    scene.render.threads = 2
    return plane, sun


def add_light(kind, *, energy=40.0, location=(0.5, -0.4, 1.1), rotation=(-20.0, -25.0, 0.0), area_size=0.01):
    light = bpy.data.objects.new("key", bpy.data.lights.new("key", kind))
    bpy.context.scene.collection.objects.link(light)
    light.data.energy = energy
    light.data.color = LIGHT_COLOR
    light.location = location
    light.rotation_euler = tuple(math.radians(a) for a in rotation)
    if kind in ('POINT', 'SPOT'):
        light.data.shadow_soft_size = 0.0
    if kind == 'SPOT':
        light.data.spot_size = math.radians(100.0)
        light.data.spot_blend = 0.3
    if kind == 'AREA':
        light.data.shape = 'SQUARE'
        light.data.size = area_size
    bpy.context.view_layer.update()
    return light


def render_exr(path):
    """Render to a float EXR: (H,W,3) linear radiance, row 0 at the bottom."""
    import OpenImageIO as oiio

    scene = bpy.context.scene
    scene.render.image_settings.file_format = 'OPEN_EXR'
    scene.render.image_settings.color_depth = '32'
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    return oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)[::-1, :, :3].astype(np.float64)


def pixel_points(size=SIZE):
    """World positions of the pixel centres on the plane (z = 0), (H,W,3), and their UVs (H,W,2)."""
    from loomlight.precompute import shading

    uv = shading.pixel_uvs(size, size)
    return np.concatenate([uv * 2.0 - 1.0, np.zeros(uv.shape[:-1] + (1,))], axis=-1), uv


def light_terms(light, points):
    from loomlight.precompute import shading

    m = light.matrix_world
    d = light.data
    return shading.local_light(d.type, d.energy, tuple(d.color), tuple(m.translation), tuple(m.to_3x3().col[2]),
                                   points, spot_size=getattr(d, "spot_size", math.pi),
                                   spot_blend=getattr(d, "spot_blend", 0.0))


def reference(bundle_path, light):
    """The CPU model per pixel (a local light has its own direction and irradiance at every pixel)."""
    from loomlight.precompute import bundle
    from loomlight.precompute import shading

    model = shading.HeightfieldCloth.from_bundle(bundle.open(bundle_path))
    points, uv = pixel_points()
    l, e = light_terms(light, points)
    if light.data.type == 'SUN':
        return model.shade(uv, l[0, 0], (0.0, 0.0, 1.0), e[0, 0], tiling=TILING)
    out = np.empty(uv.shape[:-1] + (3,))
    for i in range(uv.shape[0]):
        for j in range(uv.shape[1]):
            out[i, j] = model.shade(uv[i, j][None], l[i, j], (0.0, 0.0, 1.0), e[i, j], tiling=TILING)[0]
    return out


def srgb_diff(a, b):
    from loomlight.precompute import shading

    return np.abs(shading.to_srgb(a) - shading.to_srgb(b))


def heightfield_material(bundle_path, plane, light):
    from loomlight.addon.nodes import materials
    from loomlight.precompute import bundle

    mat = materials.build_heightfield_material(bundle.open(bundle_path), bpy.context.scene, interpolation='Closest',
                                               tiling=TILING, use_lod=False, key_light=light)
    plane.data.materials.append(mat)
    return mat


@pytest.mark.parametrize("kind", ['SUN', 'POINT', 'SPOT', 'AREA'])
def test_blender_light_units_in_cycles(source_addon, tmp_path, kind):
    """A white Diffuse BSDF in Cycles has radiance E·cos θ/π with E from ``precompute.shading.local_light``."""
    plane, sun = cycles_scene(16)
    if kind == 'SUN':
        light = sun
        sun.data.color = LIGHT_COLOR
    else:
        bpy.data.objects.remove(sun)
        light = add_light(kind, area_size=0.001)
    mat = bpy.data.materials.new("white")
    tree = mat.node_tree
    tree.nodes.clear()
    bsdf = tree.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    got = render_exr(tmp_path / f"diffuse_{kind}.exr")
    l, e = light_terms(light, pixel_points(16)[0])
    expected = e * np.maximum(l[..., 2:3], 0.0) / math.pi
    lit = expected[..., 0] > 1e-3
    rel = np.abs(got[lit] - expected[lit]) / expected[lit]
    print(f"{kind}: Diffuse BSDF vs P·k/d² model: max relative difference {rel.max():.2e} over {lit.sum()} pixels")
    assert lit.sum() > 40
    assert np.all(np.abs(got - expected) <= 5e-3 * expected + 2e-4)


@pytest.mark.parametrize("rotation", [(55.0, 0.0, 40.0), (86.0, 0.0, -120.0)], ids=["sun-35deg", "sun-4deg"])
def test_cycles_key_light_sun_matches_cpu_model(tiny_bundle, tmp_path, rotation):
    plane, sun = cycles_scene()
    sun.rotation_euler = tuple(math.radians(a) for a in rotation)
    sun.data.color = LIGHT_COLOR
    bpy.context.view_layer.update()
    mat = heightfield_material(tiny_bundle, plane, sun)
    assert mat.node_tree.nodes["Cycles Output"].inputs["Surface"].is_linked
    t0 = time.perf_counter()
    got = render_exr(tmp_path / "sun.exr")
    seconds = time.perf_counter() - t0
    ref = reference(tiny_bundle, sun)
    diff = srgb_diff(got, ref)
    print(f"Cycles key light, sun {rotation}: max |Cycles - CPU| = {diff.max() * 255:.3f}/255, "
          f"mean {diff.mean() * 255:.4f}/255, render {seconds:.2f} s")
    assert ref.max() > 0.1
    assert diff.max() <= TOLERANCE


@pytest.mark.parametrize("kind", ['POINT', 'SPOT', 'AREA'])
def test_cycles_key_light_local_lights_match_cpu_model(tiny_bundle, tmp_path, kind):
    plane, sun = cycles_scene()
    bpy.data.objects.remove(sun)
    light = add_light(kind)
    heightfield_material(tiny_bundle, plane, light)
    got = render_exr(tmp_path / f"{kind}.exr")
    ref = reference(tiny_bundle, light)
    diff = srgb_diff(got, ref)
    print(f"Cycles key light, {kind}: max |Cycles - CPU| = {diff.max() * 255:.3f}/255, mean {diff.mean() * 255:.4f}/255")
    assert ref.max() > 0.3, "the light should light the plane"
    if kind == 'SPOT':
        assert (ref[..., 0] < 1e-6).sum() > 20, "part of the plane should lie outside the spot's cone"
    assert diff.max() <= TOLERANCE


@pytest.mark.slow
def test_per_light_eevee_point_light_matches_cpu_model(tiny_bundle, tmp_path):
    plane, sun = _cloth.plane_scene(SIZE)
    bpy.data.objects.remove(sun)
    light = add_light('POINT', location=(0.0, 0.3, 1.2))
    mat = heightfield_material(tiny_bundle, plane, light)
    assert mat.loomlight.light_mode == 'PER_LIGHT'
    from loomlight.precompute import shading

    ref = np.round(shading.to_srgb(reference(tiny_bundle, light)) * 255.0) / 255.0
    _gpu, diff = _cloth.render_against(tmp_path / "eevee_point.png", ref, "EEVEE per-light, point light")
    assert ref.max() > 0.3 and ref.min() < 0.1
    assert diff.max() <= EEVEE_TOLERANCE + 1e-6

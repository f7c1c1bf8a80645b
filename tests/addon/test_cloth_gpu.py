"""The GPU path matches the CPU model: EEVEE renders of a flat plane vs ``precompute.shading``.

A 2×2 plane with UVs 0..1 fills an orthographic camera looking straight
down; Tiling 2 on a 16×16 tile puts every pixel centre of the 32×32 image on
a texel centre, and the maps are sampled Closest, so each pixel is one texel
of the model whatever EEVEE's sub-pixel jitter. One sun, black world, view
transform "Standard", no dither: the 8-bit pixels must be within 2/255 of the
CPU model's sRGB-encoded radiance. EEVEE takes a few seconds per render here
(software GL), so there are two renders: the per-light mode (sun 35° above
the plane) and the key-light mode with a low sun (4° above the plane, inside
the horizon ramp of ``precompute.shading.horizon``, where the indirect light is
scaled by l_z: both go through the same node code in the two modes).
"""

import bpy
import numpy as np
import pytest

from tests.addon import _cloth

SIZE = 32
TILING = 2.0
TOLERANCE = 2.0 / 255.0


@pytest.fixture(scope="module")
def tiny_bundle(source_addon, tmp_path_factory):
    return _cloth.bake_tiny(tmp_path_factory.mktemp("gpu"))


def reference(bundle_path, sun, *, key_light=False):
    from loomlight.precompute import bundle
    from loomlight.precompute import shading

    model = shading.HeightfieldCloth.from_bundle(bundle.open(bundle_path))
    light = np.array(sun.matrix_world.to_3x3().col[2])
    e = sun.data.energy * np.array(sun.data.color)
    lin = model.shade(shading.pixel_uvs(SIZE, SIZE), light, (0.0, 0.0, 1.0), e, tiling=TILING)
    return np.round(shading.to_srgb(lin) * 255.0) / 255.0


def heightfield_material(bundle_path, plane, *, per_light: bool):
    from loomlight.addon.nodes import heightfield_cloth, materials
    from loomlight.precompute import bundle

    b = bundle.open(bundle_path)
    mat = materials.build_heightfield_material(b, bpy.context.scene, interpolation='Closest', tiling=TILING,
                                               use_lod=False)
    plane.data.materials.append(mat)
    if not per_light:
        eevee = mat.node_tree.nodes["EEVEE Output"]
        group = mat.node_tree.nodes[heightfield_cloth.group_name(b.name)]
        mat.node_tree.links.new(group.outputs["Key Light"], eevee.inputs["Surface"])
    return mat


@pytest.mark.slow
def test_per_light_eevee_matches_cpu_model(tiny_bundle, tmp_path):
    plane, sun = _cloth.plane_scene(SIZE)
    mat = heightfield_material(tiny_bundle, plane, per_light=True)
    assert mat.loomlight.light_mode == 'PER_LIGHT'
    ref = reference(tiny_bundle, sun)
    _gpu, diff = _cloth.render_against(tmp_path / "per_light.png", ref, "per-light")
    assert ref.max() > 0.3 and ref.min() < 0.1, "the test scene should show light and shadow"
    assert diff.max() <= TOLERANCE + 1e-6


@pytest.mark.slow
def test_key_light_eevee_matches_cpu_model(tiny_bundle, tmp_path):
    from loomlight.precompute import shading

    plane, sun = _cloth.plane_scene(SIZE, sun_rotation=(86.0, 0.0, -120.0), strength=3.0)
    lz = float(sun.matrix_world.to_3x3().col[2][2])
    assert 0.0 < shading.horizon(lz) < 0.9, "the sun should be inside the horizon ramp"
    sun.data.color = (1.0, 0.9, 0.8)
    heightfield_material(tiny_bundle, plane, per_light=False)
    ref = reference(tiny_bundle, sun)
    _gpu, diff = _cloth.render_against(tmp_path / "key_light.png", ref, "key light")
    assert ref.max() > 0.1, "the low sun should still light the tops of the yarns"
    assert diff.max() <= TOLERANCE + 1e-6

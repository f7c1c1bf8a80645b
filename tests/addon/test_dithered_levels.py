"""The dithered footprint level in EEVEE (issue 16): the knit volume between two levels matches its twin.

The BTF and SVBRDF cloth are rendered between two levels by their own tests
(``test_btf_material.py``: λ ≈ 1.58 on a flat plane; ``test_garment_seams.py``:
λ from 0.9 to 1.7 on the draped panel; ``test_svbrdf_material.py``: λ 0 … 0.6).
Here the knit volume: a render size at which a pixel covers 1.6 level-0 voxels
(λ ≈ 0.68), so level 1 is read on about two thirds of the voxel columns of
level 1 and level 0 on the rest (``precompute.volume.shade``, ``level_dither``); pixel centres on a
voxel border (where rounding alone picks the voxel) are left out.
"""

import importlib

import bpy
import numpy as np
import pytest

from tests.addon import _cloth
from tests.addon.test_knit_volume import LAYERS, SIZE, TILING, TOLERANCE, knit_bundle, scene_with_volume  # noqa: F401


@pytest.mark.slow
def test_knit_volume_between_two_levels_reads_the_dithered_level(knit_bundle, tmp_path):  # noqa: F811
    from loomlight.precompute import shading

    size = 20  # a pixel covers 32 / 20 = 1.6 level-0 voxels: λ = log2(1.6) ≈ 0.68
    b, sun, _mat = scene_with_volume(knit_bundle, (30.0, 0.0, -60.0), per_light=False)
    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = size
    volshade = importlib.import_module("loomlight.precompute.volume.shade")
    light = np.array(sun.matrix_world.to_3x3().col[2])
    kw = dict(layers=LAYERS, tiling=TILING, materials=volshade.KnitMaterials.from_bundle(b),
              irradiance=sun.data.energy * np.array(sun.data.color), interpolation="closest", footprint=SIZE / size)
    uv = shading.pixel_uvs(size, size)
    colour, _ = volshade.shells(b.volume, uv, light, (0.0, 0.0, 1.0), **kw)
    ref = np.round(shading.to_srgb(colour) * 255.0) / 255.0
    mixed, _ = volshade.shells(b.volume, uv, light, (0.0, 0.0, 1.0), level_dither=False, **kw)
    assert np.abs(shading.to_srgb(mixed) - ref).max() > 4 * TOLERANCE, "the dither reads one level, not the mix"
    _gpu, diff = _cloth.render_against(tmp_path / "dither.png", ref, "knit volume, dithered level")
    # Pixel centres on a voxel border of level 0 or 1 (t · X an integer) read either voxel by rounding alone.
    t = np.mod(uv * TILING, 1.0)
    on_border = np.zeros(uv.shape[:-1], bool)
    for lv in b.volume.levels[:2]:
        p = t * np.array([lv.shape[2], lv.shape[1]])
        on_border |= (np.abs(p - np.round(p)) < 1e-3).any(axis=-1)
    assert on_border.mean() < 0.4
    assert diff[~on_border].max() <= TOLERANCE + 1e-6

"""The dithered footprint level of the BTF cloth (issue 16): one level read per pixel, the blend on average.

``precompute.shading.dithered_levels`` picks level k₀ + 1 where its weight w
exceeds the R2 threshold of the coarser texel; the node group does the same
(``addon/nodes/btf_cloth.py``, ``levels_group``; rendered against this twin
in ``tests/addon/test_btf_material.py`` and ``test_garment_seams.py``).
"""

import numpy as np
import pytest

from precompute.shading import (DITHER_STEPS, BTFCloth, dither_threshold, dithered_levels, level_sizes,
                                level_weights, pixel_uvs)
from tests.precompute.test_btf_atlas import random_btf


def test_thresholds_are_the_r2_sequence_of_the_texel_and_evenly_spread():
    t = pixel_uvs(16, 16)  # texel centres of a 16² level
    h = dither_threshold(t, 16)
    j, i = np.mgrid[0:16, 0:16]
    np.testing.assert_allclose(h, np.mod(i * DITHER_STEPS[0] + j * DITHER_STEPS[1], 1.0))
    assert h.min() >= 0.0 and h.max() < 1.0
    # Evenly spread: every tenth of [0, 1) holds about a tenth of the 256 texels (white noise would vary by ±5).
    counts = np.histogram(h, bins=10, range=(0.0, 1.0))[0]
    assert counts.min() >= 22 and counts.max() <= 30
    # Wrapped like a Closest read: t and t + 1 are the same texel.
    np.testing.assert_allclose(dither_threshold(t + 1.0, 16), h)


@pytest.mark.parametrize("lam", [0.0, 0.3, 1.0, 1.5, 2.9, 3.0, 9.0])
def test_the_level_is_one_of_the_pair_and_its_share_is_the_weight(lam):
    sizes = level_sizes(64)  # 64, 32, … 1: 7 levels
    t = pixel_uvs(256, 256)
    k = dithered_levels(lam, t, sizes)
    k0, w = level_weights(lam, len(sizes))
    assert set(np.unique(k)) <= {int(k0), int(k0) + 1}
    # Each coarse texel picks one level: the share of level k0 + 1 over the tile is w, within the dither's steps.
    assert (k == k0 + 1).mean() == pytest.approx(float(w), abs=2.0 / sizes[min(int(k0) + 1, len(sizes) - 1)] ** 2 + 0.02)
    coarse = np.floor(t * sizes[min(int(k0) + 1, len(sizes) - 1)]).astype(int)
    key = coarse[..., 0] * 1000 + coarse[..., 1]
    for value in np.unique(key)[:50]:
        assert np.unique(k[key == value]).size == 1, "one level per texel of the coarser level"


def test_one_level_gives_level_zero():
    assert (dithered_levels(2.5, pixel_uvs(4, 4), (1,)) == 0).all()


def test_dithered_lookup_reads_one_level_and_averages_to_the_trilinear_blend():
    model = BTFCloth.from_btf(random_btf(res=16), 3)
    l, v = np.array([0.3, -0.2, 0.93]), np.array([-0.1, 0.4, 0.9])
    uv = pixel_uvs(128, 128)
    lod = 1.4
    got = model.lookup(uv, l, v, interpolation="mipmap", lod=lod)
    lev = [model.lookup(uv, l, v, interpolation="mipmap", lod=float(k)) for k in (1, 2)]
    k = dithered_levels(lod, uv, [lv.shape[2] for lv in model.levels])
    np.testing.assert_allclose(got, np.where((k == 1)[..., None], lev[0], lev[1]))
    # Averaged over the tile it is the blend of both levels (every level keeps the tile mean: a sanity check).
    blend = model.lookup(uv, l, v, interpolation="trilinear", lod=lod)
    np.testing.assert_allclose(got.mean(axis=(0, 1)), blend.mean(axis=(0, 1)), rtol=0.03, atol=2e-3)
    # And it is not the blend pixel by pixel (the test can fail): it reads one level.
    assert np.abs(got - blend).max() > 1e-3

"""Mip levels of RGBA volumes for the slicer and the level-aware CPU march (``precompute.slicing.mips``)."""

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.slicing import mips, reference
from precompute.volume.mips import coarser_shape


def _random(shape, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(0, 1, shape + (3,)), rng.uniform(0, 0.8, shape + (1,))], -1)


def test_levels_halve_every_axis_down_to_one_voxel():
    levels = mips.rgba_levels(_random((5, 12, 7)))
    shapes = [lv.shape[:3] for lv in levels]
    assert shapes[0] == (5, 12, 7) and shapes[-1] == (1, 1, 1)
    for a, b in zip(shapes, shapes[1:]):
        assert b == coarser_shape(a)
    assert all(lv.dtype == np.float32 for lv in levels)
    assert len(mips.rgba_levels(_random((4, 16, 16)), max_levels=2)) == 2


def test_a_uniform_volume_keeps_its_colour_and_the_opacity_of_the_longer_step():
    rgba = np.zeros((4, 8, 8, 4))
    rgba[...] = (0.2, 0.5, 0.7, 0.3)
    levels = mips.rgba_levels(rgba)
    for k, lv in enumerate(levels):
        steps = 4 / lv.shape[0]                           # fine steps in one step of this level
        np.testing.assert_allclose(lv[..., :3], np.broadcast_to([0.2, 0.5, 0.7], lv.shape[:3] + (3,)), atol=1e-6)
        np.testing.assert_allclose(lv[..., 3], 1 - 0.7 ** steps, atol=1e-6, err_msg=f"level {k}")


def test_colour_is_weighted_by_opacity_and_transmittance_along_w_is_kept():
    rgba = np.zeros((2, 2, 2, 4))
    rgba[:, :, 0] = (1.0, 0.0, 0.0, 0.6)                  # red, fairly opaque
    rgba[:, :, 1] = (0.0, 0.0, 1.0, 0.0)                  # blue but clear: must not tint the mean
    coarse = mips.rgba_levels(rgba)[1][0, 0, 0]
    np.testing.assert_allclose(coarse[:3], [1.0, 0.0, 0.0], atol=1e-6)
    # Brute force: mean over the 2 × 2 columns of the transmittance through both fine z steps.
    columns = np.prod(1 - rgba[..., 3], axis=0)
    assert coarse[3] == pytest.approx(1 - columns.mean(), abs=1e-6)
    clear = np.zeros((2, 2, 2, 4))
    clear[..., :3] = (0.1, 0.2, 0.3)
    np.testing.assert_allclose(mips.rgba_levels(clear)[1][0, 0, 0], [0.1, 0.2, 0.3, 0.0], atol=1e-6)


def test_bad_volumes_are_input_errors():
    with pytest.raises(InputError, match=r"\(Z, Y, X, 4\)"):
        mips.rgba_levels(np.zeros((4, 4, 4)))
    with pytest.raises(InputError, match="max_levels"):
        mips.rgba_levels(np.zeros((2, 2, 2, 4)), max_levels=0)


def test_footprint_and_level_of_a_pixel():
    # One pixel moves (u, v) by (1/32, 0) along x and (0, 1/64) along y over a 64 × 64 volume: 2 voxels.
    fp = mips.footprint([1 / 32, 0.0], [0.0, 1 / 64], (64, 64))
    assert fp == pytest.approx(2.0)
    assert mips.level_of(fp, 7) == pytest.approx(1.0)
    assert mips.level_of(0.25, 7) == 0.0 and mips.level_of(1e6, 7) == 6.0
    assert mips.footprint([0.3, 0.4], [0.0, 0.0], (10, 10)) == pytest.approx(5.0)


def test_march_levels_at_level_zero_is_march_and_mixes_linearly_between_levels():
    rgba = _random((4, 8, 8), seed=3)
    mapping = reference.sheet_mapping((1, 1), 0.2, (1, 1))
    rng = np.random.default_rng(1)
    origins = np.column_stack([rng.uniform(0.1, 0.9, (50, 2)), np.full(50, 0.5)])
    d = np.array([0.1, 0.05, -1.0]) / np.linalg.norm([0.1, 0.05, -1.0])
    a = reference.march(rgba, mapping, origins, d, 0.0, 0.6, 300, 0.05)
    levels = mips.rgba_levels(rgba)
    b = reference.march_levels(levels, mapping, origins, d, 0.0, 0.6, 300, 0.2, 0.0)
    np.testing.assert_allclose(a, b, atol=1e-12)
    # λ = 1 reads level 1 alone; a uniform level 1 makes the coverage analytic.
    flat = [levels[0], np.full_like(levels[1], 0.0)]
    flat[1][...] = (0.5, 0.5, 0.5, 0.4)
    c = reference.march_levels(flat, mapping, origins, [0, 0, -1.0], 0.0, 0.6, 600, 0.2, 1.0)
    # Path 0.2 through a level of Z = 2: two of its steps of opacity 0.4.
    np.testing.assert_allclose(c[:, 3], 1 - 0.6 ** 2, atol=2e-3)
    np.testing.assert_allclose(c[:, :3], np.repeat(0.5 * c[:, 3:4], 3, axis=1), atol=1e-9)

"""The knit volume cut into parts (precompute.volume.parts): slabs, shadow blocks and scattering columns are exact.

Each part is checked against the uncut computation (the whole grid, all
traced directions, all columns) bit for bit, and the slabs also against an
independent brute-force voxelization; a build is the parts run in order.
"""

import numpy as np
import pytest

from precompute import presets
from precompute.core.errors import InputError
from precompute.volume import VolumeLevel, VolumeSettings, build, shadow_directions
from precompute.volume import parts
from precompute.volume.scatter import scatter_factors
from precompute.volume.shadows import shadow_fractions, transmittance_rows
from precompute.volume.voxelize import Segments, voxelize

SUMS = ("tensor", "length", "area", "material_length", "role_length")


def random_segments(n=300, seed=4, period=(1.0, 1.0)):
    """Segments scattered over and beyond one period (they wrap into the slabs across the border)."""
    rng = np.random.default_rng(seed)
    a = rng.uniform([-0.4, -0.4, 0.0], [period[0] + 0.4, period[1] + 0.4, 0.5], size=(n, 3))
    b = a + rng.normal(scale=0.25, size=(n, 3)) * [1.0, 1.0, 0.3]
    return Segments(start=a, end=b, radius=rng.uniform(0.01, 0.05, n), material=rng.integers(0, 3, n).astype(np.int32),
                    role=rng.integers(0, 2, n).astype(np.int8))


def brute_lengths(seg, bounds, shape, samples=4000):
    """Σ ℓ per voxel by sampling every segment at ``samples`` midpoints (wrapped in x, y; z clamped)."""
    z_n, y_n, x_n = shape
    cell = (bounds[1] - bounds[0]) / np.array([x_n, y_n, z_n])
    t = (np.arange(samples) + 0.5) / samples
    out = np.zeros(shape)
    for a, b in zip(seg.start, seg.end):
        p = (a + t[:, None] * (b - a) - bounds[0]) / cell
        i, j = np.floor(p[:, 0]).astype(int) % x_n, np.floor(p[:, 1]).astype(int) % y_n
        k = np.clip(np.floor(p[:, 2]).astype(int), 0, z_n - 1)
        np.add.at(out, (k, j, i), np.linalg.norm(b - a) / samples)
    return out


@pytest.mark.parametrize("cut", [[(0, 3), (3, 10), (10, 11), (11, 17)], [(0, 17)], [(k, k + 1) for k in range(17)]])
def test_slabs_stack_into_the_whole_grid_bit_for_bit(cut):
    seg, bounds, shape = random_segments(), np.array([[0.0, 0.0, -0.2], [1.0, 1.0, 0.8]]), (4, 17, 13)
    whole = voxelize(seg, bounds, shape, n_materials=3)
    slabs = [voxelize(seg, bounds, shape, n_materials=3, rows=r) for r in cut]
    assert [s.shape[1] for s in slabs] == [hi - lo for lo, hi in cut]
    stacked = parts.stack_slabs(slabs)
    for name in SUMS:
        assert np.array_equal(getattr(stacked, name), getattr(whole, name)), name
    # and both are the voxelization: the lengths agree with sampled segments (periodic wrap included)
    np.testing.assert_allclose(stacked.length, brute_lengths(seg, bounds, shape), atol=1e-3)


def test_a_slab_sees_strands_reaching_in_across_the_period_border():
    # one segment from y = -0.3 to y = 0.05 (grid rows -3..0 of 10): wrapped, it fills rows 7, 8, 9 and 0
    seg = Segments(start=np.array([[0.5, -0.3, 0.25]]), end=np.array([[0.5, 0.05, 0.25]]), radius=np.array([0.02]),
                   material=np.zeros(1, np.int32), role=np.zeros(1, np.int8))
    bounds, shape = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.5]]), (1, 10, 4)
    top = voxelize(seg, bounds, shape, rows=(7, 10))
    np.testing.assert_allclose(top.length[0, :, 2], [0.1, 0.1, 0.1])
    bottom = voxelize(seg, bounds, shape, rows=(0, 7))
    np.testing.assert_allclose(bottom.length[0, :, 2], [0.05, 0, 0, 0, 0, 0, 0], atol=1e-15)
    with pytest.raises(InputError, match="not inside"):
        voxelize(seg, bounds, shape, rows=(5, 11))


def level(shape=(5, 12, 14), seed=2):
    rng = np.random.default_rng(seed)
    g = rng.normal(size=shape + (3,))
    g /= np.linalg.norm(g, axis=-1, keepdims=True)
    return VolumeLevel(direction=g, opacity=rng.random(shape) * 0.7, material=np.zeros(shape), role=np.zeros(shape),
                       step=0.1)


def test_shadow_blocks_are_the_whole_traced_sets_transmittances():
    lv, bounds = level(), np.array([[0.0, 0.0, 0.0], [1.4, 1.2, 0.5]])
    traced = shadow_directions(40)
    whole = transmittance_rows(lv, bounds, traced)
    for lo, hi in parts.spans(40, 16) + [(3, 4), (7, 31)]:
        assert np.array_equal(transmittance_rows(lv, bounds, traced[lo:hi]), whole[lo:hi]), (lo, hi)


def test_scattering_columns_are_the_whole_passs_columns():
    lv, bounds = level(shape=(3, 8, 10)), np.array([[0.0, 0.0, 0.0], [1.0, 0.8, 0.3]])
    directions = shadow_directions(12)
    lv = lv.with_(shadow=shadow_fractions(lv, bounds, directions, 24))
    whole = scatter_factors(lv, bounds, directions, albedo=0.7, rays=6, bounces=2, seed=3)
    cols = [scatter_factors(lv, bounds, directions, albedo=0.7, rays=6, bounces=2, seed=3, columns=c)
            for c in ((0, 5), (5, 6), (6, 12))]
    assert np.array_equal(np.concatenate(cols, axis=-1), whole)
    with pytest.raises(InputError, match="columns"):
        scatter_factors(lv, bounds, directions, columns=(4, 13))


def test_a_build_is_its_parts_in_order_and_refuses_parts_that_do_not_cover():
    tile = presets.load(presets.find("jersey-wool")).cloth()
    s = VolumeSettings(resolution=(10, 70), layers=3, shadow_rays=20, shadow_directions=6, scatter=True,
                       scatter_rays=4)
    assert parts.slab_spans(s) == [(0, 32), (32, 64), (64, 70)] and parts.shadow_spans(s) == [(0, 16), (16, 20)]
    vol = build(tile, s, seed=5)
    strands = parts.strands_of(tile)
    slabs = [parts.voxel_slab(strands, s.shape, r) for r in reversed(parts.slab_spans(s))][::-1]  # any order
    grid = parts.grid_of(strands, s.shape, slabs)
    blocks = [parts.shadow_block(grid, s.shadow_rays, r) for r in parts.shadow_spans(s)]
    directions = shadow_directions(s.shadow_directions)
    lit = parts.lit(grid, directions, s.shadow_rays, blocks)
    orders = []
    for b in range(s.scatter_bounces):  # each order's layer blocks, in reverse: they only read the order before
        orders.append([parts.scatter_block(lit, s, directions, b, r, orders[-1] if orders else (), albedo=0.5, seed=5)
                       for r in reversed(parts.scatter_spans(s))][::-1])
    again = parts.assemble(tile, s, lit, directions, scatter=orders, seed=5)
    assert len(again.levels) == len(vol.levels)
    for a, b in zip(again.levels, vol.levels):
        for name in ("direction", "opacity", "material", "role", "shadow", "scatter"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    with pytest.raises(InputError, match="voxel slabs make"):
        parts.grid_of(strands, s.shape, slabs[:2])
    with pytest.raises(InputError, match="traced directions"):
        parts.lit(grid, directions, s.shadow_rays, blocks[:1])
    with pytest.raises(InputError, match="scattering orders"):
        parts.assemble(tile, s, lit, directions, scatter=orders[:1])
    with pytest.raises(InputError, match="do not cover the layers"):
        parts.assemble(tile, s, lit, directions, scatter=[orders[0][:1], orders[1]])


def test_scattering_layer_blocks_are_the_whole_passs_layers_on_every_level():
    # level 0 of 7 layers in blocks of 2: every level's layers are cut into consecutive runs
    runs = parts.spans(7, 2)
    for z in (7, 4, 2, 1):
        cut = [parts.level_layers(z, 7, r) for r in runs]
        assert cut[0][0] == 0 and cut[-1][1] == z and all(a[1] == b[0] for a, b in zip(cut, cut[1:])), (z, cut)
    lv, bounds = level(shape=(5, 8, 10)), np.array([[0.0, 0.0, 0.0], [1.0, 0.8, 0.5]])
    directions = shadow_directions(6)
    lv = lv.with_(shadow=shadow_fractions(lv, bounds, directions, 16))
    whole = scatter_factors(lv, bounds, directions, albedo=0.6, rays=5, bounces=2, seed=2)
    grid = parts.Grid(levels=(lv,), bounds=bounds, fibre_length=0.0, radius=0.0, segments=0)
    s = VolumeSettings(layers=5, scatter=True, scatter_rays=5, shadow_directions=6)
    total, previous = lv.shadow.copy(), ()
    for b in range(2):
        previous = [parts.scatter_block(grid, s, directions, b, r, previous, albedo=0.6, seed=2)
                    for r in parts.scatter_spans(s)]
        total += np.concatenate([p[0] for p in previous])
    assert np.array_equal(total, whole)

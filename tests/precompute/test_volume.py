"""Building knit volumes (thesis 9.2.1): voxelization, directions, opacity, materials and roles, mip levels.

References are independent of the voxelizer: the strands' polyline lengths
summed directly, straight fibres whose direction and per-voxel length are
known in closed form, and brute-force loops over the children of each
coarse voxel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.geometry.knit import KnitSpec, build_knit
from precompute.geometry.tile import ClothTile, Strand
from precompute.geometry.yarn import YarnSpec
from precompute.volume import (ROLE_LEG, ROLE_LOOP, Segments, VolumeSettings, build, coarsen_opacity, grid_bounds,
                               mip_levels, principal_directions, segments_of, voxelize)
from precompute.volume.mips import coarsen_sums, coarser_shape
from precompute.volume.voxelize import AREA_PER_LENGTH, sums_to_level

FAST = dict(shadow_directions=4, shadow_rays=8)


def knit_tile(**knit):
    spec = dict(stitch="jersey", stitch_width=1.0, stitch_height=0.8, loop_depth=0.3, yarn_radius=0.12, rows=2)
    spec.update(knit)
    return build_knit(KnitSpec(**spec), YarnSpec(plies=2, ply_twist=4.0, fibres_per_ply=6, fibre_twist=5.0))


def strand_length(s: Strand) -> float:
    p = s.points if s.shift is None else np.vstack([s.points, s.points[:1] + s.shift])
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def segs(a, b, radius=0.01, material=0, role=ROLE_LOOP):
    a, b = np.atleast_2d(np.asarray(a, float)), np.atleast_2d(np.asarray(b, float))
    n = len(a)
    return Segments(start=a, end=b, radius=np.full(n, radius), material=np.full(n, material, np.int32),
                    role=np.full(n, role, np.int8))


def test_opacity_equivalent_fibre_length_is_the_strands_length():
    tile = knit_tile()
    vol = build(tile, VolumeSettings(resolution=(48, 40), layers=6, **FAST))
    lv = vol.levels[0]
    cell = vol.voxel_size()
    # invert the opacity of one step: extinction × volume / (mean projected area per length)
    equivalent = lv.extinction * np.prod(cell) / (AREA_PER_LENGTH * vol.fibre_radius)
    total = sum(strand_length(s) for s in tile.strands)
    assert np.isfinite(equivalent).all()
    assert equivalent.sum() == pytest.approx(total, rel=0.01)
    assert vol.parameters["fibre_length"] == pytest.approx(total, rel=1e-9)


def test_parallel_fibres_give_their_direction_in_every_voxel_whichever_way_they_run():
    px, py, h = 1.0, 1.0, 0.4
    shape = (4, 8, 8)
    rng = np.random.default_rng(3)
    # periodic straight fibres along (px, py, 0): each closes onto itself after one period in x and y
    starts = np.column_stack([rng.uniform(0, px, 4000), np.zeros(4000), rng.uniform(0.0, h, 4000)])
    ends = starts + [px, py, 0.0]
    flip = rng.random(4000) < 0.5  # half of them run the other way: a normalised sum would cancel
    a, b = np.where(flip[:, None], ends, starts), np.where(flip[:, None], starts, ends)
    bounds = np.array([[0, 0, 0], [px, py, h]])
    sums = voxelize(segs(a, b), bounds, shape)
    g = principal_directions(sums.tensor)
    expect = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    assert (sums.length > 0).all()
    np.testing.assert_allclose(g, np.broadcast_to(expect, g.shape), atol=1e-6)
    # the thesis's normalised sum of signed directions would have almost cancelled
    signed = np.where(flip, -1.0, 1.0)
    assert abs(signed.mean()) < 0.05


def test_tilted_slab_direction_and_sign_rule():
    d = np.array([0.3, -0.5, 0.8])
    d /= np.linalg.norm(d)
    rng = np.random.default_rng(4)
    mid = rng.uniform([0, 0, 0.2], [1, 1, 0.8], (3000, 3))
    sums = voxelize(segs(mid - 0.15 * d, mid + 0.15 * d), np.array([[0, 0, 0], [1, 1, 1]]), (4, 4, 4))
    g = principal_directions(sums.tensor)
    full = sums.length > 0
    assert full.mean() > 0.4
    # the sign: largest component positive (z here), whichever way the fibres were given
    np.testing.assert_allclose(g[full], np.broadcast_to(d, g[full].shape), atol=1e-6)
    back = principal_directions(voxelize(segs(mid + 0.15 * d, mid - 0.15 * d), np.array([[0, 0, 0], [1, 1, 1]]),
                                         (4, 4, 4)).tensor)
    np.testing.assert_array_equal(back, g)


def test_periodic_seams_have_no_gap_and_no_double_count():
    shape = (2, 4, 8)
    bounds = np.array([[0, 0, 0], [2.0, 1.0, 1.0]])
    dx = 2.0 / 8
    y, z = 0.375, 0.25  # voxel row j = 1, layer k = 0
    # one period of a fibre along x starting mid-voxel, and the same fibre two periods further on
    for x0 in (0.3, 0.3 + 4.0, -2.0 + 0.3):
        sums = voxelize(segs([x0, y, z], [x0 + 2.0, y, z]), bounds, shape)
        row = sums.length[0, 1]
        np.testing.assert_allclose(row, dx, rtol=1e-12)
        assert sums.length.sum() == pytest.approx(2.0, rel=1e-12)
        assert np.count_nonzero(sums.length) == 8
    # a segment across the x seam: half in the last voxel, half in the first
    sums = voxelize(segs([2.0 - 0.1, y, z], [2.0 + 0.1, y, z]), bounds, shape)
    assert sums.length[0, 1, 7] == pytest.approx(0.1) and sums.length[0, 1, 0] == pytest.approx(0.1)
    # across the y seam
    sums = voxelize(segs([0.1, 0.9, z], [0.1, 1.3, z]), bounds, shape)
    assert sums.length[0, 3, 0] == pytest.approx(0.1) and sums.length[0, 0, 0] == pytest.approx(0.25)
    assert sums.length[0, 1, 0] == pytest.approx(0.05) and sums.length.sum() == pytest.approx(0.4)


def test_segments_are_split_exactly_at_voxel_faces():
    rng = np.random.default_rng(7)
    a = rng.uniform(-1, 2, (200, 3)) * [1, 1, 0.3] + [0, 0, 0.5]
    b = a + rng.normal(0, 0.4, (200, 3)) * [1, 1, 0.3]
    bounds = np.array([[0, 0, 0], [1, 1, 1]])
    s = segs(np.clip(a, [-9, -9, 0.01], [9, 9, 0.99]), np.clip(b, [-9, -9, 0.01], [9, 9, 0.99]))
    a, b = s.start, s.end
    sums = voxelize(s, bounds, (5, 7, 6))
    assert sums.length.sum() == pytest.approx(s.lengths.sum(), rel=1e-12)
    # brute force: dense samples along each segment, binned into their voxel
    t = (np.arange(4000) + 0.5) / 4000
    pts = a[:, None] + t[None, :, None] * (b - a)[:, None]
    i = np.floor(pts[..., 0] * 6).astype(int) % 6
    j = np.floor(pts[..., 1] * 7).astype(int) % 7
    k = np.floor(pts[..., 2] * 5).astype(int)
    ref = np.zeros((5, 7, 6))
    np.add.at(ref, (k, j, i), np.repeat(s.lengths / 4000, 4000).reshape(k.shape))
    np.testing.assert_allclose(sums.length, ref, atol=2e-3 * s.lengths.max())


def test_materials_and_roles_follow_the_most_fibre_length():
    # legs in material 1, loop in material 0: the role (from the centreline) and the material (from the strands) agree
    tile = knit_tile(leg_material=1, loop_material=0)
    seg = segments_of(tile)
    assert set(np.unique(seg.role)) == {ROLE_LOOP, ROLE_LEG}
    agree = np.mean((seg.material == 1) == (seg.role == ROLE_LEG))
    assert agree > 0.97
    vol = build(tile, VolumeSettings(resolution=(24, 24), layers=4, **FAST))
    lv = vol.levels[0]
    full = lv.opacity > 0
    assert np.mean((lv.material[full] == 1) == (lv.role[full] == ROLE_LEG)) > 0.9
    # a voxel holding 0.3 of material 2 and 0.2 of material 5 is material 2
    s = voxelize(Segments(start=np.array([[0.1, 0.1, 0.1], [0.1, 0.15, 0.1]]),
                          end=np.array([[0.4, 0.1, 0.1], [0.3, 0.15, 0.1]]), radius=np.full(2, 0.01),
                          material=np.array([2, 5], np.int32), role=np.array([ROLE_LEG, ROLE_LOOP], np.int8)),
                 np.array([[0, 0, 0], [1, 1, 1]]), (1, 1, 1))
    lvl = sums_to_level(s, np.zeros((1, 1, 1)), 1.0)
    assert lvl.material[0, 0, 0] == 2 and lvl.role[0, 0, 0] == ROLE_LEG


def test_mip_opacity_matches_the_mean_transmittance_of_the_children():
    rng = np.random.default_rng(11)
    alpha = rng.uniform(0, 1, (4, 6, 8)) ** 2
    alpha[0, 0, 0] = 1.0
    coarse = coarsen_opacity(alpha, (2, 3, 4))
    for c in np.ndindex(2, 3, 4):
        k, j, i = c
        cols = [np.prod(1 - alpha[2 * k:2 * k + 2, 2 * j + b, 2 * i + a]) for b in range(2) for a in range(2)]
        assert coarse[c] == pytest.approx(1 - np.mean(cols), abs=1e-12)
    # an axis already at one voxel is not halved: pure lateral averaging
    flat = coarsen_opacity(alpha[:1], (1, 3, 4))
    assert flat[0, 0, 0] == pytest.approx(np.mean(alpha[0, :2, :2]), abs=1e-12)


def test_mip_levels_sum_children_tensors_down_to_one_voxel():
    tile = knit_tile()
    seg = segments_of(tile)
    bounds = grid_bounds(seg, tile.period)
    sums = voxelize(seg, bounds, (4, 8, 16))
    rng = np.random.default_rng(1)
    l0 = sums_to_level(sums, rng.uniform(0, 0.5, sums.shape), 0.25)
    levels = mip_levels(l0, sums, 1.0)
    assert [lv.shape for lv in levels] == [(4, 8, 16), (2, 4, 8), (1, 2, 4), (1, 1, 2), (1, 1, 1)]
    assert [lv.step for lv in levels] == [0.25, 0.5, 1.0, 1.0, 1.0]
    # level 1's direction: eigenvector of the summed children tensors, by an explicit loop
    t = sums.tensor
    for c in [(0, 0, 0), (1, 2, 3), (0, 3, 7)]:
        k, j, i = c
        child = t[2 * k:2 * k + 2, 2 * j:2 * j + 2, 2 * i:2 * i + 2].reshape(-1, 6).sum(axis=0)
        m = np.array([[child[0], child[3], child[4]], [child[3], child[1], child[5]], [child[4], child[5], child[2]]])
        w, v = np.linalg.eigh(m)
        if w[-1] == 0:
            continue
        assert abs(float(np.dot(v[:, -1], levels[1].direction[c]))) == pytest.approx(1.0, abs=1e-5)


def test_odd_sizes_keep_every_length_in_every_level():
    tile = knit_tile()
    seg = segments_of(tile)
    sums = voxelize(seg, grid_bounds(seg, tile.period), (3, 5, 7))
    total, shape = sums.length.sum(), sums.shape
    while max(shape) > 1:
        shape = coarser_shape(shape)
        sums = coarsen_sums(sums, shape)
        assert sums.length.sum() == pytest.approx(total, rel=1e-12)
        assert sums.material_length.sum() == pytest.approx(total, rel=1e-12)
    assert shape == (1, 1, 1)


def test_bounds_span_one_period_and_the_strands_height():
    tile = knit_tile()
    vol = build(tile, VolumeSettings(resolution=(8, 8), layers=2, **FAST))
    b = vol.bounds
    np.testing.assert_allclose(b[:, :2], [[0, 0], tile.period])
    zs = np.concatenate([s.points[:, 2] for s in tile.strands])
    r = max(s.radius for s in tile.strands)
    assert b[0, 2] <= zs.min() - r + 1e-12 and b[1, 2] >= zs.max() + r - 1e-12
    assert b[1, 2] - b[0, 2] <= zs.max() - zs.min() + 2 * r + 1e-9
    c = vol.centres(0)
    np.testing.assert_allclose(c[1, 2, 3], b[0] + (np.array([3, 2, 1]) + 0.5) * vol.size / [8, 8, 2])


def test_bad_sizes_and_tiles_are_user_errors():
    with pytest.raises(InputError, match="layers"):
        VolumeSettings(layers=0)
    with pytest.raises(InputError, match="resolution"):
        VolumeSettings(resolution=(0, 4))
    with pytest.raises(InputError, match="at least 1 voxel"):
        voxelize(segs([0, 0, 0], [1, 0, 0]), np.array([[0, 0, 0], [1, 1, 1]]), (0, 2, 2))
    empty = ClothTile(kind="weave", period=(1.0, 1.0), yarns=(), strands=(), name="empty")
    with pytest.raises(InputError, match="no strands"):
        segments_of(empty)

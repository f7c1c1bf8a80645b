"""The prepared BTF atlas (``precompute.shading.btf_atlas``, product ``btf_grid``): levels, layout, sampling.

References are independent of the code under test: block means by loops,
the per-pixel resampling through ``precompute.measure.btf.sample`` (the slow
path the grid model had before), texel reads by hand.
"""

import json

import numpy as np
import pytest

from precompute import bundle, presets
from precompute import bake as pipeline
from precompute.core.errors import BundleError, InputError
from precompute.core.images import write_image
from precompute.measure.btf import BTF, sample
from precompute.shading import BTFCloth, grid_directions, pixel_uvs
from precompute.shading.btf_atlas import (AtlasLayout, box_matrix, footprint_lod, level_sizes, level_weights, pack,
                                          prefilter, unpack)
from tests.precompute.tiles import sheet


def fibonacci(n):
    i = np.arange(n) + 0.5
    z = 1.0 - i / n
    r = np.sqrt(1.0 - z * z)
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)


def random_btf(n_views=6, n_lights=7, res=8, seed=3):
    rng = np.random.default_rng(seed)
    images = rng.random((n_views, n_lights, res, res, 4)).astype(np.float32)
    return BTF(lights=fibonacci(n_lights), views=fibonacci(n_views), images=images)


def test_level_sizes_and_box_filter_match_block_means():
    assert level_sizes(64) == (64, 32, 16, 8, 4, 2, 1)
    assert level_sizes(6) == (6, 3, 2, 1)
    assert level_sizes(1) == (1,)
    rng = np.random.default_rng(0)
    img = rng.random((8, 8, 3)).astype(np.float32)
    levels = prefilter(img)
    for k, lev in enumerate(levels):
        b = 2 ** k
        want = np.array([[img[i * b:(i + 1) * b, j * b:(j + 1) * b].mean(axis=(0, 1)) for j in range(8 // b)]
                         for i in range(8 // b)])
        np.testing.assert_allclose(lev, want, atol=1e-6)
    # A size that does not halve: area weights, rows sum to 1, the mean is kept.
    m = box_matrix(6, 4)
    np.testing.assert_allclose(m.sum(axis=1), 1.0)
    np.testing.assert_allclose(m[0], [2 / 3, 1 / 3, 0, 0, 0, 0])
    odd = rng.random((6, 6, 4)).astype(np.float32)
    for lev in prefilter(odd):
        np.testing.assert_allclose(lev.mean(axis=(0, 1)), odd.mean(axis=(0, 1)), atol=1e-6)


def test_pack_puts_each_level_with_a_periodic_border_and_unpack_inverts_it():
    layout = AtlasLayout.full(2, 2, 8)
    rng = np.random.default_rng(1)
    levels = prefilter(rng.random((4, 5, 8, 8, 4)).astype(np.float32))
    atlas = pack(levels, layout)
    cw, ch = layout.cell
    assert atlas.shape == (4 * ch, 5 * cw, 4) == layout.shape + (4,)
    for got, want in zip(unpack(atlas, layout), levels):
        np.testing.assert_array_equal(got, want)
    # Cell (view 3, light 2), level 1 (4² texels) at its slot, with the wrap border.
    (ox, oy), rk = layout.origins[1], layout.sizes[1]
    x0, y0 = 2 * cw + ox, 3 * ch + oy
    slot = atlas[y0:y0 + rk + 2, x0:x0 + rk + 2]
    lev = levels[1][3, 2]
    np.testing.assert_array_equal(slot[1:-1, 1:-1], lev)
    np.testing.assert_array_equal(slot[0, 1:-1], lev[-1])  # bottom border = top row
    np.testing.assert_array_equal(slot[1:-1, -1], lev[:, 0])  # right border = left column
    np.testing.assert_array_equal(slot[0, 0], lev[-1, -1])
    with pytest.raises(InputError):
        unpack(atlas[:-1], layout)
    with pytest.raises(InputError):
        AtlasLayout(2, 2, 8, levels=5)


@pytest.mark.parametrize("res", [1, 2, 3, 4, 6, 8, 16, 48, 64, 100, 128])
def test_level_slots_fit_the_cell_without_overlapping(res):
    layout = AtlasLayout.full(2, 3, res)
    cw, ch = layout.cell
    used = np.zeros((ch, cw), int)
    for (x, y), rk in zip(layout.origins, layout.sizes):
        assert x + rk + 2 <= cw and y + rk + 2 <= ch
        used[y:y + rk + 2, x:x + rk + 2] += 1
    assert used.max() == 1
    assert cw * ch <= (2.6 if res < 8 else 1.8) * (res + 2) ** 2  # levels cost less than level 0 again
    if res == 64:
        assert (cw, ch) == (100, 66)


def test_grid_resampling_equals_the_per_pixel_sample_of_the_btf():
    """The whole-image blend of from_btf against measure.btf.sample at every texel centre (the old path)."""
    btf = random_btf()
    model = BTFCloth.from_btf(btf, 3)
    r = btf.resolution
    uv = pixel_uvs(r, r)
    up = btf.lights[:, 2] > 0
    solid = 2.0 * np.pi / len(btf.lights)
    for j, v in enumerate(grid_directions(3)):
        for i, l in enumerate(grid_directions(3)):
            np.testing.assert_allclose(model.tiles[j, i], sample(btf, uv, l, v), atol=2e-6)
        stored = np.stack([sample(btf, uv, l, v) for l in btf.lights[up]]).astype(np.float64)
        amb = solid * np.einsum("l,lyxc->yxc", btf.lights[up, 2], stored[..., :3])
        np.testing.assert_allclose(model.tiles[j, -1, ..., :3], amb, atol=2e-5)
        np.testing.assert_allclose(model.tiles[j, -1, ..., 3], stored[..., 3].mean(axis=0), atol=2e-6)


def test_mipmap_reads_are_texel_reads_of_two_levels_blended():
    model = BTFCloth.from_btf(random_btf(res=8), 3)
    uv = pixel_uvs(8, 8) * 0.93 + 0.011  # off the texel centres
    l, v = np.array([0.3, -0.2, 0.93]), np.array([-0.1, 0.4, 0.9])
    closest = model.lookup(uv, l, v, interpolation="closest")
    np.testing.assert_allclose(model.lookup(uv, l, v, interpolation="mipmap", lod=-2.0), closest)
    np.testing.assert_allclose(model.lookup(uv, l, v, interpolation="mipmap", lod=0.0), closest)
    # Level 3 is 1×1: the tile mean of the blend, wherever uv falls.
    far = model.lookup(uv, l, v, interpolation="mipmap", lod=10.0)
    np.testing.assert_allclose(far, np.broadcast_to(closest.mean(axis=(0, 1)), far.shape), atol=1e-5)
    # Level 1 by hand: the 2×2 block mean of level 0 around the texel containing uv.
    lev1 = model.lookup(uv, l, v, interpolation="mipmap", lod=1.0)
    full = model.lookup(pixel_uvs(8, 8), l, v)
    blocks = full.reshape(4, 2, 4, 2, 4).mean(axis=(1, 3))
    iy, ix = np.floor(uv[..., 1] * 4).astype(int), np.floor(uv[..., 0] * 4).astype(int)
    np.testing.assert_allclose(lev1, blocks[iy, ix], atol=1e-5)
    half = model.lookup(uv, l, v, interpolation="trilinear", lod=1.25)
    lev2 = model.lookup(uv, l, v, interpolation="mipmap", lod=2.0)
    np.testing.assert_allclose(half, 0.75 * lev1 + 0.25 * lev2, atol=1e-6)
    # Per-pixel directions and levels give the same as one direction and level at a time.
    lods = np.linspace(0.0, 3.0, 64).reshape(8, 8)
    per_pixel = model.lookup(uv, np.broadcast_to(l, (8, 8, 3)), v, interpolation="mipmap", lod=lods)
    one = model.lookup(uv[3, 5], l, v, interpolation="mipmap", lod=lods[3, 5])
    np.testing.assert_allclose(per_pixel[3, 5], one)
    with pytest.raises(InputError, match="lod"):
        model.lookup(uv, l, v, interpolation="mipmap")


def test_level_weights_are_continuous_and_exact_at_integers():
    lam = np.linspace(-1.0, 7.0, 801)
    k0, w = level_weights(lam, 4)
    value = (1 - w) * k0 + w * (k0 + 1)  # the level a linear ramp of levels returns
    np.testing.assert_allclose(value, np.clip(lam, 0, 3), atol=1e-12)
    k0, w = level_weights(np.array([0.0, 1.0, 2.0, 3.0]), 4)
    assert list(k0) == [0, 1, 2, 2] and list(w) == [0.0, 0.0, 0.0, 1.0]
    k0, w = level_weights(np.array([5.0]), 1)
    assert k0[0] == 0 and w[0] == 0.0


def test_footprint_level_of_an_orthographic_and_a_perspective_camera():
    # 2 world units over 32 pixels, 1 tile per world unit, 16 texels per tile: one texel per pixel.
    assert footprint_lod(16, 5.0, 1.0, 1.0, pixel_size=2.0 / 32) == pytest.approx(0.0)
    # Seen at 60° the footprint doubles along the tilt: one level coarser; so do twice the tiles.
    assert footprint_lod(16, 5.0, 0.5, 1.0, pixel_size=2.0 / 32) == pytest.approx(1.0)
    assert footprint_lod(16, 5.0, -1.0, 2.0, pixel_size=2.0 / 32) == pytest.approx(1.0)
    # Perspective: twice the distance, one level coarser; grazing views stop at the cosine floor.
    a = footprint_lod(64, np.array([1.0, 2.0]), 1.0, 100.0, pixel_angle=1e-3)
    assert a[1] - a[0] == pytest.approx(1.0)
    assert footprint_lod(64, 1.0, 0.0, 100.0, pixel_angle=1e-3) == pytest.approx(a[0] + np.log2(10.0))


# -- the product ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def btf_bundle(tmp_path_factory):
    s = presets.BakeSettings().replace(directions=32, bounces=1, btf_views=5, btf_lights=5, btf_resolution=8)
    job = pipeline.MeshBakeJob(name="grid", mesh=sheet(6), materials=[((0.7, 0.5, 0.3), 0.1, 15.0, "phong")],
                               settings=s, products=("btf",), resolution=16, rays=8)
    return pipeline.run_mesh_job(job, tmp_path_factory.mktemp("grid") / "grid.loom")


def test_mesh_bake_stores_the_prepared_atlas_and_from_bundle_uses_it(btf_bundle, monkeypatch):
    b = bundle.open(btf_bundle)
    entry = b.products["btf_grid"]
    assert entry["file"] == "btf_grid.exr" and entry["levels"] == len(level_sizes(8))
    stored = b.product("btf_grid")
    fresh = BTFCloth.from_btf(b.btf)
    assert (stored.grid_lights, stored.grid_views) == (fresh.grid_lights, fresh.grid_views)
    for got, want in zip(stored.levels, fresh.levels):
        np.testing.assert_allclose(got, want, rtol=2e-3, atol=1e-4)  # half floats
    # from_bundle loads the stored atlas for the default grids, resamples for others.
    monkeypatch.setattr(BTFCloth, "from_btf", classmethod(lambda *a, **k: pytest.fail("resampled")))
    assert BTFCloth.from_bundle(b) is stored
    monkeypatch.undo()
    assert BTFCloth.from_bundle(b, 2).grid_lights == 2


@pytest.mark.parametrize("damage", ["levels", "origins", "size"])
def test_a_broken_prepared_atlas_is_one_bundle_error(btf_bundle, tmp_path, damage):
    import shutil

    copy = tmp_path / "copy.loom"
    shutil.copytree(btf_bundle, copy)
    manifest = json.loads((copy / "bundle.json").read_text())
    entry = manifest["products"]["btf_grid"]
    if damage == "levels":
        entry["levels"] = 9
    elif damage == "origins":
        entry["origins"][1] = [0, 0]
    else:
        write_image(str(copy / "btf_grid.exr"), np.zeros((5, 5, 4), np.float32), channels=list("RGBA"))
    (copy / "bundle.json").write_text(json.dumps(manifest))
    with pytest.raises(BundleError, match="btf_grid") as info:
        bundle.open(copy).product("btf_grid")
    assert str(copy) in str(info.value) and "\n" not in str(info.value)

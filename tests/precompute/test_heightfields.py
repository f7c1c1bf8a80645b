"""Heightfield tiles: texel convention, exact periodicity, generator formulas, patterns, images, errors."""

from __future__ import annotations

import numpy as np
import OpenImageIO as OIIO
import pytest

from precompute.core.errors import InputError, LoomlightError
from precompute.geometry import heightfields as hf, patterns

# Every procedural generator with parameters that exercise it (non-square
# extents and resolutions catch x/y mix-ups).
CASES = {
    "weave": {"pattern": [[1, 0, 0], [0, 1, 1]], "yarn_width": 0.8, "yarn_height": 0.25, "crimp": 0.5},
    "weave-twill": {"pattern": "twill 2/1"},
    "weave-satin": {"pattern": "satin 5", "yarn_width": 1.0},
    "corduroy": {"ridges": 3, "depth": 0.3, "flat_fraction": 0.25},
    "plaid": {},
    "vgroove": {"slope": 0.7},
    "sine": {"amplitude": 0.2, "periods": [2, 3]},
    "flat": {"height": 0.125},
}
EXTENT = (1.5, 0.75)


def generator_of(case: str) -> str:
    return case.split("-")[0]


def random_points(n=4000, seed=1):
    rng = np.random.default_rng(seed)
    return rng.uniform(-2.0, 3.0, n) * EXTENT[0], rng.uniform(-2.0, 3.0, n) * EXTENT[1]


# --------------------------------------------------------------------------- texels


def test_texel_centres_follow_the_convention():
    x, y = hf.texel_centres((3, 5), (2.0, 1.5))
    assert x.shape == (5,) and y.shape == (3,)
    np.testing.assert_array_equal(x, (np.arange(5) + 0.5) / 5 * 2.0)
    np.testing.assert_array_equal(y, (np.arange(3) + 0.5) / 3 * 1.5)


def test_tile_samples_the_analytic_surface_at_texel_centres():
    tile = hf.sine((6, 10), EXTENT, amplitude=0.3, periods=(1, 2))
    x, y = tile.texel_centres()
    h, m = hf.evaluate("sine", {"amplitude": 0.3, "periods": [1, 2]}, EXTENT, x[None, :], y[:, None])
    np.testing.assert_array_equal(tile.height, h)
    np.testing.assert_array_equal(tile.material, m)
    # row i runs along y: the y factor varies down the rows only
    np.testing.assert_allclose(tile.height[:, 2] / tile.height[0, 2], np.sin(4 * np.pi * y / EXTENT[1]) / np.sin(4 * np.pi * y[0] / EXTENT[1]))


@pytest.mark.parametrize("case", sorted(CASES))
def test_tile_dtypes_shapes_and_read_only(case):
    gen = generator_of(case)
    tile = hf.tile_from_generator(gen, CASES[case], (12, 20), EXTENT, True)
    assert tile.height.shape == (12, 20) and tile.height.dtype == np.float64
    assert tile.material.shape == (12, 20) and tile.material.dtype == np.int16
    assert tile.resolution == (12, 20)
    assert tile.extent == EXTENT and tile.periodic is True and tile.name == gen
    assert tile.texel_size == (EXTENT[0] / 20, EXTENT[1] / 12)
    assert 0 <= tile.material.min() and tile.material.max() < hf.material_count(gen)
    with pytest.raises(ValueError):
        tile.height[0, 0] = 1.0
    with pytest.raises(ValueError):
        tile.material[0, 0] = 1


@pytest.mark.parametrize("case", sorted(CASES))
def test_generators_are_deterministic(case):
    gen = generator_of(case)
    a = hf.tile_from_generator(gen, CASES[case], (16, 24), EXTENT, True)
    b = hf.tile_from_generator(gen, CASES[case], (16, 24), EXTENT, True)
    assert a.height.tobytes() == b.height.tobytes()
    assert a.material.tobytes() == b.material.tobytes()


# --------------------------------------------------------------------------- periodicity


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("shift", [(1, 0), (0, 1), (-2, 3)])
def test_exactly_periodic_one_period_away(case, shift):
    gen = generator_of(case)
    x, y = random_points()
    h0, m0 = hf.evaluate(gen, CASES[case], EXTENT, x, y)
    h1, m1 = hf.evaluate(gen, CASES[case], EXTENT, x + shift[0] * EXTENT[0], y + shift[1] * EXTENT[1])
    np.testing.assert_allclose(h1, h0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(m1, m0)


@pytest.mark.parametrize("case", sorted(CASES))
def test_surface_continues_across_opposite_edges(case):
    # Sampling the analytic surface half a tile further on equals the tile
    # rolled by half its size: the seam moves into the middle and nothing
    # changes, so the tile continues smoothly across its edges.
    gen = generator_of(case)
    res = (16, 24)
    tile = hf.tile_from_generator(gen, CASES[case], res, EXTENT, True)
    x, y = tile.texel_centres()
    h, m = hf.evaluate(gen, CASES[case], EXTENT, x[None, :] + EXTENT[0] / 2, y[:, None] + EXTENT[1] / 2)
    np.testing.assert_allclose(h, np.roll(tile.height, (-8, -12), axis=(0, 1)), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(m, np.roll(tile.material, (-8, -12), axis=(0, 1)))


@pytest.mark.parametrize("case", ["weave", "weave-twill", "corduroy", "plaid", "sine"])
def test_no_seam_step_at_the_edges(case):
    # The jump from the last column to the first is no larger than the jumps
    # inside the tile (same along y).
    gen = generator_of(case)
    tile = hf.tile_from_generator(gen, CASES[case], (48, 64), EXTENT, True)
    h = tile.height
    assert np.abs(h[:, 0] - h[:, -1]).max() <= np.abs(np.diff(h, axis=1)).max() + 1e-12
    assert np.abs(h[0, :] - h[-1, :]).max() <= np.abs(np.diff(h, axis=0)).max() + 1e-12


# --------------------------------------------------------------------------- vgroove, sine, flat


def test_vgroove_is_the_formula_at_texel_centres():
    H, W, X, Y, slope = 5, 20, 2.0, 0.5, 0.75
    tile = hf.vgroove((H, W), (X, Y), slope=slope)
    x = (np.arange(W) + 0.5) / W * X
    expected = slope * np.abs(x - X / 2)
    for i in range(H):
        np.testing.assert_array_equal(tile.height[i], expected)
    np.testing.assert_array_equal(tile.material[0], np.where(x < X / 2, 0, 1))
    assert tile.height[:, 0].max() == tile.height.max()  # ridges at the edges
    assert np.argmin(tile.height[0]) in (W // 2 - 1, W // 2)  # valley in the middle


def test_vgroove_odd_width_has_a_texel_on_the_valley():
    tile = hf.vgroove((2, 9), (1.0, 1.0), slope=2.0)
    assert tile.height[0, 4] == 0.0
    assert tile.height[0, 0] == pytest.approx(2.0 * (0.5 - 0.5 / 9), abs=1e-15)


def test_sine_formula_and_zero_periods():
    X, Y = EXTENT
    tile = hf.sine((8, 12), EXTENT, amplitude=-0.4, periods=(2, 1))
    x, y = tile.texel_centres()
    expected = -0.4 * np.sin(2 * np.pi * 2 * x[None, :] / X) * np.sin(2 * np.pi * y[:, None] / Y)
    np.testing.assert_allclose(tile.height, expected, rtol=0, atol=1e-14)
    stripes = hf.sine((8, 12), EXTENT, amplitude=0.1, periods=(1, 0))
    np.testing.assert_array_equal(stripes.height, np.broadcast_to(stripes.height[0], (8, 12)))
    np.testing.assert_allclose(stripes.height[0], 0.1 * np.sin(2 * np.pi * x / X), atol=1e-15)


def test_flat():
    tile = hf.flat((4, 6), EXTENT, 0.25)
    assert np.all(tile.height == 0.25) and np.all(tile.material == 0)


# --------------------------------------------------------------------------- patterns


def test_plain_and_basket():
    np.testing.assert_array_equal(patterns.plain(), [[1, 0], [0, 1]])
    np.testing.assert_array_equal(patterns.basket(1), patterns.plain())
    b = patterns.basket(2)
    np.testing.assert_array_equal(b, [[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 1, 1], [0, 0, 1, 1]])
    assert b.dtype == np.int8


def test_twill_2_2_has_the_diagonal_shift():
    t = patterns.twill(2, 2)
    np.testing.assert_array_equal(t[0], [1, 1, 0, 0])
    for r in range(4):
        np.testing.assert_array_equal(t[(r + 1) % 4], np.roll(t[r], 1))
    assert (t.sum(axis=0) == 2).all() and (t.sum(axis=1) == 2).all()


def test_twill_n_m():
    t = patterns.twill(2, 1)
    assert t.shape == (3, 3)
    np.testing.assert_array_equal(t[0], [1, 1, 0])
    np.testing.assert_array_equal(t[1], [0, 1, 1])
    np.testing.assert_array_equal(patterns.twill(1, 3)[0], [1, 0, 0, 0])


@pytest.mark.parametrize("n,step", [(5, 2), (7, 2), (8, 3), (10, 3)])
def test_satin_has_one_warp_float_per_row_with_the_step(n, step):
    s = patterns.satin(n)
    assert s.shape == (n, n)
    assert (s.sum(axis=1) == 1).all() and (s.sum(axis=0) == 1).all()
    pos = s.argmax(axis=1)
    np.testing.assert_array_equal((pos[1:] - pos[:-1]) % n, step)
    assert pos[0] == 0
    np.testing.assert_array_equal(patterns.satin(n, warp_faced=True), 1 - s)


def test_satin_explicit_step_and_impossible_satins():
    s = patterns.satin(8, 5)
    np.testing.assert_array_equal(s.argmax(axis=1), (np.arange(8) * 5) % 8)
    for bad in [(4,), (6,), (5, 1), (5, 4), (8, 2)]:
        with pytest.raises(InputError):
            patterns.satin(*bad)


def test_pattern_from_spec():
    np.testing.assert_array_equal(patterns.pattern_from_spec("plain"), patterns.plain())
    np.testing.assert_array_equal(patterns.pattern_from_spec(" Twill 2 / 1 "), patterns.twill(2, 1))
    np.testing.assert_array_equal(patterns.pattern_from_spec("twill 3"), patterns.twill(3, 3))
    np.testing.assert_array_equal(patterns.pattern_from_spec("satin 8/5"), patterns.satin(8, 5))
    np.testing.assert_array_equal(patterns.pattern_from_spec("basket 3"), patterns.basket(3))
    with pytest.raises(InputError, match="did you mean 'twill'"):
        patterns.pattern_from_spec("twil 2/2")
    with pytest.raises(InputError):
        patterns.pattern_from_spec("plain 2")


@pytest.mark.parametrize("bad,match", [
    ([], "empty"),
    ([[1, 0], [1]], "rectangular"),
    ([[1, 2], [0, 1]], r"\[0\]\[1\]: must be 0 or 1"),
    ([[True, False]], "boolean"),
    ([1, 0], "expected a row"),
    (np.zeros(3), "2-D"),
    (np.zeros((0, 2)), "empty"),
    ("zigzag", "unknown weave pattern"),
])
def test_validate_pattern_rejects(bad, match):
    with pytest.raises(InputError, match=match):
        patterns.validate_pattern(bad) if not isinstance(bad, str) else hf.WeaveParams(pattern=bad)


def test_validate_pattern_accepts_arrays():
    p = patterns.validate_pattern(np.array([[True, False], [False, True]]))
    assert p.dtype == np.int8
    np.testing.assert_array_equal(p, patterns.plain())


# --------------------------------------------------------------------------- weave geometry


def crossing_points(pattern, extent):
    rows, cols = np.asarray(pattern).shape
    r, c = np.indices((rows, cols))
    return (c + 0.5) * extent[0] / cols, (r + 0.5) * extent[1] / rows


def test_weave_material_follows_the_pattern_at_crossings():
    pattern = [[1, 0, 0, 1], [0, 1, 1, 0], [1, 1, 0, 0]]  # 3 wefts × 4 warps, asymmetric
    extent = (2.0, 0.9)
    x, y = crossing_points(pattern, extent)
    h, m = hf.evaluate("weave", {"pattern": pattern}, extent, x, y)
    np.testing.assert_array_equal(m, 1 - np.array(pattern))  # 0 = warp on top where pattern is 1
    # the yarn on top has its full crown at the crossing
    spacing = 0.5 * (extent[0] / 4 + extent[1] / 3)
    np.testing.assert_allclose(h, 0.25 * spacing, rtol=1e-12)
    # The tile: with 7 texels per warp and 5 per weft a texel centre sits on every crossing.
    tile = hf.weave(pattern, (15, 28), extent)
    np.testing.assert_array_equal(tile.material[2::5, 3::7], 1 - np.array(pattern))


def test_weave_crimp_floor_and_height_range():
    pattern = patterns.plain()
    extent = (1.0, 1.0)
    yh, crimp = 0.25, 0.4
    spacing = 0.5
    top = yh * spacing
    # On a warp's axis, halfway between two wefts (a gap between wefts), only
    # the warp is there: its crown is the cosine blend of top and top·(1-crimp).
    h, m = hf.evaluate("weave", {"pattern": pattern, "crimp": crimp}, extent, 0.25, 0.5)
    assert m == 0
    assert h == pytest.approx(top * (1 - crimp / 2), rel=1e-12)
    # Where the warp passes under, it is hidden below the weft's full crown.
    h, m = hf.evaluate("weave", {"pattern": pattern, "crimp": crimp}, extent, 0.75, 0.25)
    assert m == 1 and h == pytest.approx(top, rel=1e-12)
    # Gaps between yarns go down to the floor z = 0.
    h, _ = hf.evaluate("weave", {"pattern": pattern}, extent, 0.0, 0.0)
    assert h == 0.0
    tile = hf.weave(pattern, (64, 64), extent, crimp=crimp)
    assert tile.height.min() == 0.0 and 0.95 * top < tile.height.max() <= top
    # without gaps there is no floor
    tight = hf.weave(pattern, (64, 64), extent, yarn_width=1.0)
    assert tight.height.min() > 0.0


def test_weave_yarns_run_the_right_way_and_floats_stay_level():
    # Weft-faced satin 5: weft 0 (axis y = 0.1) passes under warp 0 only and
    # floats over warps 1..4 (x = 0.3 .. 0.9): along x its crown stays at the top.
    top = 0.25 * 0.2
    x = np.linspace(0.3, 0.9, 61)
    h, m = hf.evaluate("weave", {"pattern": "satin 5"}, (1.0, 1.0), x, 0.1)
    np.testing.assert_array_equal(m, 1)
    np.testing.assert_allclose(h, top, rtol=1e-12)
    # Warp 0 (axis x = 0.1) runs along y: on top at weft 0, under elsewhere.
    h, m = hf.evaluate("weave", {"pattern": "satin 5"}, (1.0, 1.0), 0.1, np.array([0.1, 0.3, 0.5]))
    np.testing.assert_array_equal(m, [0, 1, 1])
    tile = hf.weave("satin 5", (50, 50), (1.0, 1.0))
    assert (tile.material == 1).mean() > 0.6  # weft-faced


def test_weave_rejects_bad_parameters():
    for kwargs in [{"yarn_width": 0.0}, {"yarn_width": 1.5}, {"yarn_height": -0.1}, {"crimp": 1.0},
                   {"crimp": True}, {"yarn_height": float("nan")}]:
        with pytest.raises(InputError):
            hf.weave("plain", (8, 8), (1, 1), **kwargs)


# --------------------------------------------------------------------------- corduroy, plaid


def test_corduroy_wales():
    tile = hf.corduroy((32, 32), (1.0, 1.0))
    row = tile.height[0]
    np.testing.assert_array_equal(tile.height, np.broadcast_to(row, (32, 32)))  # wales run along y
    interior = (row[1:-1] > row[:-2]) & (row[1:-1] >= row[2:])
    assert interior.sum() == 1  # one bump per tile
    assert row.max() == pytest.approx(0.3, rel=1e-2) and np.argmax(row) in (15, 16)
    assert (row == 0).sum() == pytest.approx(0.2 * 32, abs=1.0)  # the flat groove
    three = hf.corduroy((8, 96), (3.0, 1.0), ridges=3, depth=0.2)
    r = three.height[0]
    assert ((r[1:-1] > r[:-2]) & (r[1:-1] >= r[2:])).sum() == 3
    np.testing.assert_allclose(r[:32], r[32:64], atol=1e-12)
    assert r.max() == pytest.approx(0.2, rel=1e-2)
    for bad in [{"ridges": 0}, {"ridges": 1.0}, {"depth": 0.0}, {"flat_fraction": 1.0}]:
        with pytest.raises(InputError):
            hf.corduroy((8, 8), (1, 1), **bad)


def test_plaid_colours_follow_the_stitch_grid():
    colours = [[1, 0], [0, 0], [1, 1]]
    tile = hf.plaid((48, 64), (2.0, 1.0), stitches=(8, 6), colours=colours)  # 8×8 texels per stitch
    stitch = tile.material[4::8, 4::8]  # one texel in the middle of each stitch
    np.testing.assert_array_equal(stitch, np.tile(colours, (2, 4)))
    assert tile.resolution == (48, 64)
    assert set(np.unique(tile.material)) == {0, 1}


def test_plaid_pleats_and_stitch_relief():
    flat_knit = hf.plaid((64, 128), (2.0, 1.0), pleat_depth=0.0, knit_depth=0.3)
    no_knit = hf.plaid((64, 128), (2.0, 1.0), knit_depth=0.0)
    # without stitches: two rounded pleats along y, constant along y
    np.testing.assert_array_equal(no_knit.height, np.broadcast_to(no_knit.height[0], (64, 128)))
    r = no_knit.height[0]
    assert ((r[1:-1] > r[:-2]) & (r[1:-1] >= r[2:])).sum() == 2
    assert r.max() == pytest.approx(0.15 * 1.0, rel=1e-3)
    # stitches alone stay within their relief and vary along both axes
    assert 0.0 <= flat_knit.height.min() and flat_knit.height.max() <= 0.3 * (2.0 / 16) + 1e-12
    assert np.ptp(flat_knit.height, axis=0).max() > 0 and np.ptp(flat_knit.height, axis=1).max() > 0


def test_plaid_stitches_must_repeat_the_colours():
    with pytest.raises(InputError, match="multiples of the colours matrix"):
        hf.plaid((16, 16), (1, 1), stitches=(6, 8), colours=[[1, 0, 0, 0]])


# --------------------------------------------------------------------------- Table 6.1 tiles


def slopes(tile):
    dx, dy = tile.texel_size
    gx = (np.roll(tile.height, -1, 1) - np.roll(tile.height, 1, 1)) / (2 * dx)
    gy = (np.roll(tile.height, -1, 0) - np.roll(tile.height, 1, 0)) / (2 * dy)
    return np.hypot(gx, gy)


@pytest.mark.parametrize("name,res", [("corduroy", (32, 32)), ("plaid", (64, 128)), ("weave", (128, 128))])
def test_table_6_1_workloads_have_relief(name, res):
    params = {"weave": {"pattern": "plain"}}.get(name, {})
    extent = (2.0, 1.0) if name == "plaid" else (1.0, 1.0)
    tile = hf.tile_from_generator(name, params, res, extent, True)
    assert tile.resolution == res
    # steep enough for real self-shadowing: a tenth of the texels slope more
    # than 0.5 (light below ~63° from the normal is blocked somewhere), some more than 45° ...
    s = slopes(tile)
    assert np.percentile(s, 90) > 0.5 and (s > 1.0).mean() > 0.02
    # ... with a height range of 0.1 to 0.35 of the feature spacing
    spacing = {"corduroy": 1.0, "plaid": 1.0, "weave": 0.5}[name]
    assert 0.1 * spacing <= np.ptp(tile.height) <= 0.35 * spacing


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize("height,extent,match", [
    (np.array([[0.0, np.nan], [0.0, 0.0]]), (1, 1), "NaN or infinite"),
    (np.array([[0.0, np.inf], [0.0, 0.0]]), (1, 1), "NaN or infinite"),
    (np.zeros(4), (1, 1), "2-D"),
    (np.zeros((2, 2, 1)), (1, 1), "2-D"),
    (np.zeros((1, 5)), (1, 1), "2×2"),
    (np.zeros((2, 2), dtype=complex), (1, 1), "real numbers"),
    (np.zeros((2, 2), dtype=bool), (1, 1), "real numbers"),
    (np.zeros((2, 2)), (0.0, 1.0), "must be in"),
    (np.zeros((2, 2)), (1.0, -1.0), "must be in"),
    (np.zeros((2, 2)), (float("nan"), 1.0), "finite"),
    (np.zeros((2, 2)), (1.0,), "expected 2 numbers"),
])
def test_validate_height_rejects(height, extent, match):
    with pytest.raises(InputError, match=match):
        hf.validate_height(height, extent)


def test_validate_height_accepts_and_converts():
    h, ext = hf.validate_height(np.arange(6, dtype=np.int32).reshape(2, 3), [2, 1.5])
    assert h.dtype == np.float64 and ext == (2.0, 1.5)


def test_tile_rejects_mismatched_materials():
    with pytest.raises(InputError, match="material shape"):
        hf.HeightfieldTile(np.zeros((4, 4)), np.zeros((4, 3), dtype=np.int16), (1, 1), True, "t")
    with pytest.raises(InputError, match="0..255"):
        hf.HeightfieldTile(np.zeros((4, 4)), -np.ones((4, 4), dtype=np.int16), (1, 1), True, "t")
    with pytest.raises(InputError, match="integers"):
        hf.HeightfieldTile(np.zeros((4, 4)), np.zeros((4, 4)), (1, 1), True, "t")


def test_tile_from_generator_errors():
    with pytest.raises(InputError, match="did you mean 'weave'"):
        hf.tile_from_generator("weeve", {}, (8, 8), (1, 1), True)
    with pytest.raises(InputError, match="did you mean 'yarn_width'"):
        hf.tile_from_generator("weave", {"pattern": "plain", "yarn_widht": 0.5}, (8, 8), (1, 1), True)
    with pytest.raises(InputError, match="pattern: missing required key"):
        hf.tile_from_generator("weave", {}, (8, 8), (1, 1), True)
    with pytest.raises(InputError, match="resolution"):
        hf.tile_from_generator("flat", {}, (1, 8), (1, 1), True)
    with pytest.raises(InputError, match="no analytic surface"):
        hf.evaluate("image", {"file": "x.exr"}, (1, 1), 0.0, 0.0)
    assert issubclass(InputError, LoomlightError)


def test_tile_from_generator_accepts_records_and_names_tiles():
    tile = hf.tile_from_generator("weave", hf.WeaveParams(pattern=patterns.twill(2, 2)), (8, 8), (1, 1), False,
                                  tile_name="mine")
    assert tile.name == "mine" and tile.periodic is False
    assert hf.WeaveParams(pattern="twill 2/2").pattern == tuple(map(tuple, patterns.twill(2, 2).tolist()))


# --------------------------------------------------------------------------- images


def write_image(path, pixels, fmt):
    """Write ``pixels`` (scanline 0 first) with OpenImageIO."""
    pixels = np.ascontiguousarray(pixels)
    if pixels.ndim == 2:  # (H, W, C): OpenImageIO misreads a 2-D array for a one-channel image
        pixels = pixels[:, :, None]
    h, w, c = pixels.shape
    out = OIIO.ImageOutput.create(str(path))
    assert out is not None, OIIO.geterror()
    assert out.open(str(path), OIIO.ImageSpec(w, h, c, fmt))
    assert out.write_image(pixels)
    out.close()


def test_from_image_exr_round_trip_and_orientation(tmp_path):
    scan = np.linspace(0.0, 1.0, 6 * 5, dtype=np.float32).reshape(6, 5) ** 2  # scanline 0 = top
    path = tmp_path / "hf.exr"
    write_image(path, scan, "float")
    tile = hf.from_image(path, (2.0, 3.0), height_scale=0.5)
    assert tile.resolution == (6, 5) and tile.name == "hf" and tile.periodic
    np.testing.assert_array_equal(tile.height, scan[::-1].astype(np.float64) * 0.5)
    # array row H-1 (largest y, the top) is the file's first scanline
    np.testing.assert_array_equal(tile.height[-1], scan[0].astype(np.float64) * 0.5)
    assert np.all(tile.material == 0)
    assert hf.image_info(path) == (6, 5, 1)


def test_from_image_16_bit_png_is_normalized(tmp_path):
    codes = (np.arange(4 * 7, dtype=np.uint16).reshape(4, 7) * 2341)  # up to 63207
    codes[0, 0] = 65535
    path = tmp_path / "bump.png"
    write_image(path, codes, "uint16")
    tile = hf.from_image(path, (1.0, 1.0), height_scale=2.0, periodic=False)
    np.testing.assert_allclose(tile.height, codes[::-1] / 65535.0 * 2.0, rtol=0, atol=1e-15)
    assert tile.height[-1, 0] == 2.0  # the first scanline's first pixel is the top-left corner
    assert tile.periodic is False


def test_from_image_channel_selection(tmp_path):
    rgb = np.zeros((3, 4, 3), dtype=np.float32)
    rgb[..., 1] = 0.25
    rgb[0, :, 2] = 1.0
    path = tmp_path / "rgb.exr"
    write_image(path, rgb, "half")
    tile = hf.from_image(path, (1, 1), channel=2)
    np.testing.assert_array_equal(tile.height[-1], 1.0)
    np.testing.assert_array_equal(tile.height[:-1], 0.0)
    assert np.all(hf.from_image(path, (1, 1), channel=1).height == 0.25)
    with pytest.raises(InputError, match="channel 3 does not exist"):
        hf.from_image(path, (1, 1), channel=3)


def test_from_image_errors(tmp_path):
    missing = tmp_path / "nope.exr"
    with pytest.raises(InputError, match="no such image file") as info:
        hf.from_image(missing, (1, 1))
    assert str(missing) in str(info.value) and "\n" not in str(info.value)
    junk = tmp_path / "junk.exr"
    junk.write_text("not an image")
    with pytest.raises(InputError, match="cannot read") as info:
        hf.from_image(junk, (1, 1))
    assert str(junk) in str(info.value)
    nan = np.zeros((4, 4), dtype=np.float32)
    nan[1, 2] = np.nan
    write_image(tmp_path / "nan.exr", nan, "float")
    with pytest.raises(InputError, match="NaN or infinite") as info:
        hf.from_image(tmp_path / "nan.exr", (1, 1))
    assert "nan.exr" in str(info.value)
    write_image(tmp_path / "ok.exr", np.zeros((4, 4), dtype=np.float32), "float")
    for kwargs, match in [({"height_scale": 0.0}, "height_scale"), ({"height_scale": -1.0}, "height_scale"),
                          ({"channel": -1}, "channel")]:
        with pytest.raises(InputError, match=match):
            hf.from_image(tmp_path / "ok.exr", (1, 1), **kwargs)
    with pytest.raises(InputError, match="ok.exr"):
        hf.from_image(tmp_path / "ok.exr", (0.0, 1.0))
    tiny = tmp_path / "tiny.exr"
    write_image(tiny, np.zeros((1, 4), dtype=np.float32), "float")
    with pytest.raises(InputError, match="2×2"):
        hf.from_image(tiny, (1, 1))


def test_tile_from_generator_image_resolution_must_match(tmp_path):
    path = tmp_path / "hf.exr"
    write_image(path, np.ones((4, 6), dtype=np.float32), "float")
    tile = hf.tile_from_generator("image", {"file": str(path)}, None, (1, 1), True)
    assert tile.resolution == (4, 6)
    assert hf.tile_from_generator("image", {"file": str(path)}, (4, 6), (1, 1), True).resolution == (4, 6)
    with pytest.raises(InputError, match="resolution"):
        hf.tile_from_generator("image", {"file": str(path)}, (6, 4), (1, 1), True)

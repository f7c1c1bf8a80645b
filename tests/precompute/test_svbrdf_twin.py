"""The CPU twin of the SVBRDF Cloth node group (``precompute.shading.svbrdf_cloth``, thesis 8.5).

Synthetic SVBRDFs with known parameters (``_svbrdf.py``) are checked against
independent references: the fit's own ``evaluate`` at the stored views, the
Lafortune formula written out for single points, the atlas read back at the
addresses the node group computes, the analytic sky response of a
Lambertian SVBRDF, and a super-sampled, box-filtered level 0 for the
mip-mapping (Fig. 8.7).
"""

import math

import numpy as np
import pytest

from precompute import bundle, directions, fitting
from precompute.core.errors import BundleError, InputError
from precompute.shading import (SVBRDFCloth, camera_pixel_size, footprint_lod, grid_directions, grid_taps,
                                hemisphere_to_grid, level_weights, tile_coordinates)
from tests.precompute import _svbrdf


@pytest.fixture(scope="module")
def svbrdf():
    return _svbrdf.synthetic(fitting, directions, resolution=8, n_lobes=2, n_views=16, n_lights=24, seed=1)


@pytest.fixture(scope="module")
def model(svbrdf):
    return SVBRDFCloth.from_svbrdf(svbrdf)


def entry_uvs(r):
    c = (np.arange(r) + 0.5) / r
    return np.stack(np.meshgrid(c, c), axis=-1)  # [row along v, column along u]


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


LIGHTS = [unit(x) for x in ([0.3, -0.2, 0.9], [-0.7, 0.1, 0.4], [0.05, 0.6, 0.3])]


def node_views(model):
    """Directions of the view-grid nodes inside the disk (where the taps read one node alone)."""
    d = grid_directions(model.grid_views)
    return d[d[:, 2] > 0.05]


def test_at_the_view_nodes_the_twin_is_the_fit_itself(svbrdf, model):
    """Every level and entry, node views and several lights: F = T·f (evaluate × l_z), α = the coverage."""
    views = node_views(model)
    for k, lv in enumerate(svbrdf.levels):
        uv = entry_uvs(lv.resolution)
        for v in views[::4]:
            for l in LIGHTS:
                f, alpha, _ = model.level_lookup(uv, l, v, k)
                want = fitting.evaluate(svbrdf, uv, l, v, level=k)
                assert np.abs(f - want[..., :3] * l[2]).max() < 1e-5 * max(1.0, float(want.max()))
                assert np.abs(alpha[..., 0] - want[..., 3]).max() < 1e-5
    assert model.grid_views == 9, "half the spacing of btf_grid_size(16 views) = 5"


def test_lafortune_in_the_points_frame_matches_the_formula_written_out(svbrdf, model):
    """Independent of the fit's code: eqs. 8.1–8.2 by hand for single points, light and view in its frame."""
    lv = svbrdf.levels[0]
    v = node_views(model)[7]
    (index,), (weight,) = svbrdf.view_weights(v[None])
    for (row, col) in ((0, 0), (3, 5), (7, 2)):
        frame = lv.frames[row, col].astype(np.float64)
        for l in LIGHTS:
            lp, vp = frame @ l, frame @ v
            want = np.zeros(3)
            for c in range(3):
                total = lv.rho[row, col, c]
                for i in range(lv.n_lobes):
                    cx, cy, cz, n = lv.lobes[i, row, col, c]
                    total += max(0.0, cx * lp[0] * vp[0] + cy * lp[1] * vp[1] + cz * lp[2] * vp[2]) ** n
                t_v = sum(w * lv.table[row, col, i, c] for i, w in zip(index, weight))
                want[c] = t_v * max(lp[2], 0.0) * total
            uv = np.array([(col + 0.5) / 8, (row + 0.5) / 8])
            f, _, _ = model.level_lookup(uv, l, v, 0)
            assert f == pytest.approx(want, rel=1e-4, abs=1e-7)
    # Below the tangent plane nothing is lit or seen (as evaluate).
    f, _, amb = model.level_lookup(np.array([0.3, 0.3]), [0.2, 0.0, -0.5], v, 0)
    assert not f.any()
    f, _, amb = model.level_lookup(np.array([0.3, 0.3]), LIGHTS[0], [0.2, 0.0, -0.5], 0)
    assert not f.any() and not amb.any()


def test_view_table_is_continuous_in_the_view_no_slice_popping(svbrdf, model):
    """Rotating the view by 0.25° steps: no jump above the bilinear bound of the grid values (8.5.1)."""
    uv = entry_uvs(8)
    g = model.grid_views
    az = np.radians(np.arange(0.0, 360.0, 0.25))
    ring = np.stack([np.sin(np.radians(55)) * np.cos(az), np.sin(np.radians(55)) * np.sin(az),
                     np.full_like(az, np.cos(np.radians(55)))], -1)
    th = np.radians(np.arange(-80.0, 80.0, 0.25))
    meridian = np.stack([np.sin(th) * np.cos(0.4), np.sin(th) * np.sin(0.4), np.cos(th)], -1)
    nodes = model.tables[0][..., :3].reshape(8, 8, g, g, 3)
    d_max = max(np.abs(np.diff(nodes, axis=2)).max(), np.abs(np.diff(nodes, axis=3)).max())
    light = LIGHTS[0]
    for path in (ring, meridian):
        uvs = np.broadcast_to(uv, (len(path),) + uv.shape)
        views = np.broadcast_to(path[:, None, None, :], uvs.shape[:-1] + (3,))
        f, _, _ = model.level_lookup(uvs, light, views, 0)
        lobes = fitting.evaluate(model.lobes_only, uvs, light, views, level=0)[..., :3] * light[2]
        t_path = np.where(lobes > 1e-6, f / np.maximum(lobes, 1e-30), 0.0)
        jumps = np.abs(np.diff(t_path, axis=0)).max(axis=(1, 2, 3))
        c = (hemisphere_to_grid(path) + 1) * 0.5 * (g - 1)
        bound = np.abs(np.diff(c, axis=0)).sum(axis=1) * d_max + 1e-4
        assert np.all(jumps <= bound), f"jump {jumps.max():.4f} above the bilinear bound"
        assert jumps.max() < 0.05 * d_max, "popping to the nearest stored view would jump by d_max"
    assert d_max > 0.05, "the table should vary with the view"


def test_between_the_nodes_the_table_follows_the_fits_barycentric_interpolation(svbrdf, model):
    """Random views and the stored views: the bilinear taps of the resampled table against ``evaluate``'s T.

    The nodes hold the barycentric T; between them the bilinear blend departs from it by the curvature of
    the barycentric interpolant within a grid cell — measured against the spread of T among the three
    stored views around each view (what any interpolation may do there).
    """
    rng = np.random.default_rng(0)
    v = rng.normal(size=(400, 3))
    v[:, 2] = np.abs(v[:, 2]) + 0.2
    v = np.concatenate([v / np.linalg.norm(v, axis=1, keepdims=True), svbrdf.views])
    uv = np.full((len(v), 2), 0.3)  # entry (2, 2)
    l = LIGHTS[0]
    f, _, _ = model.level_lookup(uv, l, v, 0)
    lobes = fitting.evaluate(model.lobes_only, uv, l, v, level=0)[:, :3] * l[2]
    bary = fitting.evaluate(svbrdf, uv, l, v, level=0)[:, :3] * l[2]
    diff = np.abs(f - bary) / lobes
    vi, _ = svbrdf.view_weights(v)
    table = svbrdf.levels[0].table[2, 2, :, :3]
    spread = table[vi].max(axis=1) - table[vi].min(axis=1)
    ratio = diff / np.maximum(spread, 1e-6)
    print(f"|T_twin − T_barycentric|: mean {diff.mean():.4f} ({diff.mean() / table.mean():.2%} of T), "
          f"{ratio.mean():.2f} of the local spread; at the stored views at most {diff[-len(svbrdf.views):].max():.4f}")
    assert ratio.mean() < 0.15
    assert diff.mean() < 0.01 * table.mean()


def test_atlas_holds_every_level_at_the_addresses_the_group_reads(svbrdf, model):
    atlas = model.atlas()
    lay = model.layout
    assert atlas.shape == (lay.size[1], lay.size[0], 4) and atlas.dtype == np.float32
    g = model.grid_views
    for k, lv in enumerate(svbrdf.levels):
        t = entry_uvs(lv.resolution)
        level = np.full(t.shape[:-1], k)

        def at(page):
            x, y = np.moveaxis(lay.texel(page, level, t), -1, 0)
            return atlas[y, x]

        np.testing.assert_array_equal(at(lay.page_of("rho"))[..., :3], lv.rho)
        np.testing.assert_array_equal(at(lay.page_of("normal"))[..., :3], lv.frames[..., 2, :])
        np.testing.assert_array_equal(at(lay.page_of("binormal"))[..., :3], lv.frames[..., 1, :])
        for i in range(lv.n_lobes):
            for p, name in enumerate(("C_x", "C_y", "C_z", "N")):
                np.testing.assert_array_equal(at(lay.page_of(f"lobe{i}.{name}"))[..., :3], lv.lobes[i, ..., p])
        for node in (0, g + 1, g * g - 1):
            np.testing.assert_array_equal(at((node % g, node // g)), model.tables[k][:, :, node])
            np.testing.assert_array_equal(at((node % g, g + node // g))[..., :3], model.ambient[k][:, :, node])
    # Pages never overlap: every level of every page lies in its own page rectangle.
    w, h = lay.size
    assert w == g * 8 and h == (2 * g + math.ceil(len(lay.pages) / g)) * 16


def test_sky_response_of_a_lambertian_svbrdf_is_pi_rho_t(svbrdf):
    """No lobes and flat frames: A(v) = T(v) · ρ · ∫ cos dω = π ρ T (the Fibonacci midpoint rule is exact here)."""
    levels = tuple(fitting.SVBRDFLevel(rho=lv.rho, lobes=np.zeros_like(lv.lobes) + [0, 0, 0, 1],
                                       frames=fitting.frames_from_normals(np.broadcast_to([0, 0, 1.0], lv.rho.shape)),
                                       table=lv.table, views=lv.views) for lv in svbrdf.levels)
    flat = fitting.SVBRDF(levels=levels, lights=svbrdf.lights)
    m = SVBRDFCloth.from_svbrdf(flat)
    uv = entry_uvs(8)
    for v in node_views(m)[::5]:
        _, _, amb = m.level_lookup(uv, LIGHTS[0], v, 0)
        (index,), (weight,) = flat.view_weights(v[None])
        t_v = np.einsum("k,ijkc->ijc", weight, levels[0].table[:, :, index, :3])
        assert np.abs(amb - math.pi * levels[0].rho * t_v).max() < 1e-5


def test_level_blend_is_linear_in_lambda_and_exact_at_integers(model):
    uv = entry_uvs(8) * 0.999 + 0.0003
    l, v = LIGHTS[1], unit([0.2, 0.3, 0.8])
    levels = [model.level_lookup(uv, l, v, k) for k in range(model.n_levels)]
    for lam in (0.0, 1.0, 2.0, 3.0):
        got = model.lookup(uv, l, v, lam)
        k = int(lam)
        for a, b in zip(got, levels[k]):
            np.testing.assert_allclose(a, b, atol=1e-12)
    got = model.lookup(uv, l, v, 1.25, blend=True)
    for a, b0, b1 in zip(got, levels[1], levels[2]):
        np.testing.assert_allclose(a, 0.75 * b0 + 0.25 * b1, atol=1e-12)
    # What the node group reads: one of the two levels per entry, level 2 on about a quarter of them.
    got = model.lookup(uv, l, v, 1.25)
    two = np.all(np.isclose(got[0], levels[2][0], atol=1e-12), axis=-1)
    one = np.all(np.isclose(got[0], levels[1][0], atol=1e-12), axis=-1)
    assert (one | two).all() and 0.0 < (two & ~one).mean() < 0.5
    # λ beyond the coarsest level is the coarsest level; below 0 level 0.
    np.testing.assert_allclose(model.lookup(uv, l, v, 7.0)[0], levels[-1][0], atol=1e-12)
    np.testing.assert_allclose(model.lookup(uv, l, v, -3.0)[0], levels[0][0], atol=1e-12)


def test_mip_levels_remove_aliasing_at_a_distance():
    """Fig. 8.7 on the CPU: at 8 level-0 points per pixel the mip-mapped twin is the box filter of level 0.

    The uniform synthetic SVBRDF varies only in ρ and its coarser levels are
    the 2×2 means: a level-k entry is exactly the average radiance of its
    group, so where a pixel's footprint is one group the mip-mapped result
    equals level 0 super-sampled over the pixel; level 0 read at the pixel
    centre (no mip-mapping) is off by the spread of the points.
    """
    sv = _svbrdf.synthetic(fitting, directions, resolution=16, n_lobes=1, n_views=12, n_lights=16, seed=5,
                           uniform=True)
    m = SVBRDFCloth.from_svbrdf(sv)
    pixels, per_pixel = 32, 8  # a pixel covers 8×8 points: λ = 3, and pixel borders are group borders
    tiles = pixels * per_pixel / 16
    uv = (np.stack(np.meshgrid(np.arange(pixels), np.arange(pixels)), -1) + 0.5) / pixels
    light, view = LIGHTS[0], unit([0.1, -0.2, 0.9])
    kw = dict(tiling=tiles, ambient=(0.05, 0.05, 0.1))
    fine_uv = (np.stack(np.meshgrid(np.arange(pixels * per_pixel), np.arange(pixels * per_pixel)), -1) + 0.5) / (
        pixels * per_pixel)
    truth = m.shade(fine_uv, light, view, (2.0, 2.0, 2.0), lam=0.0, **kw)
    truth = truth.reshape(pixels, per_pixel, pixels, per_pixel, 3).mean(axis=(1, 3))
    # The footprint of one pixel: an orthographic camera of pixel size s over a plane of UV scale 1.
    lam = footprint_lod(16, 1.0, 1.0, tiles, pixel_size=1.0 / pixels)
    assert lam == pytest.approx(3.0)
    mipped = m.shade(uv, light, view, (2.0, 2.0, 2.0), lam=lam, **kw)
    aliased = m.shade(uv, light, view, (2.0, 2.0, 2.0), lam=0.0, **kw)
    err_mip = np.abs(mipped - truth).max()
    err_aliased = np.sqrt(np.mean((aliased - truth) ** 2))
    print(f"max error mip-mapped {err_mip:.2e}, RMS error level 0 only {err_aliased:.3f} (mean {truth.mean():.3f})")
    assert err_mip < 1e-5
    assert err_aliased > 0.1 * truth.mean()


def test_footprint_picks_coarser_levels_farther_away(model):
    """Twice the distance, one level coarser; the two nearest levels blended in between."""
    angle = camera_pixel_size(orthographic=False, lens=50.0, sensor_width=36.0, resolution=(64, 48))
    near = footprint_lod(model.resolution, 2.0, 1.0, 10.0, pixel_angle=angle)
    far = footprint_lod(model.resolution, 8.0, 1.0, 10.0, pixel_angle=angle)
    assert far - near == pytest.approx(2.0)
    k0, w = level_weights(np.array([near, far]), model.n_levels)
    assert list(k0) == [int(np.clip(np.floor(near), 0, 2)), int(min(np.floor(far), 2))]


def test_camera_pixel_size_is_the_field_of_view_over_the_pixels():
    """Perspective: 2·tan(fov/2)/N with Blender's fov = 2·atan(sensor / (2·lens)); orthographic: scale / N."""
    fov = 2 * math.atan(36.0 / (2 * 35.0))
    got = camera_pixel_size(orthographic=False, lens=35.0, sensor_width=36.0, resolution=(640, 480))
    assert got == pytest.approx(2 * math.tan(fov / 2) / 640)
    assert camera_pixel_size(orthographic=False, lens=35.0, resolution=(480, 640)) == pytest.approx(got)
    assert camera_pixel_size(orthographic=False, lens=35.0, resolution=(640, 480), percentage=50) == pytest.approx(
        2 * got)
    assert camera_pixel_size(orthographic=True, ortho_scale=6.0, resolution=(300, 200)) == pytest.approx(0.02)


def test_holes_show_the_background_and_strength_closes_them(svbrdf, model):
    uv = entry_uvs(8)
    v = svbrdf.views[9]
    f, alpha, amb = model.level_lookup(uv, LIGHTS[0], v, 0)
    holes = alpha[..., 0] < 0.9
    assert holes.any() and (~holes).any()
    bg = np.array([0.0, 0.3, 0.9])
    e = np.array([2.0, 2.0, 2.0])
    px = model.shade(uv, LIGHTS[0], v, e, background=bg)
    np.testing.assert_allclose(px, e * f + (1 - alpha) * bg, atol=1e-9)
    closed = model.shade(uv, LIGHTS[0], v, e, background=bg, strength=0.0)
    np.testing.assert_allclose(closed, e * f / np.maximum(alpha, 1e-4), atol=1e-9)


def test_per_pixel_directions_broadcast(svbrdf, model):
    """Per-pixel light and view (a garment's varying frames) give each pixel its own (3,) result."""
    uv = entry_uvs(8)
    views = np.stack([svbrdf.views[(i * 8 + j) % len(svbrdf.views)] for i in range(8) for j in range(8)]
                     ).reshape(8, 8, 3)
    f, alpha, amb = model.level_lookup(uv, LIGHTS[2], views, np.zeros((8, 8), int))
    for (i, j) in ((0, 0), (2, 5), (7, 7)):
        fi, ai, mi = model.level_lookup(uv[i, j], LIGHTS[2], views[i, j], 0)
        np.testing.assert_allclose(f[i, j], fi, atol=1e-12)
        np.testing.assert_allclose(amb[i, j], mi, atol=1e-12)


def test_bundle_round_trip_and_errors(svbrdf, model, tmp_path):
    path = _svbrdf.write_bundle(bundle, svbrdf, tmp_path / "syn.loom")
    m = SVBRDFCloth.from_bundle(bundle.open(path))
    assert m.grid_views == model.grid_views and m.layout == model.layout
    for a, b in zip(m.tables, model.tables):
        np.testing.assert_allclose(a, b, rtol=5e-3, atol=1e-3)  # the table is stored as half
    with pytest.raises(InputError, match="view grid"):
        SVBRDFCloth.from_svbrdf(svbrdf, grid=1)
    other = tmp_path / "other.loom"
    with bundle.BundleWriter(other) as w:
        w.commit({"name": "other", "kind": "mesh", "products": {},
                  "tile": {"resolution": [0, 0], "extent": [1.0, 1.0], "periodic": True, "discretization": None,
                           "vertices": 0, "faces": 0, "z_range": [0.0, 1.0]}})
    with pytest.raises(BundleError, match="svbrdf") as info:
        SVBRDFCloth.from_bundle(bundle.open(other))
    assert str(other) in str(info.value)


def test_tile_coordinates_pick_the_same_entries_as_evaluate(svbrdf, model):
    """With tiling, the twin reads entry ⌊fract(uv·tiling)·R⌋, as evaluate does at fract(uv·tiling)."""
    uv = np.random.default_rng(0).uniform(0, 1, (200, 2))
    t = tile_coordinates(uv, 3.0)
    v = node_views(model)[3]
    f_twin, _, _ = model.lookup(uv, LIGHTS[0], v, 0.0, tiling=3.0)
    want = fitting.evaluate(svbrdf, t, LIGHTS[0], v, level=0)[..., :3] * LIGHTS[0][2]
    np.testing.assert_allclose(f_twin, want, atol=1e-6)
    idx, w = grid_taps(v, model.grid_views)
    assert idx.shape == (4,) and w.sum() == pytest.approx(1.0)

"""Shadow fractions (thesis 7.2, Fig. 7.2) and the region weights shared with the Blender side."""

import time

import numpy as np
import pytest

from precompute import directions, surfaces as surface, visibility
from precompute.visibility import mesh as meshvis
from precompute.directions import regions
from precompute.visibility.shadows.fractions import ShadowFractions
from precompute.visibility.shadows.lights import ray_traced_shadows
from precompute.core.errors import InputError
from precompute.transport import scatter_regions
from precompute.geometry.tile import MeshTile
from precompute.visibility import heightfield_mesh
from tests.precompute.tiles import bumpy


def mesh_vis(h, kind="vertices", n_dirs=128):
    v, f = heightfield_mesh(h, (1.0, 1.0), True)
    m = MeshTile(v, f, (1.0, 1.0))
    s = surface.atlas_surface(m, 32) if kind == "atlas" else surface.vertex_surface(m)
    return s, meshvis.surface_visibility(s, directions.sphere(n_dirs))


def test_centres_and_weights():
    c = regions.region_centres(32)
    assert c.shape == (32, 3) and np.allclose(np.linalg.norm(c, axis=1), 1)
    assert abs(c[:, 2].mean()) < 1e-9  # uniform over the sphere
    assert np.all(regions.region_centres(16, "hemisphere")[:, 2] > 0)
    lights = directions.sphere(50).vectors
    w = regions.region_weights(lights, c, 8.0)
    assert w.shape == (50, 32) and np.allclose(w.sum(1), 1) and np.all(w >= 0)
    one = regions.region_weights(lights[3], c, 8.0)
    assert one.shape == (32,) and np.allclose(one, w[3])
    sharp = regions.region_weights(c[5] * 2.0, c, 1e4)
    assert np.isclose(sharp[5], 1.0)
    # Far from every (hemisphere) centre: the nearest takes it.
    hw = regions.region_weights((0, 0, -1), regions.region_centres(4, "hemisphere"), 8.0)
    assert np.isclose(hw.sum(), 1) and np.isclose(hw.max(), 1)
    with pytest.raises(InputError):
        regions.region_weights((0, 0, 0), c, 8.0)
    with pytest.raises(InputError):
        regions.region_centres(0)



def test_region_centres_are_the_fibonacci_direction_sets():
    np.testing.assert_array_equal(regions.region_centres(32), directions.sphere(32).vectors)
    np.testing.assert_array_equal(regions.region_centres(16, "hemisphere"), directions.hemisphere(16).vectors)


def test_one_weight_scheme_for_shadow_fractions_and_scatter_regions():
    """Scatter regions interpolate their maps with the shadow fractions' weights: w ∝ max(0, l·c)^m."""
    c = scatter_regions.centres(9)
    lights = directions.sphere(400).vectors
    p = np.maximum(lights @ c.T, 0.0) ** 8.0  # the closed form, independent of region_weights' log domain
    some = p.sum(axis=1) > 0
    assert some.mean() > 0.8
    w = regions.region_weights(lights, c, 8.0)
    np.testing.assert_allclose(w[some], p[some] / p[some].sum(axis=1, keepdims=True), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(scatter_regions.ScatterRegions(c, 8.0, np.zeros((9, 1, 1, 3))).weights(lights), w)
    # (..., 3) lights give (..., K) weights.
    np.testing.assert_array_equal(regions.region_weights(lights.reshape(20, 20, 3), c, 8.0), w.reshape(20, 20, 9))
    # The maps' factors: l_z · w / c_z above the horizon, exactly 0 at and below it.
    a = scatter_regions.map_weights(lights, c, 8.0)
    up = lights[:, 2] > 0
    np.testing.assert_allclose(a[up], lights[up, 2:3] * w[up] / c[:, 2], rtol=1e-12)
    assert np.all(a[~up] == 0.0)

def test_fractions_are_the_visibility_fractions_of_each_region():
    s, vis = mesh_vis(bumpy(16, amp=0.3))
    c = regions.region_centres(32)
    sf = ShadowFractions.fit(vis, c)
    assert sf.fractions.shape == (s.n_samples, 32) and sf.fractions.dtype == np.float32
    assert np.all((sf.fractions >= 0) & (sf.fractions <= 1))
    # Exact: escaped / traced (above the tangent plane) among the region's directions.
    region = regions.assign_regions(vis.directions, c)
    for i in (0, 7, 12, 20):
        sel = region == i
        tr = vis.traced[sel].sum(0)
        want = np.where(tr > 0, vis.escaped[sel].sum(0) / np.maximum(tr, 1), np.nan)
        got = ShadowFractions(sf.fractions, c, 1e5, sf.shape).evaluate(c[i])
        ok = tr > 0
        assert np.allclose(got[ok], want[ok], atol=1e-5)
    # Something is shadowed and something is lit.
    assert 0.05 < sf.fractions[:, c[:, 2] > 0.3].mean() < 0.99
    # Thesis-literal fractions count rays below the tangent plane as blocked: never larger.
    lit = ShadowFractions.fit(vis, c, tangent=False)
    assert np.all(lit.fractions <= sf.fractions + 1e-6)


@pytest.mark.parametrize("kind", ["atlas", "vertices"])
def test_flat_plane_is_fully_lit_from_above(kind):
    s, vis = mesh_vis(np.zeros((8, 8)), kind, 128)
    sf = ShadowFractions.fit(vis, 32)
    lights = directions.hemisphere(40).vectors
    val = sf.evaluate(lights)
    assert val.shape == (40, s.n_samples)
    assert np.allclose(val[:, s.valid], 1.0, atol=1e-6)


def test_shadow_fractions_follow_the_real_shadows():
    s, vis = mesh_vis(bumpy(24, amp=0.3), n_dirs=512)
    sf = ShadowFractions.fit(vis, 32, exponent=8.0)
    light = np.array([0.7, 0.2, 0.4])
    light /= np.linalg.norm(light)
    exact = ray_traced_shadows(s, light)
    est = sf.evaluate(light)
    facing = s.normals @ light > 0.3
    # Soft but correlated with the exact shadows, and right on average.
    assert np.corrcoef(exact[facing], est[facing])[0, 1] > 0.6
    assert abs(exact[facing].mean() - est[facing].mean()) < 0.1


def test_pack_and_unpack():
    s, vis = mesh_vis(bumpy(12), "atlas", 64)
    sf = ShadowFractions.fit(vis, 30)
    p = sf.pack()
    assert p.shape == (8, 32, 32, 4) and p.dtype == np.float16
    assert np.all(p[-1, ..., 2:] == 0)  # 30 regions: the last texture has two
    back = ShadowFractions.unpack(sf.pack(np.float32), 30)
    assert np.array_equal(back.fractions, sf.fractions) and back.shape == (32, 32)
    half = ShadowFractions.unpack(p, sf.centres, sf.exponent)
    assert np.allclose(half.fractions, sf.fractions, atol=1e-3)
    # Region 4j + c is channel c of texture j.
    assert np.allclose(p[1, ..., 2].astype(np.float32).reshape(-1), sf.fractions[:, 6], atol=1e-3)
    sv, visv = mesh_vis(bumpy(12), "vertices", 64)
    pv = ShadowFractions.fit(visv, 32).pack()
    assert pv.shape == (8, sv.n_samples, 4)
    with pytest.raises(InputError):
        ShadowFractions.unpack(p, 40)


def test_heightfield_visibility_works_too_and_is_fast():
    h = bumpy(64, amp=0.2)
    hv = visibility.heightfield(h, (1.0, 1.0), directions.sphere(128))
    t = time.perf_counter()
    sf = ShadowFractions.fit(hv, 32)
    val = sf.evaluate(np.array([0.3, 0.3, 0.9]))
    dt = time.perf_counter() - t
    assert sf.shape == (64, 64) and val.shape == (64 * 64,)
    assert sf.pack().shape == (8, 64, 64, 4)
    assert dt < 2.0  # target 0.5 s (docs/benchmarks); lenient on a shared machine

"""Shadows (thesis 6.3): interpolated visibility and the ellipse approximation."""

import numpy as np
import pytest

from precompute import directions, presets, visibility
from precompute.core.errors import InputError
from precompute.visibility.shadows import ellipses as shadows
from precompute.visibility.shadows.ellipses import ShadowEllipses, ellipse_inside
from precompute.visibility.shadows.lights import interpolated_shadows, ray_traced_shadows


def weave_vis(n_dirs=128):
    p = presets.load(str(presets.PRESETS_DIR / "plain-weave.toml"))
    tile = p.tile()
    # A 64² version of the default weave keeps the test quick.
    h = tile.height[::2, ::2]
    return visibility.heightfield(h, tile.extent, directions.sphere(n_dirs))


def test_in_ellipse_test_matches_the_geometry_of_a_rotated_ellipse():
    c = np.array([0.1, -0.2])
    ang = np.radians(30.0)
    a = np.array([np.cos(ang), np.sin(ang)])
    r = np.array([0.5, 0.2])
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    # Points on the boundary, scaled slightly in and out.
    boundary = c + np.outer(r[0] * np.cos(t), a) + np.outer(r[1] * np.sin(t), [-a[1], a[0]])
    inside = c + 0.98 * (boundary - c)
    outside = c + 1.02 * (boundary - c)
    assert ellipse_inside(c, a, r, inside).all()
    assert not ellipse_inside(c, a, r, outside).any()


def test_ellipse_textures_round_trip_and_lower_lights_are_shadowed():
    vis = weave_vis(64)
    ell = shadows.ellipses(vis)
    e0, e1 = ell.packed()
    assert e0.shape == vis.shape + (3,) and e1.shape == vis.shape + (3,)
    back = ShadowEllipses.from_packed(e0, e1)
    assert np.array_equal(back.as_array(), ell.as_array())
    assert np.allclose(np.linalg.norm(ell.axis, axis=-1), 1, atol=1e-5)
    assert not ell.test((0.3, 0.2, -0.1)).any()


def test_interpolated_visibility_is_exact_at_set_directions_and_smooth_between():
    vis = weave_vis(128)
    d = vis.directions
    for k in np.nonzero(d[:, 2] > 0.2)[0][:10]:
        assert np.array_equal(shadows.interpolated(vis, d[k]), vis.escaped[k].astype(np.float32))
    # A light sweeping slowly in azimuth: per-texel factors change in small steps (no popping).
    az = np.radians(np.linspace(0, 30, 61))
    el = np.radians(35.0)
    ls = np.stack([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.full_like(az, np.sin(el))], 1)
    f = shadows.interpolated_many(vis, ls)
    assert np.abs(np.diff(f, axis=0)).max() < 0.25
    assert (f >= 0).all() and (f <= 1).all()


def test_whole_sphere_interpolation_differs_from_the_heightfields_only_below_the_horizon():
    """The heightfield's hemisphere lookup and the general whole-sphere one share the blend."""
    vis = weave_vis(128)
    d = vis.directions
    up = np.nonzero(d[:, 2] > 0.2)[0][:10]
    both = interpolated_shadows(vis, d[up])
    assert both.shape == (len(up),) + vis.shape
    assert np.array_equal(both, shadows.interpolated_many(vis, d[up]))
    # Below the base plane the periodic tile is dark for the heightfield
    # lookup; the whole-sphere one reads the stored (blocked) rays there.
    low = np.nonzero(d[:, 2] < -0.2)[0][:5]
    assert not shadows.interpolated_many(vis, d[low]).any()
    assert np.array_equal(interpolated_shadows(vis, d[low]), vis.escaped[low].astype(np.float32))


def test_ray_traced_shadows_take_the_heightfield_surface_and_check_the_light():
    vis = weave_vis(64)
    l = np.array([0.3, -0.2, 0.6])
    exact = ray_traced_shadows(vis.surface, l)
    assert exact.shape == (vis.shape[0] * vis.shape[1],) and exact.dtype == np.float32
    assert np.array_equal(exact.reshape(vis.shape), shadows.ray_traced(vis, l))
    assert 0 < exact.mean() < 1
    for bad in ((0, 0, 0), (1, 0), (np.nan, 0, 1)):
        with pytest.raises(InputError, match="light direction"):
            ray_traced_shadows(vis.surface, bad)


@pytest.mark.slow
def test_interpolated_shadows_agree_with_ray_traced_ones():
    vis = weave_vis(256)
    rng = np.random.default_rng(0)
    agree = []
    for _ in range(12):
        l = rng.normal(size=3)
        l[2] = abs(l[2]) + 0.3
        l /= np.linalg.norm(l)
        exact = shadows.ray_traced(vis, l) > 0.5
        agree.append(((shadows.interpolated(vis, l) >= 0.5) == exact).mean())
    assert np.mean(agree) > 0.95


def test_ellipse_shadows_agree_with_interpolated_ones_on_most_texels():
    vis = weave_vis(128)
    ell = shadows.ellipses(vis)
    a = shadows.agreement(vis, ell)
    # For a typical light, nine texels in ten agree; for almost every light
    # at least four in five (the exceptions are grazing lights).
    assert a.texels_agreeing_mean > 0.9
    assert a.lights_mostly_agreeing > 0.95
    assert a.texels_agreeing_min > 0.5
    assert a.disagreement == pytest.approx(1 - a.texels_agreeing_mean)


def test_ellipse_fit_beats_its_covariance_start():
    vis = weave_vis(128)
    up = shadows.upper_directions(vis)
    pts = vis.directions[up, :2]
    lit = vis.escaped[up].reshape(len(up), -1).T
    c0, a0, r0, _ = shadows.covariance_ellipse(pts, lit)
    c, a, r = shadows.fit_ellipses(pts, lit)

    def accuracy(c, a, r):
        return (ellipse_inside(c[:, None], a[:, None], r[:, None], pts[None]) == lit).mean()

    assert accuracy(c, a, r) > accuracy(c0, a0, np.maximum(r0, 1e-3)) + 0.02
    assert accuracy(c, a, r) > 0.9


def test_degenerate_texels_get_exact_ellipses():
    # A deep narrow slot: its floor sees no sky at the directions used; a flat tile sees all.
    d = directions.hemisphere(64)
    flat = visibility.heightfield(np.zeros((4, 4)), (1, 1), d)
    ell = shadows.ellipses(flat)
    for l in d.vectors:
        assert ell.test(l).all()

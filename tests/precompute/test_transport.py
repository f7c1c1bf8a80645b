"""Method of Dependent Tests against physics and an independent path tracer."""

import numpy as np
import pytest

from precompute import directions, microbrdf, pathtracer, shadows, visibility
from precompute.transport import Transport, heightfield_lookup


def bumpy(n=24, amp=0.15):
    x = (np.arange(n) + 0.5) / n
    xx, yy = np.meshgrid(x, x)
    return amp * np.sin(2 * np.pi * xx) * np.sin(2 * np.pi * yy)


LIGHT = np.array([0.5, 0.2, 0.8]) / np.linalg.norm([0.5, 0.2, 0.8])
VIEW = np.array([0.1, -0.3, 0.95]) / np.linalg.norm([0.1, -0.3, 0.95])


def mdt(h, brdf, n_dirs, bounces, environment=None, light=LIGHT, view=VIEW):
    vis = visibility.heightfield(h, (1.0, 1.0), directions.sphere(n_dirs))
    tr = Transport(heightfield_lookup(vis), brdf)
    lv = shadows.ray_traced(vis, light)
    return tr.run(light, view, bounces=bounces, light_visibility=lv, environment=environment)


def test_flat_plane_direct_is_lambert_and_nothing_scatters():
    h = np.zeros((8, 8))
    b = microbrdf.uniform(h.shape, albedo=(0.6, 0.4, 0.2))
    res = mdt(h, b, 64, 3)
    assert np.allclose(res.direct, np.array([0.6, 0.4, 0.2]) / np.pi * LIGHT[2], rtol=1e-5)
    assert np.all(res.indirect == 0)


@pytest.mark.parametrize("specular", [0.0, 0.3])
def test_dependent_tests_match_the_path_tracer(specular):
    """Each bounce of the dependent-test transport equals the Monte Carlo
    reference within its statistical error (plus a small quadrature error
    of the finite direction set)."""
    h = bumpy(24)
    albedo = (0.8, 0.5, 0.2) if specular == 0 else (0.6, 0.4, 0.2)
    b = microbrdf.uniform(h.shape, albedo=albedo, specular=specular, exponent=4.0)
    res = mdt(h, b, 1024 if specular == 0 else 512, 3)
    ref = pathtracer.render(h, (1.0, 1.0), b, LIGHT, VIEW, bounces=3, samples=384, seed=11)
    # Direct light: both exact and identical.
    assert np.allclose(res.direct, ref.orders[0], rtol=1e-4, atol=1e-7)
    texels = h.size
    for k in (1, 2, 3):
        got = res.bounces[k - 1].reshape(-1, 3).mean(axis=0)
        want = ref.orders[k].reshape(-1, 3).mean(axis=0)
        # Standard error of the tile mean (texels are independent estimates).
        se = np.sqrt((ref.stderr[k].reshape(-1, 3) ** 2).sum(axis=0)) / texels
        assert np.all(np.abs(got - want) <= 4 * se + 0.03 * want), (k, got, want, se)
        # Per texel too: the residual is of the size of the reference's noise.
        resid = res.bounces[k - 1] - ref.orders[k]
        noise = np.sqrt((ref.stderr[k] ** 2).mean())
        assert np.sqrt((resid ** 2).mean()) < 1.6 * noise + 0.05 * want.mean()


def test_furnace_conserves_energy():
    """Albedo 1, uniform environment of radiance 1, no sun: with enough
    bounces every texel sends radiance 1 — never more — and the series
    converges from below."""
    h = bumpy(20, amp=0.25)
    b = microbrdf.uniform(h.shape, albedo=(1.0, 1.0, 1.0))
    vis = visibility.heightfield(h, (1.0, 1.0), directions.sphere(256))
    tr = Transport(heightfield_lookup(vis), b)
    res = tr.run(LIGHT, VIEW, bounces=40, irradiance=0.0, environment=(1.0, 1.0, 1.0))
    tot = res.total
    assert tot.max() <= 1.0 + 1e-4
    assert tot.min() > 0.97
    partial = np.cumsum([res.direct.mean()] + [x.mean() for x in res.bounces])
    assert np.all(np.diff(partial) >= 0)
    # The path tracer's furnace agrees.
    ref = pathtracer.render(h, (1.0, 1.0), b, LIGHT, VIEW, bounces=12, samples=64, irradiance=0.0,
                            environment=(1.0, 1.0, 1.0), texels=np.arange(0, h.size, 7), seed=2)
    sel = np.arange(0, h.size, 7)
    est = ref.total.reshape(-1, 3)[sel].mean()
    assert abs(est - 1.0) < 0.02


def test_energy_never_grows_with_absorbing_surfaces():
    h = bumpy(16, amp=0.3)
    b = microbrdf.uniform(h.shape, albedo=(0.5, 0.5, 0.5), specular=0.4, exponent=10.0)
    vis = visibility.heightfield(h, (1.0, 1.0), directions.sphere(128))
    tr = Transport(heightfield_lookup(vis), b)
    res = tr.run(LIGHT, VIEW, bounces=4, irradiance=0.0, environment=1.0)
    assert res.total.max() <= 1.0
    means = [x.mean() for x in res.bounces]
    assert all(a > b for a, b in zip(means, means[1:]))


def test_several_views_share_one_transport():
    h = bumpy(12)
    b = microbrdf.uniform(h.shape, specular=0.2)
    vis = visibility.heightfield(h, (1.0, 1.0), directions.sphere(64))
    tr = Transport(heightfield_lookup(vis), b)
    views = [VIEW, (0, 0, 1), (0.6, 0.0, 0.8)]
    many = tr.run(LIGHT, None, views=views, bounces=2)
    for v, r in zip(views, many):
        one = tr.run(LIGHT, v, bounces=2)
        assert np.allclose(one.total, r.total, rtol=1e-5, atol=1e-8)

"""Self-shadow volumes and the scattering pass (thesis 9.3): against brute force and closed forms.

The reference ray march steps through a 3×3 copy of the volume (the
periodic re-entry made explicit) with tiny steps; a transparent volume is
lit everywhere; an opaque slab and a uniform medium have analytic
transmittances; the scattering gather of a uniform medium telescopes to
1 − exp(−σ L).
"""

from __future__ import annotations

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.volume import VolumeLevel, shadow_directions, shadow_fractions, shadow_weights, transmittance
from precompute.volume.scatter import (CUTOFF, SCATTER_PERIODS, diffuse_term, gather, mean_diffuse,
                                       scatter_factors)
from precompute.volume.shadows import REENTRY_PERIODS, ray_path


def level(opacity, step):
    a = np.asarray(opacity, np.float64)
    z, y, x = a.shape
    return VolumeLevel(direction=np.tile([1.0, 0.0, 0.0], (z, y, x, 1)), opacity=a,
                       material=np.zeros(a.shape, np.int32), role=np.zeros(a.shape, np.int8), step=step)


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def brute_transmittance(opacity, bounds, omega, samples=6000):
    """exp(−∫σ) from each voxel centre through a 3×3 replicated copy, midpoint steps, to the top or bottom."""
    z_n, y_n, x_n = opacity.shape
    b = np.asarray(bounds, float)
    size = b[1] - b[0]
    cell = size / [x_n, y_n, z_n]
    sigma = -np.log1p(-np.asarray(opacity, float)) / cell[2]
    big = np.tile(sigma, (1, 3, 3))  # copies −1, 0, +1 in y and x
    kk, jj, ii = np.meshgrid(np.arange(z_n), np.arange(y_n), np.arange(x_n), indexing="ij")
    start = np.stack([(ii + 0.5) * cell[0], (jj + 0.5) * cell[1], (kk + 0.5) * cell[2]], -1).reshape(-1, 3)
    dist = np.where(omega[2] > 0, size[2] - start[:, 2], start[:, 2]) / abs(omega[2])
    h = dist / samples
    tau = np.zeros(len(start))
    for n in range(samples):
        p = start + ((n + 0.5) * h)[:, None] * omega
        i = np.floor(p[:, 0] / cell[0]).astype(int) + x_n
        j = np.floor(p[:, 1] / cell[1]).astype(int) + y_n
        k = np.floor(p[:, 2] / cell[2]).astype(int)
        assert (i >= 0).all() and (i < 3 * x_n).all() and (j >= 0).all() and (j < 3 * y_n).all()
        tau += big[k, j, i] * h
    return np.exp(-tau).reshape(opacity.shape)


@pytest.mark.parametrize("omega", [(0.3, 0.4, 0.866), (-0.5, 0.2, -0.84), (0.1, -0.6, 0.79), (0.0, 0.0, 1.0)])
def test_transmittance_matches_a_brute_force_march_through_the_replicated_volume(omega):
    rng = np.random.default_rng(5)
    shape = (5, 6, 7)
    opacity = rng.uniform(0, 1, shape) ** 3
    bounds = np.array([[0, 0, 0], [1.4, 1.2, 0.6]])
    om = unit(omega)
    got = transmittance(level(opacity, 0.12), bounds, om[None])[..., 0]
    ref = brute_transmittance(opacity, bounds, om)
    np.testing.assert_allclose(got, ref, atol=2e-3)


def test_a_transparent_volume_is_lit_from_every_direction():
    directions = shadow_directions(32)
    frac = shadow_fractions(level(np.zeros((4, 8, 8)), 0.1), np.array([[0, 0, 0], [1, 1, 0.4]]), directions, 64)
    np.testing.assert_array_equal(frac, 1.0)


def test_an_opaque_slab_gives_the_analytic_fraction():
    shape = (6, 4, 4)
    opacity = np.zeros(shape)
    opacity[3:5] = 1.0  # opaque layers 3 and 4
    bounds = np.array([[0, 0, 0], [1, 1, 0.6]])
    traced = shadow_directions(128)
    t = transmittance(level(opacity, 0.1), bounds, traced)
    up = traced[:, 2] > 0
    np.testing.assert_allclose(t[:3], np.broadcast_to(~up, t[:3].shape).astype(float), atol=1e-9)  # below
    np.testing.assert_allclose(t[5:], np.broadcast_to(up, t[5:].shape).astype(float), atol=1e-9)  # above
    assert t[3:5].max() < 1e-9  # inside: its own half voxel is opaque
    directions = shadow_directions(32)
    frac = shadow_fractions(level(opacity, 0.1), bounds, directions, 128, traced_transmittance=t)
    # the weighted fraction: Σ w over the open half / Σ w, with the weights written out here
    w = np.maximum(directions @ traced.T, 0) ** 4
    below = (w * ~up).sum(1) / w.sum(1)
    np.testing.assert_allclose(frac[0, 0, 0], below, atol=1e-6)
    np.testing.assert_allclose(frac[5, 2, 1], 1 - below, atol=1e-6)


def test_a_uniform_medium_matches_beer_lambert_with_the_re_entry_limit():
    shape = (4, 5, 6)
    alpha, dz = 0.2, 0.1
    bounds = np.array([[0, 0, 0], [0.6, 0.5, 0.4]])
    sigma = -np.log1p(-alpha) / dz
    traced = np.vstack([shadow_directions(64), unit([[1, 0, 0.001], [0, 1, -0.002], [1, 1, 0]])])
    t = transmittance(level(np.full(shape, alpha), dz), bounds, traced)
    zc = (np.arange(4) + 0.5) * dz
    for r, om in enumerate(traced):
        out = (0.4 - zc) / om[2] if om[2] > 0 else (zc / -om[2] if om[2] < 0 else np.full(4, np.inf))
        cap = REENTRY_PERIODS / (abs(om[0]) / 0.6 + abs(om[1]) / 0.5)
        expect = np.exp(-sigma * np.minimum(out, cap))
        np.testing.assert_allclose(t[:, 0, 0, r], expect, rtol=1e-6, atol=1e-12)
    # the path is traversed exactly: the lengths add up to the capped distance
    off, ell = ray_path(unit([0.3, -0.2, 0.001]), shape, [0.1, 0.1, 0.1], [0.6, 0.5])
    assert ell.sum() == pytest.approx(REENTRY_PERIODS / (0.3 / 0.6 + 0.2 / 0.5) * np.linalg.norm([0.3, -0.2, 0.001]),
                                      rel=1e-9)
    # at most 50 re-entries: side crossings of the ray from the first voxel's centre
    x = 0.05 + np.concatenate([[0], np.cumsum(ell)]) * unit([0.3, -0.2, 0.001])[0]
    y = 0.05 + np.concatenate([[0], np.cumsum(ell)]) * unit([0.3, -0.2, 0.001])[1]
    crossings = int(np.floor(x[-1] / 0.6)) + int(abs(np.floor(y[-1] / 0.5)))
    assert crossings <= 50 and (np.diff(off, axis=0) != 0).sum(axis=1).max() <= 3


def test_shadow_fractions_are_the_normalised_weighted_mean_of_the_traced_ones():
    rng = np.random.default_rng(2)
    lv = level(rng.uniform(0, 0.7, (3, 4, 5)), 0.2)
    bounds = np.array([[0, 0, 0], [1, 1, 0.6]])
    traced = shadow_directions(40)
    directions = shadow_directions(8)
    t = transmittance(lv, bounds, traced)
    frac = shadow_fractions(lv, bounds, directions, 40)
    for s in range(8):
        w = np.array([max(np.dot(directions[s], o), 0.0) ** 4 for o in traced])
        np.testing.assert_allclose(frac[..., s], (t * w).sum(-1) / w.sum(), atol=1e-6)
    np.testing.assert_allclose(shadow_weights(directions, traced).sum(1), 1.0)


def test_scattering_of_a_uniform_medium_telescopes_to_the_intercepted_fraction():
    shape = (4, 4, 4)
    alpha, dz = 0.3, 0.1
    bounds = np.array([[0, 0, 0], [0.4, 0.4, 0.4]])
    lv = level(np.full(shape, alpha), dz)
    sigma = -np.log1p(-alpha) / dz
    rays = unit(np.array([[0.2, 0.1, 0.9], [0.3, -0.4, -0.6], [0.9, 0.1, 0.05]]))
    got = gather(lv, bounds, np.ones(shape + (1,)), rays)[..., 0]
    zc = (np.arange(4) + 0.5) * dz
    expect = np.zeros(4)
    for om in rays:
        out = (0.4 - zc) / om[2] if om[2] > 0 else zc / -om[2]
        cap = SCATTER_PERIODS / (abs(om[0]) / 0.4 + abs(om[1]) / 0.4)
        tau = sigma * np.minimum(out, cap)
        expect += 1 - np.exp(-tau)
    expect /= len(rays)  # a ray dropped below the cutoff transmittance misses less than CUTOFF of it
    np.testing.assert_allclose(got[:, 0, 0], expect, atol=CUTOFF)


def test_scatter_factors_add_light_only_where_there_is_something_to_scatter():
    rng = np.random.default_rng(9)
    shape = (3, 6, 6)
    bounds = np.array([[0, 0, 0], [1, 1, 0.3]])
    directions = shadow_directions(8)
    lv = level(rng.uniform(0, 0.6, shape), 0.1)
    lv = lv.with_(shadow=shadow_fractions(lv, bounds, directions, 32))
    none = scatter_factors(lv, bounds, directions, albedo=0.0, rays=4, bounces=1)
    np.testing.assert_allclose(none, lv.shadow, atol=1e-7)
    some = scatter_factors(lv, bounds, directions, albedo=0.8, rays=8, bounces=2, seed=1)
    assert (some >= lv.shadow - 1e-7).all() and some.mean() > lv.shadow.mean()
    again = scatter_factors(lv, bounds, directions, albedo=0.8, rays=8, bounces=2, seed=1)
    np.testing.assert_array_equal(some, again)  # same seed, same bytes
    clear = level(np.zeros(shape), 0.1)
    clear = clear.with_(shadow=np.ones(shape + (8,), np.float32))
    np.testing.assert_array_equal(scatter_factors(clear, bounds, directions, albedo=1.0, rays=4), 1.0)
    with pytest.raises(InputError, match="shadow"):
        scatter_factors(level(np.zeros(shape), 0.1), bounds, directions)


def test_diffuse_terms_of_eq_9_1():
    g = unit([1.0, 2.0, 0.5])
    w = unit([0.3, -0.2, 0.9])
    c = np.dot(g, w)
    assert diffuse_term(g, w, "banks") == pytest.approx(np.sqrt(1 - c * c) ** 4.8)
    assert diffuse_term(g, w, "squared") == pytest.approx((1 - c * c) ** 2)
    # the mean over the sphere, by Monte Carlo over many uniform directions
    rng = np.random.default_rng(0)
    v = unit(rng.normal(size=(200000, 3)))
    assert mean_diffuse("banks") == pytest.approx(diffuse_term(g, v, "banks").mean(), rel=5e-3)
    with pytest.raises(InputError):
        diffuse_term(g, w, "phong")

"""BRDF of a heightfield (thesis 6.5) against physics."""

import numpy as np
import pytest

from precompute import directions, visibility
from precompute.measure import gonio
from precompute.core import microbrdf
from precompute.core.errors import InputError
from tests.precompute.tiles import bumpy


def test_flat_lambertian_plane_is_albedo_over_pi_everywhere():
    h = np.zeros((8, 8))
    vis = visibility.heightfield(h, (1, 1), directions.sphere(64))
    b = microbrdf.uniform(h.shape, albedo=(0.7, 0.5, 0.3))
    lights = directions.hemisphere(9).vectors
    views = directions.hemisphere(7).vectors
    t = gonio.heightfield_brdf(vis, b, lights, views, bounces=2)
    assert t.values.shape == (9, 7, 3)
    assert np.allclose(t.values, np.array([0.7, 0.5, 0.3]) / np.pi, rtol=1e-5)
    assert np.allclose(t.direct, t.values)
    assert np.all(t.transparency == 0)


@pytest.fixture(scope="module")
def bumpy_vis():
    return visibility.heightfield(bumpy(32, 0.12, periods=(1, 2)), (1, 1), directions.sphere(256))


def test_reciprocity(bumpy_vis):
    b = microbrdf.uniform(bumpy_vis.shape, albedo=(0.8, 0.8, 0.8))
    d = directions.hemisphere(12).vectors
    t = gonio.heightfield_brdf(bumpy_vis, b, d, d, bounces=2)
    # Without scattering the model is symmetric in (l, v) by construction
    # (same structure for shadowing and masking, Lambert micro BRDF).
    assert np.allclose(t.direct, t.direct.transpose(1, 0, 2), rtol=1e-4, atol=1e-6)
    # With scattering, Helmholtz reciprocity holds to the transport's accuracy.
    s = t.values - t.direct
    rel = np.abs(s - s.transpose(1, 0, 2)).mean() / s.mean()
    assert rel < 0.1


@pytest.mark.slow
def test_energy_is_conserved(bumpy_vis):
    """Albedo 1: the hemispherical reflectance ∫ f cos θ_v dω_v never exceeds 1."""
    b = microbrdf.uniform(bumpy_vis.shape, albedo=(1.0, 1.0, 1.0))
    views = directions.hemisphere(256).vectors
    lights = directions.hemisphere(6).vectors
    t = gonio.heightfield_brdf(bumpy_vis, b, lights, views, bounces=4)
    refl = (t.values[..., 0] * views[None, :, 2]).sum(axis=1) * (2 * np.pi / len(views))
    assert np.all(refl <= 1.0 + 0.02)
    # Scattering adds energy back that shadowing removed.
    refl_direct = (t.direct[..., 0] * views[None, :, 2]).sum(axis=1) * (2 * np.pi / len(views))
    assert np.all(refl > refl_direct)


def test_shadowing_modes_agree_roughly(bumpy_vis):
    b = microbrdf.uniform(bumpy_vis.shape, albedo=(0.5, 0.5, 0.5))
    d = directions.hemisphere(8).vectors
    d = d[d[:, 2] > 0.2]  # at grazing angles every approximation of shadows breaks down
    tabs = {m: gonio.heightfield_brdf(bumpy_vis, b, d, d, bounces=0, shadowing=m) for m in gonio.SHADOW_MODES}
    ref = tabs["rays"].direct
    for m in ("interpolated", "ellipse"):
        assert np.abs(tabs[m].direct - ref).mean() / ref.mean() < 0.08


def test_directions_below_the_surface_are_refused(bumpy_vis):
    b = microbrdf.uniform(bumpy_vis.shape)
    with pytest.raises(InputError):
        gonio.heightfield_brdf(bumpy_vis, b, [(0, 0, -1)], [(0, 0, 1)])

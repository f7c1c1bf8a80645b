"""A heightfield on a curved base (thesis 6.4): moved directions, importance, five-ellipse model."""

import numpy as np
import pytest

from precompute.visibility.shadows import curvature, ellipses as shadows
from precompute import directions, visibility
from precompute.core import microbrdf
from precompute.transport import Transport, heightfield_lookup
from tests.precompute.tiles import bumpy


@pytest.fixture(scope="module")
def vis():
    return visibility.heightfield(bumpy(48, 0.12), (1.0, 1.0), directions.sphere(128))


def test_zero_curvature_changes_nothing(vis):
    moved = curvature.bent_directions(vis, (0.0, 0.0))
    assert np.allclose(moved, vis.directions[:, None, None, :], atol=1e-6)  # float32
    w, folded = curvature.importance_weights(vis, (0.0, 0.0))
    assert np.allclose(w, 1.0, atol=1e-5)
    assert folded == 0.0


def test_bending_follows_a_cylinder_exactly():
    """A flat tile (h = 0) bent about y with curvature κ: the point at arc
    length s along x lies on the circle of radius 1/κ, so the direction from
    p to it makes an angle of κ s / 2 with the tangent plane (chord–tangent angle)."""
    n = 16
    vis = visibility.heightfield(np.zeros((n, n)), (1.0, 1.0), np.array([[1.0, 0.0, 0.0]]), periodic=False)
    k = 0.3
    moved = curvature.bent_directions(vis, (k, 0.0))[0]
    s = vis.distance[0]
    ok = s > 0
    angle = -np.arcsin(moved[..., 2][ok])
    assert np.allclose(angle, k * s[ok] / 2, atol=1e-5)


def test_importance_weights_keep_the_sphere_whole(vis):
    w, folded = curvature.importance_weights(vis, (0.05, -0.03))
    base = vis.direction_set.fan_areas()
    total = np.einsum("n,nhw->hw", base, w)
    assert folded < 0.01
    # Without fold-overs the moved triangulation still covers the sphere once.
    assert np.median(np.abs(total - 4 * np.pi)) < 1e-4
    assert (w >= 0).all()


def test_convex_bending_lights_more_and_scatters_less(vis):
    """Thesis 6.4: valleys widen on a convex base — more texels lit, less
    light trapped; a concave base does the opposite."""
    model = curvature.curvature_ellipses(vis, step=0.1)
    lights = directions.hemisphere(64, "hammersley").vectors
    lights = lights[lights[:, 2] > 0.2]
    # Within the model's range (|κ| up to its step).
    lit = {k: np.mean([model.at((k, k)).test(l).mean() for l in lights]) for k in (-0.1, 0.0, 0.1)}
    assert lit[-0.1] < lit[0.0] < lit[0.1]

    b = microbrdf.uniform(vis.shape, albedo=(0.8, 0.8, 0.8))
    light = np.array([0.3, 0.2, 0.93]) / np.linalg.norm([0.3, 0.2, 0.93])
    ind = {}
    for k in (-0.2, 0.0, 0.2):
        w, _ = curvature.importance_weights(vis, (k, k))
        table = heightfield_lookup(vis, importance=w, local_directions=curvature.bent_directions(vis, (k, k)))
        res = Transport(table, b).run(light, (0, 0, 1), bounces=1, irradiance=0.0, environment=1.0)
        ind[k] = res.bounces[0].mean()
    assert ind[0.2] < ind[0.0] < ind[-0.2]


def test_five_ellipse_model_predicts_refits(vis):
    step = 0.1
    model = curvature.curvature_ellipses(vis, step=step)
    # At κ = 0 the model is the plain fit.
    plain = shadows.ellipses(vis)
    assert np.allclose(model.at((0, 0)).as_array(), plain.as_array(), atol=1e-6)
    up = shadows.upper_directions(vis)
    lit = vis.escaped[up].reshape(len(up), -1).T
    lights = directions.hemisphere(48, "hammersley").vectors
    for kappa in ((0.05, 0.0), (0.0, -0.05), (0.04, 0.04)):
        refit = shadows.ShadowEllipses.from_array(
            curvature.bent_ellipse_params(vis, kappa, up, lit).reshape(vis.shape + (6,)))
        lin = model.at(kappa)
        agree = np.mean([(lin.test(l) == refit.test(l)).mean() for l in lights])
        assert agree > 0.95, (kappa, agree)

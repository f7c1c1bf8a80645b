"""The SVBRDF fit of thesis chapter 8: model, Jacobian, batched LM, table, levels, evaluate (no mesh needed)."""

import numpy as np
import pytest

from precompute import directions
from precompute.core.errors import InputError
from precompute.fitting import (SVBRDF, Acquisition, FitSettings, evaluate, fit_points, fit_svbrdf,
                                frames_from_normals, lafortune, level_count, levels, lm, table)
from precompute.fitting.fit import albedo, lm_subset


def _lobes(rng, p, n_lobes):
    """Known parameters (P,3,K) of a forward and a backward lobe that stay under the peak bound."""
    th = np.zeros((p, 3, lafortune.n_params(n_lobes)), np.float32)
    th[..., 0] = rng.uniform(0.05, 0.2, (p, 3))
    th[..., 3] = rng.uniform(0.95, 1.05, (p, 3))
    th[..., 1] = -th[..., 3] * rng.uniform(1.0, 1.1, (p, 3))
    th[..., 2] = -th[..., 3] * rng.uniform(0.9, 1.0, (p, 3))
    th[..., 4] = rng.uniform(12, 20, (p, 3))
    if n_lobes == 2:
        th[..., 7] = rng.uniform(0.4, 0.6, (p, 3))
        th[..., 5] = th[..., 7] * rng.uniform(0.9, 1.1, (p, 3))
        th[..., 6] = th[..., 7] * rng.uniform(1.1, 1.3, (p, 3))
        th[..., 8] = rng.uniform(2, 4, (p, 3))
    return th


def _synthetic(n_lobes, p=4, n_dir=16, seed=3):
    """Samples made from known Lafortune parameters and a known T (normalized as the fit normalizes it)."""
    rng = np.random.default_rng(seed)
    views, lights = directions.table_directions(n_dir), directions.table_directions(n_dir)
    normals = np.tile([0.0, 0.0, 1.0], (p, 1)) + rng.normal(0, 0.15, (p, 3))
    a, lz = lafortune.lobe_inputs(frames_from_normals(normals), lights, views)
    theta = _lobes(rng, p, n_lobes)
    alpha = rng.uniform(0.5, 1.0, (p, n_dir)).astype(np.float32)
    t = rng.uniform(0.7, 1.3, (p, 3, n_dir))
    t *= alpha.mean(axis=1)[:, None, None] / t.mean(axis=-1, keepdims=True)
    m = np.repeat(t, n_dir, axis=-1) * lafortune.evaluate(theta, a, lz)
    rad = (m.reshape(p, 3, n_dir, n_dir).transpose(0, 2, 3, 1) / lights[:, 2][None, None, :, None])
    return rad.astype(np.float32), alpha, normals, views, lights, theta, t


# ------------------------------------------------------------------ model
def test_jacobian_matches_central_differences():
    rng = np.random.default_rng(0)
    views, lights = directions.table_directions(6), directions.table_directions(7)
    fr = frames_from_normals(rng.normal(0, 0.2, (3, 3)) + [0, 0, 1])
    a, lz = lafortune.lobe_inputs(fr, lights, views)
    th = _lobes(rng, 3, 2).astype(np.float64)
    th[..., 4] = 3.0  # moderate exponents: differences resolve in float32
    th[..., 8] = 2.0
    _, jac = lafortune.value_and_jacobian(th, a, lz)
    for k in range(th.shape[-1]):
        h = 1e-3 * max(1.0, abs(float(th[0, 0, k])))
        up, dn = th.copy(), th.copy()
        up[..., k] += h
        dn[..., k] -= h
        fd = (lafortune.evaluate(up, a, lz).astype(np.float64) - lafortune.evaluate(dn, a, lz)) / (2 * h)
        scale = np.abs(fd).max() + 1e-6
        assert np.abs(jac[:, :, k, :] - fd).max() < 2e-2 * scale, k


def test_model_is_the_formula_of_eq_8_2_and_never_negative():
    l = np.array([[0.3, -0.2, 0.93]])
    v = np.array([[-0.4, 0.1, 0.91]])
    l, v = l / np.linalg.norm(l), v / np.linalg.norm(v)
    fr = frames_from_normals(np.array([[0.1, 0.05, 1.0]]))
    lp, vp = fr[0] @ l[0], fr[0] @ v[0]
    th = np.array([[[0.1, -0.9, -0.8, 0.7, 6.0, 0.5, 0.6, -0.9, 2.0]]], np.float32)
    a, lz = lafortune.lobe_inputs(fr, l, v)
    got = lafortune.evaluate(th, a, lz)[0, 0, 0]
    s1 = max(0.0, -0.9 * lp[0] * vp[0] - 0.8 * lp[1] * vp[1] + 0.7 * lp[2] * vp[2])
    s2 = max(0.0, 0.5 * lp[0] * vp[0] + 0.6 * lp[1] * vp[1] - 0.9 * lp[2] * vp[2])
    assert got == pytest.approx(lp[2] * (0.1 + s1 ** 6 + s2 ** 2), rel=1e-5)
    # A lobe whose base is negative everywhere adds nothing; the BRDF stays >= 0.
    rng = np.random.default_rng(1)
    th = np.concatenate([np.zeros((5, 3, 1)), rng.normal(0, 2, (5, 3, 4))], -1).astype(np.float32)
    th = lafortune.project(th)
    many = directions.table_directions(20)
    a, lz = lafortune.lobe_inputs(frames_from_normals(rng.normal(0, 0.3, (5, 3)) + [0, 0, 1]), many, many)
    assert lafortune.evaluate(th, a, lz).min() >= 0.0


def test_projection_keeps_the_constraints_and_the_peak_bound():
    th = np.array([[-0.5, 5.0, -5.0, 0.2, 0.3]], np.float32)
    p = lafortune.project(th)
    assert p[0, 0] == 0.0 and p[0, 4] == 1.0
    assert np.all(np.abs(p[0, 1:4]) <= lafortune.PEAK_MAX ** (1 / p[0, 4]) + 1e-4)
    assert lafortune.at_bounds(p)[0]
    assert not lafortune.at_bounds(lafortune.initial(np.array([0.1]), 1))[0]


def test_initial_point_follows_the_thesis():
    th = lafortune.initial(np.array([0.08, 0.08, 0.08]), 2)
    assert np.allclose(th[:, 0], 0.08)  # grey
    assert np.allclose(th[:, 1], 1.22 * th[:, 2])  # lobe 1: C_x = 1.22 C_y
    assert np.allclose(th[:, 6], 1.22 * th[:, 5])  # lobe 2: C_y = 1.22 C_x
    assert np.all(th[:, [4, 8]] >= 1)


def test_rescale_multiplies_the_model():
    rng = np.random.default_rng(2)
    views = directions.table_directions(9)
    a, lz = lafortune.lobe_inputs(frames_from_normals(np.array([[0.0, 0.2, 1.0]])), views, views)
    th = _lobes(rng, 1, 2)
    s = np.array([[0.7, 1.3, 2.0]])
    assert np.allclose(lafortune.evaluate(lafortune.rescale(th, s), a, lz),
                       s[..., None] * lafortune.evaluate(th, a, lz), rtol=1e-4, atol=1e-7)


def test_frames_are_orthonormal_with_the_tangent_in_the_xz_plane():
    rng = np.random.default_rng(4)
    n = rng.normal(0, 0.5, (50, 3)) + [0, 0, 1]
    n = np.concatenate([n, [[0, 0, 1], [0, 1, 0], [0, 0, 0]]])
    f = frames_from_normals(n).astype(np.float64)
    assert np.allclose(np.einsum("pij,pkj->pik", f, f), np.eye(3), atol=1e-5)
    assert np.allclose(np.linalg.det(f), 1.0, atol=1e-5)
    assert np.allclose(f[:50, 0, 1], 0.0, atol=1e-6)  # tangent in the x–z plane
    assert np.allclose(f[:50, 2], n[:50] / np.linalg.norm(n[:50], axis=1, keepdims=True), atol=1e-6)
    assert np.allclose(f[50], np.eye(3)) and np.allclose(f[52], np.eye(3))  # flat and empty: the tile frame


def test_eq_8_4_is_the_least_squares_factor():
    rng = np.random.default_rng(5)
    f = rng.uniform(0.1, 1, (2, 3, 4 * 5))
    d = rng.uniform(0.1, 1, (2, 3, 4 * 5))
    t = table.fit_table(f, d, np.ones((2, 3, 4)), 5)
    ff, dd = f.reshape(2, 3, 4, 5), d.reshape(2, 3, 4, 5)
    for c in (t[0, 1, 2] * 1.01, t[0, 1, 2] * 0.99):
        assert np.sum((c * ff[0, 1, 2] - dd[0, 1, 2]) ** 2) > np.sum((t[0, 1, 2] * ff[0, 1, 2] - dd[0, 1, 2]) ** 2)
    assert t[0, 1, 2] == pytest.approx(ff[0, 1, 2] @ dd[0, 1, 2] / (ff[0, 1, 2] @ ff[0, 1, 2]), rel=1e-5)


# ------------------------------------------------------------------ fit
@pytest.mark.parametrize("n_lobes", [1, 2])
def test_synthetic_parameters_and_table_are_recovered_within_one_percent(n_lobes):
    rad, alpha, normals, views, lights, theta, t = _synthetic(n_lobes)
    s = FitSettings(lobes=n_lobes, threshold=1e-6, max_alternations=300, max_iter=100, tol=1e-10, lm_samples=None)
    pf = fit_points(rad, alpha, normals, views, lights, s)
    assert np.abs(pf.theta - theta).max() <= 0.01 * np.abs(theta).max()
    assert np.all(np.abs(pf.theta - theta) <= 0.01 * np.abs(theta) + 1e-4)
    assert np.all(np.abs(pf.table[..., :3].transpose(0, 2, 1) - t) <= 0.01 * t)
    assert np.array_equal(pf.table[..., 3], alpha)  # alpha is the coverage, not fitted
    assert np.abs(pf.model - rad).max() <= 0.01 * rad.max()


def test_points_are_fitted_independently_in_one_batch():
    rad, alpha, normals, views, lights, _, _ = _synthetic(1, p=4, seed=7)
    s = FitSettings(lobes=1, threshold=0.05, threads=1)
    together = fit_points(rad, alpha, normals, views, lights, s)
    for i in (0, 3):
        alone = fit_points(rad[i:i + 1], alpha[i:i + 1], normals[i:i + 1], views, lights, s)
        if alone.alternations == together.alternations:
            assert np.allclose(alone.theta[0], together.theta[i], rtol=1e-5, atol=1e-7)
        assert np.abs(alone.model[0] - together.model[i]).max() <= 0.02 * rad[i].max()


def test_lm_lowers_the_cost_of_every_problem_and_stops_on_its_own():
    rad, alpha, normals, views, lights, _, _ = _synthetic(2, p=3, seed=8)
    a, lz = lafortune.lobe_inputs(frames_from_normals(normals), lights, views)
    data = (rad * lights[:, 2][None, None, :, None]).transpose(0, 3, 1, 2).reshape(3, 3, -1)
    th0 = lafortune.initial(np.full((3, 3), 0.1), 2)
    ones = np.ones_like(data)
    start = np.sum((lafortune.evaluate(th0, a, lz) - data) ** 2, axis=-1)
    res = lm.fit_lobes(th0, ones, a, lz, data, max_iter=40, tol=1e-6)
    assert np.all(res.cost <= start) and np.all(res.cost < 0.5 * start)
    assert np.all(res.iterations >= 1) and np.all(res.iterations <= 40)


def test_an_entry_with_no_coverage_gets_zeros_not_nan():
    rad, alpha, normals, views, lights, _, _ = _synthetic(2, p=3)
    rad[1] = 0
    alpha[1] = 0
    normals[1] = 0
    pf = fit_points(rad, alpha, normals, views, lights, FitSettings(lobes=2))
    assert pf.empty.tolist() == [False, True, False]
    assert np.all(np.isfinite(pf.theta)) and np.all(np.isfinite(pf.table))
    assert np.all(pf.theta[1][:, [0, 1, 2, 3, 5, 6, 7]] == 0) and np.all(pf.theta[1][:, [4, 8]] == 1)
    assert np.all(pf.table[1] == 0) and np.all(pf.model[1] == 0)
    # Covered but black (a yarn in full shadow): finite, and the model stays near 0.
    rad[2] = 0
    black = fit_points(rad, alpha, normals, views, lights, FitSettings(lobes=2))
    assert not black.empty[2] and np.all(np.isfinite(black.theta[2])) and np.all(np.isfinite(black.table[2]))
    assert np.abs(black.model[2]).max() < 1e-3


def test_without_the_table_only_the_lobes_are_fitted():
    rad, alpha, normals, views, lights, _, _ = _synthetic(1, p=2)
    with_t = fit_points(rad, alpha, normals, views, lights, FitSettings(lobes=1))
    without = fit_points(rad, alpha, normals, views, lights, FitSettings(lobes=1, use_table=False))
    assert without.alternations == 1 and np.all(without.table[..., :3] == 1)
    assert np.sum((with_t.model - rad) ** 2) < 0.5 * np.sum((without.model - rad) ** 2)


def test_lm_subset_uses_every_light_and_view():
    sub = lm_subset(64, 64, 1024)
    assert len(sub) == 1024
    j, i = np.divmod(sub, 64)
    assert set(j) == set(range(64)) and set(i) == set(range(64))
    assert np.array_equal(lm_subset(32, 32, 1024), np.arange(1024))


def test_settings_refuse_bad_values():
    for bad in (dict(lobes=3), dict(threshold=0), dict(threshold=float("nan")), dict(max_iter=0)):
        with pytest.raises(InputError):
            FitSettings(**bad)
    for r in (0, 3, 12, 2.0):
        with pytest.raises(InputError, match="power of two"):
            level_count(r)
    assert level_count(32) == 6 and level_count(1) == 1


# ------------------------------------------------------------------ levels
def _uniform_acquisition(r=8, n_dir=12, seed=9):
    """An acquisition of R² points that all have the same (known) BRDF and T, flat frames."""
    rad, alpha, normals, views, lights, theta, t = _synthetic(1, p=1, n_dir=n_dir, seed=seed)
    normals = np.zeros((r, r, 3))
    normals[..., 2] = 1
    a, lz = lafortune.lobe_inputs(frames_from_normals(normals[:1, :1].reshape(1, 3)), lights, views)
    m = np.repeat(t, n_dir, -1) * lafortune.evaluate(theta, a, lz)
    one = (m.reshape(1, 3, n_dir, n_dir).transpose(0, 2, 3, 1) / lights[:, 2][None, None, :, None])[0]
    rng = np.random.default_rng(seed)
    scale = rng.uniform(0.5, 1.5, (r, r, 1, 1, 1))  # points differ in brightness
    return Acquisition(radiance=(one[None, None] * scale).astype(np.float32),
                       alpha=np.broadcast_to(alpha[0], (r, r, n_dir)).copy(), normal_sum=normals,
                       views=views, lights=lights, period=np.array([1.0, 1.0]))


def test_mip_levels_count_and_box_filtering():
    acq = _uniform_acquisition(r=8)
    sv = fit_svbrdf(acq, FitSettings(lobes=1))
    assert [lv.resolution for lv in sv.levels] == [8, 4, 2, 1] and sv.entries == 85
    g = levels.group(acq.radiance)
    assert np.allclose(g[1, 2], acq.radiance[2:4, 4:6].mean(axis=(0, 1)), rtol=1e-6)
    assert np.allclose(levels.group(acq.normal_sum, reduce="sum")[0, 0], acq.normal_sum[:2, :2].sum(axis=(0, 1)))
    assert len(list(levels.pyramid(np.zeros((32, 32))))) == 6
    assert sum(4 ** k for k in range(6)) == 1365


def test_level_k_matches_the_samples_box_filtered_over_its_group():
    acq = _uniform_acquisition(r=4)
    sv = fit_svbrdf(acq, FitSettings(lobes=1, threshold=1e-4, tol=1e-8, max_iter=60))
    views, lights = acq.views, acq.lights
    for k, lv in enumerate(sv.levels):
        r = lv.resolution
        box = acq.radiance.reshape(r, 4 // r, r, 4 // r, *acq.radiance.shape[2:]).mean(axis=(1, 3))
        ij = np.stack(np.meshgrid(np.arange(r), np.arange(r), indexing="ij"), -1).reshape(-1, 2)
        uv = (ij[:, ::-1] + 0.5) / r
        for j in (0, 5, 11):
            got = evaluate(sv, uv[:, None, :], lights[None, :, :], views[j], level=k)  # (R²,L,4)
            want = box[ij[:, 0], ij[:, 1], j]  # (R²,L,3)
            assert np.abs(got[..., :3] - want).max() <= 0.01 * want.max(), (k, j)
            assert np.allclose(got[..., 3], acq.alpha[0, 0, j], atol=1e-6)
        assert lv.stats.rmse_fit < 0.01


def test_statistics_include_the_spread_inside_a_group():
    acq = _uniform_acquisition(r=4)
    sv = fit_svbrdf(acq, FitSettings(lobes=1))
    lv0, lv2 = sv.levels[0], sv.levels[2]
    assert lv0.stats.rmse == pytest.approx(lv0.stats.rmse_fit)
    # The 1×1 entry cannot follow the brightness of its 16 points: its RMSE against them is the spread.
    cl = acq.lights[:, 2][None, None, None, :, None]
    x = acq.radiance * cl
    spread = np.sqrt(np.mean((x - x.mean(axis=(0, 1), keepdims=True)) ** 2)) / x.mean()
    assert lv2.stats.rmse >= spread * 0.99
    assert lv2.stats.rmse == pytest.approx(np.hypot(spread, lv2.stats.rmse_fit), rel=0.02)


def test_albedo_of_a_lambertian_entry_is_its_albedo():
    lights = directions.table_directions(64)
    model = np.full((1, 3, 64, 3), 0.5 / np.pi)
    assert np.allclose(albedo(model, lights), 0.5, rtol=2e-3)


# ------------------------------------------------------------------ evaluate
def test_evaluate_interpolates_the_table_continuously_between_views():
    acq = _uniform_acquisition(r=2, n_dir=16)
    sv = fit_svbrdf(acq, FitSettings(lobes=1))
    l = np.array([0.3, 0.1, 0.95])
    a = np.radians(np.linspace(10, 60, 200))
    vs = np.stack([np.sin(a), np.zeros_like(a), np.cos(a)], -1)
    out = evaluate(sv, np.full((200, 2), 0.3), l, vs)
    assert np.all(np.isfinite(out)) and np.all(out >= 0)
    assert np.abs(np.diff(out[:, 0])).max() < 0.05 * out[:, 0].max()  # no popping
    # Below the horizon nothing; a fractional level blends two levels.
    assert np.all(evaluate(sv, [0.3, 0.3], [0.1, 0, -1], [0, 0, 1]) == 0)
    e0, e1 = evaluate(sv, [0.3, 0.3], l, vs[50], level=0), evaluate(sv, [0.3, 0.3], l, vs[50], level=1)
    assert np.allclose(evaluate(sv, [0.3, 0.3], l, vs[50], level=0.25), 0.75 * e0 + 0.25 * e1, atol=1e-6)
    lin = evaluate(sv, [[0.25, 0.25], [0.5, 0.5]], l, vs[50], interpolation="linear")
    assert np.allclose(lin[0], evaluate(sv, [0.25, 0.25], l, vs[50]), atol=1e-6)  # at an entry's centre
    with pytest.raises(InputError):
        evaluate(sv, [np.nan, 0], l, vs[0])
    with pytest.raises(InputError):
        evaluate(sv, [0, 0], [0, 0, 0], vs[0])


def test_svbrdf_checks_its_arrays():
    acq = _uniform_acquisition(r=2, n_dir=8)
    sv = fit_svbrdf(acq, FitSettings(lobes=1))
    lv = sv.levels[0]
    with pytest.raises(InputError):
        type(lv)(rho=lv.rho, lobes=lv.lobes, frames=lv.frames, table=lv.table[:, :, :3], views=lv.views)
    bad = lv.rho.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        type(lv)(rho=bad, lobes=lv.lobes, frames=lv.frames, table=lv.table, views=lv.views)
    with pytest.raises(InputError):
        SVBRDF(levels=(sv.levels[1], sv.levels[0]), lights=sv.lights)

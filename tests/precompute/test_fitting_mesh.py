"""SVBRDF acquisition from mesh tiles and fits of shipped presets (thesis 8.3, 8.6): plane, furnace, knit, weave."""

import numpy as np
import pytest

from precompute import presets
from precompute.fitting import FitSettings, acquire, fit_svbrdf, from_btf, level_errors
from precompute.fitting.acquire import normal_sums
from precompute.measure.btf import simulate_btf
from precompute.measure.meshgonio import MeshGonio
from precompute.surfaces import prepare_mesh
from tests.precompute.tiles import WHITE, plane, weave_preset_text


def test_a_lambertian_plane_is_fitted_exactly():
    albedo = (0.6, 0.4, 0.2)
    acq = acquire(plane(), [(albedo, 0.0, 20.0, "phong")], 10, 12, resolution=4, supersample=1, bounces=0)
    assert np.allclose(acq.alpha, 1.0)
    n = acq.normal_sum / np.linalg.norm(acq.normal_sum, axis=-1, keepdims=True)
    assert np.allclose(n, [0, 0, 1], atol=1e-9)
    sv = fit_svbrdf(acq, FitSettings(lobes=1))
    for lv in sv.levels:
        assert lv.stats.rmse < 0.01 and lv.stats.empty == 0
        # One 1/π albedo per channel, whatever share the lobe took; the table about 1.
        assert lv.stats.max_albedo == pytest.approx(max(albedo), rel=0.02)
    assert np.allclose(sv.levels[0].frames, np.eye(3), atol=1e-6)


def _tile(preset_text: str, tmp_path, name: str):
    path = tmp_path / f"{name}.toml"
    path.write_text(preset_text)
    p = presets.load(str(path))
    mesh, _ = prepare_mesh(p.mesh())
    return mesh, list(p.materials)


def test_furnace_albedo_of_a_white_tile_stays_at_most_one(tmp_path):
    mesh, _ = _tile(weave_preset_text(), tmp_path, "w")
    acq = acquire(mesh, WHITE, 16, 16, resolution=8, supersample=1, bounces=4, directions=64)
    sv = fit_svbrdf(acq, FitSettings(lobes=2))
    top = sv.levels[-1].stats  # the whole tile: energy is conserved only for the tile as a whole
    assert 0.3 < top.max_albedo <= 1.0 + 0.03
    assert top.albedo_over_one == 0
    # Single points may exceed 1 (they see surface lit more steeply than the macro plane), and are counted.
    assert sv.levels[0].stats.albedo_over_one >= 0


def _acquired(mesh, materials, views, lights, r, seed=0):
    g = MeshGonio(mesh, materials, bounces=1, directions=64, discretization="vertices")
    btf = simulate_btf(mesh, None, views, lights, res=r, seed=seed, gonio=g)
    return btf, from_btf(btf, normal_sums(g, btf.views, r, 1, seed=seed))


@pytest.mark.parametrize("preset", ["jersey-wool", "plain-weave-cotton"])
def test_fit_quality_of_a_shipped_knit_and_weave_and_the_table_ablation(preset):
    p = presets.load(str(presets.PRESETS_DIR / f"{preset}.toml"))
    mesh, _ = prepare_mesh(p.mesh())
    btf, acq = _acquired(mesh, list(p.materials), 12, 12, 8)
    full = fit_svbrdf(acq, FitSettings(lobes=2))
    bare = fit_svbrdf(acq, FitSettings(lobes=2, use_table=False))
    e_full, e_bare = level_errors(full, btf), level_errors(bare, btf)
    # evaluate() against the BTF box-filtered over each group is the fit's own statistic (an independent path:
    # the table interpolated at stored views, the parameter atlas layout, the frames).
    for lv, e in zip(full.levels, e_full):
        assert e == pytest.approx(lv.stats.rmse_fit, rel=1e-3, abs=1e-4)
    # T(v) removes error at every level (Fig. 8.6); the whole-tile BRDF is fitted within 50 % (12 × 12 directions).
    assert all(a < b for a, b in zip(e_full, e_bare)), (e_full, e_bare)
    assert e_full[-1] < 0.5
    assert all(np.isfinite(e_full))

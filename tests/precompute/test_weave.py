"""Woven tiles: one repeat, periodic yarns, crimp following the pattern, no interpenetration."""

from __future__ import annotations

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.geometry.checks import is_watertight_modulo_period, periodicity_error, yarn_separation
from precompute.geometry.patterns import pattern_from_spec
from precompute.geometry.tile import ClothTile
from precompute.geometry.weave import WeaveSpec, build_weave
from precompute.geometry.bezier import bezier_eval, polyline_curve
from precompute.geometry.tube import cloth_mesh
from precompute.geometry.yarn import YarnSpec

PATTERNS = ["plain", "twill 2/1", "satin 5", "basket 2", [[1, 1, 0], [0, 1, 1]]]


def crossing_z(curve, k):
    """z of a weave yarn at its k-th crossing (the start of Bézier segment k)."""
    return float(curve.control[k, 0, 2])


@pytest.mark.parametrize("pattern", PATTERNS)
def test_one_repeat_periodic_yarns(pattern):
    spec = WeaveSpec(pattern=pattern, warp_spacing=1.2, weft_spacing=0.8, warp_radius=0.22, weft_radius=0.18)
    tile = build_weave(spec)
    pat = pattern_from_spec(pattern) if isinstance(pattern, str) else np.array(pattern)
    R, C = pat.shape
    assert np.allclose(tile.period, (C * 1.2, R * 0.8))
    assert len(tile.yarns) == R + C and len({y.yarn for y in tile.yarns}) == R + C
    assert len(tile.strands) == R + C
    warps, wefts = tile.yarns[:C], tile.yarns[C:]
    for c, y in enumerate(warps):
        assert np.allclose(y.shift, (0, R * 0.8, 0)) and np.allclose(y.control[:, :, 0], (c + 0.5) * 1.2)
    for r, y in enumerate(wefts):
        assert np.allclose(y.shift, (C * 1.2, 0, 0)) and np.allclose(y.control[:, :, 1], (r + 0.5) * 0.8)
    assert periodicity_error(tile) < 1e-12
    # At every crossing the yarn the pattern puts on top is on top, by r_warp + r_weft (+ clearance).
    D = (0.22 + 0.18) * (1 + spec.clearance)
    for r in range(R):
        for c in range(C):
            dz = crossing_z(warps[c], r) - crossing_z(wefts[r], c)
            assert dz == pytest.approx(D if pat[r, c] == 1 else -D)
    assert yarn_separation(tile) >= -1e-6 * tile.period.max()


@pytest.mark.slow
def test_separation_independent_check():
    """Dense brute-force distances between every warp and weft centreline (and periodic copies)."""
    spec = WeaveSpec(pattern="twill 2/2", crimp=0.4)
    tile = build_weave(spec)
    t = np.linspace(0, 1, 200)
    pts = [bezier_eval(y.control, t)[0].reshape(-1, 3) for y in tile.yarns]
    px, py = tile.period
    best = np.inf
    for a in range(4):
        for b in range(4, 8):
            for i in (-1, 0, 1):
                for j in (-1, 0, 1):
                    q = pts[b] + np.array([i * px, j * py, 0])
                    d = np.linalg.norm(pts[a][:, None] - q[None], axis=2).min()
                    best = min(best, d - tile.yarns[a].radius - tile.yarns[b].radius)
    assert best >= -1e-6
    assert yarn_separation(tile) == pytest.approx(best, abs=1e-3)


def test_crimp_moves_the_bending():
    flat_warp = build_weave(WeaveSpec(pattern="plain", crimp=0.0, warp_radius=0.2, weft_radius=0.2))
    assert np.ptp(flat_warp.yarns[0].control[:, :, 2]) == 0
    assert np.ptp(flat_warp.yarns[2].control[:, :, 2]) > 0
    flat_weft = build_weave(WeaveSpec(pattern="plain", crimp=1.0, warp_radius=0.2, weft_radius=0.2))
    assert np.ptp(flat_weft.yarns[2].control[:, :, 2]) == 0


def test_materials_cycle_and_fibres():
    spec = WeaveSpec(pattern="twill 2/2", warp_materials=(0, 2), weft_materials=[1, 1, 3])
    tile = build_weave(spec, YarnSpec(plies=2, fibres_per_ply=3, ply_twist=0.5))
    assert [int(y.materials[0]) for y in tile.yarns[:4]] == [0, 2, 0, 2]
    assert [int(y.materials[0]) for y in tile.yarns[4:]] == [1, 1, 3, 1]
    assert len(tile.strands) == 8 * 6
    assert {s.material for s in tile.strands if s.yarn == 1} == {2}
    assert len(tile.material_names) == 4
    m = cloth_mesh(tile, sides=6)
    assert is_watertight_modulo_period(m)
    assert periodicity_error(m) < 1e-6 * tile.period.max()
    with pytest.raises(InputError, match="warp_materials"):
        WeaveSpec(warp_materials=(0, -1))
    with pytest.raises(InputError, match="weft_materials"):
        WeaveSpec(weft_materials=())


def test_rejects_too_thick_yarns():
    with pytest.raises(InputError, match="do not fit"):
        WeaveSpec(warp_radius=0.6, warp_spacing=1.0)
    with pytest.raises(InputError, match="interpenetrate"):
        build_weave(WeaveSpec(pattern="plain", warp_radius=0.45, weft_radius=0.45, crimp=0.5))
    with pytest.raises(InputError, match="did you mean 'twill'"):
        WeaveSpec(pattern="twil 2/2")
    out, problems = WeaveSpec.problems({"warp_radius": -1, "crimp": 2, "weft_materials": ["a"], "colour": 1})
    assert len(problems) == 4


def test_yarn_separation_reference_configurations():
    a = polyline_curve(np.array([[0, 0.5, 0.0], [1, 0.5, 0.0]]), 0.1, 0, 0, shift=(2, 0, 0))
    b = polyline_curve(np.array([[0.5, 0, 0.0], [0.5, 1, 0.0]]), 0.15, 1, 0, shift=(0, 2, 0))
    crossing = ClothTile("weave", (2, 2), [a, b], ())
    assert yarn_separation(crossing) == pytest.approx(-0.25, abs=1e-9)
    # Parallel yarns 0.7 apart (and their copies 2 - 0.7 = 1.3 away).
    c = polyline_curve(np.array([[0, 1.2, 0.0], [1, 1.2, 0.0]]), 0.2, 1, 0, shift=(2, 0, 0))
    parallel = ClothTile("weave", (2, 2), [a, c], ())
    assert yarn_separation(parallel) == pytest.approx(0.7 - 0.3, abs=1e-9)
    # A lone yarn against its own copy one period across.
    lone = ClothTile("weave", (2, 0.5), [a], ())
    assert yarn_separation(lone) == pytest.approx(0.5 - 0.2, abs=1e-9)

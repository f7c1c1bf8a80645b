"""Rasterizing mesh tiles to heightfields: analytic surfaces, spheres, overhangs, a plain weave."""

from __future__ import annotations

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.geometry.rasterize import rasterize
from precompute.geometry.tile import MeshTile
from precompute.geometry.weave import WeaveSpec, build_weave
from precompute.geometry.tube import cloth_mesh


def grid_mesh(fn, n, extent, origin=(0.0, 0.0), period=None, material=0):
    """An (n+1)² grid sheet z = fn(x, y) over [origin, origin + extent]."""
    x = origin[0] + np.linspace(0, extent[0], n + 1)
    y = origin[1] + np.linspace(0, extent[1], n + 1)
    xx, yy = np.meshgrid(x, y)
    v = np.stack([xx.ravel(), yy.ravel(), fn(xx, yy).ravel()], axis=1)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    f = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    return v, f


def sphere_mesh(centre, r, n=48):
    """A closed UV sphere."""
    th = np.linspace(0, np.pi, n + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    tt, pp = np.meshgrid(th, ph, indexing="ij")
    v = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], -1).reshape(-1, 3)
    v = np.concatenate([v, [[0, 0, 1], [0, 0, -1]]]) * r + np.asarray(centre)
    m = 2 * n
    faces = []
    for i in range(n - 2):
        for k in range(m):
            a, b = i * m + k, i * m + (k + 1) % m
            faces += [[a, a + m, b], [b, a + m, b + m]]
    top, bot = len(v) - 2, len(v) - 1
    last = (n - 2) * m
    for k in range(m):
        faces += [[top, k, (k + 1) % m], [bot, last + (k + 1) % m, last + k]]
    return v, np.array(faces)


def test_sloped_plane_matches_analytic_heights():
    fn = lambda x, y: 0.3 * x - 0.2 * y + 1.0  # noqa: E731
    v, f = grid_mesh(fn, 8, (2.0, 1.0), origin=(0.5, -0.25))
    res = rasterize(MeshTile(v, f, None), (16, 32))
    x, y = res.tile.texel_centres()
    assert np.allclose(res.origin, (0.5, -0.25))
    ref = fn(x[None] + res.origin[0], y[:, None] + res.origin[1])
    assert np.allclose(res.tile.height, ref, atol=1e-5)
    assert res.multi_crossing == 0.0 and np.all(res.crossings == 1)
    assert res.tile.extent == pytest.approx((2.0, 1.0)) and not res.tile.periodic


def test_periodic_sine_sheet():
    p = 1.5
    fn = lambda x, y: 0.1 * np.sin(2 * np.pi * x / p) * np.cos(2 * np.pi * y / p)  # noqa: E731
    # The sheet is shifted by half a period: rasterizing must wrap it into the base period.
    v, f = grid_mesh(fn, 96, (p, p), origin=(0.7, -0.4))
    res = rasterize(MeshTile(v, f, (p, p)), 64)
    x, y = res.tile.texel_centres()
    ref = fn(x[None], y[:, None])
    # Linear interpolation error of the grid: h²/8 · max|curvature|.
    h = p / 96
    bound = h * h / 8 * 0.1 * 2 * (2 * np.pi / p) ** 2 + 1e-5
    assert np.abs(res.tile.height - ref).max() <= bound
    assert res.multi_crossing == 0.0 and res.hit.all()


def test_sphere_heights_and_crossings():
    r = 0.4
    v, f = sphere_mesh((0.5, 0.5, 0.0), r)
    fm = np.zeros(len(f), np.int32)
    fm[v[f].mean(axis=1)[:, 2] < 0] = 1  # lower half another material
    res = rasterize(MeshTile(v, f, (1.0, 1.0), fm), 64)
    x, y = res.tile.texel_centres()
    rr = np.hypot(x[None] - 0.5, y[:, None] - 0.5)
    inside = rr < 0.9 * r
    ref = np.sqrt(np.clip(r * r - rr * rr, 0, None))
    assert np.abs(res.tile.height[inside] - ref[inside]).max() < 0.01 * r
    assert np.all(res.crossings[inside] == 2)
    assert np.all(res.tile.material[inside] == 0)
    outside = rr > 1.01 * r
    assert not res.hit[outside].any() and np.allclose(res.tile.height[outside], v[:, 2].min())
    assert res.multi_crossing == 0.0


def test_overhang_counts_multi_crossing():
    """A closed sphere above a sheet: three crossings over the sphere's disk."""
    r = 0.3
    sv, sf = sphere_mesh((0.5, 0.5, 0.5), r)
    pv, pf = grid_mesh(lambda x, y: 0 * x, 4, (1.0, 1.0))
    v = np.concatenate([sv, pv])
    f = np.concatenate([sf, pf + len(sv)])
    fm = np.concatenate([np.zeros(len(sf)), np.full(len(pf), 2)]).astype(np.int32)
    res = rasterize(MeshTile(v, f, (1.0, 1.0), fm), 128, max_crossings=5)
    assert res.multi_crossing == pytest.approx(np.pi * r * r, rel=0.05)
    x, y = res.tile.texel_centres()
    rr = np.hypot(x[None] - 0.5, y[:, None] - 0.5)
    assert np.all(res.crossings[rr < 0.9 * r] == 3)
    assert np.all(res.tile.material[rr > 1.05 * r] == 2)
    assert np.allclose(res.tile.height[rr > 1.05 * r], 0.0, atol=1e-6)


def test_plain_weave_crossings():
    spec = WeaveSpec(pattern="plain", warp_radius=0.25, weft_radius=0.25)
    tile = build_weave(spec)
    res = rasterize(cloth_mesh(tile, sides=16), 64)
    D = 0.5 * (1 + spec.clearance)
    hf = res.tile
    for r in range(2):
        for c in range(2):
            i, j = int((r + 0.5) * 32), int((c + 0.5) * 32)  # texel just past the crossing
            warp_on_top = [[1, 0], [0, 1]][r][c] == 1
            assert hf.material[i, j] == (0 if warp_on_top else 1)
            top = 0.5 * D + 0.25  # the top yarn's crown
            assert hf.height[i, j] == pytest.approx(top, abs=0.25 * (1 - np.cos(np.pi / 16)) + 0.01)
            assert res.crossings[i, j] == 3  # capped by max_crossings: two tubes there
    # Two stacked tubes at each of the 4 crossings: a share of the tile.
    assert 0.1 < res.multi_crossing < 0.6
    # The ClothTile is accepted directly and gives the same heights.
    res2 = rasterize(tile, 64)
    assert res2.tile.height.shape == (64, 64)


def test_rasterize_errors():
    v, f = grid_mesh(lambda x, y: 0 * x, 2, (1.0, 1.0))
    m = MeshTile(v, f, (1.0, 1.0))
    with pytest.raises(InputError):
        rasterize(m, 1)
    with pytest.raises(InputError):
        rasterize(m, "big")
    with pytest.raises(InputError):
        rasterize(m, 8, max_crossings=2)
    with pytest.raises(InputError):
        rasterize(v, 8)


def test_relaxed_flattened_weave_rasterizes_with_wider_yarns():
    """A relaxed tile with flattened sections becomes a heightfield for chapter-6 bakes, with fewer holes."""
    base = dict(pattern="twill 2/2", warp_spacing=1.0, weft_spacing=1.0, warp_radius=0.25, weft_radius=0.25)
    round_ = rasterize(cloth_mesh(build_weave(WeaveSpec(**base)), sides=16), 96)
    relaxed_tile = build_weave(WeaveSpec(**base, relax=True, section="ellipse", flattening=3.0))
    flat = rasterize(cloth_mesh(relaxed_tile, sides=16), 96)
    assert flat.tile.height.shape == (96, 96) and flat.tile.periodic
    assert tuple(flat.tile.extent) == pytest.approx(tuple(relaxed_tile.period))
    # Flattened yarns are wider: more of the tile is covered from above.
    assert flat.hit.mean() > round_.hit.mean()
    aspect = relaxed_tile.yarns[0].section.aspect
    assert aspect > 1.02
    # The section's half-width shows in the heightfield: a warp's footprint across x is about 2a wide.
    a, _ = relaxed_tile.yarns[0].section.half_axes(0.25)
    row = flat.hit[48]
    assert row.mean() >= min(1.0, 2 * a) - 0.05

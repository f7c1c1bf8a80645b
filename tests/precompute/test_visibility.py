"""Visibility textures S_i: flat planes, periodic re-entry, exact V-groove shadows."""

import numpy as np
import pytest

from precompute import directions, visibility
from precompute.visibility import trace
from precompute.visibility.shadows import ellipses as shadows
from precompute.core.errors import InputError
from precompute.core.raycast import TileScene


def grid(n, m=None):
    m = m or n
    x = (np.arange(m) + 0.5) / m
    y = (np.arange(n) + 0.5) / n
    return np.meshgrid(x, y)


def test_flat_plane_every_upward_ray_escapes():
    d = directions.sphere(64)
    for periodic in (True, False):
        vis = visibility.heightfield(np.zeros((8, 8)), (1.0, 1.0), d, periodic=periodic)
        up = d.vectors[:, 2] > 0
        assert vis.escaped[up].all()
        assert np.isnan(vis.hit_uv[up]).all()
        # Below the surface every ray is blocked, at the texel itself.
        assert not vis.escaped[~up].any()
        assert np.allclose(vis.hit_uv[~up], visibility.texel_uv(8, 8)[None], atol=1e-6)
        assert np.allclose(vis.normals, (0, 0, 1))


def test_shapes_and_dtypes_of_the_public_api():
    x, y = grid(6, 10)
    vis = visibility.heightfield(0.05 * np.sin(2 * np.pi * x), (2.0, 1.0), directions.hemisphere(16))
    assert vis.hit_uv.shape == (16, 6, 10, 2) and vis.hit_uv.dtype == np.float32
    assert vis.escaped.shape == (16, 6, 10) and vis.escaped.dtype == bool
    assert vis.directions.shape == (16, 3)
    assert vis.normals.shape == (6, 10, 3)
    assert np.allclose(np.linalg.norm(vis.normals, axis=-1), 1, atol=1e-6)
    hit = ~vis.escaped
    assert np.all((vis.hit_uv[hit] >= 0) & (vis.hit_uv[hit] < 1))


def wall_tile(n=64, lo=0.1, hi=0.2, height=0.5):
    """A wall (ridge) along y occupying u in [lo, hi]."""
    x, _ = grid(n)
    return np.where((x > lo) & (x < hi), height, 0.0)


def test_periodic_bump_is_hit_across_the_tile_edge():
    n = 64
    h = wall_tile(n)
    elev = np.radians(8.0)
    d = np.array([[np.cos(elev), 0.0, np.sin(elev)]])
    per = visibility.heightfield(h, (1.0, 1.0), d, periodic=True)
    iso = visibility.heightfield(h, (1.0, 1.0), d, periodic=False)
    x, _ = grid(n)
    start = (x[0] > 0.75) & (x[0] < 0.95)  # right of the wall, heading +x across the edge
    cols = np.nonzero(start)[0]
    # Periodic: the ray leaves through x = 1 and meets the wall's rising flank
    # in the next period, between the last floor texel and the first wall texel.
    assert not per.escaped[0][:, cols].any()
    u = per.hit_uv[0][:, cols, 0]
    dx = 1.0 / n
    assert np.all((u > 0.1 - dx) & (u < 0.1 + 2 * dx))
    # The same tile, not periodic: nothing there to hit.
    assert iso.escaped[0][:, cols].all()


def test_periodic_tracing_matches_a_brute_force_replicated_mesh():
    """Re-entry against another implementation: a 9×9 copy of the tile, no wrapping."""
    n = 32
    x, y = grid(n)
    h = 0.25 * np.sin(2 * np.pi * x) * np.cos(2 * np.pi * y) + 0.1 * np.sin(6 * np.pi * y)
    ext = np.array([1.0, 0.8])
    d = directions.sphere(96)
    vis = visibility.heightfield(h, ext, d, periodic=True)
    verts, faces = visibility.heightfield_mesh(h, ext, periodic=True)
    k = 4
    vs, fs = [], []
    for b in range(-k, k + 1):
        for a in range(-k, k + 1):
            fs.append(faces + len(vs) * len(verts))
            vs.append(verts + [a * ext[0], b * ext[1], 0.0])
    big = TileScene(np.concatenate(vs), np.concatenate(fs), period=None)
    o = visibility.ray_origins(h, ext, vis.normals.astype(float)).reshape(-1, 3)
    rng = np.random.default_rng(3)
    checked = 0
    agree = 0
    for i in rng.choice(len(d), 24, replace=False):
        dd = np.broadcast_to(d.vectors[i], o.shape)
        up = (vis.normals.reshape(-1, 3) @ d.vectors[i]) > 0
        ref = big.trace(o[up], dd[up])
        # Only rays that left the 9×9 block's interior can differ; skip those.
        inside = np.isfinite(ref.distance) & (ref.distance < 3.5 * ext.min() / max(1e-3, np.hypot(*d.vectors[i, :2])))
        got_esc = vis.escaped[i].reshape(-1)[up]
        got_uv = vis.hit_uv[i].reshape(-1, 2)[up]
        sel = inside | ref.hit
        checked += sel.sum()
        same = got_esc[sel] == ref.escaped[sel]
        agree += same.sum()
        both = sel & ref.hit & ~got_esc
        ref_uv = np.mod(ref.position[both, :2] / ext, 1.0)
        duv = np.abs(got_uv[both] - ref_uv)
        duv = np.minimum(duv, 1 - duv)  # wrap-around distance
        assert np.all(duv < 1e-4)
    assert checked > 10000
    assert agree / checked > 0.999


@pytest.mark.parametrize("elev_deg", [20.0, 30.0, 40.0])
def test_v_groove_shadowed_fraction_matches_geometry(elev_deg):
    """h = s·|x − X/2|: with light in the xz-plane at tan(elev) = t < s, a
    fraction s/(s+t) of the tile is shadowed (all of the far flank, and
    (s−t)/(s+t) of the near one)."""
    cols, rows = 512, 4
    s = 1.0
    x = (np.arange(cols) + 0.5) / cols
    h = np.tile(s * np.abs(x - 0.5), (rows, 1))
    e = np.radians(elev_deg)
    l = np.array([np.cos(e), 0.0, np.sin(e)])
    t = np.tan(e)
    expected = s / (s + t)
    vis = visibility.heightfield(h, (1.0, 1.0), l[None], periodic=True)
    shadowed = 1.0 - vis.escaped[0].mean()
    assert abs(shadowed - expected) < 3.0 / cols
    # The exact ray-traced shadow gives the same.
    assert abs((1 - shadows.ray_traced(vis, l).mean()) - expected) < 3.0 / cols


@pytest.mark.parametrize(
    "height, extent, message",
    [
        (np.full((4, 4), np.nan), (1, 1), "NaN"),
        (np.array([[0.0, np.inf], [0.0, 0.0]]), (1, 1), "NaN/inf"),
        (np.zeros((4, 4)), (0.0, 1.0), "extent"),
        (np.zeros((4, 4)), (1.0, -2.0), "extent"),
        (np.zeros((1, 4)), (1.0, 1.0), "2×2"),
        (np.zeros(4), (1.0, 1.0), "2D"),
    ],
)
def test_bad_heightfields_are_refused(height, extent, message):
    with pytest.raises(InputError, match=message):
        visibility.heightfield(height, extent, directions.sphere(8))


def test_bad_directions_are_refused():
    with pytest.raises(InputError):
        visibility.heightfield(np.zeros((4, 4)), (1, 1), np.zeros((3, 3)))
    with pytest.raises(InputError):
        visibility.heightfield(np.zeros((4, 4)), (1, 1), np.ones((3, 2)))


def test_single_direction_tracing_agrees_with_per_ray_tracing():
    """The fast path for rays sharing a direction and the general tracer give the same hits."""
    n = 24
    x, y = grid(n)
    h = 0.2 * np.sin(2 * np.pi * x) * np.cos(4 * np.pi * y)
    ext = np.array([1.0, 1.5])
    normals = visibility.heightfield_normals(h, ext)
    o = visibility.ray_origins(h, ext, normals).reshape(-1, 3)
    for periodic in (True, False):
        scene = visibility.heightfield_scene(h, ext, periodic)
        for d in directions.sphere(40).vectors:
            hit, dist, xy = scene.trace_direction(o.astype(np.float32), d)
            ref = scene.trace(o, np.broadcast_to(d, o.shape))
            assert np.array_equal(hit, ref.hit)
            assert np.allclose(dist[hit], ref.distance[ref.hit], rtol=1e-4, atol=1e-5)
            assert np.allclose(xy, ref.position[ref.hit, :2], atol=1e-4)


@pytest.mark.parametrize("periodic", [True, False])
def test_one_trace_records_uv_and_faces_of_the_same_rays(periodic, monkeypatch):
    """Heightfield (uv) and mesh (face) records of trace_visibility see the same hits; tasks do not matter."""
    n = 16
    x, y = grid(n)
    h = 0.2 * np.sin(2 * np.pi * x) * np.cos(4 * np.pi * y)
    ext = np.array([1.0, 1.5])
    normals = visibility.heightfield_normals(h, ext, periodic).reshape(-1, 3)
    o = visibility.ray_origins(h, ext, normals.reshape(n, n, 3)).reshape(-1, 3)
    verts, faces = visibility.heightfield_mesh(h, ext, periodic)
    scene = visibility.heightfield_scene(h, ext, periodic)
    d = directions.sphere(40).vectors
    traced = d @ normals.T > 0
    blocked = np.full((n * n, 2), 7.0, np.float32)
    uv = trace.trace_visibility(scene, o, d, traced, record="uv", extent=ext, wrap=periodic, blocked_uv=blocked)
    monkeypatch.setattr(trace, "RAYS_PER_TASK", 300)  # several directions per task, some alone
    runs = [trace.trace_visibility(scene, o, d, traced, record="face", threads=t) for t in (1, 2)]
    for name in ("escaped", "distance", "face", "barycentric"):
        assert np.array_equal(getattr(runs[0], name), getattr(runs[1], name)), name
    got = runs[0]
    assert np.array_equal(got.escaped, uv.escaped)
    assert not got.escaped[~traced].any() and (got.face[~traced] == -1).all() and (got.distance[~traced] == 0).all()
    assert (uv.hit_uv[~traced] == 7.0).all()
    hit = traced & ~got.escaped
    assert hit.any() and (got.face[hit] >= 0).all()
    # The face record's hit points are the uv record's hit UVs.
    f = faces[got.face[hit]]
    b = got.barycentric[hit].astype(np.float64)
    p = (1 - b[:, :1] - b[:, 1:]) * verts[f[:, 0]] + b[:, :1] * verts[f[:, 1]] + b[:, 1:] * verts[f[:, 2]]
    puv = p[:, :2] / ext
    if periodic:
        puv = np.mod(puv, 1.0)
    diff = np.abs(puv - uv.hit_uv[hit])
    diff = np.minimum(diff, 1.0 - diff) if periodic else diff
    assert diff.max() < 1e-4
    assert np.allclose(got.distance[hit], uv.distance[hit], rtol=1e-4, atol=1e-5)
    with pytest.raises(InputError, match="record"):
        trace.trace_visibility(scene, o, d, traced, record="texels")

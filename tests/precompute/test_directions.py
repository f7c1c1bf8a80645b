"""Direction sets, their spherical triangulation, lookup and fan areas (thesis 6.2.1, 6.3, 6.4).

References are independent of the code under test where possible: brute-force
hulls over all triples, per-face linear solves for barycentrics, Girard's
angle excess for spherical areas, exact z-band/azimuth areas for uniformity.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import pickle
import time

import numpy as np
import pytest

from precompute import directions
from precompute.directions import lookup
from precompute.core.errors import InputError

SETS = [(d, m) for d in ("sphere", "hemisphere") for m in ("fibonacci", "hammersley")]


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_units(n, seed):
    return unit(np.random.default_rng(seed).normal(size=(n, 3)))


def random_rotation(seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def dense(ds, idx, w):
    """(Q, N) interpolation weights per direction, independent of slot order."""
    out = np.zeros((len(idx), len(ds)))
    np.add.at(out, (np.arange(len(idx))[:, None], idx), w)
    return out


def assert_closed_manifold(faces, n):
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    directed = edges[:, 0] * n + edges[:, 1]
    reverse = edges[:, 1] * n + edges[:, 0]
    assert len(np.unique(directed)) == len(directed), "an edge is used twice in the same direction"
    assert np.array_equal(np.sort(directed), np.sort(reverse)), "an edge lacks its opposite face"
    assert np.array_equal(np.unique(faces), np.arange(n)), "a vertex is missing"
    assert len(faces) == 2 * n - 4  # Euler: V - E + F = 2 with E = 3F/2


def face_planes(v, faces):
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    normal = unit(np.cross(b - a, c - a))
    return normal, np.einsum("ij,ij->i", normal, a)


def assert_delaunay(v, faces, tol=1e-10):
    """Hull condition == empty circumcircles: no point above any face's plane; faces point outward."""
    normal, offset = face_planes(v, faces)
    assert offset.min() > 0.0, "a face is not CCW seen from outside"
    assert (v @ normal.T - offset).max() < tol


# ---------------------------------------------------------------- point sets


@pytest.mark.parametrize("domain,method", SETS)
def test_generated_sets_are_unit_counted_and_in_domain(domain, method):
    for n in (3, 4, 5, 17, 128, 1000):
        if domain == "sphere" and n < 4:
            continue
        ds = directions.make(n, domain, method)
        assert len(ds) == n and ds.vectors.shape == (n, 3) and ds.vectors.dtype == np.float64
        assert ds.domain == domain and ds.method == method
        np.testing.assert_allclose(np.linalg.norm(ds.vectors, axis=1), 1.0, atol=1e-15)
        if domain == "hemisphere":
            assert ds.vectors[:, 2].min() > 0.0
        assert np.linalg.norm(ds.vectors[:, None] - ds.vectors[None], axis=2)[np.triu_indices(n, 1)].min() > 1e-3


def test_fibonacci_formula():
    n = 10
    v = directions.sphere(n).vectors
    i = np.arange(n)
    np.testing.assert_allclose(v[:, 2], 1 - (2 * i + 1) / n, atol=1e-15)
    np.testing.assert_allclose(directions.hemisphere(n).vectors[:, 2], 1 - (i + 0.5) / n, atol=1e-15)
    azimuth = np.arctan2(v[:, 1], v[:, 0])
    step = np.angle(np.exp(1j * (azimuth[1:] - azimuth[:-1])))
    np.testing.assert_allclose(np.mod(step, 2 * np.pi), math.pi * (3 - math.sqrt(5)), atol=1e-12)


def test_hammersley_formula():
    n = 8
    v = directions.sphere(n, "hammersley").vectors
    van_der_corput = np.array([0, 4, 2, 6, 1, 5, 3, 7]) / 8.0  # bit-reversed 0..7
    np.testing.assert_allclose(v[:, 2], 1 - 2 * (van_der_corput + 0.5 / n), atol=1e-15)
    azimuth = np.mod(np.arctan2(v[:, 1], v[:, 0]), 2 * np.pi)
    np.testing.assert_allclose(azimuth, 2 * np.pi * (np.arange(n) + 0.5) / n, atol=1e-12)


@pytest.mark.parametrize("method", ["fibonacci", "hammersley"])
def test_sphere_sets_are_uniform(method):
    n = 1024
    v = directions.sphere(n, method).vectors
    rng = np.random.default_rng(5)
    centre = random_units(400, 6)
    cos_r = rng.uniform(-1.0, 1.0, 400)
    fraction = ((v @ centre.T) >= cos_r).mean(axis=0)
    # Cap area / 4 pi = (1 - cos r) / 2; random points would miss by ~sqrt(n) / n = 30 / n.
    assert np.abs(fraction - (1.0 - cos_r) / 2.0).max() < 10.0 / n
    assert np.linalg.norm(v.mean(axis=0)) < 1.0 / n


@pytest.mark.parametrize("method", ["fibonacci", "hammersley"])
def test_hemisphere_sets_are_uniform(method):
    n = 1024
    v = directions.hemisphere(n, method).vectors
    rng = np.random.default_rng(7)
    z = np.sort(rng.uniform(0.0, 1.0, (400, 2)), axis=1)
    phi = np.sort(rng.uniform(0.0, 2 * np.pi, (400, 2)), axis=1)
    azimuth = np.mod(np.arctan2(v[:, 1], v[:, 0]), 2 * np.pi)[:, None]
    inside = (v[:, 2:] >= z[:, 0]) & (v[:, 2:] < z[:, 1]) & (azimuth >= phi[:, 0]) & (azimuth < phi[:, 1])
    # Archimedes: the area of a z-band times an azimuth sector is dz * dphi.
    area = (z[:, 1] - z[:, 0]) * (phi[:, 1] - phi[:, 0]) / (2 * np.pi)
    assert np.abs(inside.mean(axis=0) - area).max() < 10.0 / n
    np.testing.assert_allclose(v.mean(axis=0), [0.0, 0.0, 0.5], atol=1.0 / n)


def test_sets_are_deterministic_and_frozen():
    a, b = directions.sphere(200), directions.sphere(200)
    assert a == b and hash(a) == hash(b)
    assert a.vectors.tobytes() == b.vectors.tobytes() and a.faces.tobytes() == b.faces.tobytes()
    assert a != directions.sphere(200, "hammersley")
    with pytest.raises(ValueError):
        a.vectors[0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.domain = "hemisphere"
    assert "n=200" in repr(a)
    a.lookup([0.0, 0.0, 1.0])  # fills the cache; the copy must not depend on it
    copy = pickle.loads(pickle.dumps(a))  # sets travel to the bake worker by pickle
    assert copy == a and not copy.vectors.flags.writeable
    np.testing.assert_array_equal(copy.lookup([0.3, 0.2, -0.9])[1], a.lookup([0.3, 0.2, -0.9])[1])


@pytest.mark.parametrize("domain", ["sphere", "hemisphere"])
def test_set_rebuilt_from_public_fields_equals_original(domain):
    ds = directions.make(64, domain)
    again = directions.DirectionSet(ds.vectors, ds.domain, ds.method, ds.faces)
    assert again == ds
    q = random_units(100, 3)
    for got, want in zip(again.lookup(q), ds.lookup(q)):
        np.testing.assert_array_equal(got, want)


# ---------------------------------------------------------------- triangulation


@pytest.mark.parametrize("domain,method", SETS)
def test_triangulation_is_closed_ccw_delaunay(domain, method):
    for n in (4, 7, 30, 128, 1024):
        ds = directions.make(n, domain, method)
        assert ds.faces.dtype == np.int32
        if domain == "sphere":
            assert_closed_manifold(ds.faces, n)
            assert_delaunay(ds.vectors, ds.faces)
        else:
            assert_closed_manifold(ds._tri_faces, len(ds._tri_vectors))
            assert_delaunay(ds._tri_vectors, ds._tri_faces)


def test_hemisphere_faces_are_folded_unfolded_faces():
    ds = directions.hemisphere(100)
    np.testing.assert_array_equal(ds._tri_vectors[:100], ds.vectors)
    mirrored = ds._tri_vectors[100:]
    np.testing.assert_array_equal(mirrored * [1, 1, -1], ds.vectors[ds._fold[100:]])
    has_real = (ds._tri_faces < 100).any(axis=1)
    np.testing.assert_array_equal(ds.faces, ds._fold[ds._tri_faces[has_real]])
    assert np.array_equal(np.unique(ds.faces), np.arange(100))
    # Triangles made of real directions only are ordinary CCW spherical triangles.
    real = ds.faces[(ds._tri_faces[has_real] < 100).all(axis=1)]
    assert len(real) > 150
    assert_delaunay(ds.vectors, real)


def test_random_points_hull_matches_brute_force():
    v = random_units(24, 11)
    faces = directions.from_vectors(v).faces
    # A triple is a hull face iff its plane has every other point on one side (general position).
    reference = set()
    for i, j, k in itertools.combinations(range(len(v)), 3):
        normal = np.cross(v[j] - v[i], v[k] - v[i])
        side = (v - v[i]) @ normal
        side[[i, j, k]] = 0.0
        if side.max() <= 0.0 or side.min() >= 0.0:
            reference.add((i, j, k))
    assert {tuple(sorted(f)) for f in faces.tolist()} == reference
    assert_closed_manifold(faces, len(v))
    assert_delaunay(v, faces, tol=1e-14)


def test_random_and_degenerate_sets_triangulate():
    for seed, n in ((1, 10), (2, 200), (3, 1500)):
        v = random_units(n, seed)
        ds = directions.from_vectors(v)
        assert_closed_manifold(ds.faces, n)
        assert_delaunay(ds.vectors, ds.faces)
    cube = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    theta, phi = np.meshgrid(np.linspace(0.2, np.pi - 0.2, 12), np.linspace(0, 2 * np.pi, 24, endpoint=False))
    latlong = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1).reshape(-1, 3)
    latlong = np.concatenate([latlong, [[0, 0, 1], [0, 0, -1]]])
    for v in (cube, axes, np.concatenate([unit(cube), axes]), latlong):  # coplanar faces everywhere
        ds = directions.from_vectors(v)
        assert_closed_manifold(ds.faces, len(v))
        assert_delaunay(ds.vectors, ds.faces)


def test_custom_hemisphere_with_horizon_directions():
    ring = np.stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4), np.zeros(8)], -1)
    v = np.concatenate([ring, [[0, 0, 1], [1, 0, 1], [-1, 1, 1]]])
    ds = directions.from_vectors(v, "hemisphere")
    assert len(ds._tri_vectors) == 8 + 2 * 3  # horizon directions are their own mirror images
    assert_closed_manifold(ds._tri_faces, len(ds._tri_vectors))
    np.testing.assert_allclose(ds.fan_areas().sum(), 2 * np.pi, rtol=1e-12)
    idx, w = ds.lookup([[1.0, 0.0, 0.0], [1.0, 0.2, -0.01]])
    assert idx[0, 0] == 0 and w[0, 0] == 1.0
    assert (idx < len(v)).all() and np.allclose(w.sum(axis=1), 1.0)


def test_triangulation_is_fast():
    start = time.perf_counter()
    directions.sphere(4096)
    # Measured about 0.25 s; the bound only catches an accidental O(N^2) Python loop.
    assert time.perf_counter() - start < 10.0


# ---------------------------------------------------------------- areas


def test_spherical_triangle_area_analytic():
    x, y, z = np.eye(3)
    assert directions.spherical_triangle_area(x, y, z) == pytest.approx(np.pi / 2, rel=1e-15)
    assert directions.spherical_triangle_area(x, z, y) == pytest.approx(-np.pi / 2, rel=1e-15)
    # A lune-like triangle with two right angles at the equator: area = apex angle.
    apex = np.array([np.cos(2.0), np.sin(2.0), 0.0])
    assert directions.spherical_triangle_area(x, apex, z) == pytest.approx(2.0, rel=1e-14)
    # Tiny triangles: the planar area, with full relative precision.
    for h in (1e-3, 1e-6):
        a, b, c = unit([0, 0, 1]), unit([h, 0, 1]), unit([0, h, 1])
        planar = 0.5 * np.linalg.norm(np.cross(b - a, c - a))
        assert directions.spherical_triangle_area(a, b, c) == pytest.approx(planar, rel=max(h * h, 1e-12))


def test_spherical_triangle_area_matches_girard():
    rng = np.random.default_rng(4)
    centre = random_units(500, 8)
    a, b, c = (unit(centre + rng.uniform(0.05, 0.8) * rng.normal(size=(500, 3))) for _ in range(3))

    def corner(p, q, r):  # angle at p between the great circles to q and r
        tq, tr = unit(q - p * np.sum(p * q, -1, keepdims=True)), unit(r - p * np.sum(p * r, -1, keepdims=True))
        return np.arccos(np.clip(np.sum(tq * tr, -1), -1, 1))

    excess = corner(a, b, c) + corner(b, c, a) + corner(c, a, b) - np.pi
    area = directions.spherical_triangle_area(a, b, c)
    np.testing.assert_allclose(np.abs(area), excess, atol=1e-9)
    np.testing.assert_array_equal(np.sign(area), np.sign(np.sum(a * np.cross(b, c), -1)))


@pytest.mark.parametrize("domain,method", SETS)
def test_fan_areas_cover_the_domain(domain, method):
    ds = directions.make(300, domain, method)
    fans = ds.fan_areas()
    assert fans.shape == (300,) and fans.dtype == np.float64 and fans.min() > 0.0
    total = 4 * np.pi if domain == "sphere" else 2 * np.pi
    np.testing.assert_allclose(fans.sum(), total, rtol=1e-13)
    # Uniform sets: fans about equal (thesis 6.4, figure 6.10 left). Hammersley sets are
    # less regular locally, and next to the horizon a direction and its mirror share a fan.
    ratio = fans / fans.mean()
    assert 0.4 < ratio.min() and ratio.max() < 1.8 and abs(np.median(ratio) - 1.0) < 0.1
    if (domain, method) == ("sphere", "fibonacci"):
        assert 0.75 < ratio.min() and ratio.max() < 1.25
    # Independent sum: thirds of each face's area (Girard is tested above).
    if domain == "sphere":
        thirds = np.zeros(300)
        for f in ds.faces:
            thirds[f] += directions.spherical_triangle_area(*ds.vectors[f]) / 3
        np.testing.assert_allclose(fans, thirds, rtol=1e-12)


@pytest.mark.parametrize("domain", ["sphere", "hemisphere"])
def test_fan_areas_unmoved_and_rotated(domain):
    ds = directions.make(128, domain)
    np.testing.assert_allclose(ds.fan_areas(ds.vectors), ds.fan_areas(), rtol=1e-13)
    if domain == "sphere":
        rotations = [random_rotation(s) for s in range(4)]
    else:  # rotations about z keep the mirror symmetry
        rotations = [np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]]) for t in (0.3, 2.0)]
    moved = np.stack([ds.vectors @ r.T for r in rotations]).reshape(2, -1, 128, 3)
    fans = ds.fan_areas(moved * 3.0)  # need not be unit
    assert fans.shape == (2, len(rotations) // 2, 128)
    np.testing.assert_allclose(fans, np.broadcast_to(ds.fan_areas(), fans.shape), rtol=1e-10)


def test_fan_areas_follow_directions_pushed_to_the_pole():
    ds = directions.sphere(256)
    theta = np.arccos(ds.vectors[:, 2])
    azimuth = np.arctan2(ds.vectors[:, 1], ds.vectors[:, 0])
    squeezed = 0.8 * theta  # every direction moves toward the north pole
    moved = np.stack([np.sin(squeezed) * np.cos(azimuth), np.sin(squeezed) * np.sin(azimuth), np.cos(squeezed)], -1)
    before, after = ds.fan_areas(), ds.fan_areas(moved)
    polar = ds.vectors[:, 2] > 0.5
    assert (after[polar] < before[polar]).all()
    # The fan ratio estimates the map's Jacobian 0.8 sin(0.8 t) / sin t (0.64 at the pole);
    # around the south pole, where directions are pulled apart, fans grow.
    jacobian = 0.8 * np.sin(squeezed) / np.sin(theta)
    away = theta < 2.6
    np.testing.assert_allclose(after[away] / before[away], jacobian[away], rtol=0.06)
    assert (after[theta > 2.9] > 2.0 * before[theta > 2.9]).all()
    np.testing.assert_allclose(after.sum(), 4 * np.pi, rtol=1e-12)


def test_hemisphere_fan_areas_move_mirrors_with_twins():
    ds = directions.hemisphere(128)
    moved = ds.vectors.copy()
    moved[:, :2] *= 1.1  # spread toward the horizon, mirrors spread with them
    fans = ds.fan_areas(moved)
    np.testing.assert_allclose(fans.sum(), 2 * np.pi, rtol=1e-12)  # still covers the hemisphere
    high = ds.vectors[:, 2] > 0.7
    assert (fans[high] > ds.fan_areas()[high]).all()
    # Reference: the unfolded triangulation moved by hand, each real vertex taking half its copies' fans.
    unfolded = unit(moved)[ds._fold]
    unfolded[128:, 2] *= -1.0
    corner = np.zeros(len(ds._fold))
    for f in ds._tri_faces:
        corner[f] += directions.spherical_triangle_area(*unfolded[f]) / 3
    np.testing.assert_allclose(fans, 0.5 * np.bincount(ds._fold, corner), rtol=1e-10)


# ---------------------------------------------------------------- lookup


def brute_force_weights(vectors, faces, q):
    """Dense (Q, N) weights from the face whose [a b c] w = q has w >= 0 (linear solves)."""
    m = np.linalg.inv(np.transpose(vectors[faces], (0, 2, 1)))  # columns a, b, c
    coords = np.einsum("fij,qj->qfi", m, q)
    inside = coords.min(axis=2) >= -1e-12
    face = np.argmax(inside, axis=1)
    assert inside.any(axis=1).all()
    w = coords[np.arange(len(q)), face]
    w = np.clip(w, 0.0, None)
    w /= w.sum(axis=1, keepdims=True)
    out = np.zeros((len(q), len(vectors)))
    np.add.at(out, (np.arange(len(q))[:, None], faces[face]), w)
    return out


@pytest.mark.parametrize("n,method", [(4, "fibonacci"), (50, "hammersley"), (128, "fibonacci"), (1024, "fibonacci")])
def test_lookup_matches_brute_force_and_reconstructs(n, method):
    ds = directions.sphere(n, method)
    q = random_units(1500, n)
    idx, w = ds.lookup(q * 2.5)  # need not be unit
    assert idx.shape == (1500, 3) and idx.dtype == np.int32 and w.dtype == np.float64
    assert w.min() >= 0.0 and np.abs(w.sum(axis=1) - 1.0).max() < 1e-14
    assert (np.diff(w, axis=1) <= 0.0).all()  # dominant direction first
    np.testing.assert_allclose(unit(np.einsum("qk,qkj->qj", w, ds.vectors[idx])), q, atol=1e-13)
    np.testing.assert_allclose(dense(ds, idx, w), brute_force_weights(ds.vectors, ds.faces, q), atol=1e-11)


def test_lookup_brute_force_fallback_agrees():
    ds = directions.sphere(200)
    grid = ds._grid()
    q = random_units(2000, 9)
    empty = dataclasses.replace(grid, start=np.zeros_like(grid.start))  # no candidates: all fall back
    found = []
    for g in (grid, empty):
        tri = lookup.locate(g, q)
        w = lookup.barycentric_weights(g, tri, q)
        assert w.min() >= 0.0
        np.testing.assert_allclose(unit(np.einsum("qk,qkj->qj", w, ds.vectors[ds.faces[tri]])), q, atol=1e-13)
        found.append(dense(ds, ds.faces[tri], w))
    np.testing.assert_allclose(found[0], found[1], atol=1e-13)


@pytest.mark.parametrize("domain,method", SETS)
def test_lookup_exact_at_set_directions(domain, method):
    ds = directions.make(257, domain, method)
    for q in (ds.vectors, ds.vectors * 7.0):
        idx, w = ds.lookup(q)
        np.testing.assert_array_equal(idx[:, 0], np.arange(257))
        np.testing.assert_array_equal(w, np.tile([1.0, 0.0, 0.0], (257, 1)))


def test_lookup_shapes():
    ds = directions.sphere(64)
    idx, w = ds.lookup(random_units(35, 1).reshape(5, 7, 3))
    assert idx.shape == (5, 7, 3) and w.shape == (5, 7, 3)
    idx, w = ds.lookup([0.0, 0.0, 1.0])
    assert idx.shape == (3,) and w.shape == (3,) and w.sum() == pytest.approx(1.0)
    idx, w = ds.lookup(np.zeros((0, 3)))
    assert idx.shape == (0, 3) and w.shape == (0, 3)


@pytest.mark.parametrize("domain", ["sphere", "hemisphere"])
def test_lookup_is_continuous(domain):
    ds = directions.make(128, domain)
    # A light sweeping 3 rad along a tilted great circle (through the horizon for the hemisphere).
    t = np.linspace(0.0, 3.0, 30001)
    axis_u, axis_v = unit([1.0, 0.2, 0.3]), unit(np.cross([1.0, 0.2, 0.3], [0.1, 1.0, 0.4]))
    q = np.cos(t)[:, None] * axis_u + np.sin(t)[:, None] * axis_v
    weights = dense(ds, *ds.lookup(q))
    step = np.abs(np.diff(weights, axis=0)).max()
    # Triangles are ~0.3 rad across; a step of 1e-4 rad may change a weight by ~1e-3, a pop would be ~0.5.
    assert step < 5e-3
    assert (weights > 0.5).any(axis=0).sum() > 10  # the sweep crossed many triangles


def test_hemisphere_lookup_mirrors_and_folds():
    ds = directions.hemisphere(128)
    q = random_units(4000, 12)
    idx, w = ds.lookup(q)
    assert (idx >= 0).all() and (idx < 128).all()
    mirrored = q * [1.0, 1.0, -1.0]
    for got, want in zip(ds.lookup(mirrored), (idx, w)):
        np.testing.assert_array_equal(got, want)
    assert w.min() >= 0.0 and np.abs(w.sum(axis=1) - 1.0).max() < 1e-14
    for row_idx, row_w in zip(idx, w):  # each direction once, or a 0-weight leftover slot
        nonzero = row_idx[row_w > 0]
        assert len(np.unique(nonzero)) == len(nonzero)
    # Reference: the unfolded triangulation as a plain sphere set, weights folded by hand.
    unfolded = directions.DirectionSet(ds._tri_vectors, "sphere", "custom", ds._tri_faces)
    up = q.copy()
    up[:, 2] = np.abs(up[:, 2])
    want = brute_force_weights(unfolded.vectors, unfolded.faces, up) @ np.eye(128)[ds._fold]
    np.testing.assert_allclose(dense(ds, idx, w), want, atol=1e-11)
    # Away from the horizon only real directions are involved: the interpolation reconstructs q.
    high = up[:, 2] > 0.4
    np.testing.assert_allclose(unit(np.einsum("qk,qkj->qj", w[high], ds.vectors[idx[high]])), up[high], atol=1e-13)


def test_lookup_is_fast_enough_to_vectorize():
    ds = directions.sphere(128)
    q = random_units(200_000, 13)
    ds.lookup(q[:10])
    start = time.perf_counter()
    ds.lookup(q)
    # About 0.08 s here (0.4 s per million); the bound only catches a per-query Python loop.
    assert time.perf_counter() - start < 5.0


# ---------------------------------------------------------------- errors


def one_line(excinfo):
    return "\n" not in str(excinfo.value) and str(excinfo.value)


@pytest.mark.parametrize(
    "args,match",
    [
        ((2,), "at least 4"),
        ((3, "sphere"), "at least 4"),
        ((2, "hemisphere"), "at least 3"),
        ((10, "cube"), "unknown direction domain"),
        ((10, "sphere", "sobol"), "unknown direction method"),
        ((10, "sphere", "custom"), "unknown direction method"),
        ((10.5,), "integer"),
        ((True,), "integer"),
    ],
)
def test_make_rejects_bad_parameters(args, match):
    with pytest.raises(InputError, match=match) as excinfo:
        directions.make(*args)
    assert one_line(excinfo)


@pytest.mark.parametrize(
    "vectors,domain,match",
    [
        ([[0, 0, 1], [1, 0, 0]], "sphere", "at least 3"),
        ([[0, 0, 1], [1, 0, 0], [0, 0, 0], [0, 1, 0]], "sphere", "zero or not finite"),
        ([[0, 0, 1], [1, 0, 0], [np.nan, 0, 0], [0, 1, 0]], "sphere", "zero or not finite"),
        ([[0, 0], [1, 0], [0, 1]], "sphere", "shape"),
        ([["a", "b", "c"]] * 4, "sphere", "array of numbers"),
        (np.concatenate([np.eye(3), -np.eye(3), [[0, 0, 2]]]), "sphere", "directions 2 and 6 coincide"),
        (np.concatenate([np.eye(3), -np.eye(3), [[1e-9, 0, 1]]]), "sphere", "coincide"),
        (np.concatenate([np.eye(3), -np.eye(3)]), "cube", "unknown direction domain"),
        ([[1, 0, 0.1], [0, 1, 0.1], [-1, -1, 0.1], [0, 0, -1]], "hemisphere", "z >= 0"),
        ([[1, 0, 1e-9], [0, 1, 0.5], [-1, -1, 0.5]], "hemisphere", "too close to its mirror"),
        ([[1, 0, 0.5], [0, 1, 0.5], [0.5, 0.3, 0.5], [1, 1, 1]], "hemisphere", "gap"),
        ([[1, 0, 0.5], [0, 1, 0.5], [0.5, 0.5, 0.5], [1, 1, 1]], "hemisphere", "directions 2 and 3 coincide"),
        ([[1, 0, 0.1], [0, 1, 0.1], [1, 1, 0.1], [1, 0.2, 0.3], [0.3, 1, 0.4]], "sphere", "gap"),
        ([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [1, 1, 0]], "sphere", "one plane"),
    ],
)
def test_from_vectors_rejects_bad_input(vectors, domain, match):
    with pytest.raises(InputError, match=match) as excinfo:
        directions.from_vectors(vectors, domain)
    assert one_line(excinfo)


def test_from_vectors_normalizes():
    v = np.concatenate([np.eye(3), -np.eye(3)]) * [[2.0], [3.0], [4.0], [5.0], [6.0], [7.0]]
    ds = directions.from_vectors(v)
    assert ds.method == "custom" and len(ds.faces) == 8
    np.testing.assert_allclose(np.linalg.norm(ds.vectors, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(ds.fan_areas(), np.full(6, 4 * np.pi / 6), rtol=1e-13)


def test_lookup_and_fan_areas_reject_bad_input():
    ds = directions.sphere(32)
    for query, match in (([0.0, 0.0, 0.0], "zero"), ([[1.0, 2.0]], "shape"), ([np.inf, 0.0, 1.0], "finite")):
        with pytest.raises(InputError, match=match) as excinfo:
            ds.lookup(query)
        assert one_line(excinfo)
    for moved, match in ((np.ones((31, 3)), "shape"), (np.zeros((32, 3)), "zero"), (np.ones(3), "shape")):
        with pytest.raises(InputError, match=match) as excinfo:
            ds.fan_areas(moved)
        assert one_line(excinfo)

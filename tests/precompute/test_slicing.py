"""Software and hardware slicing of prisms (thesis 10.3, 10.5) against an exact intersection.

The reference cuts each (convex) prism's nine edges with the plane one by one
and takes the convex hull of the crossing points in the plane — the exact
plane ∩ polyhedron polygon — with no case table and no ordering rules.
"""

import numpy as np
import pytest

from precompute import slicing
from precompute.core.errors import InputError
from precompute.slicing import hardware

N_RANDOM = 10_000


def _random_prisms(rng, count):
    """Convex prisms: a random triangle and a scaled, shifted copy of it (planar trapezoid sides)."""
    base = rng.normal(size=(count, 3, 3))
    centre = base.mean(axis=1, keepdims=True)
    nrm = np.cross(base[:, 1] - base[:, 0], base[:, 2] - base[:, 0])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    scale = rng.uniform(0.5, 1.5, size=(count, 1, 1))
    shift = nrm[:, None, :] * rng.uniform(0.2, 2.0, size=(count, 1, 1)) + rng.normal(scale=0.3, size=(count, 1, 3))
    top = centre + scale * (base - centre) + shift
    uv = rng.uniform(size=(count, 3, 2))
    return slicing.Prisms(base, top, np.concatenate([uv, np.zeros((count, 3, 1))], 2),
                          np.concatenate([uv, np.ones((count, 3, 1))], 2))


def _hull_area(points2d):
    pts = sorted(map(tuple, points2d))
    if len(pts) < 3:
        return 0.0, 0

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 1e-15:
                out.pop()
            out.append(p)
        return out

    hull = half(pts)[:-1] + half(pts[::-1])[:-1]
    x, y = np.array(hull).T
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))), len(hull)


def _basis(n):
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def _reference(prisms, n, offset):
    """Per prism: exact area of plane ∩ prism and the number of its corners."""
    corners = prisms.corners
    u, v = _basis(n)
    areas, counts = np.zeros(len(prisms)), np.zeros(len(prisms), dtype=int)
    for p in range(len(prisms)):
        found = []
        for a, b in slicing.EDGE_ENDS:
            da, db = corners[p, a] @ n - offset, corners[p, b] @ n - offset
            if da * db <= 0 and da != db:
                found.append(corners[p, a] + da / (da - db) * (corners[p, b] - corners[p, a]))
        pts = np.unique(np.round([[q @ u, q @ v] for q in found], 12), axis=0) if found else np.zeros((0, 2))
        areas[p], counts[p] = _hull_area(pts)
    return areas, counts


def _polygon_areas(poly, n):
    """Signed area (along n) of every polygon of a slice."""
    out = np.zeros(len(poly.sizes))
    for q, (start, size) in enumerate(zip(poly.starts, poly.sizes)):
        pts = poly.points[start:start + size]
        out[q] = 0.5 * np.cross(pts, np.roll(pts, -1, axis=0)).sum(axis=0) @ n
    return out


@pytest.fixture(scope="module")
def random_case():
    rng = np.random.default_rng(20261217)
    prisms = _random_prisms(rng, N_RANDOM)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    centre, _ = prisms.bounding_spheres()
    offset = float(np.median(centre @ n))
    return prisms, n, offset


def test_polygons_match_the_exact_intersection(random_case):
    prisms, n, offset = random_case
    poly = slicing.slice(prisms, n, offset)
    areas, counts = _reference(prisms, n, offset)
    cut = np.nonzero(counts >= 3)[0]
    assert len(cut) > 1000                                        # the plane really cuts many prisms
    np.testing.assert_array_equal(poly.prism, cut)
    signed = _polygon_areas(poly, n)
    assert (signed > 0).all()                                     # counter-clockwise seen from the viewer
    np.testing.assert_allclose(signed, areas[cut], rtol=1e-6, atol=1e-12)
    np.testing.assert_array_equal(poly.sizes, counts[cut])
    assert set(np.unique(poly.sizes)) <= {3, 4, 5}


def test_polygons_are_convex_in_the_order_issued(random_case):
    prisms, n, offset = random_case
    poly = slicing.slice(prisms, n, offset)
    for start, size in zip(poly.starts[:2000], poly.sizes[:2000]):
        pts = poly.points[start:start + size]
        turns = np.cross(np.roll(pts, -1, 0) - pts, np.roll(pts, -2, 0) - np.roll(pts, -1, 0)) @ n
        assert (turns > -1e-12).all()


def test_the_27_cases_give_the_thesis_point_counts(random_case):
    # Fig. 10.6: points issued per quad (c_i, c_i+1), classes a = above, b = within, c = below.
    per_pair = np.array([[0, 1, 2], [2, 1, 2], [2, 1, 0]])
    prisms, n, offset = random_case
    cls = slicing.classify(prisms, n, offset)
    expected = sum(per_pair[cls[:, i], cls[:, (i + 1) % 3]] for i in range(3))
    poly = slicing.slice(prisms, n, offset, reject=False)
    got = np.zeros(len(prisms), dtype=int)
    got[poly.prism] = poly.sizes
    np.testing.assert_array_equal(got, np.where(expected >= 3, expected, 0))
    codes = np.unique(cls @ np.array([9, 3, 1]))
    assert len(codes) >= 20                                       # most of the 27 cases occur


def test_trivial_reject_changes_nothing(random_case):
    prisms, n, offset = random_case
    a = slicing.slice(prisms, n, offset, reject=True)
    b = slicing.slice(prisms, n, offset, reject=False)
    np.testing.assert_array_equal(a.prism, b.prism)
    np.testing.assert_array_equal(a.points, b.points)


def _collapsed(points, valid, n):
    """The hardware polygon: valid vertices in order, repeated corners merged, counter-clockwise."""
    pts = points[valid]
    if len(pts) == 0:
        return pts
    keep = [0] + [i for i in range(1, len(pts)) if np.linalg.norm(pts[i] - pts[i - 1]) > 1e-9]
    pts = pts[keep]
    if len(pts) > 1 and np.linalg.norm(pts[0] - pts[-1]) <= 1e-9:
        pts = pts[:-1]
    if len(pts) >= 3 and np.cross(pts, np.roll(pts, -1, 0)).sum(0) @ n < 0:
        pts = pts[::-1]
    return pts


def test_hardware_vertices_give_the_software_polygons(random_case):
    prisms, n, offset = random_case
    sub = slicing.Prisms(*(a[:3000] for a in (prisms.base, prisms.top, prisms.base_uvw, prisms.top_uvw)))
    poly = slicing.slice(sub, n, offset)
    points, uvw, valid = hardware.emulate(sub, n, offset)
    hw_cut = [p for p in range(len(sub)) if len(_collapsed(points[p], valid[p], n)) >= 3]
    np.testing.assert_array_equal(hw_cut, poly.prism)
    for q, (start, size) in enumerate(zip(poly.starts, poly.sizes)):
        hw = _collapsed(points[poly.prism[q]], valid[poly.prism[q]], n)
        sw = poly.points[start:start + size]
        assert len(hw) == size
        shift = int(np.argmin(np.linalg.norm(hw - sw[0], axis=1)))
        np.testing.assert_allclose(np.roll(hw, -shift, axis=0), sw, atol=1e-9)


def test_fake_vertices_carry_the_five_edges_from_their_corner():
    rng = np.random.default_rng(3)
    prisms = _random_prisms(rng, 4)
    fake = hardware.fake_vertices(prisms)
    assert fake.ends.shape == (24, 5, 2, 3) and fake.ends.dtype == np.float32
    # v1_l: normal edge 1; primary edges toward corner 0, secondary toward corner 2.
    v = fake.ends[2 + 0]
    np.testing.assert_allclose(v[0], [prisms.base[0, 1], prisms.top[0, 1]], rtol=1e-6)
    np.testing.assert_allclose(v[1], [prisms.top[0, 1], prisms.top[0, 0]], rtol=1e-6)
    np.testing.assert_allclose(v[2], [prisms.base[0, 1], prisms.base[0, 0]], rtol=1e-6)
    np.testing.assert_allclose(v[4], [prisms.base[0, 1], prisms.base[0, 2]], rtol=1e-6)


def _grid(nx=6, ny=4):
    x, y = np.meshgrid(np.linspace(0, 3, nx), np.linspace(0, 2, ny), indexing="ij")
    verts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return verts, faces


def test_a_flat_sheet_sliced_parallel_gives_its_area_and_depth_coordinate():
    verts, faces = _grid()
    normals = np.tile([0.0, 0.0, 1.0], (len(verts), 1))
    prisms = slicing.Prisms.from_mesh(verts, faces, normals, 0.4, uvs=verts[:, :2], tiling=(2.0, 2.0))
    poly = slicing.slice(prisms, [0, 0, 1], 0.1)
    assert len(poly.sizes) == len(faces) and (poly.sizes == 3).all()
    assert _polygon_areas(poly, np.array([0, 0, 1.0])).sum() == pytest.approx(3 * 2)
    np.testing.assert_allclose(poly.uvw[:, 2], 0.25)
    np.testing.assert_allclose(poly.uvw[:, :2], poly.points[:, :2] * 2.0)


def test_folded_prisms_are_found_and_clamped_thickness_removes_them():
    verts, faces = _grid()
    # Normals that all point at one spot 0.5 above the sheet's centre: a thickness of 3 folds most prisms.
    normals = np.array([1.5, 1.0, 0.5]) - verts
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    thick = slicing.Prisms.from_mesh(verts, faces, normals, 3.0)
    assert slicing.folded(thick).sum() > len(faces) // 2
    safe = slicing.safe_thickness(verts, faces, normals, 3.0)
    assert (safe < 3.0).any() and (safe > 0).all()
    assert not slicing.folded(slicing.Prisms.from_mesh(verts, faces, normals, safe)).any()
    flat = slicing.Prisms.from_mesh(verts, faces, np.tile([0, 0, 1.0], (len(verts), 1)), 1.0)
    assert not slicing.folded(flat).any()


def test_view_planes_cover_the_prisms_back_to_front():
    rng = np.random.default_rng(5)
    prisms = _random_prisms(rng, 50)
    stack = slicing.view_planes(prisms, [0, 0, -1], 64)
    assert np.all(np.diff(stack.offsets) > 0)
    np.testing.assert_allclose(stack.normal, [0, 0, 1])
    z = prisms.corners[..., 2]
    assert stack.offsets[0] < z.min() + stack.spacing and stack.offsets[-1] > z.max() - stack.spacing
    cut = set()
    for off in stack.offsets:
        cut.update(slicing.slice(prisms, stack.normal, off).prism.tolist())
    assert cut == set(range(50))


@pytest.mark.parametrize("call", [
    lambda: slicing.Prisms(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3))),
    lambda: slicing.Prisms.from_mesh(np.zeros((3, 3)), [[0, 1, 3]], np.tile([0, 0, 1.0], (3, 1)), 0.1),
    lambda: slicing.Prisms.from_mesh(np.eye(3), [[0, 1, 2]], np.zeros((3, 3)), 0.1),
    lambda: slicing.Prisms.from_mesh(np.eye(3), [[0, 1, 2]], np.tile([0, 0, 1.0], (3, 1)), -1.0),
    lambda: slicing.slice(_random_prisms(np.random.default_rng(0), 2), [0, 0, 0], 0.0),
    lambda: slicing.view_planes(_random_prisms(np.random.default_rng(0), 2), [0, 0, 1], 0),
])
def test_bad_input_is_one_clear_error(call):
    with pytest.raises(InputError):
        call()

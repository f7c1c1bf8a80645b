"""Implicit yarn surfaces and marching tetrahedra (precompute/geometry/implicit.py)."""

import math
import time

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.geometry import checks
from precompute.geometry.bezier import bezier_points
from precompute.geometry.implicit import FREUDENTHAL_TETRAHEDRA, implicit_mesh
from precompute.geometry.knit import KnitSpec, build_knit
from precompute.geometry.tile import ClothTile, YarnCurve


def _line(p0, p1, r, yarn=0, mat=0, shift=None):
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    ctl = np.stack([p0, p0 + (p1 - p0) / 3, p0 + 2 * (p1 - p0) / 3, p1])[None]
    return YarnCurve(ctl, r, yarn, [mat], shift)


def _tile(curves, period=(1.0, 1.0), names=()):
    return ClothTile(kind="yarn", period=period, yarns=curves, strands=(), material_names=names, name="t")


def _volume(m):
    """Enclosed volume per period: Σ ∫ z n_z dA (exact for closed and for x/y-periodic surfaces)."""
    v = m.vertices[m.faces]
    cz = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])[:, 2] / 2
    return float((cz * v[:, :, 2].mean(1)).sum())


def _area(m):
    v = m.vertices[m.faces]
    return float(np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1).sum() / 2)


def _edge_uses_after_weld(m, tol=1e-7):
    v = np.asarray(m.vertices, float).copy()
    px, py = m.period
    v[:, 0] = np.mod(v[:, 0], px)
    v[:, 1] = np.mod(v[:, 1], py)
    q = np.round(v / tol).astype(np.int64)
    q[:, 0] %= int(round(px / tol))
    q[:, 1] %= int(round(py / tol))
    _, inv = np.unique(q, axis=0, return_inverse=True)
    f = inv.ravel()[m.faces]
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    und = np.sort(e, axis=1)
    _, count = np.unique(und, axis=0, return_counts=True)
    _, directed = np.unique(e, axis=0, return_counts=True)
    return count, directed


def test_freudenthal_tetrahedra_fill_the_cube():
    t = FREUDENTHAL_TETRAHEDRA
    assert t.shape == (6, 4) and np.all(t[:, 0] == 0) and np.all(t[:, 3] == 7)
    corners = np.stack([(np.arange(8) >> k) & 1 for k in range(3)], axis=1).astype(float)
    vols = [abs(np.linalg.det(corners[tt[1:]] - corners[tt[0]])) / 6 for tt in t]
    assert np.allclose(vols, 1 / 6)
    # the 6 tetrahedra tile the cube: random points lie in exactly one
    pts = np.random.default_rng(0).random((2000, 3))
    inside = np.zeros(len(pts), int)
    for tt in t:
        m = np.linalg.solve((corners[tt[1:]] - corners[tt[0]]).T, (pts - corners[tt[0]]).T).T
        bary = np.column_stack([1 - m.sum(1), m])
        inside += np.all(bary >= -1e-12, axis=1)
    assert np.all(inside == 1)


@pytest.fixture(scope="module")
def cylinder():
    r, px, py = 0.1, 1.0, 0.6
    c = _line([0, 0.3, 0.0], [px, 0.3, 0.0], r, shift=[px, 0, 0])
    return r, px, py, implicit_mesh(_tile([c], (px, py)), voxel=r / 5)


def test_periodic_cylinder_volume_and_radius(cylinder):
    r, px, py, m = cylinder
    assert m.period is not None and np.allclose(m.period, [px, py])
    vol = _volume(m)
    assert vol == pytest.approx(math.pi * r * r * px, rel=0.02)
    rad = np.hypot(m.vertices[:, 1] - 0.3, m.vertices[:, 2])
    assert np.abs(rad - r).max() < 0.02 * r  # vertices on the exact distance field's zero set
    # normals point out, radially
    radial = np.column_stack([np.zeros(len(rad)), m.vertices[:, 1] - 0.3, m.vertices[:, 2]]) / rad[:, None]
    assert np.min((m.normals * radial).sum(1)) > 0.98
    # unwrapped vertices: just past the border, never a tile-wide triangle
    assert m.vertices[:, 0].min() >= 0 and m.vertices[:, 0].max() <= px * (1 + 1 / 50) + 1e-9
    v = m.vertices[m.faces]
    assert np.ptp(v[:, :, 0], axis=1).max() < 2 * r / 5 + 1e-9


def test_cylinder_watertight_modulo_period(cylinder):
    m = cylinder[3]
    count, directed = _edge_uses_after_weld(m)
    assert np.all(count == 2) and np.all(directed == 1)  # closed and consistently oriented
    assert checks.is_watertight_modulo_period(m)


def test_sphere_blob_area_and_volume():
    r = 0.2
    p = np.array([0.5, 0.5, 0.0])
    blob = YarnCurve(np.tile(p, (1, 4, 1)), r, 0, [0], None)  # a degenerate skeleton: one point
    m = implicit_mesh(_tile([blob]), voxel=r / 8)
    assert _area(m) == pytest.approx(4 * math.pi * r * r, rel=0.02)
    assert _volume(m) == pytest.approx(4 / 3 * math.pi * r ** 3, rel=0.02)
    d = np.linalg.norm(m.vertices - p, axis=1)
    assert np.abs(d - r).max() < 0.01 * r
    count, directed = _edge_uses_after_weld(m)
    assert np.all(count == 2) and np.all(directed == 1)
    assert m.vertices[:, 0].max() < 1.0  # an isolated blob never reaches the border


def test_face_materials_follow_the_nearest_skeleton():
    r = 0.08
    a = _line([0, 0.25, 0], [1, 0.25, 0], r, yarn=0, mat=2, shift=[1, 0, 0])
    b = _line([0, 0.75, 0.05], [1, 0.75, 0.05], r, yarn=1, mat=5, shift=[1, 0, 0])
    m = implicit_mesh(_tile([a, b], names=("a", "b", "c", "d", "e", "f")), voxel=r / 3, name="two")
    assert m.name == "two" and m.material_names[5] == "f"
    centre_y = m.vertices[m.faces].mean(1)[:, 1]
    assert set(m.face_material[centre_y < 0.5].tolist()) == {2}
    assert set(m.face_material[centre_y > 0.5].tolist()) == {5}
    # per-segment ids: a curve whose two halves differ
    ctl = np.stack([a.control[0] * [0.5, 1, 1], a.control[0] * [0.5, 1, 1] + [0.5, 0, 0]])
    half = YarnCurve(ctl, r, 0, [1, 3], [1, 0, 0])
    m2 = implicit_mesh(_tile([half]), voxel=r / 3)
    cx = m2.vertices[m2.faces].mean(1)[:, 0] % 1.0
    core = (np.abs(cx - 0.25) < 0.15)
    assert set(m2.face_material[core].tolist()) == {1}
    assert set(m2.face_material[np.abs(cx - 0.75) < 0.15].tolist()) == {3}


@pytest.mark.slow
def test_jersey_tile_at_a_moderate_grid():
    tile = build_knit(KnitSpec(stitches=2, rows=2))
    t0 = time.perf_counter()
    m = implicit_mesh(tile, resolution=(64, 64, 24))
    dt = time.perf_counter() - t0
    assert dt < 8.0  # a few seconds on a busy machine (about 0.7 s alone)
    assert m.n_faces > 50_000 and m.normals.dtype == np.float32
    assert set(np.unique(m.face_material).tolist()) == {0, 1}  # legs and loop
    count, directed = _edge_uses_after_weld(m)
    assert np.all(count == 2) and np.all(directed == 1)
    # volume per period ≈ the tubes' volume π r² L (a little less where tubes bend or nearly touch)
    length = 0.0
    for c in tile.yarns:
        p = bezier_points(c, 64, with_end=False)
        length += np.linalg.norm(np.diff(np.vstack([p, p[:1] + c.shift]), axis=0), axis=1).sum()
    assert _volume(m) == pytest.approx(math.pi * 0.1 ** 2 * length, rel=0.06)


def test_bad_input():
    c = _line([0, 0.5, 0], [1, 0.5, 0], 0.1, shift=[1, 0, 0])
    with pytest.raises(InputError, match="resolution"):
        implicit_mesh(_tile([c]), resolution=(2, 2, 2))
    with pytest.raises(InputError, match="voxel"):
        implicit_mesh(_tile([c]), voxel=-1.0)
    with pytest.raises(InputError, match="ClothTile"):
        implicit_mesh("jersey")
    with pytest.raises(InputError, match="no yarns"):
        implicit_mesh(_tile([]))

"""Yarn sweeps and tube meshes: volumes, radii, twist rates, periodic seams, seeds, materials."""

from __future__ import annotations

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.geometry.checks import is_watertight_modulo_period, periodicity_error, weld_modulo_period
from precompute.geometry.tile import ClothTile, Strand
from precompute.geometry.bezier import bezier_points, polyline_curve
from precompute.geometry.frames import frames
from precompute.geometry.tube import cloth_mesh, tube_mesh
from precompute.geometry.yarn import YarnSpec, ply_radius, sweep
from precompute.core.schema import record_problems

L = 4.0


def straight(radius=0.3, materials=0, n=4, periodic=True):
    pts = np.stack([np.arange(n) * (L / n), np.zeros(n), np.zeros(n)], axis=1)
    if periodic:
        return polyline_curve(pts, radius, 0, materials, shift=(L, 0, 0))
    pts = np.stack([np.arange(n + 1) * (L / n), np.zeros(n + 1), np.zeros(n + 1)], axis=1)
    return polyline_curve(pts, radius, 0, materials)


def wavy(radius=0.15, yarn=0):
    """A non-planar periodic curve (its parallel transport does not close by itself)."""
    u = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    pts = np.stack([u / (2 * np.pi) * L, 0.6 * np.sin(u), 0.4 * np.cos(2 * u)], axis=1)
    return polyline_curve(pts, radius, yarn, 0, shift=(L, 0, 0), smooth=True)


def mesh_volume(mesh):
    """Divergence theorem with F = (0, 0, z): exact for a closed polyhedron; the
    end rings of a straight periodic tube along x add nothing (n_z = 0 there)."""
    v = mesh.vertices[mesh.faces]
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])  # 2·area·n
    return float(np.sum(cross[:, 2] * v[:, :, 2].mean(axis=1)) / 2.0)


def test_bare_yarn_is_one_strand():
    c = straight()
    for spec in (None, YarnSpec()):
        st = sweep(c, spec)
        assert len(st) == 1 and st[0].radius == pytest.approx(0.3)
        assert st[0].shift is not None and np.allclose(st[0].points[:, 1:], 0)


def test_straight_tube_volume_and_ring_radii():
    r, sides = 0.3, 12
    m = tube_mesh(sweep(straight(r), YarnSpec(samples_per_radius=4)), sides=sides, period=(L, 1.0))
    polygon = 0.5 * sides * r * r * np.sin(2 * np.pi / sides)  # inscribed polygon area
    assert mesh_volume(m) == pytest.approx(polygon * L, rel=1e-9)
    assert mesh_volume(m) == pytest.approx(np.pi * r * r * L, rel=0.05)
    assert np.allclose(np.hypot(m.vertices[:, 1], m.vertices[:, 2]), r, atol=1e-12)
    # Outward normals, unit length; UVs in range.
    radial = m.vertices.copy()
    radial[:, 0] = 0
    assert np.all(np.sum(m.normals * radial, axis=1) > 0)
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1, atol=1e-6)
    assert m.uv.min() >= 0 and m.uv.max() <= 1
    assert is_watertight_modulo_period(m)


def test_open_strand_caps_are_closed_and_outward():
    r = 0.2
    m = tube_mesh(sweep(straight(r, periodic=False), YarnSpec(samples_per_radius=3)), sides=10)
    assert is_watertight_modulo_period(m)  # no period: plainly closed
    polygon = 0.5 * 10 * r * r * np.sin(2 * np.pi / 10)
    # Full divergence theorem with F = (x, 0, 0) including the caps.
    v = m.vertices[m.faces]
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    vol = float(np.sum(cross[:, 0] * v[:, :, 0].mean(axis=1)) / 2.0)
    assert vol == pytest.approx(polygon * L, rel=1e-9)


def test_ply_twist_rate_rounded_to_whole_turns():
    spec = YarnSpec(plies=2, ply_twist=0.8, samples_per_turn=32)
    st = sweep(straight(0.3), spec)
    assert len(st) == 2
    rate = np.round(0.8 * L) / L  # 3 turns per period of 4
    rp = ply_radius(0.3, 2)
    for s in st:
        ang = np.unwrap(np.arctan2(s.points[:, 2], s.points[:, 1]))
        slope = np.polyfit(s.points[:, 0], ang, 1)[0] / (2 * np.pi)
        assert abs(slope) == pytest.approx(rate, rel=1e-6)
        assert np.allclose(np.hypot(s.points[:, 1], s.points[:, 2]), 0.3 - rp, atol=1e-9)
        assert s.radius == pytest.approx(rp)
    # Open yarn: the twist as asked.
    st = sweep(straight(0.3, periodic=False), spec)
    ang = np.unwrap(np.arctan2(st[0].points[:, 2], st[0].points[:, 1]))
    assert abs(np.polyfit(st[0].points[:, 0], ang, 1)[0] / (2 * np.pi)) == pytest.approx(0.8, rel=1e-6)


def test_fibre_twist_and_counts():
    spec = YarnSpec(fibres_per_ply=7, fibre_twist=-1.1, samples_per_turn=24, fibre_radius=0.1)
    st = sweep(straight(0.3, periodic=False), spec)
    assert len(st) == 7
    outer = [s for s in st if np.hypot(s.points[0, 1], s.points[0, 2]) > 1e-6]
    assert len(outer) == 6
    for s in outer:
        ang = np.unwrap(np.arctan2(s.points[:, 2], s.points[:, 1]))
        assert np.polyfit(s.points[:, 0], ang, 1)[0] / (2 * np.pi) == pytest.approx(-1.1, rel=1e-6)
        assert s.radius == pytest.approx(0.03)
    # plies x fibres
    st = sweep(wavy(), YarnSpec(plies=3, fibres_per_ply=5, ply_twist=1, fibre_twist=2))
    assert len(st) == 15 and all(s.shift is not None for s in st)


def test_bitmap_cross_section():
    bm = ((0, 1, 0), (1, 1, 1), (0, 1, 0))
    st = sweep(straight(0.3), YarnSpec(fibre_layout="bitmap", cross_section=bm))
    assert len(st) == 5
    with pytest.raises(InputError, match="cross_section"):
        YarnSpec(fibre_layout="bitmap")
    with pytest.raises(InputError, match="fibres_per_ply"):
        YarnSpec(fibre_layout="bitmap", cross_section=bm, fibres_per_ply=3)
    _, problems = record_problems(YarnSpec, {"plies": 0, "fibre_layout": "ring"})
    assert len(problems) == 2 and "did you mean 'rings'" in problems[1]


def test_periodic_seams_and_watertight_curved():
    c = wavy()
    spec = YarnSpec(plies=2, fibres_per_ply=6, ply_twist=1.3, fibre_twist=2.2)
    st = sweep(c, spec)
    m = tube_mesh(st, sides=6, period=(L, 2.0))
    assert periodicity_error(m) < 1e-6 * L
    assert is_watertight_modulo_period(m)
    # Each strand closes: the polyline continues smoothly into its shifted start
    # (the closing edge is as long as the others, no jump).
    for s in st:
        edges = np.linalg.norm(np.diff(s.points, axis=0), axis=1)
        closing = np.linalg.norm(s.points[0] + s.shift - s.points[-1])
        assert closing < 2.0 * edges.max()
    # A broken seam is detected.
    bad = Strand(st[0].points, st[0].radius, 0, 0, st[0].shift + np.array([0.01, 0, 0]))
    mb = tube_mesh([bad], period=(L, 2.0))
    assert not is_watertight_modulo_period(mb)
    assert periodicity_error(mb) > 1e-3


def test_frames_close_on_non_planar_curve():
    pts = bezier_points(wavy(), 8)
    t, n, b, length, s = frames(pts[None], np.array([[L, 0, 0]]))
    # End normal, transported over the closing edge, equals the start normal:
    # consecutive normals differ little everywhere including across the seam.
    step = np.linalg.norm(np.diff(np.concatenate([n[0], n[0, :1]]), axis=0), axis=1)
    assert step.max() < 0.5
    assert np.allclose(np.sum(t * n, axis=2), 0, atol=1e-9)
    assert np.allclose(np.cross(n, b), t, atol=1e-9)


def test_flyaways_seeded():
    spec = YarnSpec(plies=2, fibres_per_ply=3, flyaways=2.0, seed=7)
    a = sweep(straight(), spec)
    b = sweep(straight(), spec)
    c = sweep(straight(), YarnSpec(plies=2, fibres_per_ply=3, flyaways=2.0, seed=8))
    assert len(a) == 6 + round(2.0 * L)
    fa = [s for s in a if s.shift is None]
    assert len(fa) == 8 and all(s.radius == pytest.approx(0.15 * ply_radius(0.3, 2)) for s in fa)
    assert all(x.points.tobytes() == y.points.tobytes() for x, y in zip(a, b))
    fc = [s for s in c if s.shift is None]
    assert any(x.points.tobytes() != y.points.tobytes() for x, y in zip(fa, fc))
    # Fly-aways start at the yarn surface and leave it.
    for s in fa:
        r = np.hypot(s.points[:, 1], s.points[:, 2])
        assert r[0] == pytest.approx(0.3 - s.radius, abs=1e-6) and r[-1] > r[0]
    m = tube_mesh(a, period=(L, 1.0))
    assert is_watertight_modulo_period(m)


def test_materials_split_at_changes():
    c = straight(materials=[0, 2, 2, 1])
    st = sweep(c, YarnSpec(plies=2, ply_twist=0.5))
    assert len(st) == 2 * 3
    assert all(s.shift is None for s in st)
    for s in st:
        x = s.points[:, 0]
        mid = 0.5 * (x[1:] + x[:-1]) % L
        seg = np.floor(mid / (L / 4)).astype(int)
        assert np.all(np.asarray([0, 2, 2, 1])[seg] == s.material)
    # Pieces of one ply cover one period exactly, sharing end points.
    ply0 = st[:3]
    assert sum(np.ptp(s.points[:, 0]) for s in ply0) == pytest.approx(L)
    for a, b in zip(ply0[:-1], ply0[1:]):
        assert np.allclose(a.points[-1], b.points[0])
    m = tube_mesh(st, period=(L, 1.0))
    assert set(np.unique(m.face_material)) == {0, 1, 2}
    assert is_watertight_modulo_period(m)


def test_bezier_and_polyline_helpers():
    pts = np.array([[0, 0, 0], [1, 1, 0], [2, 0, 1.0]])
    c = polyline_curve(pts, 0.1, 3, [1, 2])
    assert c.n_segments == 2 and c.yarn == 3 and list(c.materials) == [1, 2]
    p = bezier_points(c, 3)
    assert p.shape == (7, 3) and np.allclose(p[::3], pts)
    cs = polyline_curve(pts, 0.1, 3, 0, shift=(3, 0, 0), smooth=True)
    assert bezier_points(cs, 4).shape == (12, 3)
    assert periodicity_error(cs) < 1e-12
    assert np.allclose(bezier_points(cs, 1), pts)
    with pytest.raises(InputError):
        bezier_points(c, 0)
    with pytest.raises(InputError):
        polyline_curve(pts[:1], 0.1, 0)


def test_tube_mesh_errors_and_cloth_mesh():
    with pytest.raises(InputError):
        tube_mesh([])
    with pytest.raises(InputError):
        tube_mesh(sweep(straight()), sides=2)
    tile = ClothTile("yarn", (L, 1.0), [straight()], sweep(straight()), ("wool",), "one")
    m = cloth_mesh(tile, sides=5)
    assert m.n_faces == 2 * 5 * len(tile.strands[0].points) and m.material_names == ("wool",)
    _, err = weld_modulo_period(m)
    assert err < 1e-9

"""Mesh visibility (thesis 7.2/7.3): flat planes, heightfield equivalence, periodic re-entry."""

import numpy as np
import pytest

from precompute import directions, surfaces as surface, visibility
from precompute.visibility import mesh as meshvis
from precompute.visibility.shadows.lights import interpolated_shadows, ray_traced_shadows
from precompute.transport import surface_lookup
from precompute.geometry.tile import MeshTile
from precompute.geometry.tube import cloth_mesh
from precompute.geometry.weave import WeaveSpec, build_weave
from precompute.core.raycast import TileScene
from precompute.visibility import heightfield_mesh
from tests.precompute.tiles import bumpy


def hf_tile(h, periodic=True):
    v, f = heightfield_mesh(h, (1.0, 1.0), periodic)
    return MeshTile(v, f, (1.0, 1.0) if periodic else None)


@pytest.mark.parametrize("kind", ["atlas", "vertices"])
def test_flat_plane_nothing_is_blocked(kind):
    m = hf_tile(np.zeros((8, 8)))
    s = surface.atlas_surface(m, 32) if kind == "atlas" else surface.vertex_surface(m)
    d = directions.sphere(64)
    vis = meshvis.surface_visibility(s, d)
    up = d.vectors[:, 2] > 0
    assert vis.escaped.shape == (64, s.n_samples) and vis.face.dtype == np.int32
    assert vis.escaped[np.ix_(up, s.valid)].all()
    assert not vis.traced[~up].any() and not vis.escaped[~up].any()
    assert not vis.hit.any() and vis.capped == 0
    assert np.all(vis.blocked_fraction() == 0)
    # Default: 128 directions over the sphere.
    assert len(meshvis.surface_visibility(s).directions) == 128


def test_mesh_visibility_equals_heightfield_visibility():
    """The vertex table of a heightfield mesh has one entry per texel: its rays
    must see what the heightfield code (an independent implementation) sees."""
    h = bumpy(24, amp=0.2)
    d = directions.sphere(96)
    hv = visibility.heightfield(h, (1.0, 1.0), d)
    s = surface.vertex_surface(hf_tile(h))
    vis = meshvis.surface_visibility(s, d)
    j = np.floor(s.positions[:, 0] * 24).astype(int) % 24
    i = np.floor(s.positions[:, 1] * 24).astype(int) % 24
    esc_h = hv.escaped.reshape(len(d), -1)[:, i * 24 + j]
    traced_h = (hv.normals.reshape(-1, 3)[i * 24 + j] @ d.vectors.T).T > 0
    both = traced_h & vis.traced
    assert both.sum() > 0.4 * both.size
    assert (traced_h != vis.traced).mean() < 0.01  # normals differ slightly (central differences vs area-weighted)
    assert np.mean(esc_h[both] != vis.escaped[both]) < 0.01
    assert 0.05 < 1 - vis.escaped[both].mean() < 0.95  # the test means something
    # Where both hit, they hit the same point.
    hit = both & ~esc_h & ~vis.escaped
    di, si = np.nonzero(hit)
    p = s.hit_points(vis.face[di, si], vis.barycentric[di, si])
    uv = hv.hit_uv.reshape(len(d), -1, 2)[di, i[si] * 24 + j[si]]
    diff = np.abs(np.mod(p[:, :2], 1.0) - uv)
    diff = np.minimum(diff, 1 - diff)
    assert np.mean(np.max(diff, axis=1) < 1e-3) > 0.98


def test_periodic_reentry_matches_a_replicated_mesh():
    """Rays of a periodic tile see what they would see in a 9×9 copy of it."""
    h = bumpy(16, amp=0.3)
    m, _ = surface.prepare_mesh(hf_tile(h))
    s = surface.vertex_surface(m)
    # Low rays that travel over several periods, none longer than the 9×9 block allows.
    d = directions.hemisphere(200).vectors
    d = d[(d[:, 2] > 0.12)]
    vis = meshvis.surface_visibility(s, d)
    shifts = [(a, b) for a in range(-4, 5) for b in range(-4, 5)]
    big_v = np.concatenate([s.mesh.vertices + (a, b, 0.0) for a, b in shifts])
    big_f = np.concatenate([s.mesh.faces + k * s.mesh.n_vertices for k in range(len(shifts))])
    brute = TileScene(big_v, big_f, period=None)
    di, si = np.nonzero(vis.traced)
    ref = brute.trace(s.origins()[si], d[di])
    got_hit = vis.hit[di, si]
    assert np.mean(got_hit != ref.hit) < 0.002
    ok = got_hit & ref.hit
    assert np.mean(vis.face[di, si][ok] == ref.face[ok] % s.mesh.n_faces) > 0.995
    # Some of those hits were in other periods, some rays escaped.
    far = np.linalg.norm(ref.position[ref.hit, :2] - s.origins()[si][ref.hit, :2], axis=1) > 1.0
    assert far.sum() > 50 and (~ref.hit).sum() > 50


def test_overhanging_triangles_see_the_same():
    """A tile whose triangles are moved by whole periods (geometry overhanging
    the base period) is the same periodic surface."""
    h = bumpy(12, amp=0.25)
    v, f = heightfield_mesh(h, (1.0, 1.0), True)
    tri = v[f]
    move = (np.arange(len(f)) % 3 == 0)
    tri[move, :, 0] += 1.0
    m2 = MeshTile(tri.reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3), (1.0, 1.0))
    d = directions.sphere(48)
    a = meshvis.surface_visibility(surface.vertex_surface(MeshTile(v, f, (1.0, 1.0))), d)
    s2 = surface.vertex_surface(m2)
    assert s2.n_samples == 144  # twins welded across faces and periods
    b = meshvis.surface_visibility(s2, d)
    # Same samples in another order: compare per-direction escape counts.
    assert np.abs(a.escaped.sum(1).astype(int) - b.escaped.sum(1)).max() <= 1


def test_atlas_visibility_and_shadows():
    h = bumpy(16, amp=0.25)
    s = surface.atlas_surface(hf_tile(h), 32)
    d = directions.sphere(128)
    vis = meshvis.surface_visibility(s, d, threads=1)
    assert not vis.traced[:, ~s.valid].any()
    assert vis.distance.dtype == np.float32 and np.all(vis.distance[vis.hit] > 0)
    light = np.array([0.6, 0.1, 0.5])
    light = light / np.linalg.norm(light)
    exact = ray_traced_shadows(s, light)
    smooth = interpolated_shadows(vis, light)
    assert exact.shape == (s.n_samples,) and np.all((smooth >= 0) & (smooth <= 1 + 1e-6))
    facing = s.valid & (s.normals @ light > 0.2)
    assert np.mean(np.abs(exact[facing] - smooth[facing]) < 0.5) > 0.9
    assert 0 < (exact[facing] == 0).mean() < 0.5


def test_reentry_cap():
    h = bumpy(12, amp=0.3)
    s = surface.vertex_surface(hf_tile(h))
    d = np.array([[1.0, 0.02, 0.01]])
    d /= np.linalg.norm(d)
    capped = meshvis.surface_visibility(s, d, max_reentries=0)
    full = meshvis.surface_visibility(s, d, max_reentries=50)
    # Grazing rays wrap around the period several times: without re-entries some stop early.
    assert capped.capped > 0 and full.capped == 0
    assert capped.hit.sum() < full.hit.sum()
    assert capped.escaped[capped.traced & ~capped.hit].all()  # a capped ray counts as seeing the sky


def test_a_woven_tube_mesh_end_to_end():
    """A generated weave (tubes overhanging the period): atlas and vertex table see the same occlusion."""
    m = cloth_mesh(build_weave(WeaveSpec()))
    prepared, warnings = surface.prepare_mesh(m)
    assert warnings == []
    d = directions.sphere(128)
    sa = surface.atlas_surface(m, 64)
    sv = surface.vertex_surface(m)
    assert sa.valid.sum() > 1000
    fa = meshvis.surface_visibility(sa, d).blocked_fraction()
    fv = meshvis.surface_visibility(sv, d).blocked_fraction()
    a = np.average(fa[sa.valid], weights=sa.area[sa.valid])
    b = np.average(fv, weights=sv.area)
    # Coarse tubes (8 sides): vertices sit on the facets' corners, texels on the facets.
    assert 0.2 < b < 0.9 and abs(a - b) < 0.06


def test_rays_that_meet_the_back_of_a_triangle_gather_nothing():
    """A plane running through a closed box: its samples inside the box see the box's walls from
    behind (the inside of a solid, dark); they keep their weight but are not active pairs."""
    plane = hf_tile(np.zeros((8, 8)))
    # A closed box 0.4 wide around the tile centre, z in [-0.2, 0.2], outward normals.
    lo, hi = np.array([0.3, 0.3, -0.2]), np.array([0.7, 0.7, 0.2])
    corners = np.array([[(hi if (k >> a) & 1 else lo)[a] for a in range(3)] for k in range(8)])
    quads = [(0, 2, 6, 4), (1, 5, 7, 3), (0, 4, 5, 1), (2, 3, 7, 6), (0, 1, 3, 2), (4, 6, 7, 5)]
    box_f = [t for a, b, c, d in quads for t in ((a, c, b), (a, d, c))]
    v = np.concatenate([plane.vertices, corners])
    f = np.concatenate([plane.faces, np.asarray(box_f) + len(plane.vertices)])
    m = MeshTile(v, f, (1.0, 1.0))
    # The box faces point outward (the centre lies behind every one of them).
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    cen = v[f].mean(axis=1)
    assert np.all(np.einsum("fc,fc->f", fn[-12:], cen[-12:] - 0.5 * (lo + hi)) > 0)
    s = surface.atlas_surface(m, 64, uv="xatlas")
    d = directions.sphere(64)
    vis = meshvis.surface_visibility(s, d)
    back = meshvis.back_face_hits(s, vis)
    table = surface_lookup(s, vis)
    active = np.zeros(vis.face.shape, bool)
    active.flat[table.pairs] = True
    on_plane = s.valid & (np.abs(s.positions[:, 2]) < 1e-9) & (s.normals[:, 2] > 0.99)
    inside = on_plane & np.all((s.positions[:, :2] > lo[:2] + 0.02) & (s.positions[:, :2] < hi[:2] - 0.02), axis=1)
    outside = on_plane & np.any((s.positions[:, :2] < lo[:2] - 0.05) | (s.positions[:, :2] > hi[:2] + 0.05), axis=1)
    assert inside.sum() > 20 and outside.sum() > 100
    # Inside: every traced ray hits the box from behind, nothing is gathered, the weights stay (dark).
    assert np.all(vis.hit[:, inside] == vis.traced[:, inside])
    assert np.all(back[:, inside] == vis.hit[:, inside])
    assert not active[:, inside].any()
    assert np.allclose(table.weights[:, inside].sum(axis=0), np.pi, rtol=1e-5)
    # Outside: rays that meet the box see its walls from the front and gather.
    hits_out = vis.hit[:, outside]
    assert hits_out.any() and not back[:, outside].any()
    assert np.array_equal(active[:, outside], hits_out)

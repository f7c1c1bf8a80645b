"""Surface discretizations: heightfield texels (6.2), atlases (7.2), vertex tables (7.3), mesh preparation."""

import numpy as np
import pytest

from precompute import directions, surfaces as surface, visibility
from precompute.geometry.checks import boundary_edges
from precompute.surfaces.prepare import edge_lengths
from precompute.core import microbrdf, vectors
from precompute.core.errors import InputError
from precompute.geometry.tile import MeshTile
from precompute.surfaces.heightfield import heightfield_mesh, heightfield_normals, ray_origins, texel_positions
from precompute.transport import Transport, heightfield_lookup, surface_lookup
from precompute.visibility import mesh as meshvis
from precompute.visibility.shadows import ellipses
from precompute.visibility.shadows.fractions import ShadowFractions
from precompute.visibility.shadows.lights import ray_traced_shadows
from tests.precompute.tiles import bumpy


def hf_tile(h, periodic=True, **kw):
    v, f = heightfield_mesh(h, (1.0, 1.0), periodic)
    return MeshTile(v, f, (1.0, 1.0) if periodic else None, **kw)


def plane_with_uv(n=8):
    """A periodic plane [0,1)² whose UVs are its x, y (a bijection into [0, 1)²)."""
    x = np.linspace(0, 1, n + 1)
    xx, yy = np.meshgrid(x, x)
    v = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    f = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    uv = v[f][..., :2] * 0.999
    return v, f, uv


def test_atlas_of_a_flat_plane():
    s = surface.atlas_surface(hf_tile(np.zeros((8, 8))), 32)
    assert s.kind == "atlas" and s.shape == (32, 32) and s.n_samples == 32 * 32
    assert s.positions.shape == (1024, 3) and s.positions.dtype == np.float64
    assert s.normals.dtype == np.float32 and s.tangents.dtype == np.float32 and s.material.dtype == np.int32
    assert s.valid.sum() > 0.5 * 1024
    assert np.allclose(s.normals[s.valid], (0, 0, 1), atol=1e-6)
    assert np.allclose(s.positions[s.valid, 2], 0.0)
    assert np.allclose(np.abs(np.sum(s.tangents * s.normals, axis=1)), 0, atol=1e-6)
    # Texel areas add up to the plane's area (up to rasterization of chart borders).
    assert abs(s.area.sum() - 1.0) < 0.1
    # Gutter texels copy their source sample.
    g = np.flatnonzero(s.gutter)
    assert len(g) and np.all(s.valid[s.source[g]])
    assert np.allclose(s.positions[g], s.positions[s.source[g]])
    assert np.all(s.source[~s.valid & ~s.gutter] == -1)


@pytest.mark.parametrize("kind", ["atlas", "vertices", "heightfield"])
def test_lookups_find_the_hit(kind):
    m = hf_tile(bumpy())
    if kind == "heightfield":
        s = surface.heightfield_surface(bumpy(), (1.0, 1.0))
    else:
        s = surface.atlas_surface(m, 64) if kind == "atlas" else surface.vertex_surface(m)
    rng = np.random.default_rng(0)
    face = rng.integers(0, s.mesh.n_faces, 500)
    b = rng.random((500, 2))
    b = np.where(b.sum(1, keepdims=True) > 1, 1 - b, b)
    idx, w = s.locate(face, b)
    assert idx.shape == (500, s.taps) and w.shape == (500, s.taps) and w.dtype == np.float32
    assert np.allclose(w.sum(1), 1, atol=1e-5) and np.all(w >= 0)
    assert np.all(s.valid[idx[w > 0]])
    near = s.nearest(face, b)
    assert near.shape == (500,) and np.all(s.valid[near])
    p = s.hit_points(face, b)
    # Interpolated sample positions reproduce the hit (periodic twins aside: a flat-ish tile, xy wrap).
    d = np.abs(p - s.positions[near])
    d[:, :2] = np.minimum(d[:, :2], 1 - d[:, :2])
    spacing = 1 / 64 if kind == "atlas" else 1 / 24
    assert np.max(np.linalg.norm(d, axis=1)) < 1.5 * spacing * 1.5


@pytest.mark.parametrize("periodic", [True, False])
def test_heightfield_surface_is_the_texture(periodic):
    h = bumpy(16, amp=0.3)
    ext = (1.0, 1.5)
    s = surface.heightfield_surface(h, ext, periodic)
    assert s.kind == "heightfield" and s.shape == (16, 16) and s.n_samples == 256 and s.taps == 4
    assert np.array_equal(s.positions, texel_positions(h, ext).reshape(-1, 3))
    n = heightfield_normals(h, ext, periodic)
    assert s.normals.dtype == np.float32 and np.array_equal(s.normals, n.reshape(-1, 3).astype(np.float32))
    # Ray origins are the heightfield's own (from the stored float32 normals).
    assert np.array_equal(s.origins(), ray_origins(h, ext, n.astype(np.float32).astype(np.float64)).reshape(-1, 3))
    assert np.allclose(np.einsum("tc,tc->t", s.tangents, s.normals), 0, atol=1e-6) and np.all(s.tangents[:, 0] > 0)
    assert s.valid.all() and not s.gutter.any() and np.array_equal(s.source, np.arange(256))
    # Each texel's triangle has the texel's grid vertex as a corner.
    corners = s.mesh.vertices[s.mesh.faces[s.sample_face]]
    assert np.all(np.min(np.linalg.norm(corners - s.positions[:, None], axis=2), axis=1) == 0)
    # Tangent-plane footprints cover the surface: the grid mesh's area, up to
    # the missing border cells of an open tile.
    mesh_area = vectors.face_areas(s.mesh.vertices, s.mesh.faces).sum()
    assert abs(s.area.sum() - mesh_area) < (0.02 if periodic else 0.15) * mesh_area
    assert np.array_equal(s.fill(np.arange(256.0).reshape(16, 16)), np.arange(256.0).reshape(16, 16))
    with pytest.raises(InputError, match="material"):
        surface.heightfield_surface(h, ext, periodic, material=np.zeros(3, int))


@pytest.mark.parametrize("periodic", [True, False])
def test_a_heightfield_surface_through_the_mesh_path_gives_the_heightfield_results(periodic):
    """One engine, several surfaces: visibility, lookup, shadows and transport agree."""
    h = bumpy(20, amp=0.3)
    d = directions.sphere(192)
    s = surface.heightfield_surface(h, (1.0, 1.0), periodic)
    hv = visibility.heightfield(h, (1.0, 1.0), d, periodic)
    sv = meshvis.surface_visibility(s, d)
    assert np.array_equal(sv.escaped, hv.escaped.reshape(len(d), -1))
    ht, st = heightfield_lookup(hv), surface_lookup(s, sv)
    assert np.array_equal(st.pairs, ht.pairs) and np.allclose(st.weights, ht.weights, rtol=1e-6, atol=1e-7)
    light = np.array([0.5, 0.2, 0.8]) / np.linalg.norm([0.5, 0.2, 0.8])
    view = np.array([0.0, 0.3, 1.0]) / np.linalg.norm([0.0, 0.3, 1.0])
    lv = ray_traced_shadows(s, light)
    assert np.array_equal(lv, ellipses.ray_traced(hv, light).reshape(-1))
    assert np.array_equal(ShadowFractions.fit(sv, 16).fractions, ShadowFractions.fit(hv, 16).fractions)
    mats = [((0.6, 0.5, 0.4), 0.2, 20.0, "phong")]
    a = Transport(ht, microbrdf.from_materials(np.zeros(h.shape, np.int32), mats)).run(
        light, view, bounces=3, light_visibility=lv.reshape(h.shape))
    b = Transport(st, microbrdf.from_materials(s.material, mats)).run(light, view, bounces=3, light_visibility=lv)
    assert np.allclose(a.total.reshape(-1, 3), b.total.reshape(-1, 3), rtol=1e-5, atol=1e-6)
    assert a.indirect.max() > 0.01  # the bounces carry light


def test_vertex_table_merges_periodic_twins_and_has_smooth_normals():
    h = bumpy()
    s = surface.vertex_surface(hf_tile(h))
    assert s.kind == "vertices" and s.shape == (24 * 24,)
    assert np.allclose(s.area.sum(), vectors.face_areas(s.mesh.vertices, s.mesh.faces).sum())
    # Entries sit at texel centres; normals agree with the heightfield's central differences.
    hn = heightfield_normals(h, (1.0, 1.0)).reshape(-1, 3)
    j = np.floor(s.positions[:, 0] * 24).astype(int) % 24
    i = np.floor(s.positions[:, 1] * 24).astype(int) % 24
    assert len(np.unique(i * 24 + j)) == 24 * 24
    assert np.max(np.linalg.norm(s.normals - hn[i * 24 + j], axis=1)) < 0.02


def test_refinement_splits_long_edges_without_cracks():
    m, _ = surface.prepare_mesh(hf_tile(bumpy(8)))
    r = surface.refine(m, 0.05)
    e = edge_lengths(r.vertices, r.faces)
    assert e.max() <= 0.05 + 1e-12
    assert np.isclose(vectors.face_areas(r.vertices, r.faces).sum(), vectors.face_areas(m.vertices, m.faces).sum(),
                      rtol=0.02)
    # No T-junctions: open edges only at the tile border, and they still match (prepare_mesh passes).
    surface.prepare_mesh(r)
    inner = boundary_edges(r.faces)
    xy = r.vertices[inner][..., :2]
    border = np.any(np.all(np.isclose(xy, xy.min(axis=(0, 1))) | np.isclose(xy, xy.max(axis=(0, 1))), axis=1), axis=1)
    assert border.all()
    s = surface.vertex_surface(m, max_edge=0.05)
    assert s.n_samples > 64 and np.allclose(np.linalg.norm(s.normals, axis=1), 1, atol=1e-5)


def test_mesh_uvs_are_used_when_bijective():
    v, f, uv = plane_with_uv()
    m = MeshTile(v, f, (1.0, 1.0), uv=uv)
    assert surface.mesh_uv_problem(m) is None
    s = surface.atlas_surface(m, 32, uv="mesh")
    assert np.allclose(s.face_uv, uv, atol=1e-6)
    # A texel's point is where its UV says.
    k = np.flatnonzero(s.valid)
    rows = k // 32
    cols = k % 32
    assert np.allclose(s.positions[k, 0], (cols + 0.5) / 32 / 0.999, atol=1e-5)
    assert np.allclose(s.positions[k, 1], (rows + 0.5) / 32 / 0.999, atol=1e-5)
    assert surface.atlas_surface(m, 32).face_uv is not None  # "auto" takes them too


def test_overlapping_or_degenerate_uvs_are_rejected():
    v, f, uv = plane_with_uv()
    folded = uv.copy()
    folded[len(f) // 2:] = folded[:len(f) // 2]  # two triangles on every point
    m = MeshTile(v, f, (1.0, 1.0), uv=folded)
    assert "overlap" in surface.mesh_uv_problem(m)
    with pytest.raises(InputError, match="UVs cannot be used"):
        surface.atlas_surface(m, 32, uv="mesh")
    s = surface.atlas_surface(m, 32)  # auto: a new atlas from xatlas
    assert not np.allclose(s.face_uv, folded)
    assert s.valid.sum() > 200
    flat = uv.copy()
    flat[3] = flat[3, 0]
    assert "zero area" in surface.mesh_uv_problem(MeshTile(v, f, (1.0, 1.0), uv=flat))
    outside = uv + 0.5
    assert "leave" in surface.mesh_uv_problem(MeshTile(v, f, (1.0, 1.0), uv=outside))


def test_prepare_drops_degenerate_faces_and_computes_normals():
    v, f = heightfield_mesh(bumpy(8), (1.0, 1.0), True)
    v2 = np.concatenate([v, [(v[0] + v[1]) / 2]])
    f2 = np.concatenate([f, [[0, 0, 1], [0, 1, len(v)]]])  # repeated vertex; zero area (collinear)
    m, warnings = surface.prepare_mesh(MeshTile(v2, f2, (1.0, 1.0)))
    assert m.n_faces == len(f)
    assert len(warnings) == 1 and "2 degenerate" in warnings[0]
    assert m.normals is not None and m.normals.dtype == np.float32
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1, atol=1e-6)
    # Border vertices share their twin's normal.
    assert np.allclose(m.normals[0], m.normals[8], atol=1e-6)


def test_open_border_and_oversized_meshes_are_one_line_errors():
    v, f = heightfield_mesh(bumpy(8), (1.0, 1.0), True)
    # Lift the last row of vertices: the border y=max no longer matches y=min.
    v2 = v.copy()
    v2[-9:, 2] += 0.2
    with pytest.raises(InputError, match="open at the tile border") as e:
        surface.prepare_mesh(MeshTile(v2, f, (1.0, 1.0)))
    assert "\n" not in str(e.value) and "does not match" in str(e.value)
    # A mesh of three repeats is not one tile.
    big = v * np.array([3.0, 1.0, 1.0])
    with pytest.raises(InputError, match="spans 3.00 periods"):
        surface.prepare_mesh(MeshTile(big, f, (1.0, 1.0)))
    with pytest.raises(InputError, match="degenerate"):
        surface.prepare_mesh(MeshTile(v, [[0, 0, 1]], (1.0, 1.0)))
    # An isolated mesh may be open.
    m, w = surface.prepare_mesh(MeshTile(v, f, None))
    assert w == []


def test_bad_options():
    m = hf_tile(np.zeros((4, 4)))
    with pytest.raises(InputError):
        surface.atlas_surface(m, 2)
    with pytest.raises(InputError):
        surface.atlas_surface(m, 16, uv="nope")
    with pytest.raises(InputError):
        surface.vertex_surface(m, max_edge=-1.0)
    with pytest.raises(InputError):
        surface.make_surface(m, "voxels")

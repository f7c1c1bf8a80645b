"""Method of Dependent Tests against physics and an independent path tracer."""

import numpy as np
import pytest

from precompute import directions, visibility
from precompute.core import microbrdf
from precompute.core.errors import InputError
from precompute.measure import pathtracer
from precompute.measure.pathtracer_adapters import HeightfieldPaths, MeshPaths
from precompute.visibility.shadows import ellipses as shadows
from precompute.transport import Transport, heightfield_lookup, surface_lookup, table_from_taps
from precompute.visibility import mesh as meshvis
from precompute.visibility.shadows.lights import ray_traced_shadows
from precompute import surfaces as surface
from precompute.geometry.tile import MeshTile
from tests.precompute.tiles import bumpy


LIGHT = np.array([0.5, 0.2, 0.8]) / np.linalg.norm([0.5, 0.2, 0.8])
VIEW = np.array([0.1, -0.3, 0.95]) / np.linalg.norm([0.1, -0.3, 0.95])


def mdt(h, brdf, n_dirs, bounces, environment=None, light=LIGHT, view=VIEW):
    vis = visibility.heightfield(h, (1.0, 1.0), directions.sphere(n_dirs))
    tr = Transport(heightfield_lookup(vis), brdf)
    lv = shadows.ray_traced(vis, light)
    return tr.run(light, view, bounces=bounces, light_visibility=lv, environment=environment)


def test_flat_plane_direct_is_lambert_and_nothing_scatters():
    h = np.zeros((8, 8))
    b = microbrdf.uniform(h.shape, albedo=(0.6, 0.4, 0.2))
    res = mdt(h, b, 64, 3)
    assert np.allclose(res.direct, np.array([0.6, 0.4, 0.2]) / np.pi * LIGHT[2], rtol=1e-5)
    assert np.all(res.indirect == 0)


@pytest.mark.slow
@pytest.mark.parametrize("specular", [0.0, 0.3])
def test_dependent_tests_match_the_path_tracer(specular):
    """Each bounce of the dependent-test transport equals the Monte Carlo
    reference within its statistical error (plus a small quadrature error
    of the finite direction set)."""
    h = bumpy(24)
    albedo = (0.8, 0.5, 0.2) if specular == 0 else (0.6, 0.4, 0.2)
    b = microbrdf.uniform(h.shape, albedo=albedo, specular=specular, exponent=4.0)
    res = mdt(h, b, 1024 if specular == 0 else 512, 3)
    ref = pathtracer.render(HeightfieldPaths(h, (1.0, 1.0), b), LIGHT, VIEW, bounces=3, samples=384, seed=11)
    # Direct light: both exact and identical.
    assert np.allclose(res.direct, ref.orders[0], rtol=1e-4, atol=1e-7)
    texels = h.size
    for k in (1, 2, 3):
        got = res.bounces[k - 1].reshape(-1, 3).mean(axis=0)
        want = ref.orders[k].reshape(-1, 3).mean(axis=0)
        # Standard error of the tile mean (texels are independent estimates).
        se = np.sqrt((ref.stderr[k].reshape(-1, 3) ** 2).sum(axis=0)) / texels
        assert np.all(np.abs(got - want) <= 4 * se + 0.03 * want), (k, got, want, se)
        # Per texel too: the residual is of the size of the reference's noise.
        resid = res.bounces[k - 1] - ref.orders[k]
        noise = np.sqrt((ref.stderr[k] ** 2).mean())
        assert np.sqrt((resid ** 2).mean()) < 1.6 * noise + 0.05 * want.mean()


@pytest.mark.slow
def test_furnace_conserves_energy():
    """Albedo 1, uniform environment of radiance 1, no sun: with enough
    bounces every texel sends radiance 1 — never more — and the series
    converges from below."""
    h = bumpy(20, amp=0.25)
    b = microbrdf.uniform(h.shape, albedo=(1.0, 1.0, 1.0))
    vis = visibility.heightfield(h, (1.0, 1.0), directions.sphere(256))
    tr = Transport(heightfield_lookup(vis), b)
    res = tr.run(LIGHT, VIEW, bounces=40, irradiance=0.0, environment=(1.0, 1.0, 1.0))
    tot = res.total
    assert tot.max() <= 1.0 + 1e-4
    assert tot.min() > 0.97
    partial = np.cumsum([res.direct.mean()] + [x.mean() for x in res.bounces])
    assert np.all(np.diff(partial) >= 0)
    # The path tracer's furnace agrees.
    ref = pathtracer.render(HeightfieldPaths(h, (1.0, 1.0), b), LIGHT, VIEW, bounces=12, samples=64,
                            irradiance=0.0, environment=(1.0, 1.0, 1.0), points=np.arange(0, h.size, 7), seed=2)
    sel = np.arange(0, h.size, 7)
    est = ref.total.reshape(-1, 3)[sel].mean()
    assert abs(est - 1.0) < 0.02


def test_energy_never_grows_with_absorbing_surfaces():
    h = bumpy(16, amp=0.3)
    b = microbrdf.uniform(h.shape, albedo=(0.5, 0.5, 0.5), specular=0.4, exponent=10.0)
    vis = visibility.heightfield(h, (1.0, 1.0), directions.sphere(128))
    tr = Transport(heightfield_lookup(vis), b)
    res = tr.run(LIGHT, VIEW, bounces=4, irradiance=0.0, environment=1.0)
    assert res.total.max() <= 1.0
    means = [x.mean() for x in res.bounces]
    assert all(a > b for a, b in zip(means, means[1:]))


def test_several_views_share_one_transport():
    h = bumpy(12)
    b = microbrdf.uniform(h.shape, specular=0.2)
    vis = visibility.heightfield(h, (1.0, 1.0), directions.sphere(64))
    tr = Transport(heightfield_lookup(vis), b)
    views = [VIEW, (0, 0, 1), (0.6, 0.0, 0.8)]
    many = tr.run(LIGHT, None, views=views, bounces=2)
    for v, r in zip(views, many):
        one = tr.run(LIGHT, v, bounces=2)
        assert np.allclose(one.total, r.total, rtol=1e-5, atol=1e-8)


# ---------------------------------------------------------------- mesh tiles (chapter 7)


def mesh_tile(h):
    v, f = visibility.heightfield_mesh(h, (1.0, 1.0), True)
    return MeshTile(v, f, (1.0, 1.0))


def mesh_transport(s, materials, n_dirs, bounces, light=LIGHT, view=VIEW, environment=None, irradiance=1.0):
    vis = meshvis.surface_visibility(s, directions.sphere(n_dirs))
    tr = Transport(surface_lookup(s, vis), microbrdf.from_materials(s.material, materials))
    lv = ray_traced_shadows(s, light)
    return tr.run(light, view, bounces=bounces, light_visibility=lv, environment=environment,
                  irradiance=irradiance)


@pytest.mark.slow
@pytest.mark.parametrize("kind,specular", [("vertices", 0.0), ("atlas", 0.0), ("vertices", 0.3)])
def test_mesh_dependent_tests_match_the_mesh_path_tracer(kind, specular):
    h = bumpy(24)
    m = mesh_tile(h)
    s = surface.vertex_surface(m) if kind == "vertices" else surface.atlas_surface(m, 40)
    mats = [((0.8, 0.5, 0.2) if specular == 0 else (0.6, 0.4, 0.2), specular, 4.0, "phong")]
    res = mesh_transport(s, mats, 1024 if specular == 0 else 512, 3)
    assert res.direct.shape == tuple(s.shape) + (3,)
    pts = np.flatnonzero(s.valid)[::2]
    ref = pathtracer.render(MeshPaths(s, mats), LIGHT, VIEW, bounces=3, samples=128, points=pts, seed=5)
    flat = lambda a: a.reshape(-1, 3)[pts]  # noqa: E731
    assert np.allclose(flat(res.direct), flat(ref.orders[0]), rtol=1e-4, atol=1e-7)
    for k in (1, 2, 3):
        got = flat(res.bounces[k - 1]).mean(axis=0)
        want = flat(ref.orders[k]).mean(axis=0)
        se = np.sqrt((flat(ref.stderr[k]) ** 2).sum(axis=0)) / len(pts)
        assert np.all(np.abs(got - want) <= 4 * se + 0.04 * want), (k, got, want, se)


@pytest.mark.slow
def test_atlas_and_vertex_table_agree_on_a_smooth_tile():
    h = bumpy(32, amp=0.12)
    m = mesh_tile(h)
    mats = [((0.8, 0.6, 0.4), 0.0, 4.0, "phong")]
    sv = surface.vertex_surface(m)
    sa = surface.atlas_surface(m, 96)
    rv = mesh_transport(sv, mats, 512, 2)
    ra = mesh_transport(sa, mats, 512, 2)
    # Common points: the mesh vertices, looked up in the atlas with its primary lookup.
    mesh = sv.mesh
    corner = np.repeat(np.arange(mesh.n_faces), 3)
    bary = np.tile(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), (mesh.n_faces, 1))
    entry = sv.vertex_entry[mesh.faces.reshape(-1)]
    idx, w = sa.locate(corner, bary)
    for name in ("direct", "indirect"):
        a = np.einsum("rk,rkc->rc", w, getattr(ra, name).reshape(-1, 3)[idx])
        b = getattr(rv, name).reshape(-1, 3)[entry]
        rel = np.abs(a - b).mean() / b.mean()
        assert rel < 0.04, (name, rel)
    assert abs(ra.indirect.reshape(-1, 3)[sa.valid].mean() / rv.indirect.mean() - 1) < 0.03


@pytest.mark.parametrize("kind", ["vertices", "atlas"])
def test_furnace_on_a_closed_periodic_mesh(kind):
    """Albedo 1, white environment, no sun: every sample sends radiance 1, never more."""
    m = mesh_tile(bumpy(16, amp=0.25))
    s = surface.vertex_surface(m) if kind == "vertices" else surface.atlas_surface(m, 32)
    res = mesh_transport(s, [((1.0, 1.0, 1.0), 0.0, 1.0, "phong")], 256, 40, irradiance=0.0,
                         environment=(1.0, 1.0, 1.0))
    tot = res.total.reshape(-1, 3)[s.valid]
    assert tot.max() <= 1.0 + 1e-4
    assert tot.min() > 0.97
    if kind == "atlas":
        # Gutter texels show their source sample, empty texels nothing.
        flat = res.total.reshape(-1, 3)
        assert np.allclose(flat[s.gutter], flat[s.source[s.gutter]])
        assert np.all(flat[s.source < 0] == 0)


def test_furnace_on_an_isolated_closed_mesh():
    """A convex closed mesh sees only the environment: radiance exactly 1."""
    v = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    f = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                  [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
    s = surface.vertex_surface(MeshTile(v, f, None), max_edge=0.3)
    res = mesh_transport(s, [((1.0, 1.0, 1.0), 0.0, 1.0, "phong")], 256, 3, irradiance=0.0,
                         environment=(1.0, 1.0, 1.0))
    facing = s.normals @ VIEW > 0
    assert facing.sum() > 20
    # Smooth normals interpolated over the cube's faces tilt a few rays into the
    # own face: they come back after a bounce, a tiny amount of light is still in flight.
    assert np.allclose(res.total[facing], 1.0, atol=3e-3)
    assert res.total.max() <= 1.0 + 1e-5
    assert np.all(res.total[~facing] == 0)  # samples facing away from the viewer send it nothing


def test_generic_taps_reproduce_the_heightfield_table():
    h = bumpy(12)
    vis = visibility.heightfield(h, (1.0, 1.0), directions.sphere(64))
    a = heightfield_lookup(vis)
    b = table_from_taps(
        directions=a.directions, normals=a.normals, weights=a.weights, cosines=a.cosines, escaped=a.escaped,
        active=(~a.escaped) & (a.weights > 0), taps=a.targets[a.taps] % a.n_texels,
        tap_weights=a.tap_weights / a.pair_weights[:, None], nearest=a.targets[a.nearest] % a.n_texels,
        shape=a.shape,
    )
    assert np.array_equal(a.targets, b.targets) and np.array_equal(a.taps, b.taps)
    assert np.allclose(a.tap_weights, b.tap_weights, atol=1e-6)
    with pytest.raises(InputError, match=r"taps must be \(M,k\) for the \d+ active pairs"):
        table_from_taps(directions=a.directions, normals=a.normals, weights=a.weights, cosines=a.cosines,
                        escaped=a.escaped, active=(~a.escaped) & (a.weights > 0), taps=a.taps[:5],
                        tap_weights=a.tap_weights[:5], nearest=a.nearest[:5], shape=a.shape)


def test_a_batch_of_lights_runs_the_same_sums_as_one_light():
    """Transport.run_many (stacked lights, bounces summed) equals Transport.run per light and view."""
    s = surface.vertex_surface(mesh_tile(bumpy(12)))
    vis = meshvis.surface_visibility(s, directions.sphere(64))
    brdf = microbrdf.from_materials(s.material, [((0.6, 0.5, 0.4), 0.2, 12.0, "phong")])
    tr = Transport(surface_lookup(s, vis), brdf, areas=s.area)
    lights = directions.hemisphere(3).vectors
    views = [VIEW, (0.0, 0.0, 1.0)]
    shade = np.stack([ray_traced_shadows(s, l) for l in lights])
    scale = np.array([1.0, 0.9, 0.8])
    many = tr.run_many(lights, views, bounces=3, light_visibility=shade, irradiance_scale=scale)
    assert many.indirect.shape == (2, 3) + tuple(s.shape) + (3,)
    assert many.sample_radiance.shape == tuple(s.shape) + (3, 3)
    for i, l in enumerate(lights):
        for j, v in enumerate(views):
            one = tr.run(l, v, bounces=3, light_visibility=shade[i] * scale[i])
            facing = s.normals @ np.asarray(v) / np.linalg.norm(v) > 0  # run sends nothing from the others
            assert np.allclose(many.indirect[j, i][facing], one.indirect[facing], rtol=1e-4, atol=1e-7)


def test_gathers_with_sample_areas_receive_no_more_than_is_sent():
    """With areas, conserve_factor scales a gather down to the flux the samples send, never up."""
    s = surface.vertex_surface(mesh_tile(bumpy(12, amp=0.3)))
    vis = meshvis.surface_visibility(s, directions.sphere(32))
    table = surface_lookup(s, vis)
    brdf = microbrdf.from_materials(s.material, [((0.8, 0.8, 0.8), 0.0, 1.0, "phong")])
    tr = Transport(table, brdf, areas=s.area)
    y = np.random.default_rng(0).random((len(table.targets), 6)).astype(np.float32) ** 4  # a few bright entries
    area = np.asarray(s.area, np.float64).reshape(-1)
    hitw = np.bincount(table.pair_texel, weights=table.pair_weights, minlength=table.n_texels)
    sent = (area * hitw) @ tr.sample_mean(y)
    for lookup, z in (("primary", table.primary(y)), ("secondary", table.secondary(y))):
        f = tr.conserve_factor(y, lookup)
        got = area[table.pair_texel] @ z
        assert f.shape == (6,) and np.all((f > 0) & (f <= 1))
        assert np.all(f * got <= sent * (1 + 1e-4))
        assert np.allclose(f, np.minimum(1.0, sent / got), rtol=1e-4)
    assert np.all(Transport(table, brdf).conserve_factor(y, "primary") == 1)

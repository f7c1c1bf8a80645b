"""Virtual gonioreflectometer of mesh tiles (thesis 7.4.1) against physics and geometry."""

import numpy as np
import pytest

from precompute import directions
from precompute.measure import meshgonio, raygrid
from precompute.core.errors import InputError
from precompute.geometry.tile import MeshTile
from tests.precompute.tiles import GREY, WHITE, bars, box, plane, sheet


# ------------------------------------------------------------------ tests
@pytest.mark.parametrize("bounces,kw", [(0, {}), (2, {"discretization": "vertices"}),
                                        (2, {"discretization": "atlas", "resolution": 16})])
def test_flat_lambertian_plane_is_albedo_over_pi(bounces, kw):
    lights = directions.hemisphere(9).vectors
    views = directions.hemisphere(7).vectors
    t = meshgonio.mesh_brdf(plane(), [((0.7, 0.5, 0.3), 0.0, 20.0, "phong")], lights, views,
                            bounces=bounces, res=16, directions=32, **kw)
    assert t.values.shape == (9, 7, 3)
    assert np.allclose(t.values, np.array([0.7, 0.5, 0.3]) / np.pi, rtol=1e-5, atol=0)
    assert np.allclose(t.direct, t.values)
    assert np.all(t.transparency == 0)


def test_plane_bsdf_is_opaque_and_dark_from_the_other_side():
    lights = directions.sphere(12).vectors
    views = directions.sphere(10).vectors
    t = meshgonio.mesh_brdf(plane(), GREY, lights, views, sphere=True, bounces=0, res=8)
    same_side = np.sign(lights[:, 2])[:, None] == np.sign(views[:, 2])[None, :]
    assert np.allclose(t.values[same_side], 0.8 / np.pi, rtol=1e-5)
    assert np.all(t.values[~same_side] == 0)
    assert np.all(t.transparency == 0)


@pytest.mark.slow
def test_albedo_one_reflects_at_most_what_arrives():
    """Closed sheet, no transmission: ∫ f cos θ_v dω_v ≤ 1 for every light, within Monte Carlo error.

    The ray-grid estimate is repeated with three jitter seeds; its error is
    the standard error of their mean (σ/√3). Before the flux scale of the
    smooth normals and the conserving gathers (TileRays.flux_scale,
    MeshGonio.sample_scale, Transport.conserve_factor) this tile reflected up
    to 1.025 with three bounces.
    """
    dset = directions.hemisphere(200)
    views = dset.vectors
    w = dset.fan_areas()  # solid angle per view direction
    lights = directions.hemisphere(5).vectors
    g = meshgonio.MeshGonio(sheet(12), WHITE, bounces=3, directions=64)
    runs = [meshgonio.mesh_brdf(None, None, lights, views, res=24, seed=k, gonio=g) for k in range(3)]
    refl = np.array([(t.values[..., 0] * views[None, :, 2] * w[None]).sum(axis=1) for t in runs])
    refl_direct = np.array([(t.direct[..., 0] * views[None, :, 2] * w[None]).sum(axis=1) for t in runs])
    mean = refl.mean(axis=0)
    err = refl.std(axis=0, ddof=1) / np.sqrt(len(runs))
    assert np.all(mean <= 1.0 + 3 * err), (mean, err)
    # The test can tell a 1 % gain (the grazing light, l_z = 0.1, divides its noise by l_z: 2 %).
    assert np.all(3 * err[lights[:, 2] > 0.2] < 0.01) and np.all(3 * err < 0.02), err
    assert np.all(refl_direct.mean(axis=0) < 0.9)  # the bumps shadow and mask
    assert np.all(mean > refl_direct.mean(axis=0) + 0.05)
    assert all(np.all(t.transparency == 0) for t in runs)


def test_flux_scale_removes_the_gain_of_smooth_normals():
    """The smooth normals of a coarse bumpy sheet over-count a light's flux; the scale is its inverse."""
    from precompute.surfaces import prepare_mesh

    mesh, _ = prepare_mesh(sheet(12))  # area-weighted vertex normals computed by prepare_mesh
    g = raygrid.TileRays(mesh)
    v, f = mesh.vertices, mesh.faces
    fn2 = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # 2·area·n_g
    # Independent reference: a fine Monte Carlo integral of ⟨n_s, l⟩⁺ over every triangle.
    rng = np.random.default_rng(2)
    r = rng.random((4000, 2))
    r = np.where(r.sum(1, keepdims=True) > 1, 1 - r, r)  # uniform barycentrics
    w = np.stack([1 - r[:, 0] - r[:, 1], r[:, 0], r[:, 1]], 1)
    ns = np.einsum("pk,fkc->fpc", w, mesh.normals.astype(np.float64)[f])
    ns /= np.linalg.norm(ns, axis=2, keepdims=True)
    area = 0.5 * np.linalg.norm(fn2, axis=1)
    for l in directions.hemisphere(6).vectors:
        geo = 0.5 * np.clip(fn2 @ l, 0, None).sum()
        assert np.isclose(0.5 * (fn2 @ l).sum(), l[2], atol=1e-9) and geo >= l[2] - 1e-9  # signed: l_z
        smooth = area @ np.clip(ns @ l, 0, None).mean(axis=1)
        assert np.isclose(g.flux_scale(l), min(1.0, geo / smooth), atol=2e-3)
    assert g.flux_scale([0, 0, 1.0]) < 0.985  # the gain this corrects (2–3 % on this tile)
    assert raygrid.TileRays(plane()).flux_scale([0.3, 0.2, 0.9]) == 1.0


@pytest.mark.slow
def test_reciprocity_within_monte_carlo_error():
    d = directions.hemisphere(10).vectors
    # Faceted sheet (face normals): the direct term is symmetric in (l, v) in expectation.
    t = meshgonio.mesh_brdf(sheet(12), GREY, d, d, bounces=0, res=64)
    s = t.direct
    assert np.abs(s - s.transpose(1, 0, 2)).mean() / s.mean() < 0.01
    # With smooth normals and two bounces of the dependent-test transport.
    t = meshgonio.mesh_brdf(sheet(12, normals=True), GREY, d, d, bounces=2, res=48, directions=64,
                            discretization="vertices")
    v = t.values
    assert np.abs(v - v.transpose(1, 0, 2)).mean() / v.mean() < 0.04


@pytest.mark.parametrize("width", [0.2, 0.5])
def test_bars_transparency_is_the_open_area(width):
    thick = 0.15
    tile = bars(width, thick)
    theta = np.radians([0.0, 20.0, 35.0])
    # Views tilted across the bars (in the y–z plane) and along them (x–z plane).
    across = np.stack([np.zeros(3), np.sin(theta), np.cos(theta)], 1)
    along = np.stack([np.sin(theta), np.zeros(3), np.cos(theta)], 1)
    tr = raygrid.transparency(tile, np.concatenate([across, along]), res=64)
    open_across = np.maximum(0.0, 1.0 - (width + thick * np.tan(theta)))
    assert np.allclose(tr[:3], open_across, atol=1.5 / 64)
    assert np.allclose(tr[3:], 1.0 - width, atol=1.5 / 64)
    # The BRDF table reports the same transparency.
    t = meshgonio.mesh_brdf(tile, GREY, [[0, 0, 1.0]], across, bounces=0, res=64)
    assert np.allclose(t.transparency, tr[:3])


def test_grid_of_crossed_bars_has_the_analytic_open_area():
    w = 0.25
    tr = raygrid.transparency(bars(w, 0.1, cross=True), [[0, 0, 1.0], [0, 0, -1.0]], res=64, jitter=False)
    assert np.allclose(tr, (1 - w) ** 2, atol=1e-9)


def test_bsdf_sees_light_from_below_through_holes():
    tile = bars(0.3, 0.2)
    lights = np.array([[0.0, 0.6, -0.8], [0.0, 0.6, 0.8]])
    views = np.array([[0.0, 0.6, 0.8], [0.0, -0.6, -0.8]])
    t = meshgonio.mesh_brdf(tile, GREY, lights, views, sphere=True, bounces=0, res=64)
    # A light below, a viewer above: the bar sides facing +y are lit through the gaps and seen.
    assert t.values[0, 0, 0] > 0.01
    # Transparency is the same from above and below.
    assert np.isclose(t.transparency[0], t.transparency[1], atol=2 / 64)
    # A closed sheet transmits nothing to the other side.
    s = meshgonio.mesh_brdf(sheet(8), GREY, lights[:1], views[:1], sphere=True, bounces=0, res=16)
    assert s.values[0, 0, 0] == 0 and s.transparency[0] == 0


def test_ray_grid_is_stratified_over_one_period():
    pts = raygrid.ray_grid((2.0, 1.0), 8, supersample=2, seed=3)
    assert pts.shape == (8, 8, 4, 2)
    cell = np.floor(pts / np.array([2.0 / 8, 1.0 / 8])).astype(int)
    assert np.all(cell[..., 0] == np.arange(8)[None, :, None])
    assert np.all(cell[..., 1] == np.arange(8)[:, None, None])
    assert np.array_equal(pts, raygrid.ray_grid((2.0, 1.0), 8, supersample=2, seed=3))


def test_user_errors_are_input_errors():
    with pytest.raises(InputError, match="above the surface"):
        meshgonio.mesh_brdf(plane(), GREY, [[0, 0, -1.0]], [[0, 0, 1.0]], bounces=0)
    with pytest.raises(InputError, match="period"):
        meshgonio.mesh_brdf(MeshTile(vertices=plane().vertices, faces=plane().faces, period=None), GREY,
                            bounces=0)
    with pytest.raises(InputError, match="material"):
        tile = MeshTile(vertices=plane().vertices, faces=plane().faces, period=(1, 1), face_material=[0, 1])
        meshgonio.mesh_brdf(tile, GREY, bounces=0)
    with pytest.raises(InputError, match="horizontal"):
        meshgonio.mesh_brdf(plane(), GREY, [[0, 0, 1.0]], [[1.0, 0, 0]], bounces=0)


# ------------------------------------------------------------------ buried samples, final gathers
def overlapping_bars(low=(0.0, 0.2), high=(0.1, 0.3), width=0.3):
    """A bar along x and a bar along y whose z ranges overlap: each runs through the other."""
    v, f = box(0, 1, 0.5 - width / 2, 0.5 + width / 2, low[0], low[1], "x")
    v2, f2 = box(0.5 - width / 2, 0.5 + width / 2, 0, 1, high[0], high[1], "y")
    f = f + [tuple(i + len(v) for i in t) for t in f2]
    return MeshTile(vertices=v + v2, faces=f, period=(1.0, 1.0), name="overlapping bars")


def sheet_through_bar():
    """The closed bumpy sheet with a bar along x that crosses it: no holes, interpenetrating."""
    s = sheet(12)
    v, f = box(0, 1, 0.35, 0.65, -0.08, 0.12, "x")
    n = len(s.vertices)
    return MeshTile(vertices=np.concatenate([s.vertices, np.asarray(v, float)]),
                    faces=np.concatenate([s.faces, np.asarray(f) + n]), period=(1.0, 1.0), name="sheet+bar")


def _inside_box(p, x0, x1, y0, y1, z0, z1, tol):
    return ((p[:, 0] > x0 + tol) & (p[:, 0] < x1 - tol) & (p[:, 1] > y0 + tol) & (p[:, 1] < y1 - tol)
            & (p[:, 2] > z0 + tol) & (p[:, 2] < z1 - tol))


def _outside_box(p, x0, x1, y0, y1, z0, z1, tol):
    return ((p[:, 0] < x0 - tol) | (p[:, 0] > x1 + tol) | (p[:, 1] < y0 - tol) | (p[:, 1] > y1 + tol)
            | (p[:, 2] < z0 - tol) | (p[:, 2] > z1 + tol))


def test_buried_samples_are_the_ones_inside_the_other_bar():
    g = meshgonio.MeshGonio(overlapping_bars(), GREY, bounces=1, directions=64, discretization="vertices",
                            max_edge=0.05)
    p = g.surface.positions.astype(np.float64)
    tol = 0.02
    bar_x, bar_y = (-1, 2, 0.35, 0.65, 0.0, 0.2), (0.35, 0.65, -1, 2, 0.1, 0.3)
    inside = _inside_box(p, *bar_x, tol) | _inside_box(p, *bar_y, tol)
    outside = _outside_box(p, *bar_x, tol) & _outside_box(p, *bar_y, tol)
    assert inside.sum() > 20
    assert np.all(g.buried[inside]) and not np.any(g.buried[outside])


def test_lookups_skip_buried_samples():
    g = meshgonio.MeshGonio(overlapping_bars(), GREY, bounces=1, directions=64, discretization="vertices",
                            max_edge=0.05)
    t = g.transport.table
    tb = g.buried[t.target_texel[t.taps]]
    some = ~tb.all(axis=1)
    assert np.any(tb[some])  # hits on triangles that cross into the other bar
    assert np.all(t.tap_weights[some][tb[some]] == 0)
    assert np.allclose(t.tap_weights.sum(axis=1), t.pair_weights, rtol=1e-5)  # the weights move, not vanish
    unburied_near = ~g.buried[t.target_texel[t.nearest]]
    assert np.all(unburied_near[some])
    # The hits of a view read the same way.
    r = g.trace_view([0.3, 0.2, 0.93], raygrid.ray_grid(g.period, 32))
    idx, w = g.prepare(r, True)["taps"]
    b = g.buried[idx]
    ok = ~b.all(axis=1)
    assert np.any(b[ok]) and np.all(w[ok][b[ok]] == 0) and np.allclose(w[ok].sum(axis=1), 1.0, atol=1e-5)


@pytest.mark.slow
def test_final_gather_estimates_what_the_samples_interpolate():
    """On a smooth sheet the gather at the hits themselves agrees with the interpolated sample gathers."""
    g = meshgonio.MeshGonio(sheet(16, normals=True), GREY, bounces=2, directions=128, discretization="vertices")
    assert not np.any(g.buried)
    v, l = np.array([0.3, 0.1, 0.95]), np.array([-0.6, 0.3, 0.74])
    v, l = v / np.linalg.norm(v), l / np.linalg.norm(l)
    r = g.trace_view(v, raygrid.ray_grid(g.period, 32))
    prep = g.prepare(r, True)
    assert "gather" in prep and prep["gather"] is None  # nothing buried, no crease
    res = g.indirect(l[None], [v])
    ind, y_mean = res.indirect, res.sample_radiance
    idx, w = prep["taps"]
    interp = np.einsum("hk,hkc->hc", w, ind[0, 0][idx])
    fg = g.crease_gather(r, prep["brdf"], prep["ndv"], np.ones(len(r.face), bool))
    own = g.apply_crease_gather(fg, y_mean)[:, 0]
    assert interp.mean() > 0.01 * 0.8 / np.pi
    assert abs(own.mean() / interp.mean() - 1) < 0.1
    assert np.corrcoef(own[:, 0], interp[:, 0])[0, 1] > 0.8


@pytest.mark.slow
def test_final_gathers_at_creases_reflect_at_most_what_arrives():
    """Albedo 1, a closed sheet with a bar through it: buried samples and crease gathers conserve energy."""
    dset = directions.hemisphere(120)
    views = dset.vectors
    w = dset.fan_areas()
    lights = directions.hemisphere(4).vectors
    g = meshgonio.MeshGonio(sheet_through_bar(), WHITE, bounces=2, directions=64, discretization="vertices",
                            max_edge=0.1)
    assert np.any(g.buried)
    runs = [meshgonio.mesh_brdf(None, None, lights, views, res=24, seed=k, gonio=g) for k in range(3)]
    refl = np.array([(t.values[..., 0] * views[None, :, 2] * w[None]).sum(axis=1) for t in runs])
    mean = refl.mean(axis=0)
    err = refl.std(axis=0, ddof=1) / np.sqrt(len(runs))
    assert np.all(mean <= 1.0 + 3 * err), (mean, err)
    assert np.all(3 * err < 0.02), err
    ref = meshgonio.MeshGonio(sheet_through_bar(), WHITE, bounces=2, directions=64, discretization="vertices",
                              max_edge=0.1, final_gather="none")
    r0 = meshgonio.mesh_brdf(None, None, lights, views, res=24, seed=0, gonio=ref)
    assert not np.allclose(r0.values, runs[0].values)  # the crease gathers did run
    assert np.allclose(r0.direct, runs[0].direct)


def test_final_gather_option_is_checked():
    with pytest.raises(InputError, match="final_gather"):
        meshgonio.MeshGonio(plane(), GREY, bounces=1, directions=16, final_gather="everywhere")

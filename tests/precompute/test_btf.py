"""BTFs of mesh tiles (thesis 7.4.2): consistency with the BRDF, sampling, bundles."""

import numpy as np
import pytest

from precompute.measure import btf as btfmod
from precompute import bundle, directions, bake as pipeline, presets
from precompute.measure import meshgonio
from precompute.core.errors import BundleError, InputError
from tests.precompute.tiles import GREY, bars, sheet

SHINY = [((0.6, 0.5, 0.4), 0.2, 12.0, "phong")]


@pytest.fixture(scope="module")
def engine():
    """One prepared engine (vertex table, 2 bounces) of a bumpy sheet, shared by the tests."""
    from precompute.surfaces import prepare_mesh

    mesh, _ = prepare_mesh(sheet(10, normals=True))
    return meshgonio.MeshGonio(mesh, SHINY, bounces=2, directions=64, discretization="vertices")


@pytest.fixture(scope="module")
def small_btf(engine):
    return btfmod.simulate_btf(engine.mesh, None, views=8, lights=8, res=16, gonio=engine)


def test_btf_average_is_the_brdf_of_the_same_rays(engine, small_btf):
    t = meshgonio.mesh_brdf(engine.mesh, None, small_btf.lights, small_btf.views, res=16, gonio=engine)
    avg = btfmod.average(small_btf)
    assert avg.shape == t.values.shape == (8, 8, 3)
    assert np.allclose(avg, t.values, rtol=1e-5, atol=1e-7)
    # Alpha is the coverage: 1 - transparency per view (0 transparency for a closed sheet).
    assert np.allclose(small_btf.images[..., 3].mean(axis=(1, 2, 3)), 1 - t.transparency)


def test_btf_shapes_and_defaults(small_btf):
    assert small_btf.images.shape == (8, 8, 16, 16, 4)
    assert small_btf.images.dtype == np.float32
    assert small_btf.bounces == 2
    assert np.allclose(small_btf.lights, directions.hemisphere(8).vectors)
    assert btfmod.DEFAULT_VIEWS == btfmod.DEFAULT_LIGHTS == 40 and btfmod.DEFAULT_RESOLUTION == 64


def test_sample_at_a_stored_direction_pair_is_the_stored_image(small_btf):
    r = small_btf.resolution
    i, j = np.meshgrid(np.arange(r), np.arange(r), indexing="ij")
    uv = np.stack([(j + 0.5) / r, (i + 0.5) / r], -1)  # pixel centres, row i along v
    for vi, li in [(0, 0), (3, 5), (7, 2)]:
        got = btfmod.sample(small_btf, uv, small_btf.lights[li], small_btf.views[vi])
        assert np.allclose(got, small_btf.images[vi, li], atol=1e-6)
    # Periodic wrap: uv + 1 reads the same.
    a = btfmod.sample(small_btf, uv[:2, :2], small_btf.lights[1], small_btf.views[1])
    b = btfmod.sample(small_btf, uv[:2, :2] + [1.0, -1.0], small_btf.lights[1], small_btf.views[1])
    assert np.allclose(a, b, atol=1e-6)


def test_a_slowly_moving_light_shows_no_popping(small_btf):
    """Rotating the light by 0.25° steps: every step changes the sample by a small fraction of its range."""
    phi = np.radians(np.arange(0.0, 360.0, 0.25))
    theta = np.radians(40.0)
    lights = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.full_like(phi, np.cos(theta))], 1)
    uv = np.array([0.3, 0.6])
    vals = np.stack([btfmod.sample(small_btf, uv, l, small_btf.views[2])[0] for l in lights])
    steps = np.abs(np.diff(vals, axis=0)).max()
    span = vals.max() - vals.min()
    assert span > 0.01
    assert steps < 0.02 * span
    # Nearest-direction selection would jump by a large part of the range.
    near = np.argmax(lights @ small_btf.lights.T, axis=1)
    jumps = np.abs(np.diff(small_btf.images[2, near, 9, 4, 0])).max()
    assert jumps > 5 * steps


def test_sample_broadcasts_over_uv(small_btf):
    uv = np.random.default_rng(1).random((5, 3, 2))
    out = btfmod.sample(small_btf, uv, [0.2, 0.1, 0.97], [0.0, -0.3, 0.95])
    assert out.shape == (5, 3, 4) and out.dtype == np.float32
    assert np.all(np.isfinite(out))
    with pytest.raises(InputError):
        btfmod.sample(small_btf, np.array([np.nan, 0.0]), [0, 0, 1], [0, 0, 1])


def test_alpha_is_the_coverage_of_a_tile_with_holes():
    tile = bars(0.25, 0.1)
    b = btfmod.simulate_btf(tile, GREY, views=[[0, 0, 1.0]], lights=[[0.3, 0.2, 0.93]], res=32, bounces=0,
                            supersample=2, jitter=False)
    alpha = b.images[0, 0, :, :, 3]
    # Rows (along y) inside the bar are covered, the others open; mean = the bar's share.
    assert np.isclose(alpha.mean(), 0.25, atol=1 / 32)
    assert set(np.unique(alpha)) <= {0.0, 0.5, 1.0}
    assert np.all(b.images[0, 0, alpha == 0, :3] == 0)  # premultiplied: nothing where nothing is


def test_bundle_round_trip(tmp_path):
    """A mesh bake with BRDF and BTF products reads back through bundle.open."""
    s = presets.BakeSettings().replace(directions=32, bounces=1, brdf_lights=5, brdf_views=4, btf_views=5,
                                       btf_lights=3, btf_resolution=8)
    # The mesh's own vertices, as the reference below samples them (the bake's default refines: test_surface_sampling).
    job = pipeline.MeshBakeJob(name="rt", mesh=sheet(6), materials=GREY, settings=s, products=("brdf", "btf"),
                               rays=16, sampling="mesh")
    path = pipeline.run_mesh_job(job, tmp_path / "rt.loom")
    b = bundle.open(path)
    b.verify()
    assert b.manifest["kind"] == "mesh"
    assert b.brdf.lights.shape == (5, 3) and b.brdf.views.shape == (4, 3)
    assert b.brdf.values.shape == (5, 4, 3) and b.brdf.transparency.shape == (4,)
    assert b.btf.lights.shape == (3, 3) and b.btf.views.shape == (5, 3)
    assert b.btf.images.shape == (5, 3, 8, 8, 4)
    # Half floats: the BTF is stored to about 3 significant digits.
    ref = btfmod.simulate_btf(sheet(6), GREY, views=5, lights=3, res=8, bounces=1, directions=32,
                              discretization="vertices")
    assert np.allclose(b.btf.images, ref.images, rtol=2e-3, atol=1e-4)
    assert b.products["btf"]["layout"]["tiles"] == 15
    # Bakes also store the surface samples' visibility (test_mesh_bundle.py), never a heightfield's.
    assert b.visibility.kind == "vertices" and b.visibility.hit.shape == (32, b.surface.n_samples)
    with pytest.raises(BundleError, match="no 'height'"):
        b.height

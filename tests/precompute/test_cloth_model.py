"""The CPU twins of the garment node groups (precompute/shading/) and the scatter regions."""

import numpy as np
import pytest

from precompute.directions.regions import region_weights
from precompute import shading
from precompute.transport import scatter_regions
from precompute.core.errors import InputError
from precompute.core.microbrdf import uniform, evaluate


def flat_model(size=4, albedo=0.5, ks=0.0):
    h = w = size
    normals = np.zeros((h, w, 3), np.float32)
    normals[..., 2] = 1
    full0 = np.zeros((h, w, 3), np.float32)
    full0[..., 2] = 2.0  # centre 0, r1 = 2: the whole sky is lit
    full1 = np.zeros((h, w, 3), np.float32)
    full1[..., 0] = 1.0
    full1[..., 2] = 2.0
    return shading.HeightfieldCloth(
        normals=normals, albedo=np.full((h, w, 3), albedo, np.float32), specular=np.full((h, w), ks, np.float32),
        exponent=np.full((h, w), 20.0, np.float32), blinn=np.zeros((h, w), np.float32),
        ellipse0=full0, ellipse1=full1)


def test_flat_lambert_tile_is_a_lambert_surface():
    m = flat_model()
    light = np.array([0.3, 0.2, 0.9])
    out = m.shade(shading.pixel_uvs(4, 4), light, (0, 0, 1), (2.0, 2.0, 2.0))
    cos = light[2] / np.linalg.norm(light)
    assert np.allclose(out, 0.5 / np.pi * cos * 2.0)


def test_lobe_matches_the_micro_brdf():
    m = flat_model(ks=0.3, albedo=0.2)
    l, v = np.array([0.4, 0.1, 0.8]), np.array([-0.3, 0.0, 0.9])
    out = m.shade(np.array([[0.1, 0.1]]), l, v)[0]
    l, v = l / np.linalg.norm(l), v / np.linalg.norm(v)
    f = evaluate(uniform((1,), albedo=(0.2,) * 3, specular=0.3, exponent=20.0), np.array([[0, 0, 1.0]]), l[None], v[None])
    assert np.allclose(out, f[0] * l[2], rtol=1e-5)


def test_ellipse_shadow_blocks_light_outside_and_below():
    e0 = np.array([0.0, 0.0, 0.5])
    e1 = np.array([1.0, 0.0, 0.5])
    assert shading.ellipse_shadow(e0, e1, np.array([0.0, 0.0, 1.0])) == 1.0
    assert shading.ellipse_shadow(e0, e1, np.array([0.8, 0.0, 0.6])) == 0.0
    assert shading.ellipse_shadow(e0, e1, np.array([0.0, 0.0, -1.0])) == 0.0


def test_region_weights_are_normalized_and_peak_at_centres():
    c = scatter_regions.centres(9)
    assert c.shape == (9, 3) and np.allclose(np.linalg.norm(c, axis=1), 1) and (c[:, 2] > 0).all()
    w = region_weights(c, c, 8.0)
    assert np.allclose(w.sum(axis=1), 1) and (np.argmax(w, axis=1) == np.arange(9)).all()


def test_sampling_wraps_and_interpolates():
    img = np.arange(16, dtype=np.float64).reshape(4, 4, 1)
    t = np.array([[0.125, 0.125], [1.125, 0.125], [0.25, 0.125]])
    assert shading.sample(img, t, "closest")[:, 0].tolist() == [0, 0, 1]
    assert shading.sample(img, t, "linear")[:, 0].tolist() == [0, 0, 0.5]
    with pytest.raises(InputError, match="interpolation must be one of .*got 'cubic'"):
        shading.sample(img, t, "cubic")


def test_exact_brdf_level_of_a_constant_brdf_is_constant():
    class Table:
        lights = np.array([[0, 0, 1.0], [0.6, 0, 0.8], [0.8, 0, 0.6]])
        views = lights
        values = np.full((3, 3, 3), 0.2)

    far = shading.BTFCloth.from_brdf(Table, 3, exact=True)
    assert far.resolution == 1 and np.allclose(far.tiles[:, :-1, ..., :3], 0.2, atol=1e-6)
    out = far.shade(np.array([0.5, 0.5]), (0, 0.6, 0.8), (0.3, 0, 0.95), (1, 1, 1))
    assert np.allclose(out, 0.2 * 0.8, rtol=1e-5)


# -- the horizon (heightfield cloth): light from below cannot reach the top ------------------------------------------

REPO = __import__("pathlib").Path(__file__).resolve().parents[2]


def elevated(elevation_deg, azimuth_deg=0.0):
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)


def bumped_model(size=4, tilt_deg=30.0):
    """A flat-shadow tile (every texel sees the whole sky) whose bump normals lean toward +x, with scatter maps."""
    m = flat_model(size, albedo=0.6, ks=0.2)
    t = np.radians(tilt_deg)
    normals = np.zeros_like(m.normals)
    normals[...] = (np.sin(t), 0.0, np.cos(t))
    c = scatter_regions.centres(9)
    maps = np.random.default_rng(1).uniform(0.02, 0.1, (len(c), size, size, 3)).astype(np.float32)
    return shading.HeightfieldCloth(
        normals=normals, albedo=m.albedo, specular=m.specular, exponent=m.exponent, blinn=m.blinn,
        ellipse0=m.ellipse0, ellipse1=m.ellipse1, centres=c, exponent_regions=8.0, scatter=maps)


def test_a_light_below_the_horizon_gives_no_light():
    m = bumped_model()
    uv = shading.pixel_uvs(4, 4)
    for elevation in (-0.01, -1.0, -10.0, -30.0, -59.0, -90.0):
        l = elevated(elevation)
        # The region weights alone do not vanish down to 60° below the horizon (the ring centres) ...
        if elevation > -45.0:
            assert region_weights(l, m.centres, 8.0).sum() > 0.99
        # ... the maps' factors do, and so does everything lit by the light (the bump normal faces it).
        assert np.all(scatter_regions.map_weights(l, m.centres, 8.0) == 0)
        out = m.shade(uv, l, (0.3, 0.0, 0.95), (3.0, 3.0, 3.0), ambient=(0.0, 0.0, 0.0))
        assert np.all(out == 0), elevation
        assert np.all(m.indirect(shading.tile_coordinates(uv), l) == 0)
    # Ambient light is not the light's: it stays.
    out = m.shade(uv, elevated(-20.0), (0, 0, 1), (3.0, 3.0, 3.0), ambient=(0.1, 0.1, 0.1))
    assert np.allclose(out, 0.1 * 0.6)


@pytest.mark.slow
def test_the_horizon_transition_is_continuous():
    m = bumped_model()
    uv = np.array([[0.1, 0.1]])
    for step in (0.02, 0.01):
        el = np.arange(-3.0, 20.0, step)
        vals = np.stack([m.shade(uv, elevated(e), (0.3, 0.0, 0.95), (1, 1, 1))[0] for e in el])
        jumps = np.abs(np.diff(vals, axis=0)).max(axis=1)
        d_lz = np.abs(np.diff(np.sin(np.radians(el))))
        # Lipschitz in l_z: f ≤ (albedo/π + ks·lobe) ~ 0.3, horizon slope 2/HORIZON_WIDTH, indirect slope ~0.2/c_z.
        bound = (0.3 * 2.0 / shading.HORIZON_WIDTH + 1.0) * d_lz
        assert np.all(jumps <= bound), f"jump {jumps.max():.2e} at step {step}°"
        assert vals[el < 0].max() == 0 and vals[el > 15].min() > 0.05


def test_direct_light_just_above_the_horizon_tends_to_zero_as_the_cosine():
    """Per texel: a bump normal facing a grazing light gets direct light ∝ l_z (not a jump, not faster)."""
    m = bumped_model()
    uv = np.array([[0.1, 0.1]])
    ratio = []
    for lz in (1e-2, 1e-3, 1e-4):
        l = np.array([np.sqrt(1 - lz * lz), 0.0, lz])
        direct = m.shade(uv, l, (0, 0, 1), (1, 1, 1), indirect=False)[0]
        ratio.append(direct / lz)
    assert np.all(ratio[-1] > 0) and np.allclose(ratio[-1], ratio[-2], rtol=2e-2)
    assert np.allclose(ratio[-2], ratio[-3], rtol=0.15)
    # The indirect term follows the light's irradiance on the macro surface: exactly ∝ l_z at a fixed azimuth.
    t = shading.tile_coordinates(uv)
    i3, i4 = (m.indirect(t, np.array([np.sqrt(1 - z * z), 0.0, z])) for z in (1e-3, 1e-4))
    assert np.allclose(i3 / 1e-3, i4 / 1e-4, rtol=1e-3) and i4.max() > 0
    # Above the horizon ramp, a flat tile is still exactly Lambertian (the factor changes nothing there).
    flat = flat_model()
    l = elevated(30.0)
    assert np.allclose(flat.shade(uv, l, (0, 0, 1))[0], 0.5 / np.pi * l[2])


@pytest.fixture(scope="module")
def weave_bundle(tmp_path_factory):
    """The bundled plain weave at 24² texels and 48 directions (a heightfield bundle with scatter regions and a
    16 × 16 BRDF table)."""
    from precompute import bundle, bake as pipeline

    folder = tmp_path_factory.mktemp("weave")
    text = (REPO / "presets/plain-weave.toml").read_text()
    text = text.replace("[128, 128]", "[24, 24]").replace("directions = 128", "directions = 48")
    (folder / "pw.toml").write_text(text)
    return bundle.open(pipeline.bake_preset(folder / "pw.toml", folder / "pw.loom"))


@pytest.fixture(scope="module")
def weave_tile(weave_bundle):
    return shading.HeightfieldCloth.from_bundle(weave_bundle)


def test_baked_tile_follows_the_cosine_down_to_the_horizon(weave_tile):
    """Physics: the flux onto the lit micro surface is l_z per unit macro area, so the tile-averaged direct term
    falls with l_z. Without the horizon factor the ellipses left half the texels lit at l_z → 0 (35× at 0.1°)."""
    m = weave_tile
    uv = shading.pixel_uvs(*m.shape[::-1])
    for azimuth in (0.0, 30.0, 90.0):
        ref = m.shade(uv, elevated(30.0, azimuth), (0, 0, 1), indirect=False).mean() / np.sin(np.radians(30.0))
        for elevation in (10.0, 5.0, 2.0, 0.5, 0.05):
            l = elevated(elevation, azimuth)
            direct = m.shade(uv, l, (0, 0, 1), indirect=False).mean()
            assert 0.7 * ref <= direct / l[2] <= 1.3 * ref, (azimuth, elevation, direct / l[2] / ref)
        below = m.shade(uv, elevated(-5.0, azimuth), (0, 0, 1), (1, 1, 1))
        assert np.all(below == 0)


def test_indirect_light_scales_with_the_macro_irradiance():
    """Maps baked for lights of irradiance 1 from c_k: a tile that scatters J per unit macro irradiance has
    I_k = c_k,z·J, and the interpolation gives back exactly l_z·J for every light above the horizon."""
    m = bumped_model()
    j = m.scatter[0]
    model = shading.HeightfieldCloth(**{**m.__dict__, "scatter": (m.centres[:, 2, None, None, None] * j)})
    t = shading.tile_coordinates(shading.pixel_uvs(4, 4))
    for l in (elevated(90.0), elevated(45.0, 10.0), elevated(12.0, 200.0), elevated(0.5, 77.0)):
        assert np.allclose(model.indirect(t, l), l[2] * j, rtol=1e-5)


# -- BRDF level of heightfield cloth: the BRDF table as an exactly fitted BTF of 1×1 images -----------------------

#: Stated tolerance of the near heightfield model averaged over the tile against the far level (= the BRDF table),
#: relative, per RGB channel, for light and view within 45° / 60° of the normal. The near level approximates the
#: simulated transport (bump map + ellipse shadows + baked indirect light, no masking): measured 17 % / 32 % at
#: worst on this bake (the far level is brighter toward the back-scattering hot spot, darker in forward scattering).
HF_LOD_TOLERANCE = {45: 0.22, 60: 0.40}
#: Stated tolerance of the far level's ambient response (quadrature of the table) against the near level's
#: ``ambient · albedo`` averaged over the tile: measured 6.5 %.
HF_AMBIENT_TOLERANCE = 0.10


def test_heightfield_brdf_level_is_the_brdf_table(weave_bundle):
    """At every stored light × view pair the far level gives back the bundle's table, azimuths included."""
    table = weave_bundle.brdf
    assert np.all(np.asarray(table.transparency) == 0)
    far = shading.BTFCloth.from_brdf(table, exact=True)
    assert far.resolution == 1 and far.grid_lights == 2 * shading.btf_grid_size(len(table.lights), 1) - 1
    for i, l in enumerate(table.lights):
        for j, v in enumerate(table.views):
            fa = far.lookup(np.array([0.37, 0.61]), l, v)
            assert np.allclose(fa[:3], table.values[i, j], rtol=1e-4, atol=1e-6), (i, j, fa, table.values[i, j])
            assert abs(fa[3] - 1.0) < 1e-6
            e = np.array([2.0, 1.5, 1.0])
            assert np.allclose(far.shade(np.array([0.1, 0.9]), l, v, e), e * l[2] * table.values[i, j], rtol=1e-4)
    # The table does depend on the azimuth (an isotropic table cannot give it back).
    back = far.lookup(np.array([0.5, 0.5]), elevated(45.0, 0.0), elevated(45.0, 0.0))[0]
    forward = far.lookup(np.array([0.5, 0.5]), elevated(45.0, 180.0), elevated(45.0, 0.0))[0]
    assert back > 1.1 * forward, (back, forward)


@pytest.mark.slow
def test_heightfield_brdf_level_interpolates_smoothly(weave_bundle):
    """Between the stored directions: continuous (Lipschitz along arcs), non-negative, no wild overshoot."""
    table = weave_bundle.brdf
    far = shading.BTFCloth.from_brdf(table, exact=True)
    uv = np.array([0.5, 0.5])
    top = float(table.values.max())
    for view in (elevated(90.0), elevated(50.0, 40.0), elevated(20.0, 200.0)):
        for elevation in (70.0, 40.0, 15.0):
            az = np.arange(0.0, 360.0, 0.5)
            vals = np.stack([far.lookup(uv, elevated(elevation, a), view)[:3] for a in az])
            assert vals.min() >= 0.0 and vals.max() <= 1.25 * top, (vals.min(), vals.max(), top)
            jumps = np.abs(np.diff(vals, axis=0)).max()
            assert jumps <= 0.05 * top, (view, elevation, jumps)
        el = np.arange(1.0, 90.0, 0.25)
        vals = np.stack([far.lookup(uv, elevated(e, 30.0), view)[:3] for e in el])
        assert np.abs(np.diff(vals, axis=0)).max() <= 0.05 * top


def test_heightfield_near_level_averages_to_the_brdf_level(weave_bundle, weave_tile):
    near, far = weave_tile, shading.BTFCloth.from_brdf(weave_bundle.brdf, exact=True)
    uv = shading.pixel_uvs(*near.shape[::-1])
    worst = {k: 0.0 for k in HF_LOD_TOLERANCE}
    errors = []
    for tl in (0.0, 30.0, 45.0, 60.0):
        for tv in (0.0, 30.0, 45.0, 60.0):
            for pl, pv in ((0, 180), (90, 45), (30, 30), (200, 110)):
                l, v = elevated(90.0 - tl, pl), elevated(90.0 - tv, pv)
                want = near.shade(uv, l, v, (2.0, 2.0, 2.0)).mean(axis=(0, 1))
                got = far.shade(np.array([0.37, 0.61]), l, v, (2.0, 2.0, 2.0))
                err = np.abs(got / want - 1).max()
                errors.append(err)
                for k in worst:
                    if max(tl, tv) <= k:
                        worst[k] = max(worst[k], err)
    print("heightfield BRDF level vs tile-averaged near model, largest relative difference:",
          {f"≤{k}°": round(v, 4) for k, v in worst.items()}, "median", round(float(np.median(errors)), 4))
    assert all(worst[k] <= HF_LOD_TOLERANCE[k] for k in worst), worst
    for v in (elevated(90.0), elevated(50.0, 30.0), elevated(30.0, 250.0)):
        amb = far.ambient_response(np.array([0.5, 0.5]), v)
        assert np.all(np.abs(amb / near.mean_albedo() - 1) <= HF_AMBIENT_TOLERANCE), (amb, near.mean_albedo())


# -- BRDF level of BTF cloth (mesh bundles): the tile average of the BTF (thesis 6.1) --------------------------------

#: Stated tolerance of the far level against the tile-averaged near level, relative, per RGB channel:
#: light and view within 45° of the normal / up to 75° (grazing, near the hot spot of back-scattering).
LOD_TOLERANCE = {45: 0.05, 75: 0.12}


@pytest.fixture(scope="module")
def cotton_tile(tmp_path_factory):
    """The bundled plain-weave-cotton mesh preset, baked small: brdf and btf products, 16 directions each."""
    from precompute import bundle, bake as pipeline

    folder = tmp_path_factory.mktemp("cotton")
    text = (REPO / "presets/plain-weave-cotton.toml").read_text()
    text += "\n[bake]\ndirections = 32\nbounces = 1\nbrdf_lights = 16\nbrdf_views = 16\n" \
            "btf_lights = 16\nbtf_views = 16\nbtf_resolution = 16\n"
    (folder / "cotton.toml").write_text(text)
    b = bundle.open(pipeline.bake_preset(folder / "cotton.toml", folder / "cotton.loom"))
    assert {"brdf", "btf"} <= set(b.products)
    near = shading.BTFCloth.from_bundle(b, 4)
    far = shading.BTFCloth.from_brdf(b.brdf, near.grid_lights, near.grid_views)
    return b, near, far


@pytest.mark.slow
def test_brdf_level_is_the_tile_average_of_the_btf(cotton_tile):
    b, near, far = cotton_tile
    assert far.resolution == 1 and far.tiles.shape[:2] == near.tiles.shape[:2]
    uv = shading.pixel_uvs(near.resolution, near.resolution)
    worst = {k: 0.0 for k in LOD_TOLERANCE}
    for tl in (0.0, 25.0, 45.0, 60.0, 75.0):
        for tv in (0.0, 25.0, 45.0, 60.0, 75.0):
            for pl in range(0, 360, 60):
                for pv in range(15, 360, 60):
                    l, v = elevated(90.0 - tl, pl), elevated(90.0 - tv, pv)
                    want = near.shade(uv, l, v, (2.0, 2.0, 2.0)).mean(axis=(0, 1))
                    got = far.shade(np.array([0.37, 0.61]), l, v, (2.0, 2.0, 2.0))
                    err = np.abs(got / want - 1).max()
                    for k in worst:
                        if max(tl, tv) <= k:
                            worst[k] = max(worst[k], err)
    print("BRDF level vs tile-averaged BTF, largest relative difference:",
          {f"≤{k}°": round(v, 4) for k, v in worst.items()})
    assert all(worst[k] <= LOD_TOLERANCE[k] for k in worst), worst


def test_brdf_level_keeps_the_holes_and_the_ambient(cotton_tile):
    """Composited over a background with ambient light: the far pixel is the near pixels' average."""
    b, near, far = cotton_tile
    uv = shading.pixel_uvs(near.resolution, near.resolution)
    trans = np.asarray(b.brdf.transparency)
    assert trans.max() > 0.1, "the open weave has holes"
    for v in (elevated(90.0), elevated(50.0, 30.0), elevated(20.0, 250.0)):  # coverage: the near level's average
        cov = far.lookup(np.array([0.5, 0.5]), (0, 0, 1), v)[3]
        want = near.lookup(uv, (0, 0, 1), v)[..., 3].mean()
        assert abs(cov - want) < 0.02, (cov, want)
    sky, bg = (0.05, 0.08, 0.15), (0.6, 0.1, 0.1)
    for l, v in ((elevated(60, 20), elevated(80, 200)), (elevated(40, 100), elevated(55, 330))):
        want = near.shade(uv, l, v, (3.0, 3.0, 3.0), ambient=sky, background=bg).mean(axis=(0, 1))
        got = far.shade(np.array([0.0, 0.0]), l, v, (3.0, 3.0, 3.0), ambient=sky, background=bg)
        assert np.allclose(got, want, rtol=0.04), (got, want)

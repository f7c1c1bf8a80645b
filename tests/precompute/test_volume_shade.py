"""The knit-volume shading twin (thesis 9.2.3, 9.3.2): eq. 9.1, shadows, slices, mips, charts, shells, atlas.

Each check compares ``precompute.volume.shade`` with an independent
evaluation: the closed form of eq. 9.1 on volumes whose fields are known,
a direct loop over the shadow directions, the analytic transmittance of a
slab, numerical quadrature, and the atlas texel addresses written out.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.volume.model import ROLE_LEG, ROLE_LOOP
from tests.precompute import knit_volumes as kv

#: The module (``precompute.volume.shade`` the attribute is the function).
volshade = importlib.import_module("precompute.volume.shade")

MATS = volshade.KnitMaterials.from_dicts(kv.MATERIALS)


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def banks(g, l, v, kd, ks, n, power):
    """Eq. 9.1 written out for one point (with the 1/π of the module notes)."""
    c = np.dot(g, l)
    h = unit(np.asarray(l) + np.asarray(v))
    s = np.dot(g, h)
    return (np.asarray(kd) * (1 - c * c) ** power + ks * (1 - s * s) ** (n / 2)) / np.pi


@pytest.mark.parametrize("mode,power", [("banks", 2.4), ("squared", 2.0)])
def test_uniform_volume_gives_eq_9_1(mode, power):
    g = unit([1.0, 0.2, 0.1])
    vol = kv.uniform(direction=g, material=1)
    light, view = unit([0.6, -0.3, 0.74]), unit([-0.2, 0.1, 1.0])
    pts = np.array([[0.1, 0.2, 0.1], [3.7, -2.2, 0.3], [0.5, 0.5, 0.45]])
    r = volshade.shade(vol, pts, light, view, materials=MATS, irradiance=[2.0, 1.5, 1.0], diffuse=mode)
    expect = banks(g, light, view, [0.2, 0.3, 0.7], 0.3, 40.0, power) * [2.0, 1.5, 1.0]
    np.testing.assert_allclose(r.radiance, np.broadcast_to(expect, (3, 3)), rtol=1e-5)
    # the default spacing is one level-0 voxel step: the stored opacity
    np.testing.assert_allclose(r.opacity, 0.3, rtol=1e-6)
    # (√(1 − c²))^4.8 really is the power 2.4 of (1 − c²); the squared form differs
    c = np.dot(g, light)
    assert np.isclose(np.sqrt(1 - c * c) ** 4.8, (1 - c * c) ** 2.4)


def test_diffuse_modes_differ_and_bad_mode_is_a_user_error():
    vol = kv.uniform()
    pts = np.array([[0.5, 0.5, 0.25]])
    a = volshade.shade(vol, pts, unit([1, 0, 1]), [0, 0, 1], diffuse="banks").radiance
    b = volshade.shade(vol, pts, unit([1, 0, 1]), [0, 0, 1], diffuse="squared").radiance
    assert b[0, 0] > a[0, 0] > 0
    with pytest.raises(InputError, match="diffuse"):
        volshade.shade(vol, pts, [0, 0, 1], [0, 0, 1], diffuse="phong")
    with pytest.raises(InputError, match="points"):
        volshade.shade(vol, np.zeros((3, 2)), [0, 0, 1], [0, 0, 1])
    with pytest.raises(InputError, match="light"):
        volshade.shade(vol, pts, [0, 0, 0], [0, 0, 1])


def test_shadow_weights_are_the_normalised_fourth_powers():
    dirs = kv.hammersley_sphere()
    light = unit([0.3, -0.5, 0.8])
    w = volshade.shadow_weights(light[None], dirs, 4)[0]
    raw = [max(float(np.dot(light, d)), 0.0) ** 4 for d in dirs]
    np.testing.assert_allclose(w, np.array(raw) / sum(raw), rtol=1e-12)
    assert np.isclose(w.sum(), 1.0)
    # a light from a direction gets most weight there and none from the opposite hemisphere
    wd = volshade.shadow_weights(dirs[5:6], dirs, 4)[0]
    assert wd.argmax() == 5 and np.all(wd[dirs @ dirs[5] <= 0] == 0)


def test_shadow_fractions_weight_the_direct_light():
    dirs = kv.hammersley_sphere()
    fractions = np.linspace(0.0, 1.0, len(dirs))
    vol = kv.uniform(shadow=fractions)
    lit = kv.uniform()
    light, view = unit([0.2, 0.4, 0.9]), np.array([0.0, 0.0, 1.0])
    pts = np.array([[0.3, 0.3, 0.2]])
    shadowed = volshade.shade(vol, pts, light, view).radiance
    full = volshade.shade(lit, pts, light, view).radiance
    expect = float(volshade.shadow_weights(light[None], dirs, 4)[0] @ fractions)
    assert 0.05 < expect < 0.95
    np.testing.assert_allclose(shadowed, full * expect, rtol=1e-5)


def test_ambient_is_the_sphere_average_of_the_diffuse_term():
    c = np.linspace(-1.0, 1.0, 200001)
    for mode, p in volshade.DIFFUSE_MODES.items():
        numeric = np.trapezoid((1 - c * c) ** p, c) / 2.0
        assert np.isclose(volshade.ambient_factor(mode), numeric, rtol=1e-6)
    assert np.isclose(volshade.ambient_factor("squared"), 8.0 / 15.0)
    dirs = kv.hammersley_sphere()
    vol = kv.uniform(shadow=np.full(len(dirs), 0.5))
    r = volshade.shade(vol, [[0.5, 0.5, 0.25]], [0, 0, 1], [0, 0, 1], irradiance=0.0, ambient=[1.0, 0.5, 0.25])
    np.testing.assert_allclose(r.radiance[0], 0.8 * np.array([1.0, 0.5, 0.25]) * 4 * volshade.ambient_factor() * 0.5,
                               rtol=1e-6)


def test_z_slices_are_interpolated_by_hand_and_clamped_at_the_ends():
    vol = kv.stitch_like(shape=(4, 8, 8))
    opacity = vol.levels[0].opacity[:, 2, 3]  # one column of voxels
    t = np.array([(3 + 0.5) / 8, (2 + 0.5) / 8])
    for depth, expect in ((0.5, 0.5 * (opacity[1] + opacity[2])),  # between slice centres 1 and 2
                          (0.4375, 0.75 * opacity[1] + 0.25 * opacity[2]), (0.375, opacity[1]),
                          (0.02, opacity[0]), (0.99, opacity[3])):  # below / above the outer centres
        r = volshade.shade(vol, [[*t, depth * 0.5]], [0, 0, 1], [0, 0, 1], interpolation="closest")
        assert np.isclose(r.opacity[0], expect, rtol=1e-6), depth


def test_slices_wrap_in_x_and_y():
    vol = kv.stitch_like(shape=(4, 8, 8))
    op = vol.levels[0].opacity
    # opacity is the same in every column of a slice; use the materials' k_s (0.1 left half, 0.3 right half)
    fields = volshade.level_fields(vol, MATS)[0]
    assert fields[0, 0, 0, 7] == pytest.approx(0.1) and fields[0, 0, 7, 7] == pytest.approx(0.3)
    # at t_x = 0 the linear read lies halfway between column 7 (right, silk) and column 0 (left, wool)
    a = volshade._sample_slices(fields, np.array([[0.0, 0.5 / 8]]), np.array([0.125]), "linear")
    assert a[0, 7] == pytest.approx(0.2) and a[0, 3] == pytest.approx(op[0, 0, 0])
    # and the same point one period over gives the same fields
    b = volshade._sample_slices(fields, np.array([[1.0 - 1e-12, 0.5 / 8]]), np.array([0.125]), "linear")
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_mip_level_by_footprint_mixes_two_levels():
    vol = kv.stitch_like(shape=(4, 8, 8))
    assert volshade.mip_level(vol, [0.5, 1.0, 2.0, 2 ** 1.5, 1e6]).tolist() == [0.0, 0.0, 1.0, 1.5, 3.0]
    pts = np.array([[0.3, 0.6, 0.2]])
    light, view = unit([0.5, 0.2, 0.8]), [0.0, 0.0, 1.0]
    fields = volshade.level_fields(vol, MATS)
    t, depth = pts[:, :2], pts[:, 2] / 0.5
    f1 = volshade._sample_slices(fields[1], t, depth, "linear")
    f2 = volshade._sample_slices(fields[2], t, depth, "linear")
    r15 = volshade.shade(vol, pts, light, view, materials=MATS, footprint=2 ** 1.5, spacing=0.25, level_dither=False)
    a1 = 1 - (1 - f1[0, 3]) ** (0.25 * 2)
    a2 = 1 - (1 - f2[0, 3]) ** (0.25 * 1)
    assert r15.level[0] == pytest.approx(1.5)
    assert r15.opacity[0] == pytest.approx(0.5 * (a1 + a2), rel=1e-6)
    # the mixed fields are shaded once: direction of the mix, materials of the mix
    f = 0.5 * (f1 + f2)
    g = unit(f[0, :3])
    sw = volshade.shadow_weights(light[None], vol.directions, 4)[0] @ f[0, 12:44]
    expect = banks(g, light, view, f[0, 4:7], f[0, 7], f[0, 8], 2.4) * sw
    np.testing.assert_allclose(r15.radiance[0], expect, rtol=1e-5)
    # What the material does: one level per voxel column of level 2, level 2 on about half of them at λ = 1.5.
    grid = np.stack(np.meshgrid((np.arange(32) + 0.5) / 32, (np.arange(32) + 0.5) / 32), -1).reshape(-1, 2)
    many = np.concatenate([grid, np.full((len(grid), 1), 0.2)], axis=1)
    kw = dict(materials=MATS, footprint=2 ** 1.5, spacing=0.25, interpolation="closest")
    dithered = volshade.shade(vol, many, light, view, **kw).opacity
    one, two = (volshade.shade(vol, many, light, view, **{**kw, "footprint": 2.0 ** k}).opacity for k in (1, 2))
    is_two = np.isclose(dithered, two) & ~np.isclose(one, two)
    assert (np.isclose(dithered, one) | np.isclose(dithered, two)).all()
    assert 0.35 < is_two.sum() / (~np.isclose(one, two)).sum() < 0.65


def test_two_row_stripe_chart_colours_loops_by_their_row_and_legs_by_the_next():
    chart = kv.stripe_chart()
    vol = kv.stitch_like(shape=(4, 16, 16), chart=chart)
    red, blue = chart.palette.astype(np.float64)
    light, view = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0])
    # loop voxels: y < 0.5 of a replication, legs above; the left half is wool (k_s 0.1)
    for row, loop_colour, leg_colour in ((0, red, blue), (1, blue, red), (2, red, blue), (-1, blue, red)):
        pts = np.array([[0.2, row + 0.2, 0.3], [0.2, row + 0.8, 0.3], [5.2, row + 0.2, 0.3]])
        r = volshade.shade(vol, pts, light, view, materials=MATS, interpolation="closest")
        no_chart = volshade.shade(vol.with_levels(vol.levels, chart=None), pts, light, view, materials=MATS,
                                  interpolation="closest")
        spec = no_chart.radiance - volshade.shade(
            vol.with_levels(vol.levels, chart=None), pts, light, view, interpolation="closest",
            materials=volshade.KnitMaterials(MATS.diffuse, [0.0, 0.0], MATS.exponent)).radiance
        diffuse = r.radiance - spec  # the chart replaces k_d only
        ratio = diffuse / diffuse.sum(axis=1, keepdims=True)
        for k, colour in ((0, loop_colour), (1, leg_colour), (2, loop_colour)):
            np.testing.assert_allclose(ratio[k], colour / colour.sum(), rtol=1e-5, err_msg=f"row {row} point {k}")


def test_shells_of_a_uniform_slab_have_the_slab_transmittance():
    vol = kv.uniform(shape=(8, 4, 4), opacity=0.2)
    uv = np.array([[0.3, 0.4]])
    for layers in (2, 8, 16):
        _, cover = volshade.shells(vol, uv, [0, 0, 1], [0, 0, 1], layers=layers)
        assert cover[0] == pytest.approx(1 - 0.8 ** 8, rel=1e-6), layers
    view = unit([0.6, 0.0, 0.8])
    _, cover = volshade.shells(vol, uv, [0, 0, 1], view, layers=4)
    assert cover[0] == pytest.approx(1 - 0.8 ** (8 / 0.8), rel=1e-6)
    with pytest.raises(InputError, match="layers"):
        volshade.shells(vol, uv, [0, 0, 1], [0, 0, 1], layers=0)


def test_shells_composite_inside_first():
    vol = kv.stitch_like(shape=(4, 8, 8))
    uv = np.array([[0.31, 0.27]])
    light, view = unit([0.3, 0.1, 0.9]), np.array([0.0, 0.0, 1.0])
    colour, _ = volshade.shells(vol, uv, light, view, layers=3, materials=MATS)
    expect = np.zeros(3)
    for layer in range(3):  # brute force: each layer over the ones below
        p = [[0.31, 0.27, (layer + 0.5) / 3 * 0.5]]
        r = volshade.shade(vol, p, light, view, materials=MATS, spacing=1 / 3)
        expect = r.opacity[0] * r.radiance[0] + (1 - r.opacity[0]) * expect
    np.testing.assert_allclose(colour[0], expect, rtol=1e-12)


def test_oblique_layers_are_read_where_the_view_ray_crosses_them():
    """Parallax: a ray through the middle of the box, intersected with each layer's plane in 3D."""
    vol = kv.stitch_like(shape=(4, 8, 8))  # box 1 × 1 × 0.5 in tile units
    uv = np.array([[0.31, 0.27], [0.8, 0.55]])
    light, view = unit([0.3, 0.1, 0.9]), unit([0.5, -0.3, 0.6])
    height = 0.5  # the box's thickness in UV units (tiling 1, one tile per UV unit)
    k = 6
    for layers, steps in ((k, 1), (1, k), (2, k // 2)):
        colour, cover = volshade.shells(vol, uv, light, view, layers=layers, steps=steps, height=height,
                                        materials=MATS)
        expect, clear = np.zeros((2, 3)), np.ones(2)
        mid = np.column_stack([uv, np.full(2, 0.25)])  # where the pixel's ray crosses the box's middle
        for layer in range(k):  # inside first
            z = (layer + 0.5) / k * 0.5
            p = mid + (z - 0.25) / view[2] * view  # the point of the ray at height z
            r = volshade.shade(vol, p, light, view, materials=MATS, spacing=1 / (k * view[2]))
            expect = r.opacity[:, None] * r.radiance + (1 - r.opacity[:, None]) * expect
            clear *= 1 - r.opacity
        np.testing.assert_allclose(colour, expect, rtol=1e-12, err_msg=f"{layers} x {steps}")
        np.testing.assert_allclose(cover, 1 - clear, rtol=1e-12)
    flat, _ = volshade.shells(vol, uv, light, view, layers=k, materials=MATS)
    assert np.abs(flat - colour).max() > 0.01, "the shift must matter for this volume"
    with pytest.raises(InputError, match="steps"):
        volshade.shells(vol, uv, light, view, layers=1, steps=0)


def test_atlas_texels_hold_the_fields_at_their_documented_addresses():
    vol = kv.stitch_like(shape=(4, 8, 8))
    fields = volshade.level_fields(vol, MATS)
    image, table = volshade.atlas(fields)
    q = volshade.quantities(vol)
    assert q == 3 + 8 and fields[0].shape[-1] == 4 * q
    assert image.shape == (sum(q * (f.shape[1] + 2) for f in fields), 4 * (8 + 2), 4)
    rng = np.random.default_rng(3)
    for k, f in enumerate(fields):
        o, x_n, y_n, z_n = table[0, k]
        assert (x_n, y_n, z_n) == f.shape[2::-1]
        for _ in range(20):
            z, j, i, g = (int(rng.integers(n)) for n in (z_n, y_n, x_n, q))
            texel = image[int(o) + g * (int(y_n) + 2) + 1 + j, z * (int(x_n) + 2) + 1 + i]
            np.testing.assert_array_equal(texel, f[z, j, i, 4 * g:4 * g + 4])
        # the border repeats the opposite edge (bilinear reads wrap)
        z = int(z_n) - 1
        row0 = int(o) + 1
        np.testing.assert_array_equal(image[row0, z * (int(x_n) + 2)], f[z, 0, -1, :4])
        np.testing.assert_array_equal(image[row0 - 1, z * (int(x_n) + 2) + 1], f[z, -1, 0, :4])


def test_bundle_round_trip_shades_alike(tmp_path):
    from precompute import bundle

    vol = kv.stitch_like(shape=(4, 8, 8), chart=kv.stripe_chart())
    path = kv.write_bundle(vol, tmp_path / "k.loom")
    b = bundle.open(path)
    back = b.volume
    mats = volshade.KnitMaterials.from_bundle(b)
    np.testing.assert_allclose(mats.diffuse, MATS.diffuse)
    pts = np.array([[0.3, 0.6, 0.2], [1.7, 2.1, 0.4]])
    light, view = unit([0.5, 0.2, 0.8]), [0.0, 0.0, 1.0]
    a = volshade.shade(vol, pts, light, view, materials=mats)
    c = volshade.shade(back, pts, light, view, materials=mats)
    np.testing.assert_allclose(c.radiance, a.radiance, atol=2e-3)  # the codec stores half floats
    np.testing.assert_allclose(c.opacity, a.opacity, atol=2e-3)


def test_roles_and_materials_follow_the_voxels():
    vol = kv.stitch_like(shape=(4, 8, 8))
    f = volshade.level_fields(vol, MATS)[0]
    lv = vol.levels[0]
    np.testing.assert_array_equal(f[..., 9] == 1.0, lv.role == ROLE_LOOP)
    np.testing.assert_array_equal(f[..., 9] == 0.0, lv.role == ROLE_LEG)
    np.testing.assert_allclose(f[..., 4:7], MATS.diffuse[lv.material], rtol=1e-6)
    np.testing.assert_allclose(f[..., 12:44], lv.shadow)


def test_the_package_exposes_the_twin():
    import precompute.volume as volume

    assert volume.shade is volshade.shade and volume.shells is volshade.shells


def test_a_tile_of_two_stitch_rows_takes_two_chart_rows():
    chart = kv.stripe_chart()
    vol = kv.stitch_like(shape=(4, 16, 16))
    vol = vol.with_levels(vol.levels, chart=chart, stitches=(1, 2))
    red, blue = chart.palette.astype(np.float64)
    # loop voxels lie in y < 0.5 of the tile: stitch row 0 of the tile (chart row 0 → red); the legs above
    # are in stitch row 1 and take the next chart row (row 2 = row 0 → red); tile 1 starts at stitch row 2
    pts = np.array([[0.2, 0.2, 0.3], [0.2, 0.8, 0.3], [0.2, 1.2, 0.3], [0.2, 1.8, 0.3]])
    kd_only = volshade.KnitMaterials(MATS.diffuse, [0.0, 0.0], MATS.exponent)
    r = volshade.shade(vol, pts, [0, 0, 1], [0, 0, 1], materials=kd_only, interpolation="closest").radiance
    ratio = r / r.sum(axis=1, keepdims=True)
    for k in range(4):
        np.testing.assert_allclose(ratio[k], red / red.sum(), rtol=1e-5)
    # a loop in stitch row 1 (shift the loop region up) takes row 1 (blue)
    lv = [level.with_(role=np.zeros_like(level.role)) for level in vol.levels]
    r = volshade.shade(vol.with_levels(lv), pts[1:2], [0, 0, 1], [0, 0, 1], materials=kd_only,
                       interpolation="closest").radiance
    np.testing.assert_allclose(r[0] / r[0].sum(), blue / blue.sum(), rtol=1e-5)

"""The sleeve of the knitwear silhouette check (``precompute.slicing.silhouette``): mesh, exact mapping, shells."""

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.slicing import Prisms, reference, silhouette

SLEEVE = silhouette.Sleeve(radius=0.5, length=1.6, thickness=0.07, tiling=(8.0, 10.0), segments=48, rings=4)


def _uniform(alpha, shape=(8, 16, 16)):
    rgba = np.zeros(shape + (4,))
    rgba[..., :3] = 0.5
    rgba[..., 3] = alpha
    return rgba


def test_the_mesh_faces_outward_and_its_uvs_are_the_exact_mapping():
    m = silhouette.sleeve_mesh(SLEEVE)
    v, f = m["vertices"], m["faces"]
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    centre = v[f].mean(axis=1)
    assert (np.einsum("ij,ij->i", n, centre * [0, 1, 1]) > 0).all()          # counter-clockwise from outside
    np.testing.assert_allclose(np.linalg.norm(m["normals"], axis=1), 1.0)
    np.testing.assert_allclose(np.hypot(v[:, 1], v[:, 2]), SLEEVE.radius)
    # Corner UVs × tiling = the exact mapping of the corner (w = 0), up to the seam (V = 1 ≡ 0).
    uvw, inside = silhouette.cylinder_mapping(SLEEVE)(v[f].reshape(-1, 3) * [1, 1 + 1e-12, 1 + 1e-12])
    assert inside.all()
    got = m["uvs"].reshape(-1, 2) * SLEEVE.tiling
    d = got - uvw[:, :2]
    d[:, 1] = (d[:, 1] + 0.5 * SLEEVE.tiling[1]) % SLEEVE.tiling[1] - 0.5 * SLEEVE.tiling[1]
    np.testing.assert_allclose(d, 0.0, atol=1e-9)
    # The prisms' tops sit at radius + thickness.
    p = Prisms.from_mesh(v, f, m["normals"], SLEEVE.thickness, uvs=m["uvs"], tiling=SLEEVE.tiling)
    np.testing.assert_allclose(np.hypot(p.top[..., 1], p.top[..., 2]), SLEEVE.radius + SLEEVE.thickness)


def test_a_ray_through_the_axis_matches_the_analytic_coverage_in_march_and_shells():
    a, z = 0.2, 8
    rgba = _uniform(a)
    origins = np.array([[0.0, 0.0, 2.0], [0.3, 0.1, 2.0]])
    d = np.array([0.0, 0.0, -1.0])
    # Ray 0 crosses the shell twice face-on: path 2t, i.e. 2Z voxel steps.
    march = reference.march_levels((rgba,), silhouette.cylinder_mapping(SLEEVE), origins, d, 1.0, 3.0, 4000,
                                   SLEEVE.thickness, 0.0)
    assert march[0, 3] == pytest.approx(1 - (1 - a) ** (2 * z), abs=2e-3)
    for k in (1, 4, 8):
        shells = silhouette.shell_coverage((rgba,), SLEEVE, origins, d, k, compensate=False)
        assert shells[0] == pytest.approx(1 - (1 - a) ** (2 * z), abs=1e-9)
    # Ray 1 (off the axis by 0.1): each hit is at cos = sqrt(1 − (0.1/ρ)²) — compensation divides by it.
    k = 4
    expect = 1.0
    for layer in range(k):
        rho = SLEEVE.radius + (layer + 0.5) / k * SLEEVE.thickness
        cos = np.sqrt(1 - (0.1 / rho) ** 2)
        expect *= (1 - a) ** (2 * z / (k * cos))
    got = silhouette.shell_coverage((rgba,), SLEEVE, origins, d, k, compensate=True)
    assert got[1] == pytest.approx(1 - expect, abs=1e-9)


def test_at_the_rim_the_march_follows_the_chord_and_the_outer_half_layer_is_missed():
    a = 0.3
    rgba = _uniform(a)
    # A ray between the outermost layer (radius + 7.5/8 t) and the shell's top: the volume's chord in the
    # march, no layer at all in the shells.
    b = SLEEVE.radius + 7.75 / 8 * SLEEVE.thickness
    origins = np.array([[0.0, b, 2.0]])
    d = np.array([0.0, 0.0, -1.0])
    march = reference.march_levels((rgba,), silhouette.cylinder_mapping(SLEEVE), origins, d, 1.0, 3.0, 8000,
                                   SLEEVE.thickness, 0.0)
    chord = 2 * np.sqrt((SLEEVE.radius + SLEEVE.thickness) ** 2 - b ** 2)
    assert march[0, 3] == pytest.approx(1 - (1 - a) ** (chord / (SLEEVE.thickness / 8)), abs=5e-3)
    assert march[0, 3] > 0.9
    for compensate in (True, False):
        assert silhouette.shell_coverage((rgba,), SLEEVE, origins, d, 8, compensate=compensate)[0] == 0.0


def test_see_through_counts_background_inside_the_reference_silhouette():
    ref = np.zeros((4, 4))
    ref[1:, :] = 0.9                                                       # 12 pixels inside
    alpha = ref.copy()
    alpha[1, :2] = 0.2                                                     # 2 seen through
    alpha[2, 0] = 0.7                                                      # within the margin
    r = silhouette.see_through(alpha, ref)
    assert r.pixels == 12 and r.fraction == pytest.approx(2 / 12) and r.mask.sum() == 2
    assert r.mean_alpha_error == pytest.approx((2 * 0.7 + 0.2) / 12)
    with pytest.raises(InputError, match="shape"):
        silhouette.see_through(alpha[:2], ref)
    with pytest.raises(InputError, match="no pixel"):
        silhouette.see_through(alpha, np.zeros((4, 4)))
    with pytest.raises(InputError):
        silhouette.Sleeve(thickness=0.0)


def test_ortho_rays_cover_the_square_bottom_row_first():
    o, d = silhouette.ortho_rays((0, 0.5, 0), (0, 0, -2), (0, 1, 0), 0.5, 4, 3.0)
    np.testing.assert_allclose(d, [0, 0, -1])
    np.testing.assert_allclose(o[0], [-0.375, 0.125, 3.0])                 # bottom left, right = +x
    np.testing.assert_allclose(o[-1], [0.375, 0.875, 3.0])


def test_level_dither_reads_one_level_per_hit_and_nothing_changes_at_whole_levels():
    rng = np.random.default_rng(4)
    rgba = np.concatenate([np.full((8, 16, 16, 3), 0.5), rng.uniform(0, 0.6, (8, 16, 16, 1))], -1)
    levels = [rgba, np.concatenate([np.full((4, 8, 8, 3), 0.5), np.full((4, 8, 8, 1), 0.9)], -1)]
    origins = np.column_stack([rng.uniform(-0.7, 0.7, 200), rng.uniform(-0.55, 0.55, 200), np.full(200, 2.0)])
    d = np.array([0.0, 0.0, -1.0])
    for lam in (0.0, 1.0):
        a = silhouette.shell_coverage(levels, SLEEVE, origins, d, 4, lam=lam, level_dither=True)
        b = silhouette.shell_coverage(levels, SLEEVE, origins, d, 4, lam=lam, level_dither=False)
        np.testing.assert_allclose(a, b, atol=1e-12)
    fine = silhouette.shell_coverage(levels, SLEEVE, origins, d, 4, lam=0.0)
    coarse = silhouette.shell_coverage(levels, SLEEVE, origins, d, 4, lam=1.0)
    half = silhouette.shell_coverage(levels, SLEEVE, origins, d, 4, lam=0.5)
    hit = coarse > 0
    # Each of the ≤ 8 hits took one of the two levels: the coverage lies between the two whole-level ones
    # and differs from both somewhere.
    assert np.all(half[hit] >= np.minimum(fine, coarse)[hit] - 1e-12)
    assert np.all(half[hit] <= np.maximum(fine, coarse)[hit] + 1e-12)
    assert np.abs(half - fine).max() > 1e-3 and np.abs(half - coarse).max() > 1e-3

"""The CPU twin of the garment node groups (precompute/cloth_model.py) and the scatter regions."""

import numpy as np
import pytest

from precompute import cloth_model, scatter_regions
from precompute.microbrdf import uniform, evaluate


def flat_model(size=4, albedo=0.5, ks=0.0):
    h = w = size
    normals = np.zeros((h, w, 3), np.float32)
    normals[..., 2] = 1
    full0 = np.zeros((h, w, 3), np.float32)
    full0[..., 2] = 2.0  # centre 0, r1 = 2: the whole sky is lit
    full1 = np.zeros((h, w, 3), np.float32)
    full1[..., 0] = 1.0
    full1[..., 2] = 2.0
    return cloth_model.HeightfieldCloth(
        normals=normals, albedo=np.full((h, w, 3), albedo, np.float32), specular=np.full((h, w), ks, np.float32),
        exponent=np.full((h, w), 20.0, np.float32), blinn=np.zeros((h, w), np.float32),
        ellipse0=full0, ellipse1=full1)


def test_flat_lambert_tile_is_a_lambert_surface():
    m = flat_model()
    light = np.array([0.3, 0.2, 0.9])
    out = m.shade(cloth_model.pixel_uvs(4, 4), light, (0, 0, 1), (2.0, 2.0, 2.0))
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
    assert cloth_model.ellipse_shadow(e0, e1, np.array([0.0, 0.0, 1.0])) == 1.0
    assert cloth_model.ellipse_shadow(e0, e1, np.array([0.8, 0.0, 0.6])) == 0.0
    assert cloth_model.ellipse_shadow(e0, e1, np.array([0.0, 0.0, -1.0])) == 0.0


def test_region_weights_are_normalized_and_peak_at_centres():
    c = scatter_regions.centres(9)
    assert c.shape == (9, 3) and np.allclose(np.linalg.norm(c, axis=1), 1) and (c[:, 2] > 0).all()
    w = scatter_regions.weights(c, c, 8.0)
    assert np.allclose(w.sum(axis=1), 1) and (np.argmax(w, axis=1) == np.arange(9)).all()


def test_sampling_wraps_and_interpolates():
    img = np.arange(16, dtype=np.float64).reshape(4, 4, 1)
    t = np.array([[0.125, 0.125], [1.125, 0.125], [0.25, 0.125]])
    assert cloth_model.sample(img, t, "closest")[:, 0].tolist() == [0, 0, 1]
    assert cloth_model.sample(img, t, "linear")[:, 0].tolist() == [0, 0, 0.5]
    with pytest.raises(Exception):
        cloth_model.sample(img, t, "cubic")


def test_brdf_lod_table_of_a_constant_brdf_is_constant():
    class Table:
        lights = np.array([[0, 0, 1.0], [0.6, 0, 0.8], [0.8, 0, 0.6]])
        views = lights
        values = np.full((3, 3, 3), 0.2)

    lod = cloth_model.brdf_lod_table(Table, size=4)
    assert lod.shape == (4, 4, 3) and np.allclose(lod, 0.2)
    out = cloth_model.shade_brdf_level(lod, (0, 0.6, 0.8), (0, 0, 1), (1, 1, 1))
    assert np.allclose(out, 0.2 * 0.8)

"""Small synthetic knit volumes with known fields, for the shading twin and the Knit Volume material tests.

Imported as ``tests.precompute.knit_volumes`` (the repository root is on
``sys.path``). The volumes do not come from the voxelizer: each field is
set by hand so the expected shading is known in closed form.
"""

from __future__ import annotations

import numpy as np

from precompute.bundle import BundleWriter
from precompute.bundle.products import volume as volume_codec
from precompute.volume.model import ROLE_LEG, ROLE_LOOP, Chart, Volume, VolumeLevel

#: Extent of the synthetic tiles (tile units): 1 × 1 × 0.5.
BOUNDS = ((0.0, 0.0, 0.0), (1.0, 1.0, 0.5))
#: Two materials: a warm diffuse one and a slightly specular blue one (albedo, specular, exponent).
MATERIALS = ({"name": "wool", "albedo": [0.8, 0.6, 0.4], "specular": 0.1, "exponent": 16.0, "lobe": "phong"},
             {"name": "silk", "albedo": [0.2, 0.3, 0.7], "specular": 0.3, "exponent": 40.0, "lobe": "phong"})


def hammersley_sphere(n: int = 32) -> np.ndarray:
    """(n,3) Hammersley directions over the sphere (z = 1 − (2i+1)/n, φ from the radical inverse)."""
    i = np.arange(n)
    bits = np.array([int(f"{k:032b}"[::-1], 2) for k in i], dtype=np.float64) / 2.0 ** 32
    z = 1.0 - (2.0 * i + 1.0) / n
    r = np.sqrt(1.0 - z * z)
    phi = 2.0 * np.pi * bits
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def halve(a: np.ndarray, mode: str) -> np.ndarray:
    """2×2×2 reduction of a (Z,Y,X,...) array (axes of size 1 kept): mean, or the first child ('pick')."""
    z, y, x = a.shape[:3]
    sz, sy, sx = (2 if n > 1 else 1 for n in (z, y, x))
    if mode == "pick":
        return a[::sz, ::sy, ::sx]
    r = a.reshape(z // sz, sz, y // sy, sy, x // sx, sx, *a.shape[3:])
    return r.mean(axis=(1, 3, 5))


def level_chain(direction, opacity, material, role, shadow, bounds=BOUNDS) -> tuple:
    """Level 0 from the given fields and every coarser level by :func:`halve`, down to 1×1×1.

    Sizes must be powers of two. Directions are averaged and renormalised
    (a test fixture, not the voxelizer's tensor rule); material and role
    take the first child.
    """
    size_z = bounds[1][2] - bounds[0][2]
    levels = []
    d, a, m, r, s = (np.asarray(v) for v in (direction, opacity, material, role, shadow))
    while True:
        levels.append(VolumeLevel(direction=d, opacity=a, material=m, role=r, step=size_z / d.shape[0], shadow=s))
        if d.shape[:3] == (1, 1, 1):
            return tuple(levels)
        d = halve(d, "mean")
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        d = np.where(n > 0, d / np.where(n > 0, n, 1.0), 0.0)
        a, s = halve(a, "mean"), halve(s, "mean")
        m, r = halve(m, "pick"), halve(r, "pick")


def uniform(shape=(4, 8, 8), direction=(1.0, 0.0, 0.0), opacity=0.3, material=0, role=ROLE_LOOP,
            shadow=None, directions=None, chart=None) -> Volume:
    """Every voxel alike; ``shadow`` (S,) per direction or None (fully lit: all 1)."""
    dirs = hammersley_sphere() if directions is None else np.asarray(directions, dtype=np.float64)
    z, y, x = shape
    g = np.broadcast_to(np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction), (z, y, x, 3))
    sh = np.ones(len(dirs)) if shadow is None else np.asarray(shadow, dtype=np.float64)
    levels = level_chain(g, np.full(shape, opacity), np.full(shape, material), np.full(shape, role),
                         np.broadcast_to(sh, (z, y, x, len(dirs))))
    return Volume(levels=levels, bounds=np.array(BOUNDS), directions=dirs, material_names=("wool", "silk"),
                  chart=chart)


def stitch_like(shape=(4, 16, 16), chart=None) -> Volume:
    """A volume with known regions: loop voxels in the lower half of each slice (y < 0.5), legs above.

    Directions turn with x and z (fibres along x in the loop, along y in the
    legs, tilted by the slice), opacity grows with z, material 1 (silk) in the
    right half (x ≥ 0.5), shadow fractions fall off toward the bottom
    slices and vary with direction: every field differs across the tile.
    """
    z, y, x = shape
    dirs = hammersley_sphere()
    kk, jj, ii = np.meshgrid(np.arange(z), np.arange(y), np.arange(x), indexing="ij")
    leg = jj >= y // 2
    tilt = (kk + 0.5) / z - 0.5
    g = np.where(leg[..., None], np.stack([0.3 * np.cos(ii * 0.4), np.ones_like(tilt), tilt], axis=-1),
                 np.stack([np.ones_like(tilt), 0.3 * np.sin(ii * 0.4), tilt], axis=-1))
    g = g / np.linalg.norm(g, axis=-1, keepdims=True)
    opacity = 0.15 + 0.6 * (kk + 0.5) / z
    material = (ii >= x // 2).astype(np.int32)
    role = np.where(leg, ROLE_LEG, ROLE_LOOP)
    depth = ((kk + 0.5) / z)[..., None]
    shadow = np.clip(0.25 + 0.75 * depth * (0.6 + 0.4 * dirs[:, 2]), 0.0, 1.0)
    levels = level_chain(g, opacity, material, role, np.broadcast_to(shadow, (z, y, x, len(dirs))))
    return Volume(levels=levels, bounds=np.array(BOUNDS), directions=dirs, material_names=("wool", "silk"),
                  chart=chart)


def stripe_chart() -> Chart:
    """A two-row stripe chart: row 0 red, row 1 blue (one column)."""
    return Chart(indices=np.array([[0], [1]]), palette=np.array([[0.9, 0.1, 0.05], [0.05, 0.15, 0.9]]),
                 names=("red", "blue"), source="stripes")


def write_bundle(volume: Volume, out, *, materials=MATERIALS, name="knit-test"):
    """Write ``volume`` as a bundle with the ``volume`` codec; returns the bundle path."""
    with BundleWriter(out, force=True) as w:
        entry = volume_codec.write(w, volume)
        return w.commit({"name": name, "tile": {"extent": [float(BOUNDS[1][0]), float(BOUNDS[1][1])],
                                                "periodic": True, "resolution": list(volume.shape[1:][::-1])},
                         "materials": list(materials), "products": {"volume": entry}})

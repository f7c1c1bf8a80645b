"""Small test tiles shared by the backend tests (heightfields and periodic meshes).

Imported as ``tests.precompute.tiles`` (the repository root is on
``sys.path`` through ``pytest.ini``): one copy of each tile instead of test
files executing each other.
"""

from __future__ import annotations

import numpy as np

from precompute.geometry.tile import MeshTile

#: One grey Phong material: (albedo, specular, exponent, model).
GREY = [((0.8, 0.8, 0.8), 0.0, 20.0, "phong")]
#: One white Phong material, albedo 1 (energy checks).
WHITE = [((1.0, 1.0, 1.0), 0.0, 20.0, "phong")]


def bumpy(n: int = 24, amp: float = 0.15, periods=(1, 1)) -> np.ndarray:
    """Heights ``amp sin(2π kx x) sin(2π ky y)`` at the texel centres of one tile.

    Parameters
    ----------
    n : int
        Texels per side.
    amp : float
        Amplitude in tile units.
    periods : (int, int)
        Sine periods ``(kx, ky)`` across the tile.

    Returns
    -------
    numpy.ndarray
        ``(n, n)`` float64 heights, periodic in both axes.
    """
    x = (np.arange(n) + 0.5) / n
    xx, yy = np.meshgrid(x, x)
    return amp * np.sin(2 * np.pi * periods[0] * xx) * np.sin(2 * np.pi * periods[1] * yy)


def plane(period=(1.0, 1.0), z: float = 0.0) -> MeshTile:
    """A flat tile of two triangles at height ``z`` covering one period."""
    px, py = period
    return MeshTile(vertices=[[0, 0, z], [px, 0, z], [px, py, z], [0, py, z]],
                    faces=[[0, 1, 2], [0, 2, 3]], period=period, name="plane")


def sheet(n: int = 16, amplitude: float = 0.15, normals: bool = False, period=(1.0, 1.0)) -> MeshTile:
    """A closed periodic bumpy sheet ``z = a sin(2πx/px) sin(2πy/py)`` over one period.

    Parameters
    ----------
    n : int
        Quads per side (``2 n²`` triangles, ``(n + 1)²`` vertices).
    amplitude : float
        ``a``, in scene units.
    normals : bool
        Attach the analytic unit vertex normals, ``((n + 1)², 3)`` float64.
    period : (float, float)
        Tile period ``(px, py)``.
    """
    px, py = period
    xx, yy = np.meshgrid(np.linspace(0.0, px, n + 1), np.linspace(0.0, py, n + 1))
    sx, sy = np.sin(2 * np.pi * xx / px), np.sin(2 * np.pi * yy / py)
    v = np.stack([xx, yy, amplitude * sx * sy], -1).reshape(-1, 3)
    f = []
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j
            f += [(a, a + 1, a + n + 2), (a, a + n + 2, a + n + 1)]
    nrm = None
    if normals:
        gx = amplitude * 2 * np.pi / px * np.cos(2 * np.pi * xx / px) * sy
        gy = amplitude * 2 * np.pi / py * sx * np.cos(2 * np.pi * yy / py)
        nrm = np.stack([-gx, -gy, np.ones_like(gx)], -1).reshape(-1, 3)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return MeshTile(vertices=v, faces=f, period=period, normals=nrm, name="sheet")


def box(x0, x1, y0, y1, z0, z1, along):
    """Vertices and outward faces of a box open at both ends along ``along`` ('x' or 'y').

    Returns
    -------
    vertices : list of (float, float, float)
        8 corners.
    faces : list of (int, int, int)
        8 triangles (the four side walls).
    """
    if along == "x":
        ring = [(y0, z0), (y1, z0), (y1, z1), (y0, z1)]
        v = [(x, a, b) for x in (x0, x1) for a, b in ring]
    else:
        ring = [(x0, z0), (x0, z1), (x1, z1), (x1, z0)]
        v = [(a, y, b) for y in (y0, y1) for a, b in ring]
    f = []
    for k in range(4):
        a, b = k, (k + 1) % 4
        f += [(a, 4 + b, 4 + a), (a, b, 4 + b)]
    return v, f


def bars(width: float = 0.3, thickness: float = 0.2, cross: bool = False, period=(1.0, 1.0)) -> MeshTile:
    """Parallel bars along x (width along y), optionally crossed by bars along y: a tile with holes."""
    px, py = period
    v, f = box(0, px, (py - width) / 2, (py + width) / 2, 0, thickness, "x")
    if cross:
        v2, f2 = box((px - width) / 2, (px + width) / 2, 0, py, thickness, 2 * thickness, "y")
        f += [tuple(i + len(v) for i in t) for t in f2]
        v += v2
    return MeshTile(vertices=v, faces=f, period=period, name="bars")


def weave_preset_text(name: str = "tiny-weave", directions: int = 32) -> str:
    """A small plain-weave mesh preset (5-sided tubes, one material, tiny BRDF/BTF) as TOML text."""
    return f"""\
schema = 1
name = "{name}"

[weave]
pattern = "plain"
warp_spacing = 0.5
weft_spacing = 0.5
warp_radius = 0.12
weft_radius = 0.12
warp_materials = [0]
weft_materials = [0]

[mesh]
sides = 5

[[materials]]
name = "cotton"
albedo = [0.7, 0.6, 0.5]

[bake]
directions = {directions}
bounces = 1
brdf_lights = 3
brdf_views = 3
btf_views = 2
btf_lights = 2
btf_resolution = 8
"""


def heightfield_preset_text(name: str = "tiny", resolution: int = 16, directions: int = 16) -> str:
    """A small sine-heightfield preset (one material, tiny BRDF) as TOML text."""
    return f"""\
schema = 1
name = "{name}"

[heightfield]
generator = "sine"
resolution = [{resolution}, {resolution}]
extent = [1.0, 1.0]

[heightfield.sine]
amplitude = 0.1
periods = [1, 1]

[[materials]]
name = "cloth"
albedo = [0.5, 0.45, 0.4]
specular = 0.1
exponent = 15.0

[bake]
directions = {directions}
bounces = 1
brdf_lights = 2
brdf_views = 2
"""

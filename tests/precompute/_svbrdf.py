"""Small synthetic SVBRDFs with known parameters, for the tests of the SVBRDF twin and material.

The ``fitting`` and ``bundle`` modules are passed in, so the same helper
serves the backend tests (``precompute.fitting``) and the add-on tests
(``loomlight.precompute.fitting``).
"""

import numpy as np


def _box(a: np.ndarray) -> np.ndarray:
    """Mean over 2×2 groups of the first two axes."""
    r = a.shape[0] // 2
    return a.reshape(r, 2, r, 2, *a.shape[2:]).mean(axis=(1, 3))


def synthetic(fitting, directions, *, resolution: int = 8, n_lobes: int = 2, n_views: int = 16,
              n_lights: int = 24, seed: int = 0, uniform: bool = False):
    """An SVBRDF of ``resolution``² points with every level (known parameters, no fit).

    Parameters
    ----------
    fitting, directions : modules
        ``precompute.fitting`` and ``precompute.directions`` as imported by the caller.
    uniform : bool
        Flat frames, the same lobes and the same T(v) at every point, only ρ
        varies: then every coarser level (ρ box-averaged) is exactly the
        average of the radiance of its group of points (the anti-aliasing
        tests rely on it). Otherwise frames, lobes, T and holes vary per point
        and the coarser levels are group means of the parameters.

    Returns
    -------
    precompute.fitting.SVBRDF
    """
    rng = np.random.default_rng(seed)
    r = int(resolution)
    views = directions.table_directions(n_views)
    lights = directions.table_directions(n_lights)
    rho = rng.uniform(0.01, 0.22, (r, r, 3)).astype(np.float32)
    if uniform:
        normals = np.broadcast_to([0.0, 0.0, 1.0], (r, r, 3))
    else:
        tilt = np.radians(rng.uniform(0.0, 25.0, (r, r)))
        az = rng.uniform(0.0, 2 * np.pi, (r, r))
        normals = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)], -1)
    channel = np.array([1.0, 0.85, 0.7])
    lobes = np.zeros((n_lobes, r, r, 3, 4), np.float32)
    for i in range(n_lobes):
        mag = (0.9 if i == 0 else 0.55) * channel
        sx, sy = (1.22, 1.0) if i == 0 else (1.0, 1.22)
        signs = (-1.0, -1.0, 1.0) if i == 0 else (0.6, 0.6, 0.8)
        lobes[i, ..., 0] = signs[0] * sx * mag
        lobes[i, ..., 1] = signs[1] * sy * mag
        lobes[i, ..., 2] = signs[2] * mag
        lobes[i, ..., 3] = 14.0 if i == 0 else 3.0
        if not uniform:
            lobes[i, ..., 3] *= rng.uniform(0.8, 1.25, (r, r))[..., None]
    # T(v): colour shift toward red at grazing views, per point unless uniform; holes at some points.
    vz = views[:, 2]
    shift = np.stack([0.75 + 0.25 * (1 - vz), 0.9 - 0.2 * (1 - vz), 0.95 - 0.35 * (1 - vz)], -1)  # (V,3)
    wobble = np.ones((r, r, 1, 1)) if uniform else rng.uniform(0.85, 1.15, (r, r, 1, 3))
    table = np.ones((r, r, len(views), 4), np.float32)
    table[..., :3] = shift[None, None] * wobble
    if not uniform:
        holes = rng.uniform(size=(r, r)) < 0.25
        table[holes, :, 3] = (0.15 + 0.7 * (1 - vz))[None, :]
        table[holes, :, :3] *= table[holes, :, 3:4]  # premultiplied
    levels = []
    rho_k, normals_k, lobes_k, table_k = rho, np.asarray(normals, np.float64), lobes, table
    while True:
        levels.append(fitting.SVBRDFLevel(rho=rho_k, lobes=lobes_k, frames=fitting.frames_from_normals(normals_k),
                                          table=table_k, views=views))
        if rho_k.shape[0] == 1:
            break
        rho_k, normals_k, table_k = _box(rho_k), _box(normals_k), _box(table_k)
        lobes_k = np.stack([_box(x) for x in lobes_k])
    return fitting.SVBRDF(levels=tuple(levels), lights=lights, period=np.array([1.0, 1.0]))


def write_bundle(bundle, svbrdf, out, *, extent=(1.0, 1.0)):
    """A bundle holding only the ``svbrdf`` product of ``svbrdf`` (F-A's codec) → its path."""
    with bundle.BundleWriter(out) as w:
        entry = w.product("svbrdf", svbrdf)
        return w.commit({"name": out.stem, "kind": "mesh",
                         "tile": {"resolution": [0, 0], "extent": list(extent), "periodic": True,
                                  "discretization": None, "vertices": 0, "faces": 0, "z_range": [0.0, 1.0]},
                         "products": {"svbrdf": entry}})

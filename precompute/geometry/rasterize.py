"""Rasterize a mesh tile into a heightfield tile (the top surface seen from above).

For every texel centre (the project-wide convention of
:mod:`~precompute.geometry.heightfields`) a vertical ray is cast downward
through the periodic tile with embreex: the first hit gives the texel's
height and material (the material of the hit face). Texels whose vertical
line meets nothing get the lowest z of the mesh and material 0.

Multi-crossing figure
---------------------
The same line is followed on below the first hit (restarting a small
distance under each hit) to count every crossing of the surface. A
heightfield of closed yarn tubes is crossed at most twice by a vertical line
(enter the top, leave the bottom), an open heightfield sheet once. A line
crossed more than twice passes through more than one enter/exit pair — a
yarn over another yarn, an overhanging loop — and the heightfield keeps only
the top one. ``multi_crossing`` is the fraction of texels whose line crosses
the surface more than twice: 0 for a true heightfield, larger the further
the geometry is from one (a plain weave has it at its crossings, a knit at
its interlocked loops).

Periodic tiles: the triangles are wrapped into the base period (each
triangle is added once for every shift by a whole period under which its
bounding box overlaps the base period), so vertical lines inside the base
period see all geometry, however far the yarns reach beyond it.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.raycast import default_threads
from ..core.schema import is_int
from ..core.signals import deferred_cancel
from .heightfields import HeightfieldTile, texel_centres
from .tile import ClothTile, MeshTile
from .tube import cloth_mesh

__all__ = ["RasterResult", "rasterize"]

#: Crossings counted per texel by default: enough to tell "more than two".
MAX_CROSSINGS = 3


def _run(scene, o, d, dists):
    """One embreex query, split over threads (embreex releases the GIL)."""
    n = len(o)
    k = min(default_threads(), max(1, n // 8192))
    if k <= 1:
        r = scene.run(o, d, dists=dists, output=1)
        return r["primID"], r["tfar"]
    bounds = np.linspace(0, n, k + 1).astype(int)
    prim = np.empty(n, np.int32)
    tfar = np.empty(n, np.float32)

    def work(j):
        a, b = bounds[j], bounds[j + 1]
        r = scene.run(o[a:b], d[a:b], dists=dists[a:b], output=1)
        prim[a:b] = r["primID"]
        tfar[a:b] = r["tfar"]

    with ThreadPoolExecutor(max_workers=k) as pool:
        list(pool.map(work, range(k)))
    return prim, tfar


@dataclass(frozen=True, eq=False)
class RasterResult:
    """Result of :func:`rasterize`.

    Attributes
    ----------
    tile : HeightfieldTile
        Top-surface heights ``(H, W)`` float64 and hit-face materials
        ``(H, W)`` int16; extent = the mesh period (or its x/y bounding box).
    multi_crossing : float
        Fraction of texels whose vertical line crosses the surface more
        than twice (see the module notes).
    crossings : (H, W) int32
        Surface crossings of each texel's vertical line, counted up to
        ``max_crossings`` (the count saturates there).
    hit : (H, W) bool
        Whether the line meets the surface at all.
    origin : (2,) float64
        Lower x/y corner of the raster (0, 0 for periodic tiles).
    """

    tile: HeightfieldTile
    multi_crossing: float
    crossings: np.ndarray
    hit: np.ndarray
    origin: np.ndarray


def _resolution(resolution):
    if is_int(resolution):
        resolution = (int(resolution), int(resolution))
    try:
        h, w = (int(x) for x in resolution)
    except (TypeError, ValueError):
        raise InputError(f"rasterize resolution must be an integer or [H, W], got {resolution!r}") from None
    if h < 2 or w < 2:
        raise InputError(f"rasterize resolution must be at least 2×2, got {h}×{w}")
    return h, w


def _wrapped_triangles(v, f, period):
    """Scene vertices/faces of the triangles overlapping the base period, and their source face."""
    if period is None:
        return v, f, np.arange(len(f))
    px, py = period
    v2 = v[:, :2]
    c0, c1, c2 = v2[f[:, 0]], v2[f[:, 1]], v2[f[:, 2]]
    lo = np.minimum(np.minimum(c0, c1), c2)
    hi = np.maximum(np.maximum(c0, c1), c2)
    kx0, kx1 = int(np.floor(lo[:, 0].min() / px)) - 1, int(np.ceil(hi[:, 0].max() / px)) + 1
    ky0, ky1 = int(np.floor(lo[:, 1].min() / py)) - 1, int(np.ceil(hi[:, 1].max() / py)) + 1
    verts, faces, src = [], [], []
    nv = 0
    for a in range(kx0, kx1 + 1):
        for b in range(ky0, ky1 + 1):
            # Copy shifted by (-a px, -b py) overlaps [0, px] x [0, py]?
            sx, sy = -a * px, -b * py
            sel = np.flatnonzero((lo[:, 0] + sx <= px) & (hi[:, 0] + sx >= 0) &
                                 (lo[:, 1] + sy <= py) & (hi[:, 1] + sy >= 0))
            if len(sel) == 0:
                continue
            fs = f[sel]
            used = np.zeros(len(v), dtype=bool)
            used[fs.ravel()] = True
            keep = np.flatnonzero(used)
            local = np.cumsum(used) - 1 + nv
            verts.append(v[keep] + np.array([sx, sy, 0.0]))
            faces.append(local[fs])
            src.append(sel)
            nv += len(keep)
    return np.concatenate(verts), np.concatenate(faces), np.concatenate(src)


def rasterize(tile, resolution, *, max_crossings: int = MAX_CROSSINGS) -> RasterResult:
    """Heightfield of a mesh or cloth tile by vertical ray casting.

    Parameters
    ----------
    tile : MeshTile or ClothTile
        A ClothTile is meshed first (:func:`~precompute.geometry.tube.cloth_mesh`, 8 sides).
    resolution : int or (H, W)
        Texels; an int means square.
    max_crossings : int
        Crossings counted per vertical line at most (>= 3; the count
        saturates there). The default 3 is all :attr:`RasterResult.multi_crossing`
        needs; ask more for full counts in :attr:`RasterResult.crossings`.

    Returns
    -------
    RasterResult
    """
    if isinstance(tile, ClothTile):
        tile = cloth_mesh(tile)
    if not isinstance(tile, MeshTile):
        raise InputError(f"rasterize needs a MeshTile or ClothTile, got {type(tile).__name__}")
    if tile.n_faces == 0:
        raise InputError(f"mesh {tile.name!r} has no faces to rasterize")
    h, w = _resolution(resolution)
    if not is_int(max_crossings) or max_crossings < 3:
        raise InputError(f"max_crossings must be an integer >= 3, got {max_crossings!r}")
    with deferred_cancel():  # an extension's import must not be split by a cancel
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

    v, f = tile.vertices, tile.faces
    period = None if tile.period is None else np.asarray(tile.period, dtype=np.float64)
    if period is None:
        origin = v[:, :2].min(axis=0)
        extent = v[:, :2].max(axis=0) - origin
        if np.any(extent <= 0):
            raise InputError(f"mesh {tile.name!r} is flat in x or y; nothing to rasterize")
    else:
        origin = np.zeros(2)
        extent = period
    sv, sf, src = _wrapped_triangles(v, f, period)
    scene = rtcore_scene.EmbreeScene(robust=True)
    mesh = TriangleMesh(scene, sv.astype(np.float32), sf.astype(np.int32))  # noqa: F841 (keep alive)
    zlo, zhi = float(v[:, 2].min()), float(v[:, 2].max())
    scale = max(float(np.max(extent)), zhi - zlo, 1e-12)
    eps = 1e-5 * scale
    x, y = texel_centres((h, w), tuple(float(e) for e in extent))
    xx, yy = np.meshgrid(x + origin[0], y + origin[1])
    n = h * w
    o = np.empty((n, 3), dtype=np.float32)
    o[:, 0], o[:, 1] = xx.ravel(), yy.ravel()
    o[:, 2] = zhi + 10 * eps
    d = np.zeros((n, 3), dtype=np.float32)
    d[:, 2] = -1.0
    far = np.full(n, (zhi - zlo) + 20 * eps, dtype=np.float32)
    prim, tfar = _run(scene, o, d, far)
    hit = prim >= 0
    t = tfar.astype(np.float64)
    height = np.where(hit, float(o[0, 2]) - t, zlo)
    material = np.zeros(n, dtype=np.int16)
    material[hit] = tile.face_material[src[prim[hit]]]
    crossings = hit.astype(np.int32)
    # Follow each line below its hits.
    act = np.flatnonzero(hit)
    z = (o[act, 2] - t[act].astype(np.float32)) - np.float32(eps)
    for _ in range(int(max_crossings) - 1):
        if len(act) == 0:
            break
        oo = o[act].copy()
        oo[:, 2] = z
        dist = np.maximum(z - np.float32(zlo) + np.float32(10 * eps), np.float32(eps)).astype(np.float32)
        p2, t2 = _run(scene, oo, d[: len(act)], dist)
        got = p2 >= 0
        act = act[got]
        crossings[act] += 1
        z = z[got] - t2[got] - np.float32(eps)
    hf = HeightfieldTile(height.reshape(h, w), material.reshape(h, w), (float(extent[0]), float(extent[1])),
                         period is not None, tile.name)
    multi = float(np.mean(crossings > 2))
    cr = crossings.reshape(h, w)
    cr.setflags(write=False)
    hm = hit.reshape(h, w)
    hm.setflags(write=False)
    return RasterResult(hf, multi, cr, hm, origin)

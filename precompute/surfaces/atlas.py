"""Texture atlases (thesis 7.2): one surface sample per atlas texel covered by the mesh.

The atlas comes from the mesh's own per-corner UVs when they are a
bijection into [0, 1)² (:func:`mesh_uv_problem`), else from xatlas (charts
packed with padding). Every texel whose centre lies in a triangle is a
sample; empty texels next to a chart (the gutter) take the values of the
nearest sample, so bilinear lookups near chart edges fetch sensible values.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress, report
from ..core.signals import deferred_cancel
from ..core.texels import nearest_texel
from ..core.vectors import face_normals
from ..geometry.tile import MeshTile
from .prepare import DEFAULT_TOL, any_tangent, prepare_mesh, ray_lift, tile_scale
from .protocol import Surface

__all__ = ["UV_MODES", "atlas_surface", "mesh_uv_problem"]

UV_MODES = ("auto", "mesh", "xatlas")


def mesh_uv_problem(mesh: MeshTile, resolution: int = 256) -> Optional[str]:
    """Why the mesh's per-corner UVs are not a bijection into [0, 1)², or None if they are.

    Checks: UVs present, inside [0, 1], every triangle of non-zero UV area
    with one orientation, and no two triangles covering the same point
    (tested on the centres of a ``resolution``² grid, plus the total UV
    area not exceeding 1).
    """
    if mesh.uv is None:
        return "the mesh has no UVs"
    uv = mesh.uv.astype(np.float64)
    if uv.min() < 0 or uv.max() > 1:
        return f"UVs leave [0, 1] (range {uv.min():.3g}..{uv.max():.3g})"
    e1 = uv[:, 1] - uv[:, 0]
    e2 = uv[:, 2] - uv[:, 0]
    signed = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    tiny = 1e-12
    if np.any(np.abs(signed) <= tiny):
        return f"{int(np.sum(np.abs(signed) <= tiny))} triangle(s) have zero area in UV"
    if np.any(signed > 0) and np.any(signed < 0):
        return "UV triangles have mixed orientation (folded or mirrored parts overlap)"
    if np.abs(signed).sum() > 1 + 1e-6:
        return f"UV triangles cover an area of {np.abs(signed).sum():.3f} > 1: they overlap"
    face, _, _ = _rasterize(uv, resolution, resolution, strict=True)
    if face.size and np.any(np.bincount(face[1], minlength=resolution * resolution) > 1):
        return "UV triangles overlap"
    return None


def _rasterize(face_uv: np.ndarray, rows: int, cols: int, strict: bool = False):
    """Texel centres inside UV triangles.

    Returns (pairs, bary): pairs (2,P) int64 rows (face, flat texel) of every
    covering, bary (P,2) Embree barycentrics; with ``strict`` only interior
    points (for the overlap test), else edges included (tolerance 1e-9).
    """
    px = face_uv[..., 0] * cols - 0.5  # texel centre j sits at x = j
    py = face_uv[..., 1] * rows - 0.5
    j0 = np.clip(np.ceil(px.min(axis=1) - 1e-9), 0, cols - 1).astype(np.int64)
    j1 = np.clip(np.floor(px.max(axis=1) + 1e-9), -1, cols - 1).astype(np.int64)
    i0 = np.clip(np.ceil(py.min(axis=1) - 1e-9), 0, rows - 1).astype(np.int64)
    i1 = np.clip(np.floor(py.max(axis=1) + 1e-9), -1, rows - 1).astype(np.int64)
    wj = np.maximum(j1 - j0 + 1, 0)
    wi = np.maximum(i1 - i0 + 1, 0)
    cnt = wj * wi
    total = int(cnt.sum())
    if total == 0:
        return np.zeros((2, 0), np.int64), np.zeros((0, 2)), np.zeros(0, np.int64)
    fid = np.repeat(np.arange(len(face_uv)), cnt)
    r = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    jj = j0[fid] + r % wj[fid]
    ii = i0[fid] + r // wj[fid]
    ax, ay = px[fid, 0], py[fid, 0]
    e1x, e1y = px[fid, 1] - ax, py[fid, 1] - ay
    e2x, e2y = px[fid, 2] - ax, py[fid, 2] - ay
    det = e1x * e2y - e1y * e2x
    qx, qy = jj - ax, ii - ay
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (qx * e2y - qy * e2x) / det
        v = (e1x * qy - e1y * qx) / det
    eps = -1e-9 if not strict else 1e-9
    inside = (u >= eps) & (v >= eps) & (1 - u - v >= eps) & np.isfinite(u) & np.isfinite(v)
    return (np.stack([fid[inside], ii[inside] * cols + jj[inside]]), np.stack([u[inside], v[inside]], 1),
            np.arange(total)[inside])


def _xatlas_uv(mesh: MeshTile, resolution: int, gutter: int) -> np.ndarray:
    """Per-corner atlas UVs (F,3,2) in [0,1)² of a ``resolution``² texture, made by xatlas."""
    with deferred_cancel():  # an extension's import must not be split by a cancel
        import xatlas

    # xatlas welds vertices closer than 1e-4 and drops faces smaller than its own epsilons in absolute
    # units: a tile in metres (a 0.8 mm knit stitch) collapses into no chart at all. The charts do not
    # depend on the scale, so the mesh goes in as its tile size of 1.
    v = ((mesh.vertices - mesh.vertices.min(axis=0)) / tile_scale(mesh)).astype(np.float32)
    f = mesh.faces.astype(np.uint32)
    tpu = 0.0
    for attempt in range(12):
        atlas = xatlas.Atlas()
        atlas.add_mesh(v, f)
        po = xatlas.PackOptions()
        # bilinear=True already keeps one texel free around each chart.
        po.padding = max(0, int(gutter) - 1)
        po.bilinear = True
        if tpu == 0.0:
            po.resolution = int(resolution)
        else:
            po.texels_per_unit = float(tpu)
            po.resolution = 0
        co = xatlas.ChartOptions()
        # Larger charts than xatlas's default: fewer seams, less padding (tubes
        # otherwise fall apart into many thin strips).
        co.max_cost = 8.0
        atlas.generate(co, po)
        w, h = int(atlas.width), int(atlas.height)
        if atlas.atlas_count == 1 and w <= resolution and h <= resolution:
            vmap, idx, uvs = atlas[0]
            # xatlas keeps the triangle order; map its vertices back to corners.
            corner_uv = uvs.astype(np.float64)[idx.astype(np.int64)]  # (F,3,2) normalized to w, h
            corner_uv[..., 0] *= w / resolution
            corner_uv[..., 1] *= h / resolution
            return corner_uv
        used_tpu = float(atlas.texels_per_unit)
        tpu = used_tpu * 0.95 * min(1.0, resolution / max(w, h, 1))
    raise InputError(f"xatlas could not pack the mesh into one {resolution}×{resolution} atlas")


def atlas_surface(mesh: MeshTile, resolution: int = 64, *, uv: str = "auto", gutter: int = 2,
                  tol: float = DEFAULT_TOL, progress: Progress = None) -> Surface:
    """A texture-space discretization (thesis 7.2): one sample per covered atlas texel.

    Parameters
    ----------
    mesh : MeshTile
        Prepared here with :func:`prepare_mesh`.
    resolution : int
        The atlas is ``resolution × resolution`` texels.
    uv : {"auto", "mesh", "xatlas"}
        ``"mesh"``: the mesh's own UVs (InputError if they are not a
        bijection into [0, 1)², see :func:`mesh_uv_problem`); ``"xatlas"``:
        a new parameterization; ``"auto"``: the mesh's UVs when usable,
        else xatlas.
    gutter : int
        Free texels between xatlas charts and dilation width, in texels.
    tol : float
        Relative tolerance of :func:`prepare_mesh`.
    progress : callable, optional

    Returns
    -------
    Surface
        ``kind="atlas"``, shape (resolution, resolution).
    """
    if uv not in UV_MODES:
        raise InputError(f"uv must be one of {', '.join(UV_MODES)}, got {uv!r}")
    resolution = int(resolution)
    if resolution < 4:
        raise InputError(f"atlas resolution must be at least 4, got {resolution}")
    if gutter < 0:
        raise InputError("gutter must be >= 0")
    m, _ = prepare_mesh(mesh, tol=tol)
    report(progress, 0.05, "parameterizing")
    problem = mesh_uv_problem(m) if uv != "xatlas" else "xatlas requested"
    if uv == "mesh" and problem is not None:
        raise InputError(f"mesh {m.name!r}: its UVs cannot be used as an atlas: {problem}")
    if problem is None:
        face_uv = m.uv.astype(np.float64)
    else:
        face_uv = _xatlas_uv(m, resolution, gutter)
    report(progress, 0.5, "rasterizing atlas")
    rows = cols = resolution
    t = rows * cols
    pairs, bary, _ = _rasterize(face_uv, rows, cols)
    texel_face = np.full(t, -1, np.int64)
    texel_bary = np.zeros((t, 2))
    # First triangle covering a texel wins (shared edges).
    order = np.lexsort((pairs[0], pairs[1]))
    tex_sorted = pairs[1][order]
    first = np.ones(len(order), bool)
    first[1:] = tex_sorted[1:] != tex_sorted[:-1]
    sel = order[first]
    texel_face[pairs[1][sel]] = pairs[0][sel]
    texel_bary[pairs[1][sel]] = bary[sel]
    valid = texel_face >= 0
    vs = m.vertices
    fc = m.faces[np.maximum(texel_face, 0)]
    w0 = 1 - texel_bary[:, 0] - texel_bary[:, 1]
    wb = np.stack([w0, texel_bary[:, 0], texel_bary[:, 1]], 1)
    positions = np.einsum("tk,tkc->tc", wb, vs[fc])
    nrm = np.einsum("tk,tkc->tc", wb, m.normals.astype(np.float64)[fc])
    ln = np.linalg.norm(nrm, axis=1)
    # Interpolated normals that cancel (opposite normals at a fold): the face normal.
    fn = face_normals(vs, fc)
    nrm = np.where((ln > 1e-6)[:, None], nrm / np.maximum(ln, 1e-300)[:, None], fn)
    # Tangent: dP/du of the face, orthogonalized against the normal.
    cu = face_uv[np.maximum(texel_face, 0)]
    du1, du2 = cu[:, 1] - cu[:, 0], cu[:, 2] - cu[:, 0]
    dp1, dp2 = vs[fc[:, 1]] - vs[fc[:, 0]], vs[fc[:, 2]] - vs[fc[:, 0]]
    det = du1[:, 0] * du2[:, 1] - du1[:, 1] * du2[:, 0]
    det = np.where(np.abs(det) > 1e-300, det, 1e-300)
    tu = (dp1 * du2[:, 1:2] - dp2 * du1[:, 1:2]) / det[:, None]
    tu -= np.sum(tu * nrm, axis=1, keepdims=True) * nrm
    lt = np.linalg.norm(tu, axis=1)
    tu = np.where((lt > 1e-12)[:, None], tu / np.maximum(lt, 1e-300)[:, None], any_tangent(nrm))
    # Area per texel: the face's 3D area over its UV area, times a texel.
    uv_area = 0.5 * np.abs(du1[:, 0] * du2[:, 1] - du1[:, 1] * du2[:, 0])
    area3 = 0.5 * np.linalg.norm(np.cross(dp1, dp2), axis=1)
    area = np.where(valid, area3 / np.maximum(uv_area, 1e-300) / t, 0.0)
    material = np.where(valid, m.face_material[np.maximum(texel_face, 0)], 0).astype(np.int32)
    nrm[~valid] = (0.0, 0.0, 1.0)
    tu[~valid] = (1.0, 0.0, 0.0)
    positions[~valid] = 0.0
    report(progress, 0.8, "filling gutters")
    source = _dilate(np.where(valid, np.arange(t), -1).reshape(rows, cols), max(gutter, 1)).reshape(-1)
    gut = (source >= 0) & ~valid
    src = np.maximum(source, 0)
    positions[gut] = positions[src[gut]]
    nrm[gut] = nrm[src[gut]]
    tu[gut] = tu[src[gut]]
    material[gut] = material[src[gut]]
    fallback = _face_fallback(m, face_uv, source, positions, valid, rows, cols)
    report(progress, 1.0, "atlas ready")
    return Surface(
        kind="atlas", mesh=m, positions=positions, normals=nrm.astype(np.float32), tangents=tu.astype(np.float32),
        material=material, valid=valid, gutter=gut, source=source.astype(np.int64), area=area,
        shape=(rows, cols), face_uv=face_uv, sample_face=texel_face, lift=ray_lift(m, tile_scale(m) / resolution),
        face_fallback=fallback,
    )


def _dilate(src: np.ndarray, steps: int) -> np.ndarray:
    """Grow the non-negative entries of a (rows, cols) index map into -1 neighbours, ``steps`` times.

    Edge neighbours are preferred over diagonal ones.
    """
    s = src.copy()
    offs = [(0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)]
    for _ in range(steps):
        pad = np.pad(s, 1, constant_values=-1)
        new = s.copy()
        empty = s < 0
        for di, dj in offs:
            cand = pad[1 + di:1 + di + s.shape[0], 1 + dj:1 + dj + s.shape[1]]
            take = empty & (new < 0) & (cand >= 0)
            new[take] = cand[take]
        if np.array_equal(new, s):
            break
        s = new
    return s


def _face_fallback(m: MeshTile, face_uv, source, positions, valid, rows, cols) -> np.ndarray:
    """(F,) sample index per triangle, for hits whose texel is empty: the sample nearest to its centroid."""
    cuv = face_uv.mean(axis=1)
    out = source[nearest_texel(cuv, rows, cols, periodic=False)].astype(np.int64)
    miss = np.flatnonzero(out < 0)
    if len(miss) and valid.any():
        cen = m.vertices[m.faces[miss]].mean(axis=1)
        vi = np.flatnonzero(valid)
        pv = positions[vi]
        for s in range(0, len(miss), 256):
            d2 = ((cen[s:s + 256, None, :] - pv[None]) ** 2).sum(-1)
            out[miss[s:s + 256]] = vi[np.argmin(d2, axis=1)]
    return np.maximum(out, 0)

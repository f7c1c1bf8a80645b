"""Voxelizing strands (thesis 9.2.1): polylines split exactly at voxel faces, periodic in x and y.

Every strand segment is cut at each voxel face it crosses, so each piece
lies in one voxel; pieces are wrapped into the base period in x and y (the
grid is one period wide), z is clamped to the grid (the bounds hold every
strand). A voxel sums, over its pieces of length ℓ, unit direction t,
fibre radius r, material m and role q:

* the direction tensor Σ ℓ t tᵀ (its principal eigenvector is the voxel's
  direction: opposite strands do not cancel),
* the fibre length Σ ℓ and the projected area Σ (π/2) r ℓ (the mean over
  all directions of the area 2 r ℓ |sin θ| a cylinder casts),
* the fibre length per material and per role.

These :class:`VoxelSums` are additive: a coarse voxel's sums are the sums
of its children's (:mod:`.mips`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..geometry.bezier import bezier_eval
from .model import ROLE_LEG, ROLE_LOOP, VolumeLevel

__all__ = ["Segments", "VoxelSums", "segments_of", "voxelize", "grid_bounds", "principal_directions",
           "sums_to_level", "MAX_VOXELS"]

#: Most voxels of level 0 (a 1024 × 1024 × 64 grid).
MAX_VOXELS = 1 << 26
#: Mean projected area of a cylinder of radius r per unit length, over all directions: (π/2) r.
AREA_PER_LENGTH = math.pi / 2
#: Segments voxelized at once (bounds the temporary arrays of their pieces).
_CHUNK = 4096


@dataclass(frozen=True, eq=False)
class Segments:
    """Straight fibre segments in tile space.

    Attributes
    ----------
    start, end : (N,3) float64
    radius : (N,) float64
    material : (N,) int32
    role : (N,) int8
        :data:`~.model.ROLE_LOOP` or :data:`~.model.ROLE_LEG`.
    """

    start: np.ndarray
    end: np.ndarray
    radius: np.ndarray
    material: np.ndarray
    role: np.ndarray

    @property
    def lengths(self) -> np.ndarray:
        """(N,) float64 segment lengths."""
        return np.linalg.norm(self.end - self.start, axis=1)


@dataclass(frozen=True, eq=False)
class VoxelSums:
    """Additive per-voxel sums of one grid (see the module notes).

    Attributes
    ----------
    tensor : (Z,Y,X,6) float64
        Σ ℓ t tᵀ as (xx, yy, zz, xy, xz, yz).
    length : (Z,Y,X) float64
        Σ ℓ.
    area : (Z,Y,X) float64
        Σ (π/2) r ℓ, the mean projected fibre area.
    material_length : (Z,Y,X,M) float64
        Σ ℓ per material id.
    role_length : (Z,Y,X,2) float64
        Σ ℓ per role (loop, leg).
    """

    tensor: np.ndarray
    length: np.ndarray
    area: np.ndarray
    material_length: np.ndarray
    role_length: np.ndarray

    @property
    def shape(self) -> tuple:
        return self.length.shape


def _roles_of(points: np.ndarray, yarn_samples, period) -> np.ndarray:
    """Role of each point: that of the nearest centreline sample of its yarn (periodic in x and y)."""
    cpts, croles = yarn_samples
    out = np.empty(len(points), np.int8)
    p = np.asarray(period, dtype=np.float64)
    step = max(1, (1 << 22) // max(1, len(cpts)))
    for a in range(0, len(points), step):
        d = points[a:a + step, None, :2] - cpts[None, :, :2]
        d -= p * np.round(d / p)
        dz = points[a:a + step, None, 2] - cpts[None, :, 2]
        out[a:a + step] = croles[np.argmin(np.sum(d * d, axis=2) + dz * dz, axis=1)]
    return out


def _centreline_roles(tile) -> dict:
    """yarn id → ((C,3) dense centreline samples, (C,) role of each) for a knit tile; empty otherwise."""
    roles = tile.params.get("segment_roles") if tile.kind == "knit" else None
    if not roles:
        return {}
    out = {}
    t = (np.arange(8) + 0.5) / 8
    for y in tile.yarns:
        c = y.control  # (S,4,3) cubic Bézier segments
        pts = bezier_eval(c, t)[0].reshape(-1, 3)
        seg_role = np.array([ROLE_LEG if roles[s % len(roles)] == "leg" else ROLE_LOOP for s in range(len(c))],
                            np.int8)
        out[y.yarn] = (pts, np.repeat(seg_role, len(t)))
    return out


def segments_of(tile) -> Segments:
    """The straight segments of a tile's strands, with materials and (for knits) leg/loop roles.

    Parameters
    ----------
    tile : ClothTile
        A weave or knit tile (:meth:`~precompute.presets.Preset.cloth`).
        Periodic strands contribute their closing segment to ``points[0] + shift``.

    Returns
    -------
    Segments
        Roles of a knit come from the stitch segment (``tile.params["segment_roles"]``)
        of the nearest point of the strand's yarn centreline; other tiles are all loop.

    Raises
    ------
    InputError
        A tile without strands.
    """
    if not tile.strands:
        raise InputError(f"tile {tile.name!r} has no strands to voxelize")
    starts, ends, radius, material, yarn = [], [], [], [], []
    for s in tile.strands:
        p = s.points
        if s.shift is not None:
            p = np.vstack([p, p[:1] + s.shift])
        starts.append(p[:-1])
        ends.append(p[1:])
        n = len(p) - 1
        radius.append(np.full(n, s.radius))
        material.append(np.full(n, s.material, np.int32))
        yarn.append(np.full(n, s.yarn, np.int64))
    a, b = np.concatenate(starts), np.concatenate(ends)
    yarn = np.concatenate(yarn)
    role = np.full(len(a), ROLE_LOOP, np.int8)
    centre = _centreline_roles(tile)
    for y, samples in centre.items():
        sel = np.flatnonzero(yarn == y)
        role[sel] = _roles_of(0.5 * (a[sel] + b[sel]), samples, tile.period)
    return Segments(start=a, end=b, radius=np.concatenate(radius), material=np.concatenate(material), role=role)


def grid_bounds(segments: Segments, period) -> np.ndarray:
    """The box a volume of these segments spans: x, y one period from 0, z the strands' range padded by their radius.

    Returns
    -------
    (2,3) float64
    """
    z = np.concatenate([segments.start[:, 2], segments.end[:, 2]])
    r = np.concatenate([segments.radius, segments.radius])
    lo, hi = float(np.min(z - r)), float(np.max(z + r))
    px, py = (float(v) for v in period)
    return np.array([[0.0, 0.0, lo], [px, py, hi]])


def _reaches_rows(ya: np.ndarray, yb: np.ndarray, y_n: int, lo: int, hi: int) -> np.ndarray:
    """(N,) bool: whether a segment from grid y ``ya`` to ``yb`` crosses a row ``lo <= j < hi`` (mod ``y_n``)."""
    first = np.floor(np.minimum(ya, yb)).astype(np.int64)
    last = np.floor(np.maximum(ya, yb)).astype(np.int64)
    # the first row at or after the segment's first one that lies in the slab (mod y_n)
    start = first % y_n
    ahead = np.where(start < lo, lo - start, np.where(start < hi, 0, lo + y_n - start))
    return first + ahead <= last


def _pieces(a: np.ndarray, b: np.ndarray):
    """Cut segments (grid coordinates) at integer planes: (segment index, t0, t1) of every piece."""
    n = len(a)
    ts = [np.zeros(n), np.ones(n)]
    ids = [np.arange(n), np.arange(n)]
    for ax in range(3):
        lo, hi = np.minimum(a[:, ax], b[:, ax]), np.maximum(a[:, ax], b[:, ax])
        first = np.floor(lo) + 1.0
        count = np.maximum(0, np.floor(hi) - np.floor(lo)).astype(np.int64)
        if not count.any():
            continue
        seg = np.repeat(np.arange(n), count)
        k = np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)
        plane = first[seg] + k
        d = b[seg, ax] - a[seg, ax]
        ts.append(np.clip((plane - a[seg, ax]) / d, 0.0, 1.0))
        ids.append(seg)
    t, seg = np.concatenate(ts), np.concatenate(ids)
    order = np.lexsort((t, seg))
    t, seg = t[order], seg[order]
    same = seg[1:] == seg[:-1]
    return seg[:-1][same], t[:-1][same], t[1:][same]


def voxelize(segments: Segments, bounds, shape, *, n_materials: int = None, rows=None,
             progress=None) -> VoxelSums:
    """Sum the segments into a periodic grid, cutting them exactly at voxel faces.

    ``rows`` = (lo, hi) sums only the slab of grid rows ``lo <= j < hi``
    (a y range, after the periodic wrap): a slab takes, from each chunk of
    segments, those whose y range reaches one of its rows (strands from
    across the period border included) and keeps their pieces in its rows.
    Every piece is cut exactly as in the whole grid and a voxel sums its
    pieces in the same order, so the slabs of a grid, stacked along y, are
    the whole grid's sums bit for bit (:mod:`.parts`).

    Parameters
    ----------
    segments : Segments
    bounds : (2,3) float
        The grid's box; x and y are one period (pieces wrap around).
    shape : (int, int, int)
        (Z, Y, X) voxels, each >= 1.
    n_materials : int, optional
        M (default: the largest material id + 1).
    rows : (int, int), optional
        The slab ``[lo, hi)`` of grid rows (y) to sum (default: all).
    progress : callable, optional
        ``(fraction, message)``.

    Returns
    -------
    VoxelSums
        (Z, hi − lo, X) voxels (the slab's rows).
    """
    z_n, y_n, x_n = (int(v) for v in shape)
    if min(z_n, y_n, x_n) < 1:
        raise InputError(f"volume size must be at least 1 voxel on each axis, got {x_n} {y_n} {z_n} (X Y Z)")
    if x_n * y_n * z_n > MAX_VOXELS:
        raise InputError(f"volume of {x_n}×{y_n}×{z_n} voxels is over the limit of {MAX_VOXELS}")
    b = np.asarray(bounds, dtype=np.float64)
    cell = (b[1] - b[0]) / np.array([x_n, y_n, z_n], dtype=np.float64)
    m_n = int(n_materials if n_materials is not None else segments.material.max() + 1)
    r_lo, r_hi = (0, y_n) if rows is None else (int(rows[0]), int(rows[1]))
    if not 0 <= r_lo < r_hi <= y_n:
        raise InputError(f"voxel slab rows {r_lo}..{r_hi} are not inside the grid's 0..{y_n}")
    s_n = r_hi - r_lo
    nvox = x_n * s_n * z_n
    tensor = np.zeros((6, nvox))
    length = np.zeros(nvox)
    area = np.zeros(nvox)
    mat = np.zeros(nvox * m_n)
    role = np.zeros(nvox * 2)
    total = len(segments.start)
    seg_len = segments.lengths
    keep = np.flatnonzero(seg_len > 0)
    for c0 in range(0, len(keep), _CHUNK):
        idx = keep[c0:c0 + _CHUNK]  # chunks of the whole grid: a slab sums its pieces in the same groups
        a = (segments.start[idx] - b[0]) / cell
        e = (segments.end[idx] - b[0]) / cell
        if s_n < y_n:
            near = _reaches_rows(a[:, 1], e[:, 1], y_n, r_lo, r_hi)
            idx, a, e = idx[near], a[near], e[near]
        seg, t0, t1 = _pieces(a, e)
        mid = a[seg] + (0.5 * (t0 + t1))[:, None] * (e[seg] - a[seg])
        i = np.floor(mid[:, 0]).astype(np.int64) % x_n
        j = np.floor(mid[:, 1]).astype(np.int64) % y_n - r_lo
        k = np.clip(np.floor(mid[:, 2]).astype(np.int64), 0, z_n - 1)
        inside = (j >= 0) & (j < s_n)
        if s_n < y_n:
            seg, t0, t1, i, j, k = seg[inside], t0[inside], t1[inside], i[inside], j[inside], k[inside]
        flat = (k * s_n + j) * x_n + i
        src = idx[seg]
        ell = (t1 - t0) * seg_len[src]
        u = (segments.end[src] - segments.start[src]) / seg_len[src][:, None]
        for q, (p, r) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
            tensor[q] += np.bincount(flat, ell * u[:, p] * u[:, r], minlength=nvox)
        length += np.bincount(flat, ell, minlength=nvox)
        area += np.bincount(flat, AREA_PER_LENGTH * segments.radius[src] * ell, minlength=nvox)
        mat += np.bincount(flat * m_n + segments.material[src], ell, minlength=nvox * m_n)
        role += np.bincount(flat * 2 + segments.role[src], ell, minlength=nvox * 2)
        if progress is not None:
            done = min(len(keep), c0 + _CHUNK)
            progress(done / max(1, len(keep)), f"voxelized {done} of {total} segments")
    shp = (z_n, s_n, x_n)
    return VoxelSums(tensor=np.moveaxis(tensor.reshape((6,) + shp), 0, -1), length=length.reshape(shp),
                     area=area.reshape(shp), material_length=mat.reshape(shp + (m_n,)),
                     role_length=role.reshape(shp + (2,)))


def principal_directions(tensor: np.ndarray) -> np.ndarray:
    """Unit principal eigenvectors of direction tensors, sign fixed (largest component positive).

    Parameters
    ----------
    tensor : (...,6) float64
        (xx, yy, zz, xy, xz, yz).

    Returns
    -------
    (...,3) float32
        The eigenvector of the largest eigenvalue; (0, 0, 0) where the tensor is 0.
    """
    t = tensor.reshape(-1, 6)
    out = np.zeros((len(t), 3), np.float32)
    nz = np.flatnonzero(t[:, :3].sum(axis=1) > 0)
    if len(nz):
        s = t[nz]
        m = np.empty((len(nz), 3, 3))
        m[:, 0, 0], m[:, 1, 1], m[:, 2, 2] = s[:, 0], s[:, 1], s[:, 2]
        m[:, 0, 1] = m[:, 1, 0] = s[:, 3]
        m[:, 0, 2] = m[:, 2, 0] = s[:, 4]
        m[:, 1, 2] = m[:, 2, 1] = s[:, 5]
        _, vec = np.linalg.eigh(m)
        v = vec[:, :, 2]
        big = np.argmax(np.abs(v), axis=1)
        v *= np.sign(v[np.arange(len(v)), big])[:, None]
        out[nz] = v
    return out.reshape(tensor.shape[:-1] + (3,))


def sums_to_level(sums: VoxelSums, opacity: np.ndarray, step: float):
    """A :class:`~.model.VolumeLevel` from sums and the opacity chosen for them (level 0 or a mip).

    Parameters
    ----------
    sums : VoxelSums
    opacity : (Z,Y,X) float
    step : float
        Voxel z size.

    Returns
    -------
    VolumeLevel
    """
    return VolumeLevel(direction=principal_directions(sums.tensor), opacity=opacity,
                      material=np.argmax(sums.material_length, axis=-1).astype(np.int32),
                      role=np.where(sums.role_length[..., ROLE_LEG] > sums.role_length[..., ROLE_LOOP],
                                    ROLE_LEG, ROLE_LOOP).astype(np.int8), step=step)


"""Ray casting against one tile of micro geometry with embreex, periodic tiles exact.

A periodic tile is replicated K×K (K = 3) into one Embree scene. A ray starts
in the central copy; when it leaves the replicated block through a side
without hitting anything, it re-enters through the opposite side (shifted by
K periods, which the geometry repeats exactly) and continues. It escapes when
it leaves the slab between the lowest and highest point of the geometry. So
hits in neighbouring periods (thesis Fig. 6.3) are found exactly, however far
away, up to ``max_reentries`` re-entries.

embreex releases the GIL while tracing, so rays are split into chunks traced
by a thread pool.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .errors import InputError
from .progress import Progress, report
from .signals import deferred_cancel

#: Copies per axis of a periodic tile in the scene (odd: the origin's copy is central).
REPLICAS = 3


@dataclass(frozen=True)
class RayHits:
    """Result of :meth:`TileScene.trace`.

    Attributes
    ----------
    hit : (R,) bool
        True where the ray hit the geometry.
    distance : (R,) float64
        Distance along the (unwrapped) ray to the hit; for escaped rays the
        distance at which the ray left the slab of the geometry (inf for
        rays that never left it, i.e. ran out of re-entries).
    position : (R,3) float64
        Hit point in tile space, x/y wrapped into the base period for
        periodic tiles; NaN where the ray escaped.
    face : (R,) int64
        Index of the hit triangle of the tile mesh, -1 where escaped.
    barycentric : (R,2) float64
        Embree's (u, v) on that triangle: p = (1-u-v)·v0 + u·v1 + v·v2.
    reentries : (R,) int32
        How often each ray re-entered the tile block.
    """

    hit: np.ndarray
    distance: np.ndarray
    position: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    reentries: np.ndarray

    @property
    def escaped(self) -> np.ndarray:
        """(R,) bool, the complement of :attr:`hit`."""
        return ~self.hit


def _empty_hits(n: int):
    """Result arrays of :class:`RayHits` for n rays, all escaped."""
    return (np.zeros(n, dtype=bool), np.full(n, np.inf), np.full((n, 3), np.nan),
            np.full(n, -1, dtype=np.int64), np.zeros((n, 2)), np.zeros(n, dtype=np.int32))


def default_threads() -> int:
    """Worker threads for tracing: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class TileScene:
    """An Embree scene of one tile of micro geometry.

    Parameters
    ----------
    vertices : (V,3) array_like of float
        Tile mesh vertices in scene units (z along the macro normal).
    faces : (F,3) array_like of int
        Triangles.
    period : (2,) array_like of float or None
        Tile period (x, y) for a periodic tile; None for an isolated tile,
        whose rays escape when they leave the tile's bounding box.
    origin : (2,) array_like of float, optional
        Lower corner (x, y) of the base period; defaults to the vertices'
        minimum. Hit positions are wrapped into ``[origin, origin + period)``.
    robust : bool
        Embree's robust (watertight) traversal, so rays through shared edges
        and vertices of the regular heightfield grid are not lost.
    replicas : int
        Odd number of copies per axis of a periodic tile in the scene. More
        copies mean fewer re-entries but a larger scene.
    """

    def __init__(self, vertices, faces, period=None, origin=None, robust: bool = True,
                 replicas: int = REPLICAS):
        with deferred_cancel():  # an extension's import must not be split by a cancel
            from embreex import rtcore_scene
            from embreex.mesh_construction import TriangleMesh

        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3:
            raise InputError("tile mesh needs at least 3 vertices of 3 coordinates")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise InputError("tile mesh needs at least one triangle")
        if not np.all(np.isfinite(v)):
            raise InputError("tile mesh has non-finite vertex coordinates")
        self.vertices = v
        self.faces = f
        self.n_faces = len(f)
        self.periodic = period is not None
        lo, hi = v.min(axis=0), v.max(axis=0)
        scale = float(np.max(hi - lo)) or 1.0
        # Slab margin: rays have left the geometry once beyond it.
        margin = 1e-6 * scale
        self.z_range = (lo[2] - margin, hi[2] + margin)
        if self.periodic:
            p = np.asarray(period, dtype=np.float64)
            if p.shape != (2,) or not np.all(np.isfinite(p)) or np.any(p <= 0):
                raise InputError(f"tile period must be two positive numbers, got {period!r}")
            self.period = p
            self.origin = lo[:2].copy() if origin is None else np.asarray(origin, dtype=np.float64)
            if replicas < 1 or replicas % 2 == 0:
                raise ValueError("replicas must be a positive odd number")
            self.replicas = replicas
            k = replicas // 2
            shifts = [(a, b) for b in range(-k, k + 1) for a in range(-k, k + 1)]
            copies = [v + np.array([a * p[0], b * p[1], 0.0]) for a, b in shifts]
            scene_v = np.concatenate(copies)
            scene_f = np.concatenate([f + i * len(v) for i in range(len(shifts))])
            self._copy_shift = np.array(shifts, dtype=np.float64) * p  # (K², 2)
            # Block of the K×K copies that rays live in between re-entries.
            self.box_lo = self.origin - k * p
            self.box_hi = self.origin + (k + 1) * p
        else:
            self.period = None
            self.replicas = 1
            self.origin = lo[:2].copy()
            scene_v, scene_f = v, f
            self._copy_shift = np.zeros((1, 2))
            self.box_lo = lo[:2] - margin
            self.box_hi = hi[:2] + margin
        self._scene = rtcore_scene.EmbreeScene(robust=robust)
        # Keep a reference: embreex does not copy the buffers for us to free.
        self._mesh = TriangleMesh(
            self._scene, scene_v.astype(np.float32), scene_f.astype(np.int32)
        )

    # ------------------------------------------------------------------ tracing
    def raw(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """One plain embreex call (no re-entry, one thread): hit distance, inf on miss.

        Only for benchmarks: the throughput baseline of :meth:`trace`.
        """
        o = np.ascontiguousarray(origins, dtype=np.float32)
        d = np.ascontiguousarray(directions, dtype=np.float32)
        res = self._scene.run(o, d, output=1)
        t = res["tfar"].astype(np.float64)
        t[res["primID"] < 0] = np.inf
        return t

    def trace(
        self,
        origins,
        directions,
        *,
        max_reentries: Optional[int] = None,
        threads: Optional[int] = None,
        chunk: int = 65536,
        progress: Progress = None,
    ) -> RayHits:
        """Trace rays, re-entering periodic tiles through the opposite side.

        Parameters
        ----------
        origins : (R,3) array_like of float
            Ray origins; for periodic tiles inside (or within a small margin
            of) the base period ``[origin, origin + period)``.
        directions : (R,3) array_like of float
            Unit ray directions.
        max_reentries : int, optional
            Cap on re-entries per ray (the thesis uses 50 for near-horizontal
            rays in 9.3.1). Default: enough for any ray that is not exactly
            horizontal to cross the whole height of the tile.
        threads : int, optional
            Worker threads; default all usable CPUs.
        chunk : int
            Rays per task.
        progress : callable, optional
            ``(fraction, message)`` after each chunk.

        Returns
        -------
        RayHits
        """
        o = np.asarray(origins, dtype=np.float64)
        d = np.asarray(directions, dtype=np.float64)
        if o.shape != d.shape or o.ndim != 2 or o.shape[1] != 3:
            raise InputError("origins and directions must both be (R,3)")
        n = len(o)
        if max_reentries is None:
            max_reentries = self.default_reentries(d)
        hit, dist, pos, face, bary, reent = _empty_hits(n)
        bounds = [(s, min(n, s + chunk)) for s in range(0, n, chunk)]
        if not bounds:
            return RayHits(hit, dist, pos, face, bary, reent)

        def work(b):
            s, e = b
            out = self._trace_chunk(o[s:e], d[s:e], max_reentries)
            hit[s:e], dist[s:e], pos[s:e], face[s:e], bary[s:e], reent[s:e] = out
            return e - s

        nthreads = threads or default_threads()
        done = 0
        if nthreads == 1 or len(bounds) == 1:
            for b in bounds:
                done += work(b)
                report(progress, done / n, "tracing rays")
        else:
            with ThreadPoolExecutor(max_workers=nthreads) as pool:
                for k in pool.map(work, bounds):
                    done += k
                    report(progress, done / n, "tracing rays")
        return RayHits(hit, dist, pos, face, bary, reent)

    def trace_direction(self, origins: np.ndarray, direction, max_reentries: Optional[int] = None):
        """Trace rays that share one direction (the visibility textures' case), single-threaded.

        The same re-entry logic as :meth:`trace`, with the per-ray direction
        arithmetic folded into scalars; run several of these in threads.

        Parameters
        ----------
        origins : (R,3) float32
            Ray origins.
        direction : (3,) float
            The common unit direction.
        max_reentries : int, optional

        Returns
        -------
        hit : (R,) bool
        distance : (R,) float32
            Distance to the hit, or to where the ray left the slab (0 if it
            ran out of re-entries).
        hit_xy : (H,2) float64
            Tile-space x/y of the hits (``hit`` order), wrapped into the base period.
        """
        d = np.asarray(direction, dtype=np.float64)
        if max_reentries is None:
            max_reentries = self.default_reentries(d[None])
        o = np.asarray(origins, dtype=np.float32)
        n = len(o)
        hit = np.zeros(n, dtype=bool)
        dist = np.zeros(n, dtype=np.float32)
        xy = np.zeros((n, 2), dtype=np.float32)
        zlo, zhi = self.z_range
        # Which face of the block / slab each axis leaves through, and 1/d.
        bound = [self.box_hi[0] if d[0] > 0 else self.box_lo[0],
                 self.box_hi[1] if d[1] > 0 else self.box_lo[1],
                 zhi if d[2] > 0 else zlo]
        inv = [1.0 / c if c != 0 else 0.0 for c in d]
        d32 = d.astype(np.float32)
        width = self.replicas * self.period if self.periodic else None
        idx = None  # None: all rays, the first leg avoids index copies
        p = o
        travelled = None
        for leg in range(max_reentries + 1):
            m = len(p)
            if m == 0:
                break
            t_ax = [np.maximum((np.float32(bound[a]) - p[:, a]) * np.float32(inv[a]), 0.0) if d[a] != 0
                    else None for a in range(3)]
            if t_ax[0] is None and t_ax[1] is None:
                t_side = np.full(m, np.inf, np.float32)
            elif t_ax[0] is None or t_ax[1] is None:
                t_side = t_ax[0] if t_ax[1] is None else t_ax[1]
            else:
                t_side = np.minimum(t_ax[0], t_ax[1])
            t_z = t_ax[2] if t_ax[2] is not None else np.full(m, np.inf, np.float32)
            t_end = np.minimum(np.minimum(t_side, t_z), np.float32(3.0e38))
            res = self._scene.run(np.ascontiguousarray(p), np.broadcast_to(d32, (m, 3)).copy(),
                                  dists=t_end, output=1)
            got = res["primID"] >= 0
            tl = res["tfar"]
            miss = ~got
            leave_z = miss & (t_z <= t_side)
            if idx is None:
                # First leg, all rays: whole-array writes, no index lists.
                ids = None
                hit = got
                dist = np.where(got, tl, np.where(leave_z, t_z, np.float32(0.0)))
                xy[got] = p[got, :2] + tl[got, None] * d32[None, :2]
            else:
                ids = idx
                if got.any():
                    gi = ids[got]
                    hit[gi] = True
                    tt = tl[got]
                    dist[gi] = travelled[got] + tt
                    xy[gi] = p[got, :2] + tt[:, None] * d32[None, :2]
                if leave_z.any():
                    ei = ids[leave_z]
                    dist[ei] = travelled[leave_z] + t_z[leave_z]
            wrap = miss & (t_z > t_side)
            if not self.periodic:
                # An isolated tile: leaving the box is escaping it (single leg).
                dist[wrap] = t_side[wrap]
                break
            if not wrap.any() or leg == max_reentries:
                break
            tw = t_side[wrap]
            q = p[wrap] + tw[:, None] * d32[None]
            tol = np.float32(1e-6 * float(width.max()))
            for a in (0, 1):
                if d[a] > 0:
                    q[q[:, a] >= np.float32(self.box_hi[a]) - tol, a] -= np.float32(width[a])
                elif d[a] < 0:
                    q[q[:, a] <= np.float32(self.box_lo[a]) + tol, a] += np.float32(width[a])
            travelled = tw if travelled is None else travelled[wrap] + tw
            idx = np.flatnonzero(wrap) if ids is None else ids[wrap]
            p = q
        out = xy[hit].astype(np.float64)
        if self.periodic and len(out):
            out = self.origin + np.mod(out - self.origin, self.period)
        return hit, dist.astype(np.float32, copy=False), out

    def default_reentries(self, d: np.ndarray) -> int:
        """Re-entries enough for any of the directions that is not exactly horizontal to cross the slab.

        Parameters
        ----------
        d : (R,3) float64
            Unit ray directions.

        Returns
        -------
        int
            0 for an isolated tile; 50 when every direction is horizontal; at most 10000.
        """
        if not self.periodic:
            return 0
        dz = np.abs(d[:, 2])
        dz = dz[dz > 1e-9]
        if len(dz) == 0:
            return 50
        # Horizontal run needed to cross the slab at the shallowest slope,
        # in units of the block width a ray crosses between re-entries.
        height = self.z_range[1] - self.z_range[0]
        run = height / dz.min()
        width = self.replicas * float(self.period.min())
        return int(min(10000, np.ceil(run / width) + 2))

    def _trace_chunk(self, o, d, max_reentries):
        n = len(o)
        hit, dist, pos, face, bary, reent = _empty_hits(n)
        zlo, zhi = self.z_range
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
        # Per-ray distance to each face of the block/slab is linear in the
        # origin; the first leg uses the full arrays without index copies.
        active = None
        p, dd, iv = o, d, inv
        travelled = np.zeros(n)
        width = self.replicas * self.period if self.periodic else None
        hi3 = np.array([self.box_hi[0], self.box_hi[1], zhi])
        lo3 = np.array([self.box_lo[0], self.box_lo[1], zlo])
        for leg in range(max_reentries + 1):
            m = len(p)
            if m == 0:
                break
            # Distance to leave the x/y block and the z slab, all axes at once.
            with np.errstate(invalid="ignore"):
                tb = (np.where(dd > 0, hi3, lo3) - p) * iv
            tb[dd == 0] = np.inf
            np.maximum(tb, 0.0, out=tb)
            t_side = np.minimum(tb[:, 0], tb[:, 1])
            t_z = tb[:, 2]
            t_end = np.minimum(t_side, t_z)
            res = self._scene.run(
                p.astype(np.float32), dd.astype(np.float32),
                dists=np.minimum(t_end, 3.0e38).astype(np.float32), output=1,
            )
            prim = res["primID"]
            got = prim >= 0
            idx = np.arange(n) if active is None else active
            if got.any():
                gi = idx[got]
                tl = res["tfar"][got].astype(np.float64)
                hit[gi] = True
                dist[gi] = travelled[gi] + tl
                # Copies share the base triangle's coordinates, so the base face index suffices.
                face[gi] = prim[got] % self.n_faces
                bary[gi, 0] = res["u"][got]
                bary[gi, 1] = res["v"][got]
                pos[gi] = p[got] + tl[:, None] * dd[got]
            miss = ~got
            esc = miss & (t_z <= t_side)
            if esc.any():
                ei = idx[esc]
                dist[ei] = travelled[ei] + t_z[esc]
            wrap = miss & (t_z > t_side)
            if not self.periodic:
                # An isolated tile: leaving the box is escaping it.
                if wrap.any():
                    wi = idx[wrap]
                    dist[wi] = travelled[wi] + t_side[wrap]
                break
            if not wrap.any() or leg == max_reentries:
                break
            tw = t_side[wrap]
            q = p[wrap] + tw[:, None] * dd[wrap]
            dw = dd[wrap]
            tol = 1e-9 * float(width.max())
            for ax in (0, 1):
                right = (dw[:, ax] > 0) & (q[:, ax] >= self.box_hi[ax] - tol)
                left = (dw[:, ax] < 0) & (q[:, ax] <= self.box_lo[ax] + tol)
                q[right, ax] -= width[ax]
                q[left, ax] += width[ax]
            active = idx[wrap]
            travelled[active] += tw
            reent[active] += 1
            p, dd, iv = q, dw, iv[wrap]
        if self.periodic and hit.any():
            xy = pos[hit, :2]
            pos[hit, :2] = self.origin + np.mod(xy - self.origin, self.period)
        return hit, dist, pos, face, bary, reent

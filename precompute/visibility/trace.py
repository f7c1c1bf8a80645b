"""The one visibility trace of every surface kind (thesis 6.2.1, 7.2, 7.3).

For each direction d_i of a set, the rays from the samples marked in
``traced`` (those whose tangent plane d_i lies above, d_i · n > 0) are cast
through a :class:`~precompute.core.raycast.TileScene`; the others are
blocked by the sample's own surface and not traced. Tasks of whole
directions run in a thread pool (embreex releases the GIL). Heightfield
texels and the samples of a mesh surface (atlas texels, vertex-table
entries) both go through :func:`trace_visibility`; they differ only in what
a hit records:

* ``record="uv"`` (heightfields): the tile UV of the hit point, from the
  shared-direction tracer :meth:`TileScene.trace_direction` (the fast path
  the visibility benchmark measures);
* ``record="face"`` (meshes): the hit triangle and Embree's barycentric
  (u, v) on it, from :meth:`TileScene.trace`, which also tells which rays
  ran out of re-entries; consecutive directions are grouped into tasks of
  about :data:`RAYS_PER_TASK` rays.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress, report
from ..core.raycast import TileScene, default_threads

__all__ = ["RECORDS", "VisibilityRays", "trace_visibility"]

RECORDS = ("uv", "face")

#: Rays per task of the general (``record="face"``) tracer: whole directions
#: are grouped up to about this many rays, so per-call overhead stays small.
RAYS_PER_TASK = 1 << 16


@dataclass(frozen=True, eq=False)
class VisibilityRays:
    """Per (direction, sample) results of :func:`trace_visibility`.

    Attributes
    ----------
    escaped : (N,T) bool
        The ray was traced and left the geometry without a hit.
    distance : (N,T) float32
        Distance to the hit, or to where the ray left the slab of the
        geometry; 0 for rays not traced and for rays that ran out of
        re-entries.
    hit_uv : (N,T,2) float32 or None
        ``record="uv"``: tile UV in [0, 1)² of the hit (wrapped for a
        periodic tile), NaN where the ray escaped, ``blocked_uv`` where it
        was not traced.
    face : (N,T) int32 or None
        ``record="face"``: hit triangle of the scene's mesh, -1 where no hit.
    barycentric : (N,T,2) float32 or None
        ``record="face"``: Embree (u, v) of the hit (0 elsewhere).
    capped : int
        ``record="face"``: rays that ran out of re-entries (they count as
        escaped); the shared-direction tracer of ``record="uv"`` does not
        tell them apart and reports 0.
    """

    escaped: np.ndarray
    distance: np.ndarray
    hit_uv: Optional[np.ndarray] = None
    face: Optional[np.ndarray] = None
    barycentric: Optional[np.ndarray] = None
    capped: int = 0


def trace_visibility(
    scene: TileScene,
    origins: np.ndarray,
    directions: np.ndarray,
    traced: np.ndarray,
    *,
    record: str,
    extent: Optional[np.ndarray] = None,
    wrap: bool = False,
    blocked_uv: Optional[np.ndarray] = None,
    max_reentries: Optional[int] = None,
    threads: Optional[int] = None,
    progress: Progress = None,
    label: str = "visibility",
) -> VisibilityRays:
    """Trace the visibility rays of every sample along every direction.

    Parameters
    ----------
    scene : TileScene
        The tile's scene.
    origins : (T,3) float
        Ray origins (samples lifted off their surface).
    directions : (N,3) float64
        Unit directions d_i.
    traced : (N,T) bool
        Which rays to cast (the rest are blocked at their own sample).
    record : {"uv", "face"}
        What a hit records (see the module notes).
    extent : (2,) float64, optional
        Tile size (x, y) for ``record="uv"``: hit UV = hit x/y over it.
    wrap : bool
        ``record="uv"``: wrap the UV into [0, 1)² (periodic tiles).
    blocked_uv : (T,2) float32, optional
        ``record="uv"``: the UV recorded for the rays not traced (a
        heightfield texel's own UV: blocked at itself); default 0.
    max_reentries : int, optional
        Cap on re-entries of periodic rays; default
        :meth:`TileScene.default_reentries` of the whole set.
    threads : int, optional
        Tracing threads (default: all usable CPUs).
    progress : callable, optional
        ``(fraction, message)``, message ``"{label} {done}/{N} directions"``.
    label : str
        First word of the progress messages.

    Returns
    -------
    VisibilityRays
    """
    if record not in RECORDS:
        raise InputError(f"visibility record must be one of {', '.join(RECORDS)}, got {record!r}")
    if record == "uv" and extent is None:
        raise InputError("a uv visibility trace needs the tile extent")
    d = np.asarray(directions, dtype=np.float64)
    traced = np.asarray(traced, dtype=bool)
    n, t = len(d), len(origins)
    if traced.shape != (n, t):
        raise InputError(f"traced must be (directions, samples) = ({n}, {t}), got {traced.shape}")
    if max_reentries is None:
        max_reentries = scene.default_reentries(d)
    escaped = np.zeros((n, t), dtype=bool)
    distance = np.zeros((n, t), dtype=np.float32)
    if record == "uv":
        hit_uv = np.zeros((n, t, 2), dtype=np.float32)
        face = bary = None
        origins = np.asarray(origins, dtype=np.float32)
        e = np.asarray(extent, dtype=np.float64)
    else:
        hit_uv = None
        face = np.full((n, t), -1, dtype=np.int32)
        bary = np.zeros((n, t, 2), dtype=np.float32)
        origins = np.asarray(origins, dtype=np.float64)
    capped = np.zeros(n, dtype=np.int64)

    def trace_uv(k: int) -> None:
        if blocked_uv is not None:
            hit_uv[k] = blocked_uv
        rays = np.flatnonzero(traced[k])
        if len(rays) == 0:
            return
        hit, dist, hit_xy = scene.trace_direction(origins[rays], d[k], max_reentries)
        uv = hit_xy / e
        if wrap:
            uv = np.mod(uv, 1.0)
        uvh = uv.astype(np.float32)
        uvh[uvh >= 1.0] = 0.0  # float32 rounding of values just below 1 wraps to 0
        out = np.full((len(rays), 2), np.nan, dtype=np.float32)
        out[hit] = uvh
        hit_uv[k, rays] = out
        escaped[k, rays] = ~hit
        distance[k, rays] = dist

    def trace_faces(k: int, stop: int) -> None:
        di, si = np.nonzero(traced[k:stop])
        if len(di) == 0:
            return
        di += k
        hits = scene.trace(origins[si], d[di], max_reentries=max_reentries, threads=1)
        hit = hits.hit
        escaped[di, si] = ~hit
        face[di, si] = np.where(hit, hits.face, -1)
        bary[di, si] = np.where(hit[:, None], hits.barycentric, 0.0)
        ok = np.isfinite(hits.distance)
        distance[di, si] = np.where(ok, hits.distance, 0.0)
        capped[k] = np.sum(~hit & ~ok)

    # Tasks: one direction for the shared-direction tracer; for the general
    # tracer, runs of directions of about RAYS_PER_TASK rays (fewer calls).
    if record == "uv":
        starts = np.arange(n + 1)
    else:
        cum = np.concatenate([[0], np.cumsum(traced.sum(axis=1))])
        starts = [0]
        while starts[-1] < n:
            lo = starts[-1]
            starts.append(max(lo + 1, int(np.searchsorted(cum, cum[lo] + RAYS_PER_TASK, side="right")) - 1))
        starts = np.asarray(starts)

    def task(b: int) -> int:
        k, stop = int(starts[b]), int(starts[b + 1])
        if record == "uv":
            trace_uv(k)
        else:
            trace_faces(k, stop)
        return stop - k

    nthreads = threads or default_threads()
    done = 0
    if nthreads == 1:
        for b in range(len(starts) - 1):
            done += task(b)
            report(progress, done / n, f"{label} {done}/{n} directions")
    else:
        with ThreadPoolExecutor(max_workers=nthreads) as pool:
            for count, size in enumerate(pool.map(task, range(len(starts) - 1)), start=1):
                done += size
                if record == "face" or count % 8 == 0 or done == n:
                    report(progress, done / n, f"{label} {done}/{n} directions")
    return VisibilityRays(escaped=escaped, distance=distance, hit_uv=hit_uv, face=face, barycentric=bary,
                          capped=int(capped.sum()))

"""Reference Monte Carlo path tracer for mesh tiles (validates the transport of chapter 7).

An independent check of the dependent-test transport on a
:class:`~precompute.surfaces.Surface`: from given surface points, fresh
cosine-distributed directions around the shading normal and real rays into
the (periodic) mesh at every bounce, a real shadow ray toward the distant
light at every path vertex, shading at the exact hit point (normal
interpolated from the mesh's vertex normals with the hit's barycentrics,
material of the triangle hit). Nothing is discretized except the start
points; no visibility table is shared.

Path order k (light scattered k times inside the geometry before the
viewer) is estimated separately with its standard error, so tests can
compare each bounce of :class:`~precompute.transport.Transport`.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..core import microbrdf
from ..core.errors import InputError
from ..visibility.mesh import MAX_REENTRIES, mesh_scene
from ..core.microbrdf import MicroBRDF
from .pathtracer import ReferenceResult, _cosine_directions
from ..core.progress import Progress, report
from ..core.vectors import face_normals, normalized_or
from ..surfaces import Surface


def _material_brdf(materials) -> MicroBRDF:
    """One MicroBRDF entry per material id: (n_materials,) parameters."""
    if isinstance(materials, MicroBRDF):
        return materials.flat()
    mats = list(materials)
    return microbrdf.from_materials(np.arange(len(mats)), mats)


def render(
    surface: Surface,
    materials,
    light,
    view,
    *,
    bounces: int = 1,
    samples: int = 256,
    irradiance=(1.0, 1.0, 1.0),
    environment=None,
    points: Optional[np.ndarray] = None,
    max_reentries: int = MAX_REENTRIES,
    seed: int = 0,
    progress: Progress = None,
) -> ReferenceResult:
    """Path-trace the radiance that surface samples send toward ``view``.

    Parameters
    ----------
    surface : Surface
        Start points (sample positions, normals and materials) and the mesh.
    materials : sequence of (albedo, specular, exponent, lobe) or MicroBRDF
        Micro BRDF per material id (as for
        :func:`precompute.core.microbrdf.from_materials`), or a MicroBRDF with one
        entry per material id.
    light, view : (3,) float
        Directions toward the distant light and the viewer.
    bounces : int
        Longest path order to estimate.
    samples : int
        Paths per point.
    irradiance : (3,) float
    environment : (3,) float, optional
        Constant radiance of escaped rays.
    points : (R,) int, optional
        Sample indices to render (default: every valid sample).
    max_reentries : int
    seed : int
    progress : callable, optional

    Returns
    -------
    ReferenceResult
        ``orders`` and ``stderr`` of shape (bounces+1, *surface.shape, 3);
        entries not rendered are 0.
    """
    if bounces < 0:
        raise InputError("bounces must be >= 0")
    mats = _material_brdf(materials)
    mesh = surface.mesh
    if int(mesh.face_material.max()) >= len(mats.specular):
        raise InputError(f"the mesh uses material ids up to {int(mesh.face_material.max())} "
                         f"but {len(mats.specular)} material(s) are given")
    rng = np.random.default_rng(seed)
    scene = mesh_scene(mesh)
    l = np.asarray(light, dtype=np.float64)
    l = l / np.linalg.norm(l)
    v = np.asarray(view, dtype=np.float64)
    v = v / np.linalg.norm(v)
    irr = np.broadcast_to(np.asarray(irradiance, dtype=np.float64), (3,))
    env = None if environment is None else np.broadcast_to(np.asarray(environment, dtype=np.float64), (3,))
    sel = np.flatnonzero(surface.valid) if points is None else np.asarray(points, dtype=np.int64)
    lift = surface.lift
    vn = mesh.normals.astype(np.float64)

    def trace(o, d):
        return scene.trace(o, d, max_reentries=max_reentries)

    def sun(pos, nrm, params, wo, at_eye):
        """Direct sun light at points toward wo, with a real shadow ray."""
        lit = trace(pos + lift * nrm, np.broadcast_to(l, pos.shape)).escaped
        f = microbrdf.evaluate(params, nrm, l[None], wo, check_outgoing=at_eye)
        return f * (np.clip(nrm @ l, 0, None) * lit)[:, None] * irr

    def shade(face, bary):
        """Interpolated unit normal and material at hits."""
        fc = mesh.faces[face]
        w = np.stack([1 - bary[:, 0] - bary[:, 1], bary[:, 0], bary[:, 1]], 1)
        n = np.einsum("rk,rkc->rc", w, vn[fc])
        ln = np.linalg.norm(n, axis=1, keepdims=True)
        n = normalized_or(n, face_normals(mesh.vertices, fc))
        return n, mats.take(mesh.face_material[face])

    sample = np.repeat(sel, samples)
    r = len(sample)
    acc = np.zeros((bounces + 1, r, 3))
    pos = surface.positions[sample].astype(np.float64)
    nrm = surface.normals[sample].astype(np.float64)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    params = mats.take(surface.material[sample])
    wo = np.broadcast_to(v, (r, 3)).copy()
    acc[0] = sun(pos, nrm, params, wo, True)
    throughput = np.ones((r, 3))
    alive = np.arange(r)
    origin = pos + lift * nrm
    for k in range(1, bounces + 1 + (env is not None)):
        if len(alive) == 0:
            break
        w = _cosine_directions(nrm, rng)
        # Estimator f·cos/pdf with pdf = cos/π.
        f = microbrdf.evaluate(params, nrm, w, wo, check_outgoing=(k == 1))
        throughput[alive] *= f * np.pi
        hits = trace(origin, w)
        if env is not None:
            esc = hits.escaped
            acc[k - 1, alive[esc]] += throughput[alive[esc]] * env
        if k > bounces:
            break
        ok = hits.hit
        alive = alive[ok]
        hp = hits.position[ok]
        nrm, params = shade(hits.face[ok], hits.barycentric[ok])
        wo = -w[ok]
        acc[k, alive] += throughput[alive] * sun(hp, nrm, params, wo, False)
        origin = hp + lift * nrm
        report(progress, k / max(bounces, 1), f"mesh reference bounce {k}/{bounces}")
    acc = acc.reshape(bounces + 1, len(sel), samples, 3)
    mean = acc.mean(axis=2)
    err = acc.std(axis=2, ddof=1) / np.sqrt(samples) if samples > 1 else np.zeros_like(mean)
    t = surface.n_samples
    orders = np.zeros((bounces + 1, t, 3))
    stderr = np.zeros_like(orders)
    orders[:, sel] = mean
    stderr[:, sel] = err
    shape = tuple(surface.shape)
    return ReferenceResult(
        orders=orders.reshape((bounces + 1,) + shape + (3,)),
        stderr=stderr.reshape((bounces + 1,) + shape + (3,)),
        samples=samples,
    )

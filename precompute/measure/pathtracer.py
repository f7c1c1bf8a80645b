"""Reference Monte Carlo path tracer: one bounce loop for every kind of tile.

An independent check of :mod:`precompute.transport`: from each start sample,
fresh random directions (cosine-weighted around the shading normal) and real
rays cast into the geometry at every bounce, a real shadow ray toward the
distant light at every path vertex, shading at the actual hit point.
Nothing is precomputed or shared between samples except the scene.

The loop (:func:`render`) knows nothing of the geometry: a *scene adapter*
(:mod:`precompute.measure.pathtracer_adapters`: heightfields, mesh surfaces)
gives the start points, traces rays and shades hits.

The estimate of order k (light scattered k times before the viewer) is
returned separately with its standard error, so tests can compare each
bounce of the dependent-test transport with it within Monte Carlo error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Protocol

import numpy as np

from ..core import microbrdf
from ..core.errors import InputError
from ..core.microbrdf import MicroBRDF
from ..core.progress import Progress, report
from ..core.raycast import RayHits


@dataclass(frozen=True)
class ReferenceResult:
    """Per-sample Monte Carlo estimates by path length.

    Attributes
    ----------
    orders : (B+1,*shape,3) float64
        ``orders[0]`` direct light (sun + environment), ``orders[k]`` light
        scattered k times inside the geometry; ``shape`` is the adapter's
        sample shape ((H, W) texels, ``surface.shape`` samples).
    stderr : (B+1,*shape,3) float64
        Standard error of each estimate.
    samples : int
        Paths per sample.
    """

    orders: np.ndarray
    stderr: np.ndarray
    samples: int

    @property
    def total(self) -> np.ndarray:
        """(*shape,3) sum over all orders."""
        return self.orders.sum(axis=0)


class PathScene(Protocol):
    """What the bounce loop needs of a tile (see :mod:`precompute.measure.pathtracer_adapters`)."""

    #: Sample shape the results come back in; prod(shape) start samples.
    shape: tuple
    #: Distance shadow and bounce rays start above a hit, along its normal.
    lift: float

    def default_samples(self) -> np.ndarray:
        """(R,) int64 flat indices of the samples rendered when none are named."""

    def start(self, samples: np.ndarray) -> tuple:
        """(origins (R,3) lifted off the surface, unit normals (R,3), flat MicroBRDF) of start samples."""

    def trace(self, origins: np.ndarray, directions: np.ndarray) -> RayHits:
        """Trace rays through the (periodic) scene."""

    def shade(self, hits: RayHits) -> tuple:
        """(unit normals (H,3), flat MicroBRDF) at the hits of ``hits``."""


def cosine_directions(normals: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Cosine-distributed unit directions around each normal.

    Parameters
    ----------
    normals : (R,3) float64
        Unit normals.
    rng : numpy.random.Generator

    Returns
    -------
    (R,3) float64
    """
    r = len(normals)
    u1, u2 = rng.random(r), rng.random(r)
    rad = np.sqrt(u1)
    phi = 2 * np.pi * u2
    local = np.stack([rad * np.cos(phi), rad * np.sin(phi), np.sqrt(np.maximum(0.0, 1 - u1))], axis=1)
    n = normals
    # Orthonormal frame per normal (Duff et al. branchless construction).
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    s = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return local[:, :1] * t + local[:, 1:2] * s + local[:, 2:] * n


def _unit(v) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


def render(
    scene: PathScene,
    light,
    view,
    *,
    bounces: int = 1,
    samples: int = 256,
    irradiance=(1.0, 1.0, 1.0),
    environment=None,
    points: Optional[np.ndarray] = None,
    seed: int = 0,
    check_eye: bool = True,
    progress: Progress = None,
) -> ReferenceResult:
    """Path-trace the radiance the samples of ``scene`` send toward ``view``.

    Parameters
    ----------
    scene : PathScene
        A scene adapter (:mod:`precompute.measure.pathtracer_adapters`).
    light, view : (3,) float
        Directions toward the (distant) light and the viewer.
    bounces : int
        Longest path order to estimate.
    samples : int
        Paths per start sample.
    irradiance : (3,) float
        RGB irradiance of the light.
    environment : (3,) float, optional
        Constant radiance of escaped rays.
    points : (R,) int, optional
        Flat sample indices to render (default: the adapter's); others stay 0.
    seed : int
    check_eye : bool
        Require the view above the start samples' shading normal for the
        Lambert part (as at a surface point); False shades every start point
        toward the view, the convention of a hit the viewer sees
        (:meth:`precompute.measure.meshgonio.MeshGonio.direct`).
    progress : callable, optional

    Returns
    -------
    ReferenceResult
    """
    if bounces < 0:
        raise InputError("bounces must be >= 0")
    rng = np.random.default_rng(seed)
    l, v = _unit(light), _unit(view)
    irr = np.broadcast_to(np.asarray(irradiance, dtype=np.float64), (3,))
    env = None if environment is None else np.broadcast_to(np.asarray(environment, dtype=np.float64), (3,))
    sel = scene.default_samples() if points is None else np.asarray(points, dtype=np.int64)

    def sun(origin, nrm, params: MicroBRDF, wo, at_eye):
        """Direct sun light toward wo at lifted points, with a real shadow ray."""
        lit = scene.trace(origin, np.broadcast_to(l, origin.shape)).escaped
        # Between surface points the outgoing direction is above the true
        # surface by construction (see microbrdf.evaluate).
        f = microbrdf.evaluate(params, nrm, l[None], wo, check_outgoing=at_eye and check_eye)
        return f * (np.clip(nrm @ l, 0, None) * lit)[:, None] * irr

    # All paths of all selected samples at once.
    origin, nrm, params = scene.start(np.repeat(sel, samples))
    r = len(origin)
    acc = np.zeros((bounces + 1, r, 3))
    wo = np.broadcast_to(v, (r, 3)).copy()
    acc[0] = sun(origin, nrm, params, wo, True)
    throughput = np.ones((r, 3))
    alive = np.arange(r)
    # With an environment, one more ray per path sees it after the last bounce.
    for k in range(1, bounces + 1 + (env is not None)):
        if len(alive) == 0:
            break
        w = cosine_directions(nrm, rng)
        # Estimator f·cos/pdf with pdf = cos/π.
        f = microbrdf.evaluate(params, nrm, w, wo, check_outgoing=(k == 1 and check_eye))
        throughput[alive] *= f * np.pi
        hits = scene.trace(origin, w)
        if env is not None:
            esc = hits.escaped
            acc[k - 1, alive[esc]] += throughput[alive[esc]] * env
        if k > bounces:
            break
        ok = hits.hit
        alive = alive[ok]
        nrm, params = scene.shade(hits)
        origin = hits.position[ok] + scene.lift * nrm  # the true hit point, x/y in the base period
        wo = -w[ok]
        acc[k, alive] += throughput[alive] * sun(origin, nrm, params, wo, False)
        report(progress, k / max(bounces, 1), f"reference bounce {k}/{bounces}")
    acc = acc.reshape(bounces + 1, len(sel), samples, 3)
    mean = acc.mean(axis=2)
    err = acc.std(axis=2, ddof=1) / np.sqrt(samples) if samples > 1 else np.zeros_like(mean)
    shape = tuple(scene.shape)
    orders = np.zeros((bounces + 1, int(np.prod(shape)), 3))
    stderr = np.zeros_like(orders)
    orders[:, sel] = mean
    stderr[:, sel] = err
    return ReferenceResult(orders=orders.reshape((bounces + 1,) + shape + (3,)),
                           stderr=stderr.reshape((bounces + 1,) + shape + (3,)), samples=samples)

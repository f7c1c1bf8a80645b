"""Reference Monte Carlo path tracer for heightfield tiles.

An independent check of :mod:`transport`: per texel, fresh random directions
(cosine-weighted around the shading normal) and real rays cast into the
geometry at every bounce, shadow rays toward the light at every vertex,
shading from the surface at the actual hit point (bilinearly interpolated
normal, the material of the texel hit). Nothing is precomputed or shared
between texels except the scene.

The estimate of order k (light scattered k times before the viewer) is
returned separately with its standard error, so tests can compare each
bounce of the dependent-test transport with it within Monte Carlo error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core import microbrdf
from ..core.errors import InputError
from ..core.microbrdf import MicroBRDF
from ..core.progress import Progress, report
from ..core.texels import nearest_texel, sample_bilinear
from ..visibility import heightfield_normals, heightfield_scene, ray_origins, validate_heightfield


@dataclass(frozen=True)
class ReferenceResult:
    """Per-texel Monte Carlo estimates by path length.

    Attributes
    ----------
    orders : (B+1,H,W,3) float64
        ``orders[0]`` direct light (sun + environment), ``orders[k]`` light
        scattered k times inside the geometry.
    stderr : (B+1,H,W,3) float64
        Standard error of each estimate.
    samples : int
        Paths per texel.
    """

    orders: np.ndarray
    stderr: np.ndarray
    samples: int

    @property
    def total(self) -> np.ndarray:
        """(H,W,3) sum over all orders."""
        return self.orders.sum(axis=0)


def _cosine_directions(normals: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Cosine-distributed unit directions around each normal (R,3) → (R,3)."""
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


def render(
    height,
    extent,
    brdf: MicroBRDF,
    light,
    view,
    *,
    bounces: int = 1,
    samples: int = 256,
    irradiance=(1.0, 1.0, 1.0),
    environment=None,
    periodic: bool = True,
    texels: Optional[np.ndarray] = None,
    seed: int = 0,
    progress: Progress = None,
) -> ReferenceResult:
    """Path-trace the radiance each texel sends toward ``view``.

    Parameters
    ----------
    height : (H,W) float
    extent : (2,) float
    brdf : MicroBRDF
        Per-texel micro BRDF of shape (H, W).
    light, view : (3,) float
        Directions toward the (distant) light and the viewer.
    bounces : int
        Longest path order to estimate.
    samples : int
        Paths per texel.
    irradiance : (3,) float
        RGB irradiance of the light.
    environment : (3,) float, optional
        Constant radiance of escaped rays.
    periodic : bool
    texels : (K,) int, optional
        Flat texel indices to render (default all); others stay 0.
    seed : int
    progress : callable, optional

    Returns
    -------
    ReferenceResult
    """
    h, e = validate_heightfield(height, extent)
    rows, cols = h.shape
    if brdf.shape != h.shape:
        raise InputError("micro BRDF and heightfield must have the same resolution")
    rng = np.random.default_rng(seed)
    scene = heightfield_scene(h, e, periodic)
    normals = heightfield_normals(h, e, periodic)
    flat_n = normals.reshape(-1, 3)
    origins = ray_origins(h, e, normals).reshape(-1, 3)
    l = np.asarray(light, dtype=np.float64)
    l = l / np.linalg.norm(l)
    v = np.asarray(view, dtype=np.float64)
    v = v / np.linalg.norm(v)
    irr = np.broadcast_to(np.asarray(irradiance, dtype=np.float64), (3,))
    env = None if environment is None else np.broadcast_to(np.asarray(environment, dtype=np.float64), (3,))
    fb = brdf.flat()
    sel = np.arange(rows * cols) if texels is None else np.asarray(texels, dtype=np.int64)
    lift = 1e-3 * min(e[0] / cols, e[1] / rows)

    def sun(pos, nrm, params, wo, at_eye):
        """Direct sun light at points toward wo, with a real shadow ray."""
        sh = scene.trace(pos + lift * nrm, np.broadcast_to(l, pos.shape)).escaped
        # Between surface points the outgoing direction is above the true
        # surface by construction (see microbrdf.evaluate).
        f = microbrdf.evaluate(params, nrm, l[None], wo, check_outgoing=at_eye)
        return f * (np.clip(nrm @ l, 0, None) * sh)[:, None] * irr

    # All paths of all selected texels at once.
    tex = np.repeat(sel, samples)
    r = len(tex)
    acc = np.zeros((bounces + 1, r, 3))
    pos0 = origins[tex]
    nrm = flat_n[tex]
    params = fb.take(tex)
    wo = np.broadcast_to(v, (r, 3)).copy()
    acc[0] = sun(pos0 - lift * nrm, nrm, params, wo, True)  # sun() lifts the shadow ray itself
    throughput = np.ones((r, 3))
    alive = np.arange(r)
    pos = pos0
    # With an environment, one more ray per path sees it after the last bounce.
    for k in range(1, bounces + 1 + (env is not None)):
        if len(alive) == 0:
            break
        w = _cosine_directions(nrm, rng)
        # Estimator f·cos/pdf with pdf = cos/π.
        f = microbrdf.evaluate(params, nrm, w, wo, check_outgoing=(k == 1))
        throughput[alive] *= f * np.pi
        hits = scene.trace(pos, w)
        if env is not None:
            esc = hits.escaped
            acc[k - 1, alive[esc]] += throughput[alive[esc]] * env
        if k > bounces:
            break
        ok = hits.hit
        alive = alive[ok]
        hp = hits.position[ok]  # the true hit point, x/y wrapped into the base period
        uv = hp[:, :2] / e
        nrm = sample_bilinear(normals, uv, periodic)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        params = fb.take(nearest_texel(uv, rows, cols, periodic))
        wo = -w[ok]
        acc[k, alive] += throughput[alive] * sun(hp, nrm, params, wo, False)
        pos = hp + lift * nrm
        report(progress, k / bounces, f"reference bounce {k}/{bounces}")
    acc = acc.reshape(bounces + 1, len(sel), samples, 3)
    mean = acc.mean(axis=2)
    err = acc.std(axis=2, ddof=1) / np.sqrt(samples) if samples > 1 else np.zeros_like(mean)
    orders = np.zeros((bounces + 1, rows * cols, 3))
    stderr = np.zeros_like(orders)
    orders[:, sel] = mean
    stderr[:, sel] = err
    return ReferenceResult(
        orders=orders.reshape(bounces + 1, rows, cols, 3),
        stderr=stderr.reshape(bounces + 1, rows, cols, 3),
        samples=samples,
    )

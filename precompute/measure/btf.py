"""Bidirectional texture functions of mesh tiles (thesis 7.4.2).

Same rays and the same shading as the virtual gonioreflectometer
(:mod:`precompute.measure.meshgonio`), but instead of one averaged sample per
(view, light) pair a whole image of one period is kept: pixel (i, j) of the
R×R image is the ray (or ``supersample``² rays) through the cell
x ∈ [j, j+1)·px/R, y ∈ [i, i+1)·py/R of the reference plane (the middle of
the tile's slab), row i along y, bottom-up. Per pixel:

* RGB — radiance toward the viewer for a light of irradiance 1, divided by
  |cos θ_l| (1/sr, like the BRDF), averaged over the pixel's rays, with
  rays that pass through the tile counting 0 (premultiplied by alpha);
* A — coverage: the fraction of the pixel's rays that hit the geometry.

So the mean of a BTF image over its pixels is exactly the BRDF sample of
the same pair (:func:`average`), and compositing over a background b gives
RGB + (1 − A)·b. The thesis's BTFs have 40 views × 40 lights at 64² RGBA
(25 MB); so do the defaults here.

:func:`sample` reads a BTF at tile coordinates for any light and view: the
three stored lights and three stored views around each direction
(barycentric weights over the triangulated direction sets,
:meth:`~precompute.directions.DirectionSet.lookup`) give up to 3×3 images,
each read bilinearly with periodic wrap; the weights vary continuously with
the directions, so a slowly moving light shows no popping.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .. import directions as dirmod
from ..core.errors import InputError
from ..core.progress import Progress, report
from ..core.texels import bilinear_taps
from .meshgonio import MeshGonio, trace_measurement
from .raygrid import DEFAULT_RESOLUTION

#: Defaults of thesis 7.4.2: 40 view and 40 light directions, 64² images.
DEFAULT_VIEWS = 40
DEFAULT_LIGHTS = 40


@dataclass(frozen=True, eq=False)
class BTF:
    """A tabulated BTF of one period.

    Attributes
    ----------
    lights : (L,3) float64
        Directions toward the light.
    views : (V,3) float64
        Directions toward the viewer.
    images : (V,L,R,R,4) float32
        Per view and light an RGBA image of one period (bottom-up rows):
        RGB in 1/sr without cos θ_l, premultiplied; A = coverage.
    bounces : int
        Scattering bounces included.
    sphere : bool
        Directions cover the whole sphere (else the upper hemisphere).
    period : (2,) float64 or None
        Tile period the images cover.
    """

    lights: np.ndarray
    views: np.ndarray
    images: np.ndarray
    bounces: int = 0
    sphere: bool = False
    period: Optional[np.ndarray] = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        l = np.asarray(self.lights, dtype=np.float64).reshape(-1, 3)
        v = np.asarray(self.views, dtype=np.float64).reshape(-1, 3)
        im = np.asarray(self.images, dtype=np.float32)
        if im.ndim != 5 or im.shape[:2] != (len(v), len(l)) or im.shape[4] != 4 or im.shape[2] != im.shape[3]:
            raise InputError(f"BTF images must be (V={len(v)}, L={len(l)}, R, R, 4), got {im.shape}")
        object.__setattr__(self, "lights", l)
        object.__setattr__(self, "views", v)
        object.__setattr__(self, "images", im)
        object.__setattr__(self, "bounces", int(self.bounces))
        object.__setattr__(self, "sphere", bool(self.sphere))

    @property
    def resolution(self) -> int:
        """R, pixels per side of each image."""
        return int(self.images.shape[2])

    def direction_set(self, which: str):
        """The triangulated set of ``"lights"`` or ``"views"`` (None if it has too few directions)."""
        if which not in self._cache:
            vec = self.lights if which == "lights" else self.views
            domain = "sphere" if self.sphere or np.any(vec[:, 2] < 0) else "hemisphere"
            try:
                self._cache[which] = dirmod.from_vectors(vec, domain)
            except InputError:
                self._cache[which] = None
        return self._cache[which]


def simulate_btf(
    mesh,
    brdf,
    views=DEFAULT_VIEWS,
    lights=DEFAULT_LIGHTS,
    *,
    res: int = DEFAULT_RESOLUTION,
    bounces: int = 2,
    supersample: int = 1,
    sphere: bool = False,
    seed: int = 0,
    jitter: bool = True,
    surface=None,
    gonio: Optional[MeshGonio] = None,
    progress: Progress = None,
    **engine,
) -> BTF:
    """Simulate the BTF of a periodic mesh tile.

    Parameters
    ----------
    mesh : MeshTile
        Periodic tile.
    brdf : MicroBRDF or sequence of materials
        Micro BRDF (see :class:`~precompute.measure.meshgonio.MeshGonio`).
    views, lights : int or (V,3), (L,3) float
        Directions, or how many Fibonacci directions over the hemisphere
        (the sphere with ``sphere``); 40 each by default.
    res : int
        Pixels per side of each image.
    bounces : int
        Scattering bounces of the indirect light.
    supersample : int
        Rays per pixel side (``supersample``² rays per pixel; the alpha is
        then a fractional coverage).
    sphere : bool
        Directions over the whole sphere (transmission, light from below).
    seed, jitter
        Ray grid jitter (:func:`~precompute.measure.raygrid.ray_grid`).
    surface : Surface, optional
    gonio : MeshGonio, optional
        A prepared engine.
    progress : callable, optional
    **engine
        Passed to :class:`~precompute.measure.meshgonio.MeshGonio`.

    Returns
    -------
    BTF
    """
    l, v, g, rays = trace_measurement(mesh, brdf, lights, views, sphere=sphere, res=res, supersample=supersample,
                                      seed=seed, jitter=jitter, bounces=bounces, surface=surface, gonio=gonio,
                                      progress=progress, engine=engine)
    images = np.zeros((len(v), len(l), res, res, 4), np.float32)
    for j, r in enumerate(rays):
        images[j, :, :, :, 3] = r.hit.mean(axis=-1)
    for i, shaded in g.radiance(l, rays):
        for j, (_, t) in enumerate(shaded):
            images[j, i, :, :, :3] = t.mean(axis=2, dtype=np.float64) / abs(l[i, 2])
        report(progress, 0.25 + 0.75 * (i + 1) / len(l), f"BTF light {i + 1}/{len(l)}")
    return BTF(lights=l, views=v, images=images, bounces=int(g.bounces), sphere=bool(sphere),
               period=np.asarray(g.period, dtype=np.float64))


def average(btf: BTF) -> np.ndarray:
    """(L,V,3) float32 mean RGB of every image: the BRDF of the same rays (1/sr)."""
    m = btf.images[..., :3].mean(axis=(2, 3), dtype=np.float64)  # (V,L,3)
    return m.transpose(1, 0, 2).astype(np.float32)


def direction_weights(btf: BTF, which: str, q) -> tuple:
    """Stored ``"lights"`` or ``"views"`` around directions ``q`` (...,3): indices (...,3) int64, weights (...,3).

    The barycentric weights :func:`sample` blends with (the nearest direction
    where the set has too few directions to triangulate).
    """
    return _weights(btf, which, q)


def _weights(btf: BTF, which: str, q: np.ndarray):
    """(...,3) indices and weights of the stored directions around each query."""
    dset = btf.direction_set(which)
    vec = btf.lights if which == "lights" else btf.views
    qq = np.asarray(q, dtype=np.float64)
    if dset is None:
        # Too few directions to triangulate: the nearest one.
        idx = np.argmax(qq @ vec.T, axis=-1)[..., None].repeat(3, axis=-1)
        w = np.zeros(idx.shape)
        w[..., 0] = 1.0
        return idx.astype(np.int64), w
    idx, w = dset.lookup(qq)
    return idx.astype(np.int64), w


def sample(btf: BTF, uv, light, view) -> np.ndarray:
    """RGBA of the BTF at tile coordinates ``uv`` for a light and a view direction.

    Parameters
    ----------
    btf : BTF
    uv : (...,2) float
        Tile coordinates (u, v), wrapped periodically.
    light, view : (3,) or (...,3) float
        Directions toward the light and the viewer (broadcast against uv).

    Returns
    -------
    (...,4) float32
        Barycentric blend over the ≤ 3 stored lights × ≤ 3 stored views
        around the directions of bilinear reads of their images.
    """
    uv = np.asarray(uv, dtype=np.float64)
    if uv.ndim == 0 or uv.shape[-1] != 2 or not np.all(np.isfinite(uv)):
        raise InputError("BTF uv must be finite (..., 2) coordinates")
    lead = uv.shape[:-1]
    lq = np.broadcast_to(np.asarray(light, dtype=np.float64), lead + (3,))
    vq = np.broadcast_to(np.asarray(view, dtype=np.float64), lead + (3,))
    li, lw = _weights(btf, "lights", lq.reshape(-1, 3))
    vi, vw = _weights(btf, "views", vq.reshape(-1, 3))
    r = btf.resolution
    n_l = len(btf.lights)
    flat = btf.images.reshape(-1, 4)
    taps, tw = bilinear_taps(np.mod(uv.reshape(-1, 2), 1.0), r, r, periodic=True)  # (Q,4)
    out = np.zeros((len(taps), 4), np.float64)
    for a in range(3):
        for b in range(3):
            w = lw[:, a] * vw[:, b]
            if not np.any(w > 0):
                continue
            image = (vi[:, b] * n_l + li[:, a]) * (r * r)  # (Q,)
            px = flat[image[:, None] + taps]  # (Q,4 taps,4 channels)
            out += (w[:, None] * np.einsum("qk,qkc->qc", tw, px))
    return out.reshape(lead + (4,)).astype(np.float32)


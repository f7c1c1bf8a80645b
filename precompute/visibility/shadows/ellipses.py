"""Self-shadowing of heightfields (thesis 6.3).

Two representations, both derived from the visibility textures S_i:

(a) **Interpolated visibility**: for a light direction l, the three set
    directions enclosing l on the direction triangulation and their
    barycentric weights; the visibility factor is the weighted fraction of
    those rays that escaped — smooth in l, between 0 and 1. The blend and
    the exact one-ray shadows are those of every surface kind
    (:mod:`.lights`); a heightfield blends over the upper hemisphere only.
(b) **Shadow ellipses**: per texel, the unshadowed directions of the upper
    hemisphere projected into the tangent plane of the base surface (drop
    z) are enclosed by an ellipse (centre c, unit major axis a, radii r1
    along a and r2 along a⊥). It starts from the eigenvectors of the
    covariance of the lit points, then its radii are optimized locally to
    maximize (lit directions inside − shadowed directions inside). The test
    for a light l is eqs. 6.1–6.3:

        l'_x = ⟨a, l_xy − c⟩,  l'_y = ⟨a⊥, l_xy − c⟩,  lit ⇔ 1 − l'_x²/r1² − l'_y²/r2² ≥ 0

    and l_z > 0. We project in the base surface's tangent plane (the tile
    frame), which is also the tangent space a renderer has on a garment;
    for a periodic heightfield every light below that plane is blocked, so
    the projection loses nothing.

Ellipses are stored as six values per texel in two RGB textures:
``ellipse_0 = (c_x, c_y, r1)``, ``ellipse_1 = (a_x, a_y, r2)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ...core.errors import InputError
from ...core.progress import Progress, report
from ... import directions as dirmod
from .lights import interpolated_escapes, ray_traced_shadows

#: Radius of the ellipse of a texel that sees no sky at all (always shadowed).
EMPTY_RADIUS = 1e-4
#: Radius of a texel that sees the whole sky (the ellipse covers the unit disk).
FULL_RADIUS = 2.0


@dataclass(frozen=True)
class ShadowEllipses:
    """Per-texel shadow ellipses.

    Attributes
    ----------
    center : (H,W,2) float32
        c in the tangent plane (projected direction coordinates).
    axis : (H,W,2) float32
        Unit major axis a.
    radii : (H,W,2) float32
        r1 (along a), r2 (along a⊥).
    """

    center: np.ndarray
    axis: np.ndarray
    radii: np.ndarray

    @property
    def shape(self) -> tuple:
        return self.center.shape[:-1]

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """The two RGB textures ``(c_x, c_y, r1)`` and ``(a_x, a_y, r2)``, (H,W,3) float32 each."""
        e0 = np.concatenate([self.center, self.radii[..., :1]], axis=-1)
        e1 = np.concatenate([self.axis, self.radii[..., 1:]], axis=-1)
        return e0.astype(np.float32), e1.astype(np.float32)

    @classmethod
    def from_packed(cls, e0: np.ndarray, e1: np.ndarray) -> "ShadowEllipses":
        """Inverse of :meth:`packed`."""
        e0 = np.asarray(e0, dtype=np.float32)
        e1 = np.asarray(e1, dtype=np.float32)
        return cls(center=e0[..., :2], axis=e1[..., :2], radii=np.stack([e0[..., 2], e1[..., 2]], -1))

    def as_array(self) -> np.ndarray:
        """(H,W,6) float32: c_x, c_y, a_x, a_y, r1, r2."""
        return np.concatenate([self.center, self.axis, self.radii], axis=-1).astype(np.float32)

    @classmethod
    def from_array(cls, a: np.ndarray) -> "ShadowEllipses":
        """Inverse of :meth:`as_array`."""
        a = np.asarray(a, dtype=np.float32)
        return cls(center=a[..., 0:2], axis=a[..., 2:4], radii=a[..., 4:6])

    def test(self, light) -> np.ndarray:
        """Eqs. 6.1–6.3: lit (True) or shadowed for one light direction → (H,W) bool."""
        l = np.asarray(light, dtype=np.float64)
        l = l / np.linalg.norm(l)
        if l[2] <= 0:
            return np.zeros(self.shape, dtype=bool)
        return ellipse_inside(self.center, self.axis, self.radii, l[:2])


def ellipse_inside(center, axis, radii, points) -> np.ndarray:
    """In-ellipse test of eqs. 6.1–6.3, broadcasting.

    Parameters
    ----------
    center, axis, radii : (...,2) float
    points : (...,2) float
        Projected directions.

    Returns
    -------
    (...) bool
    """
    dx = points[..., 0] - center[..., 0]
    dy = points[..., 1] - center[..., 1]
    lx = axis[..., 0] * dx + axis[..., 1] * dy
    ly = -axis[..., 1] * dx + axis[..., 0] * dy
    r1 = np.maximum(radii[..., 0], 1e-12)
    r2 = np.maximum(radii[..., 1], 1e-12)
    return 1.0 - (lx / r1) ** 2 - (ly / r2) ** 2 >= 0.0


def shadow_directions(vis):
    """The upper-hemisphere directions of ``vis`` and their triangulation.

    Shadow and masking lookups interpolate only between directions above the
    base plane, with the triangulation mirrored at the horizon: for a
    periodic heightfield every direction below the base plane is blocked, so
    they carry no information, and interpolating across the horizon toward
    them would darken grazing lights even on a flat tile.

    Returns
    -------
    up : (K,) int
        Indices of the upper directions in ``vis.directions``.
    dset : DirectionSet
        Hemisphere triangulation of those K directions (cached on ``vis``).
    """
    cached = vis.__dict__.get("_shadow_set")
    if cached is not None:
        return cached
    up = upper_directions(vis)
    if len(up) < 3:
        raise InputError("shadows need at least 3 directions above the base plane")
    dset = vis.direction_set
    if dset is None or dset.domain != "hemisphere" or len(dset) != len(up):
        dset = dirmod.from_vectors(vis.directions[up], domain="hemisphere")
    object.__setattr__(vis, "_shadow_set", (up, dset))  # frozen dataclass: a cache, not state
    return up, dset


def interpolated(vis, light, direction_set=None) -> np.ndarray:
    """(a) Smooth visibility factor of every texel for one light direction.

    Parameters
    ----------
    vis : HeightfieldVisibility
    light : (3,) float
        Direction toward the light.
    direction_set : DirectionSet, optional
        Triangulation of ``vis.directions`` (built if omitted).

    Returns
    -------
    (H,W) float32 in [0, 1]
    """
    return interpolated_many(vis, np.asarray(light, dtype=np.float64)[None], direction_set)[0]


def interpolated_many(vis, lights, direction_set=None) -> np.ndarray:
    """(a) for several lights: (L,3) → (L,H,W) float32.

    ``direction_set`` is accepted for compatibility and ignored: lookups use
    :func:`shadow_directions`.
    """
    up, dset = shadow_directions(vis)
    l = np.asarray(lights, dtype=np.float64)
    l = l / np.linalg.norm(l, axis=1, keepdims=True)
    # A ray toward the light that escaped means the texel is lit.
    out = interpolated_escapes(vis.escaped[up], dset, l)
    # Lights at or below the base plane are blocked by the periodic tile.
    out[l[:, 2] <= 0] = 0.0
    return out


def ray_traced(vis, light, scene=None) -> np.ndarray:
    """Exact shadows for one light: one real ray per texel → (H,W) float32 (1 lit, 0 shadowed).

    :func:`~.lights.ray_traced_shadows` of the heightfield's surface
    (``scene``: a prebuilt :func:`~precompute.visibility.heightfield_scene`).
    """
    return ray_traced_shadows(vis.surface, light, scene=scene).reshape(vis.shape)


# ---------------------------------------------------------------- ellipses
def covariance_ellipse(points, lit):
    """Covariance ellipse of the lit points: the start of the fit in :func:`fit_ellipses`.

    Parameters
    ----------
    points : (K,2) or (T,K,2) float
        Projected directions (shared, or per texel).
    lit : (T,K) bool
        Whether direction k is unshadowed at texel t.

    Returns
    -------
    center, axis, radii : (T,2) float64
        Mean of the lit points, unit major axis, radii of the uniformly filled
        ellipse with the same covariance.
    count : (T,) float64
        Number of lit directions.
    """
    w = lit.astype(np.float64)
    cnt = w.sum(axis=1)
    safe = np.maximum(cnt, 1.0)
    if points.ndim == 2:
        mean = (w @ points) / safe[:, None]
        dev = points[None] - mean[:, None]
    else:
        mean = np.einsum("tk,tkc->tc", w, points) / safe[:, None]
        dev = points - mean[:, None]
    cxx = np.einsum("tk,tk->t", w, dev[..., 0] ** 2) / safe
    cyy = np.einsum("tk,tk->t", w, dev[..., 1] ** 2) / safe
    cxy = np.einsum("tk,tk->t", w, dev[..., 0] * dev[..., 1]) / safe
    # Closed-form eigen decomposition of the 2×2 covariance.
    tr = cxx + cyy
    disc = np.sqrt(np.maximum(((cxx - cyy) * 0.5) ** 2 + cxy ** 2, 0.0))
    l1 = tr * 0.5 + disc
    l2 = np.maximum(tr * 0.5 - disc, 0.0)
    theta = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
    axis = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    # A uniformly filled ellipse of radius r has variance r²/4 along its axis.
    radii = 2.0 * np.sqrt(np.stack([l1, l2], axis=-1))
    return mean, axis, radii, cnt


def _best_radius(q_axis: np.ndarray, q_other: np.ndarray, r2_other: np.ndarray, lit: np.ndarray):
    """Exact line search for one squared radius with the other fixed.

    A direction with squared ellipse-frame coordinates (q_axis, q_other) is
    inside iff q_axis / r² ≤ 1 − q_other / r2_other, i.e. iff r² ≥ its
    threshold. The score Σ (+1 lit, −1 shadowed) over the directions inside
    is therefore a step function of r², maximized by a prefix of the
    thresholds in sorted order.

    Returns
    -------
    r2 : (T,) float32
        The best squared radius (midway to the next threshold).
    score : (T,) float32
        Its score (≤ 0 means an empty ellipse is as good).
    """
    t, k = lit.shape
    room = 1.0 - q_other / r2_other[:, None]
    ok = room > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        thr = np.where(ok, q_axis / np.where(ok, room, 1.0), np.inf).astype(np.float32)
    # Sort thresholds with their lit flag in one go: non-negative float32
    # bit patterns order like the floats; the flag rides in the lowest bit.
    # Unreachable directions (infinite threshold) count as shadowed, so a
    # best prefix never reaches into them.
    key = thr.view(np.int32).astype(np.int64) << 1
    key |= lit & ok
    key.sort(axis=1)
    cs = np.cumsum((key & 1).astype(np.int16) * 2 - 1, axis=1, dtype=np.int32)
    best = np.argmax(cs, axis=1)
    rows = np.arange(t)

    def threshold(col):
        return (key[rows, col] >> 1).astype(np.int32).view(np.float32)

    cur = threshold(best)
    nxt = np.where(best + 1 < k, threshold(np.minimum(best + 1, k - 1)), np.inf)
    r2 = np.where(np.isfinite(nxt), 0.5 * (cur + nxt), cur * 1.05 + 1e-6)
    return r2.astype(np.float32), cs[rows, best].astype(np.float32)


def fit_ellipses(
    points: np.ndarray,
    lit: np.ndarray,
    *,
    rounds: int = 2,
    progress: Progress = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit one shadow ellipse per texel.

    Starts from the covariance ellipse of the lit points, then optimizes
    r1 and r2 in turn by an exact line search (:func:`_best_radius`) for the
    most lit minus shadowed directions inside.

    Parameters
    ----------
    points : (K,2) or (T,K,2) float
        Projected upper-hemisphere directions (shared, or per texel for a
        curved base).
    lit : (T,K) bool
        Whether direction k is unshadowed at texel t.
    rounds : int
        Rounds of the alternating radius search.

    Returns
    -------
    center, axis, radii : (T,2) float32
    """
    points = np.asarray(points, dtype=np.float64)
    lit = np.asarray(lit, dtype=bool)
    t, k = lit.shape
    center, axis, radii, cnt = covariance_ellipse(points, lit)
    if points.ndim == 2:
        dx = points[None, :, 0] - center[:, None, 0]
        dy = points[None, :, 1] - center[:, None, 1]
    else:
        dx = points[..., 0] - center[:, None, 0]
        dy = points[..., 1] - center[:, None, 1]
    lx = axis[:, None, 0] * dx + axis[:, None, 1] * dy
    ly = -axis[:, None, 1] * dx + axis[:, None, 0] * dy
    q = ((lx * lx).astype(np.float32), (ly * ly).astype(np.float32))
    r2 = (np.maximum(radii, 1e-3) ** 2).astype(np.float32)
    for rnd in range(rounds):
        for ax in (0, 1):
            best, score = _best_radius(q[ax], q[1 - ax], r2[:, 1 - ax], lit)
            r2[:, ax] = np.where(score > 0, best, r2[:, ax])
        report(progress, (rnd + 1) / rounds, f"shadow ellipses {rnd + 1}/{rounds}")
    r = np.sqrt(r2)
    # Texels that see no sky / all of it get exact degenerate ellipses.
    none = cnt == 0
    every = cnt == k
    center = center.astype(np.float32)
    axis = axis.astype(np.float32)
    center[none | every] = 0.0
    axis[none | every] = (1.0, 0.0)
    r[none] = EMPTY_RADIUS
    r[every] = FULL_RADIUS
    return center, axis, r.astype(np.float32)


def upper_directions(vis) -> np.ndarray:
    """Indices of the directions above the base plane (z > 0)."""
    return np.nonzero(vis.directions[:, 2] > 0)[0]


def ellipses(vis, *, progress: Progress = None) -> ShadowEllipses:
    """(b) Shadow ellipses of every texel from the visibility textures.

    Parameters
    ----------
    vis : HeightfieldVisibility

    Returns
    -------
    ShadowEllipses
    """
    up = upper_directions(vis)
    if len(up) < 3:
        raise InputError("shadow ellipses need at least 3 directions above the base plane")
    rows, cols = vis.shape
    pts = vis.directions[up, :2]
    lit = vis.escaped[up].reshape(len(up), -1).T  # (T,K)
    c, a, r = fit_ellipses(pts, lit, progress=progress)
    return ShadowEllipses(
        center=c.reshape(rows, cols, 2), axis=a.reshape(rows, cols, 2), radii=r.reshape(rows, cols, 2)
    )


@dataclass(frozen=True)
class Agreement:
    """How often the ellipse test (b) and the interpolated factor (a) agree.

    Attributes
    ----------
    disagreement : float
        Fraction of (texel, light) pairs where (b) says lit and (a) < 0.5, or
        the reverse.
    texels_agreeing_mean : float
        Per light, the fraction of texels on which both agree; mean over the lights.
    texels_agreeing_min : float
        The same for the light where they agree least (a grazing one).
    lights_mostly_agreeing : float
        Fraction of the lights for which both agree on at least 80 % of the texels.
    lights : int
        Test light directions used.
    """

    disagreement: float
    texels_agreeing_mean: float
    texels_agreeing_min: float
    lights_mostly_agreeing: float
    lights: int

    def as_dict(self) -> dict:
        return {
            "disagreement": self.disagreement,
            "texels_agreeing_mean": self.texels_agreeing_mean,
            "texels_agreeing_min": self.texels_agreeing_min,
            "lights_mostly_agreeing": self.lights_mostly_agreeing,
            "lights": self.lights,
        }


def agreement(vis, ell: ShadowEllipses, lights: Optional[np.ndarray] = None, direction_set=None) -> Agreement:
    """Compare ellipse shadows with interpolated visibility over test lights.

    Parameters
    ----------
    vis : HeightfieldVisibility
    ell : ShadowEllipses
    lights : (L,3) float, optional
        Test light directions; default a Hammersley hemisphere set of 256,
        above 5° elevation (not the set the ellipses were fitted on).

    Returns
    -------
    Agreement
    """
    if lights is None:
        lights = dirmod.hemisphere(256, method="hammersley").vectors
        lights = lights[lights[:, 2] > np.sin(np.radians(5.0))]
    lights = np.asarray(lights, dtype=np.float64)
    a = interpolated_many(vis, lights, direction_set) >= 0.5
    b = np.stack([ell.test(l) for l in lights])
    same = (a == b).reshape(len(lights), -1).mean(axis=1)
    return Agreement(
        disagreement=float(1.0 - same.mean()),
        texels_agreeing_mean=float(same.mean()),
        texels_agreeing_min=float(same.min()),
        lights_mostly_agreeing=float((same >= 0.8).mean()),
        lights=len(lights),
    )

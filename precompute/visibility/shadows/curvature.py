"""A heightfield on a curved base (thesis 6.4).

Bending the base by small curvatures keeps which points see which (the
visibility textures stay valid) but moves the directions: from texel p, the
point q it sees along d_i now lies along a different direction d'_i(p),
which depends on how far q is. The set of directions per texel is then no
longer uniform; each direction's importance is the area of its triangle fan
on the sphere after the move relative to before. For escaped rays the point
that matters is where the ray leaves the slab of the heightfield (it grazes
whatever it passed); it moves the same way.

Bending model: the base is bent about the x and y axes with curvatures
κ = (κ_x, κ_y) in 1/scene unit; positive bends the surface away from its
normal (convex, valleys widen), negative toward it (concave). A base point
at offset (Δx, Δy) from p moves to

    B = (sin θ_x / κ_x, sin θ_y / κ_y, −(1 − cos θ_x)/κ_x − (1 − cos θ_y)/κ_y),
    θ = (κ_x Δx, κ_y Δy),

with normal N ∝ (sin θ_x, sin θ_y, cos θ_x cos θ_y) in p's frame (exact for
a cylinder, the usual separable approximation when both are non-zero), and
a point at height h above it to B + h N.

Shadow ellipses under curvature use the thesis's five-ellipse linear model:
ellipses fitted at κ = 0, ±ε along x and ±ε along y give the ellipse
parameters as a linear function of κ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.errors import InputError
from ...core.progress import Progress, report
from ... import directions as dirmod
from .ellipses import ShadowEllipses, fit_ellipses, upper_directions


def _bend(offset: np.ndarray, kappa: float):
    """Bent base coordinate, its drop, and the sin/cos of the base rotation along one axis."""
    if abs(kappa) < 1e-12:
        zero = np.zeros_like(offset)
        return offset, zero, zero, np.ones_like(offset)
    th = np.float32(kappa) * offset
    s, c = np.sin(th), np.cos(th)
    return s / np.float32(kappa), (c - 1.0) / np.float32(kappa), s, c


def bent_directions(vis, kappa, indices=None) -> np.ndarray:
    """Per-texel directions d'_i(p) when the base is bent by ``kappa``.

    Parameters
    ----------
    vis : HeightfieldVisibility
    kappa : (2,) float
        Curvatures (κ_x, κ_y) in 1/scene unit.
    indices : (K,) int, optional
        Only these directions (default all N).

    Returns
    -------
    (K,H,W,3) float32 unit vectors; equal to the set's directions for κ = 0.
    """
    kx, ky = (float(k) for k in np.broadcast_to(np.asarray(kappa, dtype=np.float64), (2,)))
    if not (np.isfinite(kx) and np.isfinite(ky)):
        raise InputError("curvature must be finite")
    idx = np.arange(len(vis.directions)) if indices is None else np.asarray(indices)
    d = vis.directions[idx].astype(np.float32)
    t = vis.distance[idx]  # (K,H,W) float32
    # Flat-base offset p → q.
    ox = t * d[:, 0, None, None]
    oy = t * d[:, 1, None, None]
    oz = t * d[:, 2, None, None]
    hp = vis.height.astype(np.float32)[None]
    hq = hp + oz
    bx, zx, sx, cx = _bend(ox, kx)
    by, zy, sy, cy = _bend(oy, ky)
    nz = cx * cy
    inv = 1.0 / np.sqrt(sx * sx + sy * sy + nz * nz)
    vx = bx + hq * sx * inv
    vy = by + hq * sy * inv
    # hq·n_z − hp written without the cancellation of two nearly equal heights.
    vz = zx + zy + oz * nz * inv + hp * (nz * inv - 1.0)
    length = np.sqrt(vx * vx + vy * vy + vz * vz)
    ok = length > 1e-12
    inv_len = np.where(ok, 1.0 / np.where(ok, length, 1.0), 0.0)
    out = np.stack([vx * inv_len, vy * inv_len, vz * inv_len], axis=-1)
    # Rays blocked at their own texel (distance 0) keep their direction.
    out[~ok] = np.broadcast_to(d[:, None, None, :], out.shape)[~ok]
    return out


def importance_weights(vis, kappa, direction_set=None) -> tuple[np.ndarray, float]:
    """Relative importance of each direction per texel on a bent base.

    Parameters
    ----------
    vis : HeightfieldVisibility
    kappa : (2,) float
    direction_set : DirectionSet, optional
        Triangulation of ``vis.directions`` (``vis.direction_set`` if omitted).

    Returns
    -------
    weights : (N,H,W) float64
        Fan area after bending / fan area before; exactly 1 for κ = 0.
        Fans that fold over entirely get weight 0.
    folded : float
        Fraction of (texel, triangle) pairs whose triangle flipped — where
        the small-curvature assumption (no visibility change) breaks.
    """
    dset = direction_set or vis.direction_set
    if dset is None:
        dset = dirmod.from_vectors(vis.directions)
    n = len(vis.directions)
    rows, cols = vis.shape
    moved = bent_directions(vis, kappa).astype(np.float64).reshape(n, rows * cols, 3).transpose(1, 0, 2)  # (T,N,3)
    base = dset.fan_areas()
    f = np.asarray(dset.faces)
    # Hemisphere sets list horizon triangles with a repeated (folded) index; skip those.
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    a, b, c = moved[:, f[:, 0]], moved[:, f[:, 1]], moved[:, f[:, 2]]
    orient = np.einsum("tfc,tfc->tf", np.cross(b - a, c - a), a + b + c)
    folded = float((orient <= 0).mean())
    # A folded triangle (a visibility change the model does not represent)
    # subtracts area; a fan cannot have less than none.
    after = np.maximum(dset.fan_areas(moved), 0.0)  # (T,N)
    w = after / base[None]
    return w.T.reshape(n, rows, cols), folded


def bent_ellipse_params(vis, kappa, up, lit) -> np.ndarray:
    """Shadow ellipses fitted on the directions of the upper set bent by ``kappa``.

    Parameters
    ----------
    vis : HeightfieldVisibility
    kappa : (2,) float
        Curvatures (κ_x, κ_y) in 1/scene unit.
    up : (K,) int
        Indices of the upper directions (:func:`~.ellipses.upper_directions`).
    lit : (T,K) bool
        Whether direction k is unshadowed at texel t.

    Returns
    -------
    (T,6) float64
        c_x, c_y, a_x, a_y, r1, r2 per texel (the layout of :meth:`ShadowEllipses.as_array`).
    """
    rows, cols = vis.shape
    if not np.any(np.asarray(kappa, dtype=np.float64)):
        pts = vis.directions[up, :2]  # flat base: the shared directions, as shadows.ellipses
    else:
        moved = bent_directions(vis, kappa, up).reshape(len(up), rows * cols, 3)
        pts = moved[..., :2].transpose(1, 0, 2)  # (T,K,2)
    c, a, r = fit_ellipses(pts, lit)
    return np.concatenate([c, a, r], axis=1).astype(np.float64)


def _align(ref: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Make ellipse params p comparable with ref: same axis sign, same axis role."""
    p = p.copy()
    dot = np.einsum("tc,tc->t", ref[:, 2:4], p[:, 2:4])
    # The axis turned by more than 45°: the radii swapped roles.
    swap = np.abs(dot) < np.sqrt(0.5)
    ax = p[swap, 2:4].copy()
    p[swap, 2] = -ax[:, 1]
    p[swap, 3] = ax[:, 0]
    p[swap, 4], p[swap, 5] = p[swap, 5].copy(), p[swap, 4].copy()
    flip = np.einsum("tc,tc->t", ref[:, 2:4], p[:, 2:4]) < 0
    p[flip, 2:4] *= -1
    return p


@dataclass(frozen=True)
class CurvatureEllipses:
    """The five-ellipse linear model: ellipse(κ) ≈ base + κ_x·d_dx + κ_y·d_dy.

    Attributes
    ----------
    base : (H,W,6) float32
        Ellipse parameters (c_x, c_y, a_x, a_y, r1, r2) at κ = 0.
    d_dx, d_dy : (H,W,6) float32
        Their derivatives with respect to κ_x and κ_y (central differences).
    step : float
        ε used for the differences.
    """

    base: np.ndarray
    d_dx: np.ndarray
    d_dy: np.ndarray
    step: float

    def at(self, kappa) -> ShadowEllipses:
        """Shadow ellipses for curvature κ = (κ_x, κ_y) from the linear model."""
        kx, ky = np.broadcast_to(np.asarray(kappa, dtype=np.float64), (2,))
        p = self.base + kx * self.d_dx + ky * self.d_dy
        ax = p[..., 2:4]
        ax = ax / np.maximum(np.linalg.norm(ax, axis=-1, keepdims=True), 1e-12)
        r = np.maximum(p[..., 4:6], 0.0)
        return ShadowEllipses(center=p[..., 0:2].astype(np.float32), axis=ax.astype(np.float32),
                              radii=r.astype(np.float32))


def curvature_ellipses(vis, step: float = 0.05, *, progress: Progress = None) -> CurvatureEllipses:
    """Fit the five ellipses per texel and build the linear model (thesis 6.4).

    Parameters
    ----------
    vis : HeightfieldVisibility
    step : float
        ε, the small curvature (1/scene unit) of the four bent fits.

    Returns
    -------
    CurvatureEllipses
    """
    if not (step > 0 and np.isfinite(step)):
        raise InputError("curvature step must be a positive number")
    up = upper_directions(vis)
    if len(up) < 3:
        raise InputError("shadow ellipses need at least 3 directions above the base plane")
    rows, cols = vis.shape
    lit = vis.escaped[up].reshape(len(up), -1).T
    kappas = [(0.0, 0.0), (step, 0.0), (-step, 0.0), (0.0, step), (0.0, -step)]
    fits = []
    for i, k in enumerate(kappas):
        fits.append(bent_ellipse_params(vis, k, up, lit))
        report(progress, (i + 1) / len(kappas), f"curvature ellipses {i + 1}/5")
    p0 = fits[0]
    fits = [p0] + [_align(p0, p) for p in fits[1:]]
    d_dx = (fits[1] - fits[2]) / (2 * step)
    d_dy = (fits[3] - fits[4]) / (2 * step)
    shape = (rows, cols, 6)
    return CurvatureEllipses(
        base=p0.reshape(shape).astype(np.float32),
        d_dx=d_dx.reshape(shape).astype(np.float32),
        d_dy=d_dy.reshape(shape).astype(np.float32),
        step=float(step),
    )

"""Regular light and view grids over the hemisphere, the directions the "BTF Cloth" node group blends.

Directions in the tangent frame map to the unit disk by a scaled Lambert
azimuthal equal-area projection (:func:`hemisphere_to_grid`); a G×G grid
of nodes over [−1, 1]² is read with bilinear taps (:func:`grid_taps`), the
same four the node group computes.
"""

from __future__ import annotations

import numpy as np

#: Largest re-packed BTF atlas (pixels) :func:`btf_grid_size` allows by default (64 MiB in float32 RGBA).
BTF_ATLAS_BUDGET = 4 * 1024 * 1024


def btf_grid_size(n_directions: int, resolution: int, *, budget: int = BTF_ATLAS_BUDGET) -> int:
    """Default side G of the light and view grids for a BTF of ``n_directions`` stored directions.

    The G×G grid over the disk |p| ≤ 1 has about π(G−1)²/4 cells inside the
    hemisphere; G is chosen so there are as many cells as stored directions
    (at least 3), then reduced until the atlas (G²+1)·G² tiles of (R+2)²
    pixels fits ``budget``.
    """
    g = max(3, int(np.ceil(np.sqrt(4.0 * max(int(n_directions), 1) / np.pi))))
    while g > 3 and (g * g + 1) * g * g * (resolution + 2) ** 2 > budget:
        g -= 1
    return g


def hemisphere_to_grid(d) -> np.ndarray:
    """Direction(s) (...,3) in the tangent frame → disk coordinates p (...,2), |p| ≤ 1.

    ``p = (d_x, d_y) / sqrt(1 + max(d_z, 0))``: the Lambert azimuthal
    equal-area projection, scaled so the horizon is the unit circle and the
    zenith the centre (smooth there, no pole). Directions below the horizon
    are treated as z = 0 (their light is cut by the cosine anyway).
    """
    d = np.asarray(d, dtype=np.float64)
    return d[..., :2] / np.sqrt(1.0 + np.maximum(d[..., 2], 0.0))[..., None]


def grid_to_hemisphere(p) -> np.ndarray:
    """Inverse of :func:`hemisphere_to_grid` for (...,2) points; outside the disk → the horizon direction."""
    p = np.asarray(p, dtype=np.float64)
    r2 = np.sum(p * p, axis=-1)
    inside = r2 <= 1.0
    z = np.where(inside, 1.0 - r2, 0.0)
    scale = np.where(inside, np.sqrt(2.0 - np.minimum(r2, 1.0)), 1.0 / np.sqrt(np.maximum(r2, 1e-300)))
    return np.concatenate([p * scale[..., None], z[..., None]], axis=-1)


def grid_directions(g: int) -> np.ndarray:
    """(G²,3) float64: the directions of the grid nodes, node k = j·G + i at p = (−1 + 2i/(G−1), −1 + 2j/(G−1))."""
    x = -1.0 + 2.0 * np.arange(g) / (g - 1)
    px, py = np.meshgrid(x, x)  # [j, i]
    return grid_to_hemisphere(np.stack([px, py], axis=-1).reshape(-1, 2))


def grid_taps(d, g: int):
    """Bilinear taps of direction(s) (...,3) on the G×G grid: node indices (...,4) int64 and weights (...,4).

    Grid coordinate ``c = (p + 1)/2 · (G − 1)``, cell ``i0 = clamp(floor(c), 0, G − 2)``,
    ``f = c − i0``; taps (i0, j0), (i0+1, j0), (i0, j0+1), (i0+1, j0+1) with
    weights (1−f_x)(1−f_y), f_x(1−f_y), (1−f_x)f_y, f_x f_y — the order the
    node group uses.
    """
    c = (hemisphere_to_grid(d) + 1.0) * 0.5 * (g - 1)
    i0 = np.clip(np.floor(c), 0, g - 2)
    f = c - i0
    i0 = i0.astype(np.int64)
    ix, iy, fx, fy = i0[..., 0], i0[..., 1], f[..., 0], f[..., 1]
    idx = np.stack([iy * g + ix, iy * g + ix + 1, (iy + 1) * g + ix, (iy + 1) * g + ix + 1], axis=-1)
    w = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=-1)
    return idx, w


#: Weight of ``|x|²`` against the gradient energy in :func:`exact_grid_weights` (only makes the form definite).
EXACT_FIT_RIDGE = 1e-8


def exact_grid_weights(directions, g: int) -> np.ndarray:
    """(G², N) float64 A: node values ``A @ y`` whose bilinear taps give back ``y`` at the N ``directions``.

    Of all node values x with ``Σ_k w_k(d_i) x_{idx_k(d_i)} = y_i`` (the taps of
    :func:`grid_taps`) for every stored direction d_i, the one of least
    gradient energy over the grid (squared differences of neighbouring nodes,
    plus :data:`EXACT_FIT_RIDGE` · |x|²): ``x = Q⁻¹ Wᵀ (W Q⁻¹ Wᵀ)⁻¹ y``. A
    membrane through the samples: exact at the stored directions, smooth and
    without wild overshoot between them, constant for constant data. Needs
    G² ≥ N and distinct directions (an ill-posed system is solved in the
    least-squares sense).
    """
    d = np.asarray(directions, dtype=np.float64)
    n, m = len(d), g * g
    idx, w = grid_taps(d, g)
    W = np.zeros((n, m))
    np.add.at(W, (np.repeat(np.arange(n), 4), idx.ravel()), w.ravel())
    k = np.arange(m).reshape(g, g)
    pairs = np.concatenate([np.stack([k[:, :-1].ravel(), k[:, 1:].ravel()], 1),
                            np.stack([k[:-1, :].ravel(), k[1:, :].ravel()], 1)])
    D = np.zeros((len(pairs), m))
    D[np.arange(len(pairs)), pairs[:, 0]] = -1.0
    D[np.arange(len(pairs)), pairs[:, 1]] = 1.0
    q_inv = np.linalg.inv(D.T @ D + EXACT_FIT_RIDGE * np.eye(m))
    return q_inv @ W.T @ np.linalg.pinv(W @ q_inv @ W.T, rcond=1e-12)



"""The hardware algorithm's six fake vertices per prism (thesis 10.5), and its CPU emulation.

Every prism is drawn as six vertices ``v0_l, v0_r, v1_l, v1_r, v2_l, v2_r``.
Vertex ``k_s`` (side s ∈ {l, r}) carries five edges (Fig. 10.8): normal
edge ``k``; the *primary* upper and lower edges leaving corner ``k`` toward
its neighbour on side s (l: corner k−1, r: corner k+1); the *secondary*
ones toward the other neighbour.  Each vertex moves to the first of these
the plane crosses, in the order of Fig. 10.7: the normal edge (λ ∈ [0, 1]);
else the nearer crossing of the two primary edges (λ ∈ (0, 1], measured
from corner k); else of the secondary ones; else "nirvana" (no point).
Drawn as a polygon in that order, the six vertices give the slice polygon,
corners repeated where it has fewer than six.

:func:`fake_vertices` builds the vertex attributes a vertex shader needs;
:func:`emulate` runs the same selection in numpy — the reference the GLSL
shader is compared with, and the software result it must equal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .prisms import Prisms

__all__ = ["FakeVertices", "fake_vertices", "emulate", "SIDES", "NIRVANA"]

#: Neighbour of corner k that the primary edges of its two vertices lead to (l: k−1, r: k+1).
SIDES = (-1, +1)

#: λ given to a missed edge: outside every valid range, and finite so that weighted sums stay finite (10.5.2).
NIRVANA = 2.0


@dataclass(frozen=True)
class FakeVertices:
    """Attributes of the 6·P fake vertices, in draw order (prism-major, then v0_l … v2_r).

    Attributes
    ----------
    ends : ndarray, shape (6P, 5, 2, 3), float32
        For each vertex its five edges — normal, primary upper, primary
        lower, secondary upper, secondary lower — as (start, end) points,
        each starting at the vertex's own corner side.
    uvw : ndarray, shape (6P, 5, 2, 3), float32
        The volume texture coordinates of those end points.
    prism : ndarray, shape (6P,), int32
        Prism of each vertex.
    """

    ends: np.ndarray
    uvw: np.ndarray
    prism: np.ndarray


def _edge_table() -> np.ndarray:
    """Corner indices (6 vertices, 5 edges, 2 ends) into the six corners (0–2 base, 3–5 top)."""
    table = np.zeros((6, 5, 2), dtype=np.int64)
    for k in range(3):
        for s, side in enumerate(SIDES):
            near, far = (k + side) % 3, (k - side) % 3
            table[2 * k + s] = [[k, k + 3], [k + 3, near + 3], [k, near], [k + 3, far + 3], [k, far]]
    return table


#: (6, 5, 2) corner indices of every fake vertex's five edges.
EDGES = _edge_table()


def fake_vertices(prisms: Prisms) -> FakeVertices:
    """The vertex attributes of the hardware algorithm for every prism.

    Parameters
    ----------
    prisms : Prisms

    Returns
    -------
    FakeVertices
    """
    corners = prisms.corners
    uvw = np.concatenate([prisms.base_uvw, prisms.top_uvw], axis=1)
    p = len(prisms)
    return FakeVertices(ends=corners[:, EDGES].reshape(p * 6, 5, 2, 3).astype(np.float32),
                        uvw=uvw[:, EDGES].reshape(p * 6, 5, 2, 3).astype(np.float32),
                        prism=np.repeat(np.arange(p, dtype=np.int32), 6))


def emulate(prisms: Prisms, normal, offset: float) -> tuple:
    """Run the vertex program of Fig. 10.7 on the CPU for every fake vertex.

    Parameters
    ----------
    prisms : Prisms
    normal : array_like, shape (3,)
    offset : float
        The plane ⟨normal, x⟩ = offset.

    Returns
    -------
    points : ndarray, shape (P, 6, 3), float64
    uvw : ndarray, shape (P, 6, 3), float64
    valid : ndarray, shape (P, 6), bool
        False for vertices sent to nirvana (their points are NaN).
    """
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    scale = float(np.linalg.norm(n))
    n, off = n / scale, float(offset) / scale
    corners = prisms.corners
    uvw_c = np.concatenate([prisms.base_uvw, prisms.top_uvw], axis=1)
    d = corners @ n - off                                   # (P, 6)
    de = d[:, EDGES]                                        # (P, 6, 5, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = de[..., 0] / (de[..., 0] - de[..., 1])
    lam = np.where((de[..., 0] == 0) & (de[..., 1] == 0), 0.0, lam)
    lam = np.where(np.isfinite(lam), np.minimum(lam, NIRVANA), NIRVANA)
    normal_ok = (lam[..., 0] >= 0) & (lam[..., 0] <= 1)
    side_ok = (lam[..., 1:] > 0) & (lam[..., 1:] <= 1)
    side_lam = np.where(side_ok, lam[..., 1:], NIRVANA)     # (P, 6, 4): primary u, l, secondary u, l
    choice = np.full(d.shape[:1] + (6,), -1, dtype=np.int64)
    chosen_lam = np.zeros(d.shape[:1] + (6,))
    for first in (2, 0):                                    # secondary, then primary overrides, then normal
        pair = side_lam[..., first:first + 2]
        pick = np.argmin(pair, axis=-1)
        best = np.take_along_axis(pair, pick[..., None], axis=-1)[..., 0]
        hit = best <= 1
        choice = np.where(hit, 1 + first + pick, choice)
        chosen_lam = np.where(hit, best, chosen_lam)
    choice = np.where(normal_ok, 0, choice)
    chosen_lam = np.where(normal_ok, lam[..., 0], chosen_lam)
    valid = choice >= 0
    edge = np.where(valid, choice, 0)
    idx = EDGES[np.arange(6)[None, :], edge]                # (P, 6, 2) corner indices
    rows = np.arange(len(prisms))[:, None]
    a, b = corners[rows, idx[..., 0]], corners[rows, idx[..., 1]]
    ua, ub = uvw_c[rows, idx[..., 0]], uvw_c[rows, idx[..., 1]]
    t = chosen_lam[..., None]
    points = np.where(valid[..., None], a + t * (b - a), np.nan)
    uvw = np.where(valid[..., None], ua + t * (ub - ua), np.nan)
    return points, uvw, valid

"""Software slicing of prisms by a plane (thesis 10.3, Fig. 10.6), vectorised over all prisms.

The polygon where the plane ⟨normal, x⟩ = offset cuts a prism is found as
the thesis does: the prism's side is walked quadrilateral by quadrilateral
(quad ``i`` spans normal edges ``i`` and ``i+1``); in each quad the plane
crosses normal edge ``i`` and/or the quad's upper and lower edge, and those
points are issued in the order the plane's trace meets them going from
edge ``i`` to edge ``i+1`` — which is exactly the table of Fig. 10.6
(``(a,c)`` → upper then lower, ``(c,a)`` → lower then upper, …).
Normal edges own their end points (closed interval), upper and lower edges
only their interiors, so no corner is issued twice.

Every prism of the plane is handled at once in numpy: no Python loop over
prisms.  Prisms whose bounding sphere misses the plane are rejected first
(the thesis's trivial reject), which is what makes a stack of planes cheap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from .prisms import Prisms

__all__ = ["Polygons", "classify", "slice", "slice_edges", "ABOVE", "WITHIN", "BELOW", "EDGE_ENDS"]

#: Classes of a normal edge against the plane (Fig. 10.3): the plane passes above it, crosses it, or passes
#: below it.
ABOVE, WITHIN, BELOW = 0, 1, 2

#: The nine prism edges as (start, end) corner indices into :attr:`Prisms.corners` (0–2 lower, 3–5 upper):
#: edges 0–2 normal edges k (k → k+3), 3–5 lower edges k → k+1, 6–8 upper edges k → k+1.
EDGE_ENDS = np.array([[0, 3], [1, 4], [2, 5],
                      [0, 1], [1, 2], [2, 0],
                      [3, 4], [4, 5], [5, 3]], dtype=np.int64)


@dataclass(frozen=True)
class Polygons:
    """Q convex polygons with K points in all, as :func:`slice` returns them.

    Attributes
    ----------
    points : ndarray, shape (K, 3), float64
    uvw : ndarray, shape (K, 3), float64
        Volume texture coordinates of the points.
    sizes : ndarray, shape (Q,), int64
        Points of each polygon (3, 4 or 5), stored consecutively.
    prism : ndarray, shape (Q,), int64
        The prism each polygon comes from.
    edges : ndarray, shape (K,), int64
        The prism edge (index into :data:`EDGE_ENDS`) each point lies on.
    """

    points: np.ndarray
    uvw: np.ndarray
    sizes: np.ndarray
    prism: np.ndarray
    edges: np.ndarray

    def __iter__(self):
        # Unpacks as the 4-tuple: points, uvw, sizes, prism.
        return iter((self.points, self.uvw, self.sizes, self.prism))

    @property
    def starts(self) -> np.ndarray:
        """Index of each polygon's first point, shape (Q,)."""
        return np.concatenate([[0], np.cumsum(self.sizes)[:-1]]).astype(np.int64)


def _plane(normal, offset) -> tuple:
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    length = float(np.linalg.norm(n))
    if not np.isfinite(length) or length < 1e-12 or not np.isfinite(offset):
        raise InputError("slice: the plane needs a finite, non-zero normal and a finite offset")
    return n / length, float(offset) / length


def classify(prisms: Prisms, normal, offset: float) -> np.ndarray:
    """Class of each normal edge against the plane (Fig. 10.3).

    Parameters
    ----------
    prisms : Prisms
    normal : array_like, shape (3,)
    offset : float
        The plane is ⟨normal, x⟩ = offset.

    Returns
    -------
    ndarray, shape (P, 3), int8
        :data:`ABOVE` (both ends behind the plane, as seen from the side
        ``normal`` points to: the plane passes above the edge of a prism
        facing the viewer), :data:`WITHIN` (the plane crosses the edge or
        touches it) or :data:`BELOW` (both ends in front of the plane).
        Classifying by sides rather than by where the plane meets the
        prolonged edge keeps the table of Fig. 10.6 true for prisms of any
        orientation.
    """
    n, off = _plane(normal, offset)
    db = prisms.base @ n - off
    dt = prisms.top @ n - off
    return np.where(db * dt <= 0, WITHIN, np.where(db < 0, ABOVE, BELOW)).astype(np.int8)


def _crossings(d: np.ndarray, closed: bool) -> tuple:
    """Parameter λ of the crossing along edges with end distances d[..., 0], d[..., 1]; NaN where none."""
    d0, d1 = d[..., 0], d[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = d0 / (d0 - d1)
    both_zero = (d0 == 0) & (d1 == 0)
    lam = np.where(both_zero, 0.0, lam)
    ok = (lam >= 0) & (lam <= 1) if closed else (lam > 0) & (lam < 1)
    ok &= (d0 * d1 <= 0)
    return np.where(ok, lam, np.nan)


def slice_edges(prisms: Prisms, normal, offset: float, candidates=None) -> tuple:
    """Which prism edges the plane crosses, and where, in polygon order.

    This is the classification half of the slicer (what the hybrid algorithm
    of 10.4 keeps on the CPU): for every polygon point it names the prism,
    the edge and the parameter along it.

    Parameters
    ----------
    prisms : Prisms
    normal : array_like, shape (3,)
    offset : float
    candidates : ndarray of int, optional
        Prisms to consider (e.g. those whose bounding sphere meets the plane);
        all by default.

    Returns
    -------
    prism : ndarray, shape (K,), int64
    edge : ndarray, shape (K,), int64
        Index into :data:`EDGE_ENDS`.
    lam : ndarray, shape (K,), float64
        Position along the edge from its start (0) to its end (1).
    sizes : ndarray, shape (Q,), int64
    owner : ndarray, shape (Q,), int64
        Prism of each polygon; points of polygon q are consecutive.
    """
    n, off = _plane(normal, offset)
    ids = np.arange(len(prisms), dtype=np.int64) if candidates is None else np.asarray(candidates, dtype=np.int64)
    corners = prisms.corners[ids]                                 # (C, 6, 3)
    d = corners @ n - off                                         # (C, 6)
    # A corner within rounding of the plane is on it: the normal edge then owns it alone, instead of an
    # adjacent edge crossing at λ ≈ 1e-17 and issuing the same point twice.
    d[np.abs(d) <= 1e-12 * (abs(off) + np.abs(corners).max(initial=0.0))] = 0.0
    ends = d[:, EDGE_ENDS]                                        # (C, 9, 2)
    lam = np.concatenate([_crossings(ends[:, :3], True), _crossings(ends[:, 3:], False)], axis=1)  # (C, 9)
    # Slots per quad i: normal edge i (key 0), upper edge i (key λ), lower edge i (key λ): order by key.
    quad = np.tile(np.array([0, 1, 2, 0, 1, 2, 0, 1, 2]), (len(ids), 1))
    key = np.where(np.arange(9) < 3, 0.0, lam)
    valid = np.isfinite(lam)
    row, col = np.nonzero(valid)
    order = np.lexsort((key[row, col], quad[row, col], row))
    row, col = row[order], col[order]
    counts = np.bincount(row, minlength=len(ids))
    keep_prism = counts >= 3                                       # a plane touching an edge or corner only
    keep = keep_prism[row]
    row, col = row[keep], col[keep]
    sizes = counts[keep_prism].astype(np.int64)
    owner = ids[np.nonzero(keep_prism)[0]]
    prism = ids[row]
    lam_k = lam[row, col]
    # Counter-clockwise seen from the side `normal` points to: flip the polygons that wind the other way.
    pts = _interpolate(prisms.corners, prism, col, lam_k)
    flip = _clockwise(pts, sizes, n)
    if flip.any():
        perm = _reversal(sizes, flip)
        prism, col, lam_k = prism[perm], col[perm], lam_k[perm]
    return prism, col.astype(np.int64), lam_k, sizes, owner


def _interpolate(values: np.ndarray, prism: np.ndarray, edge: np.ndarray, lam: np.ndarray) -> np.ndarray:
    a = values[prism, EDGE_ENDS[edge, 0]]
    b = values[prism, EDGE_ENDS[edge, 1]]
    return a + lam[:, None] * (b - a)


def _clockwise(points: np.ndarray, sizes: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Per polygon: its vector area points against ``n``."""
    if len(sizes) == 0:
        return np.zeros(0, dtype=bool)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    poly = np.repeat(np.arange(len(sizes)), sizes)
    nxt = np.arange(len(points)) + 1
    ends = starts + sizes
    nxt[ends - 1] = starts
    area = np.zeros((len(sizes), 3))
    np.add.at(area, poly, np.cross(points, points[nxt]))
    return area @ n < 0


def _reversal(sizes: np.ndarray, flip: np.ndarray) -> np.ndarray:
    """Permutation of the points that reverses the flagged polygons (first point kept first)."""
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    poly = np.repeat(np.arange(len(sizes)), sizes)
    local = np.arange(int(sizes.sum())) - starts[poly]
    rev = np.where(local == 0, 0, sizes[poly] - local)
    local = np.where(flip[poly], rev, local)
    return starts[poly] + local


def slice(prisms: Prisms, normal, offset: float, *, reject: bool = True) -> Polygons:  # noqa: A001 (the issue's name)
    """Cut every prism with the plane ⟨normal, x⟩ = offset.

    Parameters
    ----------
    prisms : Prisms
    normal : array_like, shape (3,)
        Plane normal, pointing to the viewer (need not be unit length).
    offset : float
    reject : bool
        Skip prisms whose bounding sphere misses the plane first (the
        thesis's trivial reject); the result is the same either way.

    Returns
    -------
    Polygons
        Unpacks as ``points (K,3), uvw (K,3), sizes (Q,), prism (Q,)``:
        polygon q has ``sizes[q]`` consecutive points (3, 4 or 5),
        counter-clockwise seen from the side ``normal`` points to.
    """
    n, off = _plane(normal, offset)
    candidates = None
    if reject and len(prisms):
        centre, radius = prisms.bounding_spheres()
        candidates = np.nonzero(np.abs(centre @ n - off) <= radius * (1 + 1e-12))[0]
    prism, edge, lam, sizes, owner = slice_edges(prisms, n, off, candidates)
    uvw = np.concatenate([prisms.base_uvw, prisms.top_uvw], axis=1)
    return Polygons(points=_interpolate(prisms.corners, prism, edge, lam),
                    uvw=_interpolate(uvw, prism, edge, lam), sizes=sizes, prism=owner, edges=edge)

"""Spherical Delaunay triangulation of direction sets: the convex hull of unit vectors (thesis 6.3).

Points on the unit sphere are triangulated by an incremental 3D convex hull
in a fixed pseudo-random insertion order, so the same vectors always give
the same faces. Hemisphere sets are triangulated with their mirror images
(:func:`unfolded_triangulation`) so that directions near the horizon are
enclosed by triangles.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .spherical import chord_angle

__all__ = ["triangulate", "unfolded_triangulation"]

# Directions closer than this (radians) are duplicates: they add nothing to a
# sampling and make slivers the lookup cannot resolve.
_MIN_SEPARATION = 1e-7
# A point whose scale-free height over a hull face is below this lies on the
# face's plane. Fibonacci/Hammersley sets have many cocircular 4-tuples; the
# tolerance resolves them consistently instead of by round-off.
_COPLANAR = 1e-12
# Hull faces must keep the origin this far inside, or some direction would
# fall outside every spherical triangle.
_MIN_PLANE_OFFSET = 1e-9


class _Degenerate(Exception):
    """The hull cannot take point ``index``: it duplicates a vertex, or (a bug) round-off won."""

    def __init__(self, index: int):
        super().__init__(index)
        self.index = index


def triangulate(points: np.ndarray, fold: np.ndarray) -> np.ndarray:
    """Spherical Delaunay triangulation of unit vectors, validated.

    Parameters
    ----------
    points : numpy.ndarray
        (M, 3) float64 unit vectors.
    fold : numpy.ndarray
        (M,) real index of each point, for error messages.

    Returns
    -------
    numpy.ndarray
        (2M - 4, 3) int32 faces, CCW seen from outside.
    """
    try:
        faces = _Hull(points).faces()
    except _Degenerate as exc:
        j = exc.index
        distance = np.linalg.norm(points - points[j], axis=1)
        distance[j] = np.inf
        k = int(np.argmin(distance))
        if distance[k] >= _MIN_SEPARATION:
            raise RuntimeError(f"convex hull failed to insert direction {fold[j]} (round-off); please report") from None
        _raise_near_pair(j, k, points, fold)
    _check_covers(points, faces)
    _check_separation(points, faces, fold)
    return faces


def _raise_near_pair(i: int, j: int, points: np.ndarray, fold: np.ndarray):
    angle = chord_angle(points[i], points[j])
    ri, rj = sorted((int(fold[i]), int(fold[j])))
    if ri == rj:
        raise InputError(
            f"direction {ri} is {angle / 2:.2g} rad above the horizon, too close to its mirror image; "
            f"put it on the horizon (z = 0) or higher"
        )
    raise InputError(f"directions {ri} and {rj} coincide ({angle:.2g} rad apart); remove duplicates")


def _check_covers(points: np.ndarray, faces: np.ndarray) -> None:
    """Every face plane must keep the origin strictly inside the hull."""
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    normal = np.cross(b - a, c - a)
    offset = np.einsum("ij,ij->i", normal, a) / np.linalg.norm(normal, axis=1)
    if not (offset > _MIN_PLANE_OFFSET).all():
        raise InputError(
            "the directions leave a gap: some directions lie outside every triangle "
            "(a sphere set must surround the origin, a hemisphere set must go all around the zenith)"
        )


def _check_separation(points: np.ndarray, faces: np.ndarray, fold: np.ndarray) -> None:
    """Reject near-duplicates; a nearest neighbour is always a Delaunay neighbour."""
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    length = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    k = int(np.argmin(length))
    if length[k] < _MIN_SEPARATION:
        _raise_near_pair(int(edges[k, 0]), int(edges[k, 1]), points, fold)


def _insertion_order(n: int) -> np.ndarray:
    """A fixed pseudo-random permutation (Knuth multiplicative hash).

    Random insertion keeps the visible regions small on average; a hash
    instead of a random generator keeps the output identical everywhere.
    """
    key = (np.arange(n, dtype=np.uint64) * np.uint64(2654435761)) & np.uint64(0xFFFFFFFF)
    return np.argsort(key, kind="stable")


class _Hull:
    """Incremental 3D convex hull with face adjacency.

    Faces are kept CCW seen from outside in Python lists (``tri``: vertex
    triples, ``adj``: the face across edge k = (tri[k], tri[k+1])). The
    per-point visibility test is vectorized over all faces with numpy;
    deleted faces' slots are reused so every slot is a live face.
    """

    def __init__(self, points: np.ndarray):
        self.p = points
        n = len(points)
        cap = max(4, 2 * n)
        self.origin = np.zeros((cap, 3))  # first vertex a of each face
        self.normal = np.zeros((cap, 3))  # (b - a) x (c - a) / size
        self.offset = np.zeros(cap)  # normal . a
        self.fuzz = np.zeros(cap)  # bound on the round-off of the fast height, plus the tolerance
        self.tri: list[list[int]] = []
        self.adj: list[list[int]] = []
        order = _insertion_order(n)
        first = self._simplex(order)
        for j in order:
            if j not in first:
                self._insert(int(j))

    def faces(self) -> np.ndarray:
        f = np.array(self.tri, dtype=np.int32).reshape(-1, 3)
        # Canonical form (smallest index first, rows sorted) so equal inputs give equal bytes.
        f = np.take_along_axis(f, (np.argmin(f, axis=1)[:, None] + np.arange(3)) % 3, axis=1)
        return f[np.lexsort(f.T[::-1])]

    def _simplex(self, order: np.ndarray) -> set[int]:
        """Start from four well-spread points: the first, farthest, off-line, off-plane."""
        p = self.p
        i0 = int(order[0])
        i1 = int(np.argmax(np.linalg.norm(p - p[i0], axis=1)))
        line = p[i1] - p[i0]
        i2 = int(np.argmax(np.linalg.norm(np.cross(p - p[i0], line), axis=1)))
        normal = np.cross(line, p[i2] - p[i0])
        height = (p - p[i0]) @ normal
        i3 = int(np.argmax(np.abs(height)))
        if np.linalg.norm(normal) < 1e-9 or abs(height[i3]) < 1e-9 * np.linalg.norm(normal):
            raise InputError("the directions lie in one plane, so they cannot surround every direction")
        if height[i3] > 0:  # keep (i0, i1, i2) clockwise seen from i3, i.e. CCW from outside
            i1, i2 = i2, i1
        tets = [[i0, i1, i2], [i0, i3, i1], [i1, i3, i2], [i2, i3, i0]]
        edge_face = {}
        for f, t in enumerate(tets):
            for k in range(3):
                edge_face[(t[k], t[(k + 1) % 3])] = f
        for f, t in enumerate(tets):
            self.tri.append(list(t))
            self.adj.append([edge_face[(t[(k + 1) % 3], t[k])] for k in range(3)])
        self._set_geometry(list(range(4)))
        return {i0, i1, i2, i3}

    def _set_geometry(self, slots: list[int]) -> None:
        """Plane of each face in ``slots``, scaled by |normal| times the longest edge.

        Heights over these planes are then dimensionless, so one coplanarity
        tolerance serves faces of every size.
        """
        s = np.asarray(slots)
        corners = self.p[np.asarray([self.tri[k] for k in slots])]  # (h, 3, 3)
        a = corners[:, 0]
        edges = corners[:, [1, 2, 0]] - corners  # b - a, c - b, a - c
        longest = np.sqrt(np.einsum("hkj,hkj->hk", edges, edges).max(axis=1))
        u, v = edges[:, 0], -edges[:, 2]
        normal = u[:, [1, 2, 0]] * v[:, [2, 0, 1]] - u[:, [2, 0, 1]] * v[:, [1, 2, 0]]
        normal /= (np.sqrt(np.einsum("ij,ij->i", normal, normal)) * longest)[:, None]
        self.origin[s] = a
        self.normal[s] = normal
        self.offset[s] = np.einsum("ij,ij->i", normal, a)
        self.fuzz[s] = 64.0 * np.finfo(np.float64).eps / longest + 2.0 * _COPLANAR

    def _heights(self, q: np.ndarray) -> np.ndarray:
        """Height of q over every face plane divided by the face size (dimensionless).

        A fast matrix-vector product first; where its round-off could flip
        the sign or the coplanar decision, recomputed as normal . (q - a).
        """
        m = len(self.tri)
        h = self.normal[:m] @ q - self.offset[:m]
        unsure = np.flatnonzero(np.abs(h) < self.fuzz[:m])
        if len(unsure):
            h[unsure] = np.einsum("ij,ij->i", q - self.origin[unsure], self.normal[unsure])
        return h

    def _insert(self, j: int) -> None:
        h = self._heights(self.p[j])
        f0 = int(np.argmax(h))
        if h[f0] <= _COPLANAR:  # on or inside the hull: a duplicate of a vertex
            raise _Degenerate(j)
        # Faces the point lies on count as hidden; if that leaves an invalid
        # region (round-off around a cocircular spot), count them as visible.
        for threshold in (_COPLANAR, -_COPLANAR):
            visible = self._visible_region(f0, h, threshold)
            horizon = self._horizon(visible)
            if horizon is not None and len(horizon) == len(visible) + 2:
                break
        else:
            raise _Degenerate(j)
        self._cone(visible, horizon, j)

    def _visible_region(self, f0: int, h: np.ndarray, threshold: float) -> list[int]:
        """Faces above ``threshold`` reachable from f0 over adjacency.

        Walking keeps the region connected even if round-off marks a stray
        face elsewhere as visible.
        """
        seen = {f0}
        stack = [f0]
        while stack:
            for g in self.adj[stack.pop()]:
                if g not in seen and h[g] > threshold:
                    seen.add(g)
                    stack.append(g)
        return list(seen)

    def _horizon(self, visible: list[int]):
        """Boundary edges of the visible region as one cycle, or None if it is not a disk.

        Each item is (a, b, outer face, index of the edge in the outer face).
        """
        inside = set(visible)
        nxt = {}
        for f in visible:
            t, nb = self.tri[f], self.adj[f]
            for k in range(3):
                g = nb[k]
                if g not in inside:
                    a = t[k]
                    if a in nxt:
                        return None
                    nxt[a] = (t[(k + 1) % 3], g, self.adj[g].index(f))
        start = next(iter(nxt))
        cycle = []
        a = start
        for _ in range(len(nxt)):
            b, g, kg = nxt[a]
            cycle.append((a, b, g, kg))
            a = b
            if a == start:
                break
        return cycle if a == start and len(cycle) == len(nxt) else None

    def _cone(self, visible: list[int], horizon: list, j: int) -> None:
        """Replace the visible faces by a fan from point j to the horizon."""
        m = len(self.tri)
        slots = visible + [m, m + 1]
        self.tri.extend([[], []])
        self.adj.extend([[], []])
        h = len(horizon)
        for k, (a, b, g, kg) in enumerate(horizon):
            s = slots[k]
            self.tri[s] = [a, b, j]
            self.adj[s] = [g, slots[(k + 1) % h], slots[k - 1]]
            self.adj[g][kg] = s
        self._set_geometry(slots)


def unfolded_triangulation(vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate upper-hemisphere directions together with their mirror images (z -> -z).

    Parameters
    ----------
    vectors : numpy.ndarray
        (N, 3) float64 unit vectors with z >= 0.

    Returns
    -------
    tri_vectors : numpy.ndarray
        (M, 3) float64: the N real vectors first, then the mirrors of those with z > 0.
    faces : numpy.ndarray
        (2M - 4, 3) int32 faces of the unfolded triangulation.
    fold : numpy.ndarray
        (M,) int64 real index of each unfolded vertex.
    """
    lifted = np.flatnonzero(vectors[:, 2] > 0.0)
    mirrors = vectors[lifted] * np.array([1.0, 1.0, -1.0])
    tri_vectors = np.concatenate([vectors, mirrors])
    fold = np.concatenate([np.arange(len(vectors)), lifted])
    return tri_vectors, triangulate(tri_vectors, fold), fold

"""Direction sets for precomputed visibility (thesis 6.2.1, 6.3, 6.4).

Visibility is sampled along a set D of N uniformly distributed directions
(6.2.1). To shade with a light between the samples, 6.3 triangulates D on the
unit sphere and interpolates the three directions around the light; 6.4 uses
the areas of the triangle fans around each direction as importance weights
when the tile is bent and the directions move.

Every direction is a float64 unit vector in the tile frame (z = macro surface
normal). A :class:`DirectionSet` holds the vectors, their spherical Delaunay
triangulation (the convex hull of points on the unit sphere) and a lazily
built cube-map grid for fast lookup.

Hemisphere sets (z > 0) are triangulated together with their mirror images
(z -> -z) so that directions near the horizon are enclosed by triangles; this
*unfolded* triangulation is kept privately and everything the set returns is
folded back onto the real (upper) directions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InputError

__all__ = [
    "DOMAINS",
    "METHODS",
    "DirectionSet",
    "from_vectors",
    "hemisphere",
    "make",
    "spherical_triangle_area",
    "sphere",
]

DOMAINS = ("sphere", "hemisphere")
METHODS = ("fibonacci", "hammersley")

_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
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
# Relative slack for "query inside a triangle" and snapping of weights to 0.
_INSIDE = 1e-12
_SNAP = 1e-12
# Angle between a cube face's axis and its corners, for the lookup grid.
_CUBE_CORNER_COS = 1.0 / math.sqrt(3.0)
_CUBE_CORNER_SIN = math.sqrt(2.0 / 3.0)
# Queries (and moved-vector rows) processed per block, to bound memory.
_BLOCK = 1 << 17


# --------------------------------------------------------------------------
# The set
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class DirectionSet:
    """A set of unit directions with its spherical triangulation.

    Build one with :func:`sphere`, :func:`hemisphere`, :func:`make` or
    :func:`from_vectors`. Arrays are read-only; equal sets compare equal.

    Attributes
    ----------
    vectors : numpy.ndarray
        (N, 3) float64 unit vectors in the tile frame (z = macro normal).
    domain : str
        ``"sphere"`` or ``"hemisphere"`` (every vector has z >= 0; the
        generated sets have z > 0).
    method : str
        ``"fibonacci"``, ``"hammersley"`` or ``"custom"``.
    faces : numpy.ndarray
        (F, 3) int32 indices into ``vectors``. For a sphere: the spherical
        Delaunay triangulation, every triangle counter-clockwise seen from
        outside, F = 2N - 4. For a hemisphere: the triangles of the unfolded
        triangulation (directions plus mirror images) that have at least one
        real vertex, with mirrored vertices replaced by their real twins.
        Triangles that straddle the horizon may therefore repeat an index (a
        direction and its own mirror) or, folded up, overlap other triangles
        and lose their orientation; use :meth:`lookup` and :meth:`fan_areas`
        rather than ``faces`` for geometry near the horizon.
    """

    vectors: np.ndarray
    domain: str
    method: str
    faces: np.ndarray
    # Unfolded triangulation: (M, 3) vectors, (F', 3) int32 faces and the
    # (M,) int64 real index of each unfolded vertex. For spheres these are
    # the public arrays; left out, they are rebuilt from ``vectors``.
    _tri_vectors: np.ndarray | None = field(default=None, repr=False)
    _tri_faces: np.ndarray | None = field(default=None, repr=False)
    _fold: np.ndarray | None = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_choice(self.domain, DOMAINS, "direction domain")
        _check_choice(self.method, METHODS + ("custom",), "direction method")
        vectors = _unit_rows(self.vectors, "direction set vectors")
        if self.domain == "hemisphere" and (vectors[:, 2] < 0.0).any():
            raise InputError("hemisphere direction set vectors need z >= 0")
        faces = _index_rows(self.faces, len(vectors), "direction set faces")
        unfolded = self._unfolding(vectors, faces)
        names = ("vectors", "faces", "_tri_vectors", "_tri_faces", "_fold")
        for name, value in zip(names, (vectors, faces) + unfolded):
            object.__setattr__(self, name, _frozen(value))

    def _unfolding(self, vectors: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The given unfolded triangulation, checked, or one derived from ``vectors``."""
        if self._tri_faces is None:
            if self.domain == "sphere":
                return vectors, faces, np.arange(len(vectors))
            return _unfolded_triangulation(vectors)
        tri_vectors = _unit_rows(self._tri_vectors, "unfolded vectors")
        tri_faces = _index_rows(self._tri_faces, len(tri_vectors), "unfolded faces")
        fold = np.asarray(self._fold)
        if fold.shape != (len(tri_vectors),) or not np.issubdtype(fold.dtype, np.integer):
            raise InputError("direction set: fold must hold one integer per unfolded vector")
        if fold.min() < 0 or fold.max() >= len(vectors):
            raise InputError("direction set: fold index out of range")
        return tri_vectors, tri_faces, fold.astype(np.int64)

    def __len__(self) -> int:
        return len(self.vectors)

    def __repr__(self) -> str:
        return f"DirectionSet(n={len(self)}, domain={self.domain!r}, method={self.method!r}, faces={len(self.faces)})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DirectionSet):
            return NotImplemented
        return (
            self.domain == other.domain
            and self.method == other.method
            and np.array_equal(self.vectors, other.vectors)
            and np.array_equal(self._tri_faces, other._tri_faces)
        )

    def __hash__(self) -> int:
        return hash((self.domain, self.method, self.vectors.tobytes(), self._tri_faces.tobytes()))

    def __reduce__(self):
        # Rebuild through __init__ so arrays come back read-only; the lookup grid is rebuilt lazily.
        fields = (self.vectors, self.domain, self.method, self.faces, self._tri_vectors, self._tri_faces, self._fold)
        return (DirectionSet, fields)

    # ---- lookup ----------------------------------------------------------

    def lookup(self, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The three set directions around each query, with barycentric weights.

        The weights are the gnomonic (ray-plane) barycentric coordinates of
        the spherical triangle that contains the query: q is proportional to
        ``w0*v[i0] + w1*v[i1] + w2*v[i2]`` with ``w >= 0``, ``sum(w) == 1``.
        They are continuous across triangle edges, so a moving light gives
        smoothly varying interpolated visibility, and a query equal to a set
        direction gets weight exactly 1 on it. Weights below 1e-12 of their
        sum are snapped to 0.

        For a hemisphere set, queries with z < 0 are mirrored to z > 0 first,
        and weights on mirrored directions are added to their real twins; a
        slot freed that way keeps a valid index with weight 0.

        Parameters
        ----------
        query : array_like
            (..., 3) directions, any non-zero finite length.

        Returns
        -------
        indices : numpy.ndarray
            (..., 3) int32 indices into :attr:`vectors`.
        weights : numpy.ndarray
            (..., 3) float64, >= 0, summing to 1, sorted by decreasing weight
            (so ``indices[..., 0]`` is the dominant direction).

        Raises
        ------
        InputError
            If the query is not (..., 3), not finite or has a zero vector.
        """
        q = np.asarray(query, dtype=np.float64)
        if q.ndim == 0 or q.shape[-1] != 3:
            raise InputError(f"lookup queries must have shape (..., 3), got {q.shape}")
        lead = q.shape[:-1]
        q = _normalize(q.reshape(-1, 3), "lookup query")
        if self.domain == "hemisphere":
            q[:, 2] = np.abs(q[:, 2])
        grid = self._grid()
        indices = np.empty((len(q), 3), dtype=np.int32)
        weights = np.empty((len(q), 3), dtype=np.float64)
        for lo in range(0, len(q), _BLOCK):
            block = slice(lo, lo + _BLOCK)
            tri = _locate(grid, q[block])
            w = _weights(grid, tri, q[block])
            idx = self._fold[self._tri_faces[tri]]
            if self.domain == "hemisphere":
                _merge_twins(idx, w)
            _sort3_descending(idx, w)
            indices[block] = idx
            weights[block] = w
        return indices.reshape(lead + (3,)), weights.reshape(lead + (3,))

    def _grid(self) -> "_Grid":
        grid = self._cache.get("grid")
        if grid is None:
            grid = _build_grid(self._tri_vectors, self._tri_faces)
            self._cache["grid"] = grid
        return grid

    # ---- importance weights (6.4) -------------------------------------------

    def fan_areas(self, moved: np.ndarray | None = None) -> np.ndarray:
        """Solid angle of the triangle fan around each direction.

        Each triangle's signed spherical area is split in thirds to its
        corners. For a sphere set the fans sum to 4*pi. With ``moved`` the
        same connectivity is evaluated on displaced directions (thesis 6.4:
        per texel, the directions move with the curvature of the base
        geometry); the ratio to the unmoved fan is the importance weight. A
        triangle that folds over under the move contributes negative area
        (the thesis assumes curvatures small enough that this does not
        happen).

        For a hemisphere set the areas are computed on the unfolded
        triangulation, mirrored vertices moving with their mirrored twins,
        and each real direction gets half the summed fans of its copies
        (itself and its mirror image). The real fans therefore sum to 2*pi
        and do not depend on how the triangulation split the cocircular
        quadrilaterals that straddle the horizon.

        Parameters
        ----------
        moved : array_like, optional
            (..., N, 3) displaced directions (normalized here), vertex ``i``
            being the moved ``vectors[i]``.

        Returns
        -------
        numpy.ndarray
            (N,) float64 steradians, or (..., N) for ``moved``.

        Raises
        ------
        InputError
            If ``moved`` is not (..., N, 3), not finite or has a zero vector.
        """
        if moved is None:
            fans = self._cache.get("fans")
            if fans is None:
                fans = self._fans(self._tri_vectors[None])[0]
                self._cache["fans"] = _frozen(fans)
            return fans.copy()
        m = np.asarray(moved, dtype=np.float64)
        n = len(self)
        if m.ndim < 2 or m.shape[-2:] != (n, 3):
            raise InputError(f"moved directions must have shape (..., {n}, 3), got {m.shape}")
        lead = m.shape[:-2]
        m = _normalize(m.reshape(-1, 3), "moved direction").reshape(-1, n, 3)
        return self._fans(self._unfold(m)).reshape(lead + (n,))

    def _unfold(self, real: np.ndarray) -> np.ndarray:
        """(B, N, 3) real directions -> (B, M, 3) unfolded ones (mirrors mirrored)."""
        if self.domain == "sphere":
            return real
        out = real[:, self._fold, :]
        mirrored = np.arange(len(self._fold)) >= len(self)
        out[:, mirrored, 2] *= -1.0
        return out

    def _fans(self, tri_vectors: np.ndarray) -> np.ndarray:
        """(B, M, 3) unfolded vertex positions -> (B, N) fan areas of real vertices."""
        faces = self._tri_faces
        per_corner, starts, targets = self._fan_plan()
        rows = max(1, _BLOCK // max(1, len(faces)))
        out = np.zeros((len(tri_vectors), len(self)), dtype=np.float64)
        for lo in range(0, len(tri_vectors), rows):
            t = tri_vectors[lo:lo + rows]
            thirds = spherical_triangle_area(t[:, faces[:, 0]], t[:, faces[:, 1]], t[:, faces[:, 2]]) / 3.0
            out[lo:lo + rows, targets] = np.add.reduceat(thirds[:, per_corner], starts, axis=1)
        if self.domain == "hemisphere":
            out *= 0.5
        return out

    def _fan_plan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Face order that groups the 3F corners by real vertex, for reduceat."""
        plan = self._cache.get("fan_plan")
        if plan is None:
            corner_vertex = self._fold[self._tri_faces.T.ravel()]
            order = np.argsort(corner_vertex, kind="stable")
            per_corner = np.tile(np.arange(len(self._tri_faces)), 3)[order]
            sorted_vertex = corner_vertex[order]
            starts = np.flatnonzero(np.r_[True, sorted_vertex[1:] != sorted_vertex[:-1]])
            plan = (per_corner, starts, sorted_vertex[starts])
            self._cache["fan_plan"] = plan
        return plan


# --------------------------------------------------------------------------
# Construction
# --------------------------------------------------------------------------


def sphere(n: int, method: str = "fibonacci") -> DirectionSet:
    """A uniform set of ``n`` directions over the whole sphere (see :func:`make`)."""
    return make(n, "sphere", method)


def hemisphere(n: int, method: str = "fibonacci") -> DirectionSet:
    """A uniform set of ``n`` directions over the upper hemisphere z > 0 (see :func:`make`)."""
    return make(n, "hemisphere", method)


def make(n: int, domain: str = "sphere", method: str = "fibonacci") -> DirectionSet:
    """A deterministic, area-uniform direction set.

    ``"fibonacci"``: z_i = 1 - (2i+1)/n on the sphere, 1 - (i+0.5)/n on the
    hemisphere, azimuth i times the golden angle. ``"hammersley"``: azimuth
    2*pi*(i+0.5)/n, z from the base-2 radical inverse r(i), shifted by half a
    stratum, as 1 - 2 (r(i) + 1/(2n)) (sphere) or 1 - (r(i) + 1/(2n))
    (hemisphere). No generated direction lies on a pole or on the horizon.

    Parameters
    ----------
    n : int
        Number of directions: at least 4 for a sphere, 3 for a hemisphere.
    domain : str
        ``"sphere"`` or ``"hemisphere"``.
    method : str
        ``"fibonacci"`` or ``"hammersley"``.

    Returns
    -------
    DirectionSet

    Raises
    ------
    InputError
        For a bad ``n``, domain or method.
    """
    _check_choice(domain, DOMAINS, "direction domain")
    _check_choice(method, METHODS, "direction method")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise InputError(f"number of directions must be an integer, got {n!r}")
    least = 4 if domain == "sphere" else 3
    if n < least:
        raise InputError(f"a {domain} direction set needs at least {least} directions, got {n}")
    hemi = domain == "hemisphere"
    vectors = fibonacci_vectors(int(n), hemi) if method == "fibonacci" else _hammersley(int(n), hemi)
    return _build(vectors, domain, method)


def from_vectors(vectors, domain: str = "sphere") -> DirectionSet:
    """A direction set from any user vectors (method ``"custom"``).

    Parameters
    ----------
    vectors : array_like
        (N, 3) non-zero finite vectors; normalized here. A hemisphere set
        needs z >= 0 (z == 0 is a direction on the horizon, its own mirror).
    domain : str
        ``"sphere"`` or ``"hemisphere"``.

    Returns
    -------
    DirectionSet

    Raises
    ------
    InputError
        For fewer than 3 vectors, zero or non-finite vectors, duplicates
        (closer than 1e-7 rad), z < 0 on a hemisphere, or directions that
        leave part of the domain outside every triangle (e.g. all in one
        half of the sphere).
    """
    _check_choice(domain, DOMAINS, "direction domain")
    try:
        v = np.array(vectors, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"directions must be an (N, 3) array of numbers: {exc}") from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"directions must have shape (N, 3), got {v.shape}")
    if len(v) < 3:
        raise InputError(f"a direction set needs at least 3 directions, got {len(v)}")
    v = _normalize(v, "direction")
    if domain == "hemisphere":
        below = np.flatnonzero(v[:, 2] < 0.0)
        if len(below):
            raise InputError(
                f"hemisphere directions need z >= 0, direction {below[0]} has z = {v[below[0], 2]:.3g} "
                f"({len(below)} below the horizon)"
            )
    return _build(v, domain, "custom")


def _build(vectors: np.ndarray, domain: str, method: str) -> DirectionSet:
    if domain == "sphere":
        faces = _triangulate(vectors, np.arange(len(vectors)))
        return DirectionSet(vectors, domain, method, faces, vectors, faces, np.arange(len(vectors)))
    tri_vectors, tri_faces, fold = _unfolded_triangulation(vectors)
    has_real = (tri_faces < len(vectors)).any(axis=1)
    faces = fold[tri_faces[has_real]].astype(np.int32)
    return DirectionSet(vectors, domain, method, faces, tri_vectors, tri_faces, fold)


def _unfolded_triangulation(vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangulate upper directions with their mirror images.

    Returns (M, 3) vectors (the N real ones first, then the mirrors of those
    with z > 0), (F, 3) int32 faces and the (M,) real index of each vertex.
    """
    lifted = np.flatnonzero(vectors[:, 2] > 0.0)
    mirrors = vectors[lifted] * np.array([1.0, 1.0, -1.0])
    tri_vectors = np.concatenate([vectors, mirrors])
    fold = np.concatenate([np.arange(len(vectors)), lifted])
    return tri_vectors, _triangulate(tri_vectors, fold), fold


# --------------------------------------------------------------------------
# Point sets
# --------------------------------------------------------------------------


def _from_z_phi(z: np.ndarray, phi: np.ndarray) -> np.ndarray:
    r = np.sqrt(np.maximum((1.0 - z) * (1.0 + z), 0.0))  # (1-z)(1+z): no cancellation near the poles
    v = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def fibonacci_vectors(n: int, hemi: bool) -> np.ndarray:
    """(n,3) float64 Fibonacci-spiral unit vectors over the hemisphere (z > 0) or the sphere.

    The bare vectors, for any n >= 1 (a triangulated :class:`DirectionSet`
    needs n >= 3 on the hemisphere, n >= 4 on the sphere).
    """
    i = np.arange(n, dtype=np.float64)
    z = 1.0 - (i + 0.5) / n if hemi else 1.0 - (2.0 * i + 1.0) / n
    return _from_z_phi(z, np.mod(i * _GOLDEN_ANGLE, 2.0 * math.pi))


def table_directions(n: int, sphere: bool = False) -> np.ndarray:
    """(n,3) float64 Fibonacci directions of a BRDF/BTF table axis over the hemisphere (or sphere).

    The same vectors as :func:`hemisphere` / :func:`sphere` where those
    exist, and the bare spiral for the 1–3 directions a table may also ask for.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"number of table directions must be a whole number >= 1, got {n!r}")
    n = int(n)
    if sphere:
        return globals()["sphere"](n).vectors if n >= 4 else fibonacci_vectors(n, False)
    return hemisphere(n).vectors if n >= 3 else fibonacci_vectors(n, True)


def _radical_inverse2(i: np.ndarray) -> np.ndarray:
    """Base-2 radical inverse (van der Corput) of non-negative integers, float64 in [0, 1)."""
    i = np.asarray(i, dtype=np.uint64)
    out = np.zeros(i.shape, dtype=np.float64)
    scale = 0.5
    for bit in range(max(1, int(i.max(initial=0)).bit_length())):
        out += ((i >> np.uint64(bit)) & np.uint64(1)).astype(np.float64) * scale
        scale *= 0.5
    return out


def _hammersley(n: int, hemi: bool) -> np.ndarray:
    i = np.arange(n)
    r = _radical_inverse2(i) + 0.5 / n  # centred in its stratum: no pole points, stays < 1
    z = 1.0 - r if hemi else 1.0 - 2.0 * r
    return _from_z_phi(z, 2.0 * math.pi * (i + 0.5) / n)


# --------------------------------------------------------------------------
# Triangulation: incremental convex hull of points on the unit sphere
# --------------------------------------------------------------------------


class _Degenerate(Exception):
    """The hull cannot take point ``index``: it duplicates a vertex, or (a bug) round-off won."""

    def __init__(self, index: int):
        super().__init__(index)
        self.index = index


def _triangulate(points: np.ndarray, fold: np.ndarray) -> np.ndarray:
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
    angle = _angle(points[i], points[j])
    ri, rj = sorted((int(fold[i]), int(fold[j])))
    if ri == rj:
        raise InputError(
            f"direction {ri} is {angle / 2:.2g} rad above the horizon, too close to its mirror image; "
            f"put it on the horizon (z = 0) or higher"
        )
    raise InputError(f"directions {ri} and {rj} coincide ({angle:.2g} rad apart); remove duplicates")


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(2.0 * np.arcsin(min(1.0, np.linalg.norm(a - b) / 2.0)))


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


# --------------------------------------------------------------------------
# Lookup: cube-map grid of candidate triangles
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class _Grid:
    """Candidate triangles per cube-map cell.

    ``edge`` (F, 3, 3): rows b x c, c x a, a x b of each triangle (a, b, c)
    (computed from differences for accuracy): q . edge[k] is the k-th
    unnormalized barycentric coordinate. ``pivot`` (F, 3, 3): rows b, c, a,
    a vertex on each edge plane. ``start``/``tris``: CSR lists of triangles
    per cell, best candidate first.
    """

    res: int
    edge: np.ndarray
    pivot: np.ndarray
    start: np.ndarray
    tris: np.ndarray


def _edge_normals(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    # b x c == (b - c) x c, and the difference form loses no digits for small triangles.
    return np.stack([np.cross(b - c, c), np.cross(c - a, a), np.cross(a - b, b)], axis=1)


def _cube_cells(q: np.ndarray, res: int) -> np.ndarray:
    """Cube-map cell of each unit direction: face (2*axis + negative) * res^2 + row * res + column."""
    axis = np.argmax(np.abs(q), axis=1)
    major = np.take_along_axis(q, axis[:, None], axis=1)[:, 0]
    depth = np.abs(major)
    u = np.take_along_axis(q, ((axis + 1) % 3)[:, None], axis=1)[:, 0] / depth
    v = np.take_along_axis(q, ((axis + 2) % 3)[:, None], axis=1)[:, 0] / depth
    iu = np.clip(((u + 1.0) * (0.5 * res)).astype(np.int64), 0, res - 1)
    iv = np.clip(((v + 1.0) * (0.5 * res)).astype(np.int64), 0, res - 1)
    face = 2 * axis + (major < 0)
    return (face * res + iu) * res + iv


def _cap_range(ce: np.ndarray, cs: np.ndarray, sin_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range of x_s / x_e over a cap (centre components ce, cs; ce > sin_r).

    The plane x . (s - k e) = 0 meets the cap iff its angle to the centre is
    at most r, a quadratic in k whose roots bound the gnomonic coordinate.
    """
    root = sin_r * np.sqrt(np.maximum(ce * ce + cs * cs - sin_r * sin_r, 0.0))
    denom = ce * ce - sin_r * sin_r
    return (cs * ce - root) / denom, (cs * ce + root) / denom


def _cell_span(lo: np.ndarray, hi: np.ndarray, res: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.clip(np.floor((lo + 1.0) * (0.5 * res)), 0, res - 1).astype(np.int64)
    hi = np.clip(np.floor((hi + 1.0) * (0.5 * res)), 0, res - 1).astype(np.int64)
    return lo, hi


def _build_grid(vertices: np.ndarray, faces: np.ndarray) -> _Grid:
    """Bin every triangle into the cube-map cells its circumcap overlaps.

    The cap {x : n . x >= n . a} above a triangle's plane contains the
    spherical triangle, and its gnomonic bounding box on each cube face is
    exact (:func:`_cap_range`), so the candidate lists are conservative.
    """
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    cos_r = np.clip(np.einsum("ij,ij->i", normal, a), 0.0, 1.0)
    sin_r = np.minimum(np.sqrt((1.0 - cos_r) * (1.0 + cos_r)) + 1e-9, 1.0)  # margin for round-off
    res = max(1, int(math.ceil(math.sqrt(len(faces) / 3.0))))  # about two cells per triangle
    pair_tri, pair_cell = [], []
    for axis in range(3):
        for negative in (0, 1):
            ce = normal[:, axis] * (-1.0 if negative else 1.0)
            cs, ct = normal[:, (axis + 1) % 3], normal[:, (axis + 2) % 3]
            tri, cells = _face_cells(ce, cs, ct, cos_r, sin_r, res)
            pair_tri.append(tri)
            pair_cell.append(cells + (2 * axis + negative) * res * res)
    pair_tri = np.concatenate(pair_tri)
    pair_cell = np.concatenate(pair_cell)
    # Within a cell, try the triangle whose centroid is nearest the cell centre first.
    centroid = a + b + c
    centroid /= np.linalg.norm(centroid, axis=1, keepdims=True)
    closeness = np.einsum("ij,ij->i", centroid[pair_tri], _cell_centres(res)[pair_cell])
    order = np.lexsort((-closeness, pair_cell))
    start = np.searchsorted(pair_cell[order], np.arange(6 * res * res + 1))
    pivot = np.stack([b, c, a], axis=1)
    return _Grid(res, _edge_normals(a, b, c), pivot, start, pair_tri[order])


def _face_cells(ce, cs, ct, cos_r, sin_r, res: int) -> tuple[np.ndarray, np.ndarray]:
    """(triangle, cell) pairs on one cube face, cells numbered row * res + column.

    ce, cs, ct: cap centre along the face axis and the face's u, v axes.
    """
    ahead = ce > sin_r + 1e-12
    # A cap over this face's horizon plane has no bounded gnomonic box; if it
    # comes within the face's 54.7 degree corner angle, take the whole face.
    reach = cos_r * _CUBE_CORNER_COS - sin_r * _CUBE_CORNER_SIN - 1e-9
    straddles = ~ahead & (ce >= reach)
    lo_u, hi_u = np.full(len(ce), -1.0), np.full(len(ce), 1.0)
    lo_v, hi_v = lo_u.copy(), hi_u.copy()
    lo_u[ahead], hi_u[ahead] = _cap_range(ce[ahead], cs[ahead], sin_r[ahead])
    lo_v[ahead], hi_v[ahead] = _cap_range(ce[ahead], ct[ahead], sin_r[ahead])
    keep = (ahead | straddles) & (lo_u <= 1.0) & (hi_u >= -1.0) & (lo_v <= 1.0) & (hi_v >= -1.0)
    tri = np.flatnonzero(keep)
    u0, u1 = _cell_span(lo_u[tri] - 1e-9, hi_u[tri] + 1e-9, res)
    v0, v1 = _cell_span(lo_v[tri] - 1e-9, hi_v[tri] + 1e-9, res)
    width = v1 - v0 + 1
    count = (u1 - u0 + 1) * width
    owner = np.repeat(np.arange(len(tri)), count)
    local = np.arange(owner.size) - np.repeat(np.cumsum(count) - count, count)
    cells = (u0[owner] + local // width[owner]) * res + v0[owner] + local % width[owner]
    return tri[owner], cells


def _cell_centres(res: int) -> np.ndarray:
    """(6 res^2, 3) unit direction through the centre of every cell, in :func:`_cube_cells` order."""
    g = -1.0 + (2.0 * np.arange(res) + 1.0) / res
    u, v = np.meshgrid(g, g, indexing="ij")
    out = []
    for axis in range(3):
        for negative in (0, 1):
            d = np.empty((res * res, 3))
            d[:, axis] = -1.0 if negative else 1.0
            d[:, (axis + 1) % 3] = u.ravel()
            d[:, (axis + 2) % 3] = v.ravel()
            out.append(d)
    out = np.concatenate(out)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _inside(edge: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Whether each q (m, 3) lies in its triangle, given the triangles' ``edge`` (m, 3, 3)."""
    w = np.einsum("mij,mj->mi", edge, q)
    w0, w1, w2 = w[:, 0], w[:, 1], w[:, 2]
    total = w0 + w1 + w2
    return (total > 0.0) & (np.minimum(np.minimum(w0, w1), w2) >= -_INSIDE * total)


def _locate(grid: _Grid, q: np.ndarray) -> np.ndarray:
    """Index of a triangle containing each unit query (m, 3) -> (m,) int64.

    Tries the cell's candidates in order, each round vectorized over the
    queries still unresolved; whatever round-off leaves unresolved falls
    back to a test against every triangle.
    """
    cell = _cube_cells(q, grid.res)
    first = grid.start[cell]
    count = grid.start[cell + 1] - first
    found = np.full(len(q), -1, dtype=np.int64)
    active = np.arange(len(q))
    rank = 0
    while len(active):
        active = active[count[active] > rank]
        candidate = grid.tris[first[active] + rank]
        ok = _inside(grid.edge[candidate], q[active])
        found[active[ok]] = candidate[ok]
        active = active[~ok]
        rank += 1
    lost = np.flatnonzero(found < 0)
    if len(lost):
        found[lost] = _locate_brute_force(grid.edge, q[lost])
    return found


def _locate_brute_force(edge: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The triangle in which each query lies deepest (largest smallest barycentric)."""
    out = np.empty(len(q), dtype=np.int64)
    rows = max(1, (1 << 20) // len(edge))
    for lo in range(0, len(q), rows):
        w = np.einsum("fij,mj->mfi", edge, q[lo:lo + rows])
        total = w.sum(axis=2)
        depth = np.where(total > 0.0, w.min(axis=2) / np.where(total > 0.0, total, 1.0), -np.inf)
        out[lo:lo + rows] = np.argmax(depth, axis=1)
    return out


def _weights(grid: _Grid, tri: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Normalized barycentrics (m, 3) of q in triangles ``tri``.

    Each coordinate is taken relative to a vertex its edge plane passes
    through, (q - b) . (b x c), so it is exactly 0 when q is that vertex
    however small the triangle.
    """
    w = np.einsum("mij,mij->mi", grid.edge[tri], q[:, None, :] - grid.pivot[tri])
    w[w < _SNAP * (w[:, 0] + w[:, 1] + w[:, 2])[:, None]] = 0.0
    return w / (w[:, 0] + w[:, 1] + w[:, 2])[:, None]


def _merge_twins(idx: np.ndarray, w: np.ndarray) -> None:
    """Add weights of repeated indices (a direction and its mirror) into one slot, in place."""
    for i, j in ((0, 1), (0, 2), (1, 2)):
        same = idx[:, i] == idx[:, j]
        w[same, i] += w[same, j]
        w[same, j] = 0.0


def _sort3_descending(idx: np.ndarray, w: np.ndarray) -> None:
    """Sort each row of 3 by decreasing weight, in place (a 3-element sorting network)."""
    for i, j in ((0, 1), (1, 2), (0, 1)):
        swap = w[:, j] > w[:, i]
        wi, wj = w[:, i].copy(), w[:, j].copy()
        w[:, i], w[:, j] = np.where(swap, wj, wi), np.where(swap, wi, wj)
        ii, ij = idx[:, i].copy(), idx[:, j].copy()
        idx[:, i], idx[:, j] = np.where(swap, ij, ii), np.where(swap, ii, ij)


# --------------------------------------------------------------------------
# Spherical geometry and array checks
# --------------------------------------------------------------------------


def spherical_triangle_area(a, b, c) -> np.ndarray:
    """Signed solid angle of spherical triangles (Van Oosterom & Strackee 1983).

    tan(E/2) = det(a, b, c) / (1 + a.b + b.c + c.a), evaluated with atan2 so
    triangles up to a hemisphere and beyond keep their sign and size. The
    determinant is taken as a . ((b - a) x (c - a)) so tiny triangles keep
    full relative precision.

    Parameters
    ----------
    a, b, c : array_like
        (..., 3) unit vectors (not normalized here), broadcast together.

    Returns
    -------
    numpy.ndarray
        (...) float64 steradians, in (-2*pi, 2*pi]: positive when a, b, c
        run counter-clockwise seen from outside the sphere, negative when
        clockwise. Take ``abs`` for the unsigned area.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    det = np.sum(a * np.cross(b - a, c - a), axis=-1)
    denom = 1.0 + np.sum(a * b, axis=-1) + np.sum(b * c, axis=-1) + np.sum(c * a, axis=-1)
    return 2.0 * np.arctan2(det, denom)


def _normalize(v: np.ndarray, what: str) -> np.ndarray:
    """(m, 3) -> unit rows (a new array); InputError for zero or non-finite rows."""
    v = np.asarray(v, dtype=np.float64)
    length = np.sqrt(np.einsum("...i,...i->...", v, v))[..., None]
    bad = ~np.isfinite(length[..., 0]) | (length[..., 0] == 0.0)
    if bad.any():
        k = int(np.flatnonzero(bad.ravel())[0])
        raise InputError(f"{what} {k} is zero or not finite ({int(bad.sum())} such vectors)")
    return v / length


def _check_choice(value, choices: tuple, what: str) -> None:
    if value not in choices:
        raise InputError(f"unknown {what} {value!r}; use one of {', '.join(choices)}")


def _unit_rows(v, what: str) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"{what} must have shape (N, 3), got {v.shape}")
    if not np.all(np.abs(np.linalg.norm(v, axis=1) - 1.0) < 1e-9):
        raise InputError(f"{what} must be finite unit vectors")
    return v


def _index_rows(f, n: int, what: str) -> np.ndarray:
    f = np.asarray(f)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise InputError(f"{what} must be an (F, 3) integer array, got {f.dtype} {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= n):
        raise InputError(f"{what} index out of range [0, {n})")
    return f.astype(np.int32)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a

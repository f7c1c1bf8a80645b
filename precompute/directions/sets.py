"""Direction sets: uniform point sets on the sphere and the :class:`DirectionSet` (thesis 6.2.1, 6.3, 6.4).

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
from .checks import check_choice, frozen, index_rows, unit_rows
from .hull import triangulate, unfolded_triangulation
from .lookup import Grid, barycentric_weights, build_grid, locate, merge_twins, sort3_descending
from .spherical import normalized, spherical_triangle_area

DOMAINS = ("sphere", "hemisphere")
METHODS = ("fibonacci", "hammersley")

_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
# Queries (and moved-vector rows) processed per block, to bound memory.
_BLOCK = 1 << 17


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
        check_choice(self.domain, DOMAINS, "direction domain")
        check_choice(self.method, METHODS + ("custom",), "direction method")
        vectors = unit_rows(self.vectors, "direction set vectors")
        if self.domain == "hemisphere" and (vectors[:, 2] < 0.0).any():
            raise InputError("hemisphere direction set vectors need z >= 0")
        faces = index_rows(self.faces, len(vectors), "direction set faces")
        unfolded = self._unfolding(vectors, faces)
        names = ("vectors", "faces", "_tri_vectors", "_tri_faces", "_fold")
        for name, value in zip(names, (vectors, faces) + unfolded):
            object.__setattr__(self, name, frozen(value))

    def _unfolding(self, vectors: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The given unfolded triangulation, checked, or one derived from ``vectors``."""
        if self._tri_faces is None:
            if self.domain == "sphere":
                return vectors, faces, np.arange(len(vectors))
            return unfolded_triangulation(vectors)
        tri_vectors = unit_rows(self._tri_vectors, "unfolded vectors")
        tri_faces = index_rows(self._tri_faces, len(tri_vectors), "unfolded faces")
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
        q = normalized(q.reshape(-1, 3), "lookup query")
        if self.domain == "hemisphere":
            q[:, 2] = np.abs(q[:, 2])
        grid = self._grid()
        indices = np.empty((len(q), 3), dtype=np.int32)
        weights = np.empty((len(q), 3), dtype=np.float64)
        for lo in range(0, len(q), _BLOCK):
            block = slice(lo, lo + _BLOCK)
            tri = locate(grid, q[block])
            w = barycentric_weights(grid, tri, q[block])
            idx = self._fold[self._tri_faces[tri]]
            if self.domain == "hemisphere":
                merge_twins(idx, w)
            sort3_descending(idx, w)
            indices[block] = idx
            weights[block] = w
        return indices.reshape(lead + (3,)), weights.reshape(lead + (3,))

    def _grid(self) -> "Grid":
        grid = self._cache.get("grid")
        if grid is None:
            grid = build_grid(self._tri_vectors, self._tri_faces)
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
                self._cache["fans"] = frozen(fans)
            return fans.copy()
        m = np.asarray(moved, dtype=np.float64)
        n = len(self)
        if m.ndim < 2 or m.shape[-2:] != (n, 3):
            raise InputError(f"moved directions must have shape (..., {n}, 3), got {m.shape}")
        lead = m.shape[:-2]
        m = normalized(m.reshape(-1, 3), "moved direction").reshape(-1, n, 3)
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
    check_choice(domain, DOMAINS, "direction domain")
    check_choice(method, METHODS, "direction method")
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
        Triangulated, with ``method="custom"``.

    Raises
    ------
    InputError
        For fewer than 3 vectors, zero or non-finite vectors, duplicates
        (closer than 1e-7 rad), z < 0 on a hemisphere, or directions that
        leave part of the domain outside every triangle (e.g. all in one
        half of the sphere).
    """
    check_choice(domain, DOMAINS, "direction domain")
    try:
        v = np.array(vectors, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"directions must be an (N, 3) array of numbers: {exc}") from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"directions must have shape (N, 3), got {v.shape}")
    if len(v) < 3:
        raise InputError(f"a direction set needs at least 3 directions, got {len(v)}")
    v = normalized(v, "direction")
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
        faces = triangulate(vectors, np.arange(len(vectors)))
        return DirectionSet(vectors, domain, method, faces, vectors, faces, np.arange(len(vectors)))
    tri_vectors, tri_faces, fold = unfolded_triangulation(vectors)
    has_real = (tri_faces < len(vectors)).any(axis=1)
    faces = fold[tri_faces[has_real]].astype(np.int32)
    return DirectionSet(vectors, domain, method, faces, tri_vectors, tri_faces, fold)


def as_vectors(directions) -> tuple[np.ndarray, "DirectionSet | None"]:
    """Directions given as a :class:`DirectionSet` or as plain vectors, as unit vectors.

    Parameters
    ----------
    directions : DirectionSet or array_like
        A set, or (N, 3) (or one (3,)) non-zero finite vectors.

    Returns
    -------
    vectors : numpy.ndarray
        (N, 3) float64 unit vectors.
    direction_set : DirectionSet or None
        The set they came from, when one was given.

    Raises
    ------
    InputError
        For a wrong shape, no direction, or a zero or non-finite vector.
    """
    dset = directions if hasattr(directions, "vectors") else None
    d = np.asarray(dset.vectors if dset is not None else directions, dtype=np.float64)
    if d.ndim == 1 and d.shape == (3,):
        d = d[None]
    if d.ndim != 2 or d.shape[1] != 3:
        raise InputError(f"directions must be an (N,3) array, got shape {d.shape}")
    if len(d) < 1:
        raise InputError("need at least one direction")
    norm = np.linalg.norm(d, axis=1)
    if not np.all(np.isfinite(norm)) or np.any(norm < 1e-12):
        raise InputError("directions must be finite, non-zero vectors")
    return d / norm[:, None], dset


def _from_z_phi(z: np.ndarray, phi: np.ndarray) -> np.ndarray:
    r = np.sqrt(np.maximum((1.0 - z) * (1.0 + z), 0.0))  # (1-z)(1+z): no cancellation near the poles
    v = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def fibonacci_vectors(n: int, hemi: bool) -> np.ndarray:
    """Fibonacci-spiral unit vectors over the hemisphere (z > 0) or the sphere.

    The bare vectors, for any n >= 1 (a triangulated :class:`DirectionSet`
    needs n >= 3 on the hemisphere, n >= 4 on the sphere); the one copy of
    the spiral (direction sets, shadow-region centres, table axes).

    Parameters
    ----------
    n : int
        Number of vectors (>= 1).
    hemi : bool
        Upper hemisphere (z_i = 1 - (i+0.5)/n) instead of the sphere (z_i = 1 - (2i+1)/n).

    Returns
    -------
    numpy.ndarray
        (n, 3) float64 unit vectors, azimuth i times the golden angle.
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

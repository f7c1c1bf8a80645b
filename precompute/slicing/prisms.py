"""Prisms of a volumetric texture over a triangle mesh (thesis 10.2).

Each mesh triangle, extruded along its three vertex normals by the
per-vertex thickness, spans a prism.  Corner ``k`` of the lower triangle
(the mesh triangle) is joined to corner ``k`` of the upper triangle by the
*normal edge* ``k``; the triangle's own edges are the *lower edges*, their
copies at the top the *upper edges* (Fig. 10.2b).  Volume texture
coordinates run (u, v) along the surface and w from 0 at the base to 1 at
the top.

Prisms whose normals cross within the thickness fold over themselves; they
are found by :func:`folded` and can be repaired by :func:`safe_thickness`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError

__all__ = ["Prisms", "folded", "safe_thickness", "FOLD_SAMPLES"]

#: Heights (fractions of the thickness) at which a prism's cross-section is checked for folding.
FOLD_SAMPLES = np.linspace(0.0, 1.0, 9)[1:]


def _as_corners(a, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (3, 3):
        raise InputError(f"prisms: {name} must have shape (P, 3, 3), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"prisms: {name} holds NaN or infinite values")
    return arr


@dataclass(frozen=True)
class Prisms:
    """P prisms: lower and upper triangles with their volume texture coordinates.

    Attributes
    ----------
    base, top : ndarray, shape (P, 3, 3), float64
        Corners of the lower and upper triangle; corner ``k`` of ``base`` and
        of ``top`` are the ends of normal edge ``k``.
    base_uvw, top_uvw : ndarray, shape (P, 3, 3), float64
        Volume texture coordinates (u, v, w) of those corners.
    """

    base: np.ndarray
    top: np.ndarray
    base_uvw: np.ndarray
    top_uvw: np.ndarray

    def __post_init__(self):
        shapes = {name: _as_corners(getattr(self, name), name).shape
                  for name in ("base", "top", "base_uvw", "top_uvw")}
        if len(set(shapes.values())) != 1:
            raise InputError(f"prisms: base, top and their uvw must have one shape, got {sorted(set(shapes.values()))}")
        for name in ("base", "top", "base_uvw", "top_uvw"):
            object.__setattr__(self, name, _as_corners(getattr(self, name), name))

    def __len__(self) -> int:
        return int(self.base.shape[0])

    @property
    def corners(self) -> np.ndarray:
        """All six corners, lower then upper, shape (P, 6, 3)."""
        return np.concatenate([self.base, self.top], axis=1)

    def bounding_spheres(self) -> tuple:
        """Centre (P, 3) and radius (P,) of a sphere around each prism (centroid of its six corners)."""
        corners = self.corners
        centre = corners.mean(axis=1)
        radius = np.linalg.norm(corners - centre[:, None, :], axis=2).max(axis=1)
        return centre, radius

    @classmethod
    def from_mesh(cls, vertices, faces, normals, thickness, uvs=None, *, tiling=(1.0, 1.0)) -> "Prisms":
        """Extrude every triangle of a mesh along its vertex normals.

        Parameters
        ----------
        vertices : array_like, shape (V, 3), float
        faces : array_like, shape (F, 3), int
            Triangles, counter-clockwise seen from the side the normals point to.
        normals : array_like, shape (V, 3), float
            Vertex normals (normalised here; a zero normal is an error).
        thickness : float or array_like, shape (V,)
            Length of each normal edge, in the mesh's units (> 0).
        uvs : array_like, shape (V, 2) or (F, 3, 2), optional
            Surface texture coordinates, per vertex or per face corner; (u, v)
            of the volume are these times ``tiling``.  Without them the
            volume's u, v are the vertices' x, y.
        tiling : (float, float)
            Repetitions of the volume per unit of UV.

        Returns
        -------
        Prisms
            One prism per face, in face order.
        """
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
        n = np.asarray(normals, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
            raise InputError(f"prisms: vertices must have shape (V, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or not np.issubdtype(f.dtype, np.integer):
            raise InputError(f"prisms: faces must be a non-empty integer array of shape (F, 3), got {f.shape}")
        if f.min() < 0 or f.max() >= len(v):
            raise InputError(f"prisms: a face refers to a vertex outside 0..{len(v) - 1}")
        if n.shape != v.shape:
            raise InputError(f"prisms: normals must have the vertices' shape {v.shape}, got {n.shape}")
        length = np.linalg.norm(n, axis=1)
        if not np.isfinite(n).all() or (length < 1e-12).any():
            raise InputError("prisms: every vertex needs a finite, non-zero normal")
        t = np.broadcast_to(np.asarray(thickness, dtype=np.float64), (len(v),))
        if not np.isfinite(t).all() or (t <= 0).any():
            raise InputError("prisms: thickness must be positive and finite at every vertex")
        offset = n / length[:, None] * t[:, None]
        base, top = v[f], (v + offset)[f]
        if uvs is None:
            uv = v[f][..., :2]
        else:
            uv = np.asarray(uvs, dtype=np.float64)
            if uv.shape == (len(v), 2):
                uv = uv[f]
            elif uv.shape != (len(f), 3, 2):
                raise InputError(f"prisms: uvs must have shape (V, 2) or (F, 3, 2), got {uv.shape}")
        uv = uv * np.asarray(tiling, dtype=np.float64)
        zeros, ones = np.zeros(uv.shape[:2] + (1,)), np.ones(uv.shape[:2] + (1,))
        return cls(base, top, np.concatenate([uv, zeros], axis=2), np.concatenate([uv, ones], axis=2))


def _section_normals(base: np.ndarray, top: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Area normals of the cross-sections at heights ``h`` (H,): shape (H, P, 3)."""
    tri = base[None] + h[:, None, None, None] * (top - base)[None]
    return np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])


def folded(prisms: Prisms) -> np.ndarray:
    """Which prisms are degenerate or fold over themselves.

    A prism is *folded* when its cross-section at some height between base
    and top turns over (its area normal points against the base's): the
    normal edges cross within the thickness.  A base of zero area counts as
    degenerate.

    Parameters
    ----------
    prisms : Prisms

    Returns
    -------
    ndarray, shape (P,), bool
    """
    base_n = np.cross(prisms.base[:, 1] - prisms.base[:, 0], prisms.base[:, 2] - prisms.base[:, 0])
    area2 = np.einsum("pi,pi->p", base_n, base_n)
    sections = _section_normals(prisms.base, prisms.top, FOLD_SAMPLES)
    turned = (np.einsum("hpi,pi->hp", sections, base_n) <= 0).any(axis=0)
    scale = np.abs(prisms.base).max() + np.abs(prisms.top).max() + 1e-300
    return turned | (area2 <= (1e-12 * scale ** 2) ** 2)


def safe_thickness(vertices, faces, normals, thickness, margin: float = 0.9) -> np.ndarray:
    """Per-vertex thickness clamped so that no prism folds.

    For each face the largest fraction s of its corners' thicknesses at which
    the cross-section still faces the base's way is found (the first root in
    (0, 1] of the quadratic ⟨n(s), n(0)⟩ = 0); each vertex keeps
    ``margin · min(s)`` over its faces.

    Parameters
    ----------
    vertices, faces, normals, thickness
        As for :meth:`Prisms.from_mesh`.
    margin : float
        Fraction of the folding limit kept (0 < margin ≤ 1).

    Returns
    -------
    ndarray, shape (V,), float64
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    n = np.asarray(normals, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    t = np.broadcast_to(np.asarray(thickness, dtype=np.float64), (len(v),)).copy()
    p, d = v[f], (n * t[:, None])[f]                     # (F,3,3): corners and their extrusion vectors
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    g1, g2 = d[:, 1] - d[:, 0], d[:, 2] - d[:, 0]
    n0 = np.cross(e1, e2)
    # n(s) = e1×e2 + s (e1×g2 + g1×e2) + s² g1×g2; its component along n0 is a + b s + c s².
    a = np.einsum("fi,fi->f", n0, n0)
    b = np.einsum("fi,fi->f", np.cross(e1, g2) + np.cross(g1, e2), n0)
    c = np.einsum("fi,fi->f", np.cross(g1, g2), n0)
    s = np.ones(len(f))
    roots = np.full((len(f), 2), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b - 4 * a * c
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        quad = np.abs(c) > 1e-300
        roots[:, 0] = np.where(quad, (-b - sq) / (2 * c), -a / b)
        roots[:, 1] = np.where(quad, (-b + sq) / (2 * c), np.inf)
    roots[~np.isfinite(roots) | (roots <= 0)] = np.inf
    s = np.minimum(s, roots.min(axis=1) * margin)
    per_vertex = np.ones(len(v))
    np.minimum.at(per_vertex, f.ravel(), np.repeat(s, 3))
    return t * per_vertex

"""The test surfaces of the thesis's Table 10.1, as numpy meshes: a distorted torus and a hilly terrain.

Each function returns ``(vertices (V,3), faces (F,3), normals (V,3), uvs (V,2), thickness)``, float64 / int64,
ready for :meth:`precompute.slicing.Prisms.from_mesh`.
"""

from __future__ import annotations

import numpy as np

from ..core.vectors import face_cross

__all__ = ["SCENES", "torus", "terrain"]


def _grid_faces(nu: int, nv: int, wrap_u: bool, wrap_v: bool) -> np.ndarray:
    cu, cv = (nu if wrap_u else nu - 1), (nv if wrap_v else nv - 1)
    i, j = np.meshgrid(np.arange(cu), np.arange(cv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    return np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    n = np.zeros_like(v)
    fn = face_cross(v, f)  # area-weighted
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def torus() -> tuple:
    """A distorted torus of 576 triangles (24 × 12 quads), as in Fig. 10.11."""
    nu, nv = 24, 12
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False), np.linspace(0, 2 * np.pi, nv, endpoint=False),
                       indexing="ij")
    r = 0.35 * (1 + 0.25 * np.sin(3 * u))
    x, y, z = (1 + r * np.cos(v)) * np.cos(u), (1 + r * np.cos(v)) * np.sin(u), r * np.sin(v) * (1 + 0.3 * np.cos(2 * u))
    verts = np.stack([x, y, z], -1).reshape(-1, 3)
    faces = _grid_faces(nu, nv, True, True)
    uv = np.stack([u / (2 * np.pi) * 6, v / (2 * np.pi) * 2], -1).reshape(-1, 2)
    return verts, faces, _vertex_normals(verts, faces), uv, 0.08


def terrain() -> tuple:
    """A hilly terrain of 3 200 triangles (41 × 41 vertices), as in Fig. 10.15."""
    n = 41
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n), indexing="ij")
    z = 0.15 * np.sin(3 * x) * np.cos(2.5 * y) + 0.08 * np.sin(7 * x + 2 * y)
    verts = np.stack([x, y, z], -1).reshape(-1, 3)
    faces = _grid_faces(n, n, False, False)
    return verts, faces, _vertex_normals(verts, faces), np.stack([x, y], -1).reshape(-1, 2) * 4, 0.06


SCENES = {"torus": torus, "terrain": terrain}

"""Small vector helpers shared by every mesh-handling module (one copy each).

Face normals and areas of triangle meshes appear in the surface
discretizations, visibility, the gonioreflectometer and the path tracer;
they live here so that all of them agree to the last bit.
"""

from __future__ import annotations

import numpy as np


def face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,3) float64 un-normalised face normals ``(b − a) × (c − a)``; length = 2 · area.

    Parameters
    ----------
    vertices : (V,3) array_like
        Vertex positions.
    faces : (F,3) array_like of int
        Triangle corner indices, counter-clockwise seen from the front.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) float64 triangle areas."""
    return 0.5 * np.linalg.norm(face_cross(vertices, faces), axis=1)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,3) float64 unit face normals; a degenerate triangle gets the zero vector."""
    fn = face_cross(vertices, faces)
    length = np.linalg.norm(fn, axis=1, keepdims=True)
    return fn / np.where(length > 0, length, 1.0)


def normalized_or(vectors: np.ndarray, fallback: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Rows of ``vectors`` scaled to unit length; rows shorter than ``eps`` take ``fallback``.

    Parameters
    ----------
    vectors, fallback : (N,3) array_like
        The vectors and what replaces the ones that (nearly) vanish, e.g.
        interpolated normals that cancel at a fold and the face normal.
    """
    v = np.asarray(vectors, dtype=np.float64)
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(length > eps, v / np.maximum(length, 1e-300), fallback)


def unit_rows(vectors: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Vectors along the last axis scaled to unit length; (near) zero ones stay (near) zero.

    Parameters
    ----------
    vectors : (..., 3) array_like of float
    eps : float
        Lengths below it divide by ``eps`` instead, so a vanishing vector
        gives no NaN.

    Returns
    -------
    (..., 3) float64
    """
    v = np.asarray(vectors, dtype=np.float64)
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), eps)

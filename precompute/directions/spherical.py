"""Spherical geometry of unit direction vectors: triangle areas, normalization, angles."""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError

__all__ = ["chord_angle", "normalized", "spherical_triangle_area"]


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


def normalized(v: np.ndarray, what: str) -> np.ndarray:
    """Unit rows of non-zero, finite vectors.

    Parameters
    ----------
    v : array_like
        (..., 3) vectors.
    what : str
        What the vectors are, for the error message.

    Returns
    -------
    numpy.ndarray
        (..., 3) float64 unit vectors (a new array).

    Raises
    ------
    InputError
        For a zero or non-finite vector.
    """
    v = np.asarray(v, dtype=np.float64)
    length = np.sqrt(np.einsum("...i,...i->...", v, v))[..., None]
    bad = ~np.isfinite(length[..., 0]) | (length[..., 0] == 0.0)
    if bad.any():
        k = int(np.flatnonzero(bad.ravel())[0])
        raise InputError(f"{what} {k} is zero or not finite ({int(bad.sum())} such vectors)")
    return v / length


def chord_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle in radians between two unit vectors, from their chord (exact for tiny angles).

    Parameters
    ----------
    a, b : numpy.ndarray
        (3,) float64 unit vectors.

    Returns
    -------
    float
    """
    return float(2.0 * np.arcsin(min(1.0, np.linalg.norm(a - b) / 2.0)))

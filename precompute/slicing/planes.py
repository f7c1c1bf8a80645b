"""The stack of slicing planes for a view (thesis 10.2): orthogonal to the view, back to front.

Planes are spaced evenly between the farthest and the nearest point of the
prisms' bounding spheres along the view axis, so the whole volume is
covered whatever the mesh.  For a perspective camera the planes are
orthogonal to the camera's viewing axis (the usual choice of view-aligned
slicing; the thesis does not distinguish).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from .prisms import Prisms

__all__ = ["PlaneStack", "view_planes", "MAX_PLANES"]

#: Upper bound on the planes of one stack (the thesis uses up to 1 000).
MAX_PLANES = 16384


@dataclass(frozen=True)
class PlaneStack:
    """N parallel planes ⟨normal, x⟩ = offsets[i], ordered back to front.

    Attributes
    ----------
    normal : ndarray, shape (3,), float64
        Unit normal pointing toward the viewer.
    offsets : ndarray, shape (N,), float64
        Increasing: the first plane is the farthest from the viewer.
    """

    normal: np.ndarray
    offsets: np.ndarray

    @property
    def spacing(self) -> float:
        """Distance between neighbouring planes (0 for a single plane)."""
        return float(self.offsets[1] - self.offsets[0]) if len(self.offsets) > 1 else 0.0


def view_planes(prisms: Prisms, view_direction, count: int) -> PlaneStack:
    """Planes orthogonal to ``view_direction`` covering every prism, back to front.

    Parameters
    ----------
    prisms : Prisms
    view_direction : array_like, shape (3,)
        Direction the camera looks along (from the eye into the scene).
    count : int
        Number of planes (1 … :data:`MAX_PLANES`).

    Returns
    -------
    PlaneStack
        Plane ``i`` sits at the centre of the i-th of ``count`` equal slabs of
        the depth range, so no plane grazes the outermost sphere points.
    """
    if not (isinstance(count, (int, np.integer)) and 1 <= count <= MAX_PLANES):
        raise InputError(f"planes: the number of planes must be 1..{MAX_PLANES}, got {count!r}")
    if len(prisms) == 0:
        raise InputError("planes: there are no prisms to slice")
    d = np.asarray(view_direction, dtype=np.float64).reshape(3)
    length = float(np.linalg.norm(d))
    if not np.isfinite(length) or length < 1e-12:
        raise InputError("planes: the view direction must be a finite, non-zero vector")
    normal = -d / length
    centre, radius = prisms.bounding_spheres()
    depth = centre @ normal
    near, far = float((depth + radius).max()), float((depth - radius).min())
    step = (near - far) / count
    return PlaneStack(normal=normal, offsets=far + (np.arange(count) + 0.5) * step)

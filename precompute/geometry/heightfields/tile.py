"""The heightfield tile record, its checks and the project-wide texel convention.

``height`` has shape ``(H, W)``; texel ``(i, j)`` sits at
``x = (j + 0.5) / W * X``, ``y = (i + 0.5) / H * Y`` (:func:`texel_centres`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.errors import InputError
from ...core.limits import MAX_COORDINATE, MAX_MATERIALS, MIN_EXTENT
from ...core.schema import Rule, coerce

__all__ = ["HeightfieldTile", "validate_extent", "validate_height", "check_resolution", "texel_centres"]

_EXTENT_RULE = Rule("number2", lo=MIN_EXTENT, hi=MAX_COORDINATE)
_RESOLUTION_RULE = Rule("integer2", lo=2)


def validate_extent(extent, *, what: str = "heightfield") -> tuple:
    """``(X, Y)`` as floats, both in ``MIN_EXTENT .. MAX_COORDINATE`` (:mod:`precompute.core.limits`).

    Raises
    ------
    InputError
        Not two numbers, non-finite or out of that range.
    """
    value, problems = coerce(_EXTENT_RULE, extent)
    if problems:
        raise InputError(f"{what}: " + "; ".join(f"extent{sub}: {msg}" for sub, msg in problems))
    return value


def validate_height(height, extent, *, what: str = "height"):
    """Check a heightfield array and its extent; used by every entry point.

    Parameters
    ----------
    height : array_like
        ``(H, W)`` real heights, H and W >= 2.
    extent : sequence of 2 float
        ``(X, Y)`` tile size in scene units, finite and > 0.
    what : str
        Name for messages (e.g. the file the heights came from).

    Returns
    -------
    height : numpy.ndarray
        ``(H, W)`` float64 (the input itself when it already is).
    extent : tuple of float
        ``(X, Y)``.

    Raises
    ------
    InputError
        Non-numeric, not 2-D, smaller than 2×2, NaN/inf heights or heights
        beyond ±MAX_COORDINATE, or a bad extent.
    """
    ext = validate_extent(extent, what=what)
    arr = np.asarray(height)
    if arr.dtype.kind not in "iuf":
        raise InputError(f"{what}: expected real numbers, got an array of {arr.dtype}")
    if arr.ndim != 2:
        raise InputError(f"{what}: expected a 2-D (H, W) array, got shape {tuple(arr.shape)}")
    if arr.shape[0] < 2 or arr.shape[1] < 2:
        raise InputError(f"{what}: needs at least 2×2 texels, got {arr.shape[0]}×{arr.shape[1]}")
    arr = arr.astype(np.float64, copy=False)
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = (int(t) for t in np.argwhere(bad)[0])
        raise InputError(f"{what}: {int(bad.sum())} heights are NaN or infinite (first at row {i}, column {j})")
    if float(np.abs(arr).max()) > MAX_COORDINATE:
        raise InputError(f"{what}: heights must be within ±{MAX_COORDINATE:g} scene units, "
                         f"got {float(np.abs(arr).max()):.3g}")
    return arr, ext


@dataclass(frozen=True, eq=False)
class HeightfieldTile:
    """One periodic (or single) heightfield tile.

    Attributes
    ----------
    height : numpy.ndarray
        ``(H, W)`` float64, scene units, z along the macro normal; read-only.
        Texel ``(i, j)`` is at ``x = (j + 0.5) / W * X``, ``y = (i + 0.5) / H * Y``.
    material : numpy.ndarray
        ``(H, W)`` int16 material id per texel, ``0 .. M-1``; read-only.
    extent : tuple of float
        ``(X, Y)`` tile size in scene units.
    periodic : bool
        Whether the tile repeats (rays leaving one edge re-enter at the opposite one).
    name : str
        What made it (generator, file stem or preset name).

    Raises
    ------
    InputError
        Bad heights or extent (see :func:`validate_height`), or a material
        array of another shape, non-integer or outside ``0 .. MAX_MATERIALS - 1``.
    """

    height: np.ndarray
    material: np.ndarray
    extent: tuple
    periodic: bool
    name: str

    def __post_init__(self):
        height, extent = validate_height(self.height, self.extent, what=f"heightfield {self.name!r}")
        material = np.asarray(self.material)
        if material.shape != height.shape:
            raise InputError(f"heightfield {self.name!r}: material shape {tuple(material.shape)} "
                             f"differs from height shape {tuple(height.shape)}")
        if material.dtype.kind not in "iu":
            raise InputError(f"heightfield {self.name!r}: material ids must be integers, got {material.dtype}")
        if material.min() < 0 or material.max() >= MAX_MATERIALS:
            raise InputError(f"heightfield {self.name!r}: material ids must be in 0..{MAX_MATERIALS - 1}")
        # Own read-only copies: a frozen tile must not change under its users.
        h = np.array(height, dtype=np.float64, order="C")
        m = np.array(material, dtype=np.int16, order="C")
        h.setflags(write=False)
        m.setflags(write=False)
        object.__setattr__(self, "height", h)
        object.__setattr__(self, "material", m)
        object.__setattr__(self, "extent", extent)
        object.__setattr__(self, "periodic", bool(self.periodic))
        object.__setattr__(self, "name", str(self.name))

    @property
    def resolution(self) -> tuple:
        """``(H, W)``: rows along y, columns along x."""
        return tuple(int(n) for n in self.height.shape)

    @property
    def texel_size(self) -> tuple:
        """``(X / W, Y / H)`` in scene units."""
        h, w = self.height.shape
        return (self.extent[0] / w, self.extent[1] / h)

    @property
    def material_count(self) -> int:
        """``max(material) + 1``: ids present (the generator may declare more)."""
        return int(self.material.max()) + 1

    def texel_centres(self) -> tuple:
        """``(x, y)``: ``(W,)`` and ``(H,)`` float64 texel centre coordinates."""
        return texel_centres(self.resolution, self.extent)


def check_resolution(resolution) -> tuple:
    """``(H, W)`` as ints, both >= 2.

    Raises
    ------
    InputError
        Not two integers, or one below 2.
    """
    value, problems = coerce(_RESOLUTION_RULE, resolution)
    if problems:
        raise InputError("; ".join(f"resolution [H, W]{sub}: {msg}" for sub, msg in problems))
    return value


def texel_centres(resolution, extent) -> tuple:
    """Texel centre coordinates of the project-wide convention.

    Parameters
    ----------
    resolution : sequence of 2 int
        ``(H, W)``.
    extent : sequence of 2 float
        ``(X, Y)``.

    Returns
    -------
    x : numpy.ndarray
        ``(W,)`` float64, ``(j + 0.5) / W * X``.
    y : numpy.ndarray
        ``(H,)`` float64, ``(i + 0.5) / H * Y``.
    """
    h, w = check_resolution(resolution)
    ex, ey = validate_extent(extent)
    x = (np.arange(w, dtype=np.float64) + 0.5) / w * ex
    y = (np.arange(h, dtype=np.float64) + 0.5) / h * ey
    return x, y

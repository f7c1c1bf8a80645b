"""The knit volume of thesis chapter 9: per-voxel fibre direction, opacity, material, role and shadow fractions.

A :class:`Volume` is a stack of :class:`VolumeLevel` mip levels; level 0
is the full grid, each next level is built from 2×2×2 children
(:mod:`.mips`), the last has one voxel. The grid spans :attr:`Volume.bounds`
in tile space: x and y exactly one period (the volume repeats), z the
strands' range. Voxel ``(k, j, i)`` of a level with shape ``(Z, Y, X)`` is
centred at ``bounds[0] + ((i, j, k) + 0.5) · size / (X, Y, Z)``.

Opacity is "the opacity of one voxel step": of a path of the voxel's z size
(the spacing of the rendered shells) through it. A path of length ``t``
through the voxel has transmittance ``(1 - opacity) ** (t / step)``
(:attr:`VolumeLevel.extinction`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..core.errors import InputError

__all__ = ["ROLE_LOOP", "ROLE_LEG", "ROLES", "VolumeLevel", "Chart", "Volume", "voxel_centres"]

#: ``role`` value of a voxel whose fibre length is mostly in a stitch's loop (and of empty voxels).
ROLE_LOOP = 0
#: ``role`` value of a voxel whose fibre length is mostly in a stitch's legs.
ROLE_LEG = 1
#: Role names by value.
ROLES = ("loop", "leg")


def _frozen(a, dtype, ndim: int, what: str) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    if arr.ndim != ndim:
        raise InputError(f"volume: {what} must have {ndim} dimensions, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class VolumeLevel:
    """One mip level of a knit volume.

    Attributes
    ----------
    direction : (Z,Y,X,3) float32
        Unit fibre direction per voxel (the principal eigenvector of
        Σ ℓ t tᵀ, sign chosen so that its largest component is positive);
        (0, 0, 0) where the voxel holds no fibre.
    opacity : (Z,Y,X) float32
        Opacity of one voxel step (a path of length :attr:`step`), in [0, 1].
    material : (Z,Y,X) int32
        Material id holding most fibre length; 0 where empty.
    role : (Z,Y,X) int8
        :data:`ROLE_LOOP` or :data:`ROLE_LEG`, by most fibre length; loop where empty.
    step : float
        The voxel's z size in scene units (the path length ``opacity`` refers to).
    shadow : (Z,Y,X,S) float32 or None
        Fraction of light from each of the volume's S shadow directions that
        reaches the voxel centre, in [0, 1]; None before shadows are computed.
    scatter : (Z,Y,X,S) float32 or None
        The view-independent light factor of thesis 9.3.3 (shadowed and
        in-scattered light per shadow direction), ≥ 0; None unless asked for.
    """

    direction: np.ndarray
    opacity: np.ndarray
    material: np.ndarray
    role: np.ndarray
    step: float
    shadow: Optional[np.ndarray] = None
    scatter: Optional[np.ndarray] = None

    def __post_init__(self):
        d = _frozen(self.direction, np.float32, 4, "direction")
        shape = d.shape[:3]
        if d.shape[3] != 3 or min(shape) < 1:
            raise InputError(f"volume: direction must be (Z,Y,X,3) with Z, Y, X >= 1, got {d.shape}")
        object.__setattr__(self, "direction", d)
        for name, dtype in (("opacity", np.float32), ("material", np.int32), ("role", np.int8)):
            a = _frozen(getattr(self, name), dtype, 3, name)
            if a.shape != shape:
                raise InputError(f"volume: {name} has shape {a.shape}, the direction {shape}")
            object.__setattr__(self, name, a)
        if not (np.all(self.opacity >= 0) and np.all(self.opacity <= 1)):
            raise InputError("volume: opacity must lie in [0, 1]")
        step = float(self.step)
        if not np.isfinite(step) or step <= 0:
            raise InputError(f"volume: step must be a positive length, got {self.step!r}")
        object.__setattr__(self, "step", step)
        for name in ("shadow", "scatter"):
            a = getattr(self, name)
            if a is None:
                continue
            a = _frozen(a, np.float32, 4, name)
            if a.shape[:3] != shape:
                raise InputError(f"volume: {name} has shape {a.shape}, the grid {shape}")
            object.__setattr__(self, name, a)

    @property
    def shape(self) -> tuple:
        """(Z, Y, X)."""
        return tuple(int(n) for n in self.opacity.shape)

    @property
    def extinction(self) -> np.ndarray:
        """(Z,Y,X) float64 extinction σ = −ln(1 − opacity) / step, per scene unit (inf where opaque)."""
        with np.errstate(divide="ignore"):
            return -np.log1p(-self.opacity.astype(np.float64)) / self.step

    def with_(self, **changes) -> "VolumeLevel":
        """A copy with some fields replaced (``shadow=…``, ``scatter=…``)."""
        values = {k: getattr(self, k) for k in ("direction", "opacity", "material", "role", "step", "shadow",
                                                "scatter")}
        values.update(changes)
        return VolumeLevel(**values)


@dataclass(frozen=True, eq=False)
class Chart:
    """A stitch colour chart (thesis 9.2.3, Fig. 9.3): one palette index per stitch replication.

    Attributes
    ----------
    indices : (H,W) int32
        Palette index of stitch (row r, column c); row 0 is the bottom row
        of the garment (the first knitted), column 0 the left.
    palette : (P,3) float32
        Linear Rec.709 colours.
    names : tuple of str
        Name of each palette colour (may be empty strings).
    source : str
        Where the chart came from (a file name), for messages and the manifest.
    """

    indices: np.ndarray
    palette: np.ndarray
    names: tuple = ()
    source: str = ""

    def __post_init__(self):
        idx = _frozen(self.indices, np.int32, 2, "chart indices")
        pal = _frozen(self.palette, np.float32, 2, "chart palette")
        if min(idx.shape) < 1 or pal.shape[0] < 1 or pal.shape[1] != 3:
            raise InputError(f"chart {self.source or ''}: needs at least one stitch and one (P,3) palette colour")
        if idx.min() < 0 or idx.max() >= len(pal):
            raise InputError(f"chart {self.source or ''}: palette index {int(idx.max())} outside 0..{len(pal) - 1}")
        if not np.all(np.isfinite(pal)) or pal.min() < 0:
            raise InputError(f"chart {self.source or ''}: palette colours must be finite and >= 0")
        object.__setattr__(self, "indices", idx)
        object.__setattr__(self, "palette", pal)
        names = tuple(str(n) for n in self.names)
        object.__setattr__(self, "names", names + ("",) * (len(pal) - len(names)))

    @property
    def colours(self) -> np.ndarray:
        """(H,W,3) float32: each stitch's colour (T_a of thesis 9.2.3)."""
        return self.palette[self.indices]

    def stitch_colours(self, row, col, role) -> np.ndarray:
        """Colour of stitch parts: the loop keeps its own row's colour, the legs take the next row's (T_a/T_b).

        Parameters
        ----------
        row, col : int array-like
            Stitch replication indices (any integers; the chart repeats).
        role : array-like of int
            :data:`ROLE_LOOP` or :data:`ROLE_LEG`, broadcast with ``row``.

        Returns
        -------
        (...,3) float32
        """
        h, w = self.indices.shape
        row = np.asarray(row, dtype=np.int64)
        r = np.where(np.asarray(role) == ROLE_LEG, row + 1, row) % h
        return self.palette[self.indices[r, np.asarray(col, dtype=np.int64) % w]]


@dataclass(frozen=True, eq=False)
class Volume:
    """A knit volume with all its mip levels.

    Attributes
    ----------
    levels : tuple of VolumeLevel
        Level 0 first; level k+1 halves each axis of level k that is > 1; the
        last level is 1×1×1.
    bounds : (2,3) float64
        Lower and upper corner of the box level 0 spans in tile space.
    directions : (S,3) float64
        Unit shadow directions (32 Hammersley directions over the sphere by
        default); ``shadow[..., s]`` belongs to ``directions[s]``.
    fibre_radius : float
        Length-weighted mean fibre radius (scene units) the opacity came from.
    material_names : tuple of str
        Name of material id k.
    chart : Chart or None
        The stitch colour chart, if one was given.
    stitches : (int, int)
        (columns, rows) of stitches one period holds (1, 1 for a weave).
    parameters : dict
        How it was built (JSON types): grid, shadow rays, scatter settings.
    """

    levels: tuple
    bounds: np.ndarray
    directions: np.ndarray
    fibre_radius: float = 0.0
    material_names: tuple = ()
    chart: Optional[Chart] = None
    stitches: tuple = (1, 1)
    parameters: dict = field(default_factory=dict)

    def __post_init__(self):
        levels = tuple(self.levels)
        if not levels or not all(isinstance(lv, VolumeLevel) for lv in levels):
            raise InputError("volume: needs at least one VolumeLevel")
        b = _frozen(self.bounds, np.float64, 2, "bounds")
        if b.shape != (2, 3) or not np.all(b[1] > b[0]):
            raise InputError(f"volume: bounds must be (2,3) with upper > lower, got {b.tolist()}")
        d = _frozen(np.asarray(self.directions, dtype=np.float64).reshape(-1, 3), np.float64, 2, "directions")
        object.__setattr__(self, "levels", levels)
        object.__setattr__(self, "bounds", b)
        object.__setattr__(self, "directions", d)
        object.__setattr__(self, "material_names", tuple(str(n) for n in self.material_names))
        object.__setattr__(self, "stitches", tuple(int(n) for n in self.stitches))

    @property
    def size(self) -> np.ndarray:
        """(3,) float64 extent of the box, ``bounds[1] - bounds[0]``."""
        return self.bounds[1] - self.bounds[0]

    @property
    def shape(self) -> tuple:
        """(Z, Y, X) of level 0."""
        return self.levels[0].shape

    def voxel_size(self, level: int = 0) -> np.ndarray:
        """(3,) float64 (dx, dy, dz) of a level's voxels."""
        z, y, x = self.levels[level].shape
        return self.size / np.array([x, y, z], dtype=np.float64)

    def centres(self, level: int = 0) -> np.ndarray:
        """(Z,Y,X,3) float64 voxel centres of a level (see the module notes)."""
        return voxel_centres(self.bounds, self.levels[level].shape)

    def with_levels(self, levels, **changes) -> "Volume":
        """A copy with other levels (and other fields changed)."""
        values = {k: getattr(self, k) for k in ("bounds", "directions", "fibre_radius", "material_names", "chart",
                                                "stitches", "parameters")}
        values.update(changes)
        return Volume(levels=tuple(levels), **values)


def voxel_centres(bounds, shape) -> np.ndarray:
    """Centres of a grid of ``shape`` (Z,Y,X) spanning ``bounds`` (2,3).

    Returns
    -------
    (Z,Y,X,3) float64
        Voxel (k,j,i) at ``bounds[0] + ((i,j,k) + 0.5) · size / (X,Y,Z)``.
    """
    b = np.asarray(bounds, dtype=np.float64)
    z, y, x = shape
    axes = [b[0, a] + (np.arange(n) + 0.5) * (b[1, a] - b[0, a]) / n for a, n in enumerate((x, y, z))]
    kk, jj, ii = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    return np.stack([ii, jj, kk], axis=-1)

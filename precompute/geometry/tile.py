"""Data model of one periodic tile of cloth: yarn centrelines, strands, meshes.

These are the shared currency of the modeling part (yarn sweeps, weaves, knit
stitches, implicit surfaces) and its consumers (mesh files, rasterization to
heightfields, Blender objects, mesh visibility and BTF simulation).

Tile space (see ``ARCHITECTURE.md``): x/y in scene units, z along the macro
normal. A periodic tile's base period is ``[0, px) × [0, py)``. Geometry is
*periodic by construction*: a curve or tube that leaves the base period
through one side continues as its copy shifted by ``shift`` (a whole number
of periods), so nothing is clipped open at the tile border.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.limits import MAX_COORDINATE, MAX_MATERIALS, MAX_MESH_FACES, MAX_MESH_VERTICES, MIN_EXTENT
from .sections import YarnSection


def _frozen(a, dtype, shape_tail, what: str) -> np.ndarray:
    arr = np.array(a, dtype=dtype, order="C")
    if arr.ndim != 1 + len(shape_tail) or tuple(arr.shape[1:]) != tuple(shape_tail):
        raise InputError(f"{what}: expected shape (n, {', '.join(map(str, shape_tail))}), got {arr.shape}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise InputError(f"{what}: contains NaN or infinite values")
    arr.setflags(write=False)
    return arr


def _material_ids(value, n: int, what: str, per: str) -> np.ndarray:
    """``value`` as read-only (n,) int32 material ids in ``0 .. MAX_MATERIALS - 1``, checked before the cast."""
    m = np.asarray(value).reshape(-1)
    if m.shape != (n,) or (n and (m.dtype.kind not in "iuf" or not np.all(np.isfinite(m)) or m.min() < 0
                                  or m.max() >= MAX_MATERIALS or not np.all(m == np.round(m)))):
        raise InputError(f"{what}: needs one material id in 0..{MAX_MATERIALS - 1} per {per}")
    m = m.astype(np.int32)
    m.setflags(write=False)
    return m


def _bounded(arr: np.ndarray, what: str) -> np.ndarray:
    """``arr`` unchanged, or :class:`InputError` when a value exceeds :data:`MAX_COORDINATE` in magnitude."""
    if arr.size and float(np.abs(arr).max()) > MAX_COORDINATE:
        raise InputError(f"{what}: coordinates must be within ±{MAX_COORDINATE:g} scene units")
    return arr


def _optional_vector(value, n: int, positive: bool, what: str, name: str, expected: str):
    """``value`` as a read-only ``(n,)`` float64 array of finite numbers (> 0 if ``positive``), or None."""
    if value is None:
        return None
    v = np.array(value, dtype=np.float64).reshape(-1)
    if v.shape != (n,) or not np.all(np.isfinite(v)) or (positive and np.any(v <= 0)) \
            or np.any(np.abs(v) > MAX_COORDINATE):
        raise InputError(f"{what}: {name} must be {expected}, got {value!r}")
    v.setflags(write=False)
    return v


def _period(period, what: str):
    p = _optional_vector(period, 2, True, what, "period", "two positive numbers")
    if p is not None and np.any(p < MIN_EXTENT):
        raise InputError(f"{what}: period must be at least {MIN_EXTENT:g} scene units, got {tuple(p.tolist())}")
    return p


def _shift(shift, what: str):
    return _optional_vector(shift, 3, False, what, "shift", "three numbers")


def _section(section, what: str):
    if section is not None and not isinstance(section, YarnSection):
        raise InputError(f"{what}: section must be a YarnSection or None, got {type(section).__name__}")
    return section


@dataclass(frozen=True, eq=False)
class YarnCurve:
    """A yarn centreline: consecutive cubic Bézier segments.

    Attributes
    ----------
    control : (S,4,3) float64
        Control points of S segments; ``control[k, 3] == control[k+1, 0]``.
        A polyline centreline is written as segments whose inner control
        points lie on the thirds of each edge.
    radius : float
        Yarn radius in scene units.
    yarn : int
        Which yarn this is (0-based, unique within a tile).
    materials : (S,) int32
        Material id per segment (a knit's legs and loop may differ, 9.2.1).
    shift : (3,) float64 or None
        For a periodic yarn, the curve continues as ``control + shift`` after
        its last point: ``control[-1, 3] == control[0, 0] + shift``. None for
        an open curve (ends are capped).
    section : YarnSection or None
        Flattened cross-section (:mod:`.sections`); ``radius`` is then the
        equivalent radius (the round section of the same area). None: round.
    """

    control: np.ndarray
    radius: float
    yarn: int
    materials: np.ndarray
    shift: Optional[np.ndarray] = None
    section: Optional[YarnSection] = None

    def __post_init__(self):
        c = _bounded(_frozen(self.control, np.float64, (4, 3), f"yarn {self.yarn} control points"),
                     f"yarn {self.yarn} control points")
        if len(c) == 0:
            raise InputError(f"yarn {self.yarn}: needs at least one segment")
        m = _material_ids(self.materials, len(c), f"yarn {self.yarn}", "segment")
        r = float(self.radius)
        if not np.isfinite(r) or r < MIN_EXTENT or r > MAX_COORDINATE:
            raise InputError(f"yarn {self.yarn}: radius must be in {MIN_EXTENT:g}..{MAX_COORDINATE:g}, "
                             f"got {self.radius!r}")
        object.__setattr__(self, "control", c)
        object.__setattr__(self, "materials", m)
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "yarn", int(self.yarn))
        object.__setattr__(self, "shift", _shift(self.shift, f"yarn {self.yarn}"))
        _section(self.section, f"yarn {self.yarn}")

    @property
    def n_segments(self) -> int:
        """S, the number of Bézier segments."""
        return len(self.control)


@dataclass(frozen=True, eq=False)
class Strand:
    """One swept strand (a fibre, a ply, or a whole yarn) as a polyline tube.

    Attributes
    ----------
    points : (P,3) float64
        Polyline of the strand's centre, in tile space (may extend beyond
        the base period).
    radius : float
        Tube radius.
    material : int
        Material id.
    yarn : int
        The yarn the strand belongs to.
    shift : (3,) float64 or None
        Periodic continuation as for :class:`YarnCurve`: the polyline goes on
        as ``points + shift``, and ``points[-1] + (points[1] - points[0])``
        is close to ``points[0] + shift`` (the last point is *not* repeated).
        None for an open strand (a fly-away fibre), whose tube is capped.
    section : YarnSection or None
        Flattened cross-section of the tube (``radius`` the equivalent
        radius), oriented by :func:`~precompute.geometry.frames.flat_frames`;
        None: round.
    """

    points: np.ndarray
    radius: float
    material: int
    yarn: int
    shift: Optional[np.ndarray] = None
    section: Optional[YarnSection] = None

    def __post_init__(self):
        p = _bounded(_frozen(self.points, np.float64, (3,), f"strand of yarn {self.yarn}"),
                     f"strand of yarn {self.yarn}")
        if len(p) < 2:
            raise InputError(f"strand of yarn {self.yarn}: needs at least 2 points")
        r = float(self.radius)
        if not np.isfinite(r) or r <= 0 or r > MAX_COORDINATE:
            raise InputError(f"strand of yarn {self.yarn}: radius must be positive and at most {MAX_COORDINATE:g}")
        if not 0 <= int(self.material) < MAX_MATERIALS:
            raise InputError(f"strand of yarn {self.yarn}: material id {self.material} is outside "
                             f"0..{MAX_MATERIALS - 1}")
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "material", int(self.material))
        object.__setattr__(self, "yarn", int(self.yarn))
        object.__setattr__(self, "shift", _shift(self.shift, f"strand of yarn {self.yarn}"))
        _section(self.section, f"strand of yarn {self.yarn}")


@dataclass(frozen=True, eq=False)
class MeshTile:
    """A triangle mesh of one tile.

    Attributes
    ----------
    vertices : (V,3) float64
    faces : (F,3) int64
        Counter-clockwise seen from outside (normals point out).
    period : (2,) float64 or None
        ``(px, py)`` for a periodic tile whose base period is
        ``[0, px) × [0, py)``; None for an isolated piece of geometry.
    face_material : (F,) int32
        Material id per face.
    normals : (V,3) float32 or None
        Smooth per-vertex unit normals; None when not known (consumers
        compute them from the faces).
    uv : (F,3,2) float32 or None
        Per-corner texture coordinates (as Blender's face corners), so a
        seam needs no duplicated vertices.
    material_names : tuple of str
        Name of material id k (may be shorter than the ids used).
    name : str
    """

    vertices: np.ndarray
    faces: np.ndarray
    period: Optional[np.ndarray]
    face_material: Optional[np.ndarray] = None
    normals: Optional[np.ndarray] = None
    uv: Optional[np.ndarray] = None
    material_names: tuple = ()
    name: str = "tile"

    def __post_init__(self):
        v = _bounded(_frozen(self.vertices, np.float64, (3,), f"mesh {self.name!r} vertices"),
                     f"mesh {self.name!r} vertices")
        f = _frozen(self.faces, np.int64, (3,), f"mesh {self.name!r} faces")
        if len(v) > MAX_MESH_VERTICES or len(f) > MAX_MESH_FACES:
            raise InputError(f"mesh {self.name!r}: {len(v)} vertices and {len(f)} faces; the limits are "
                             f"{MAX_MESH_VERTICES} and {MAX_MESH_FACES}")
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise InputError(f"mesh {self.name!r}: face indices outside 0..{len(v) - 1}")
        fm = np.zeros(len(f), np.int32) if self.face_material is None else \
            _material_ids(self.face_material, len(f), f"mesh {self.name!r}", "face")
        if len(self.material_names) > MAX_MATERIALS:
            raise InputError(f"mesh {self.name!r}: {len(self.material_names)} material names, more than the "
                             f"limit of {MAX_MATERIALS}")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "face_material", fm)
        object.__setattr__(self, "period", _period(self.period, f"mesh {self.name!r}"))
        if self.normals is not None:
            object.__setattr__(self, "normals", _frozen(self.normals, np.float32, (3,), f"mesh {self.name!r} normals"))
            if len(self.normals) != len(v):
                raise InputError(f"mesh {self.name!r}: {len(self.normals)} normals for {len(v)} vertices")
        if self.uv is not None:
            uv = np.array(self.uv, dtype=np.float32)
            if uv.shape != (len(f), 3, 2) or not np.all(np.isfinite(uv)):
                raise InputError(f"mesh {self.name!r}: uv must be finite (F, 3, 2) per-corner coordinates")
            uv.setflags(write=False)
            object.__setattr__(self, "uv", uv)
        object.__setattr__(self, "material_names", tuple(str(n) for n in self.material_names))
        object.__setattr__(self, "name", str(self.name))

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def material_count(self) -> int:
        """``max(face_material) + 1`` (at least the number of names)."""
        used = int(self.face_material.max()) + 1 if len(self.face_material) else 0
        return max(used, len(self.material_names))


@dataclass(frozen=True, eq=False)
class ClothTile:
    """A modelled tile: its yarns, their strands and the period.

    Attributes
    ----------
    kind : str
        ``"weave"``, ``"knit"`` or ``"yarn"``.
    period : (2,) float64
        ``(px, py)``: exactly one pattern repeat.
    yarns : tuple of YarnCurve
        Yarn centrelines.
    strands : tuple of Strand
        Swept strands (fibres or plies); the yarn centrelines themselves
        when the yarns have no sub-structure.
    material_names : tuple of str
        Name of material id k.
    name : str
    """

    kind: str
    period: np.ndarray
    yarns: tuple
    strands: tuple
    material_names: tuple = ()
    name: str = "tile"
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "period", _period(self.period, f"tile {self.name!r}"))
        object.__setattr__(self, "yarns", tuple(self.yarns))
        object.__setattr__(self, "strands", tuple(self.strands))
        object.__setattr__(self, "material_names", tuple(str(n) for n in self.material_names))

"""Heightfield tiles: procedural periodic cloth surfaces and image heightfields.

A :class:`HeightfieldTile` is one repeat of a surface ``z = h(x, y)`` over the
rectangle ``[0, X) × [0, Y)`` of the tile plane, z along the macro normal, all
in scene units (thesis chapter 6 works on such tiles: corduroy, a pleated knit
and a weave, Table 6.1).

Texel convention (fixed project-wide)
-------------------------------------
``height`` has shape ``(H, W)``; texel ``(i, j)`` sits at::

    x = (j + 0.5) / W * X        y = (i + 0.5) / H * Y

so row ``i`` runs along y (row 0 is the smallest y) and column ``j`` along x.
:func:`texel_centres` returns exactly these coordinates.

Every procedural generator is an analytic function of ``(x, y)``
(:func:`evaluate`) sampled at the texel centres. The textile ones (weave,
corduroy, plaid) are exactly periodic with the tile: evaluated one period away
they give the same height and material, so the tile continues across its
opposite edges without a seam. Their shape parameters are fractions of the
feature spacing (yarn, wale, pleat, stitch), so a tile keeps its shape when its
extent changes; the test surfaces (vgroove, sine, flat) and images take heights
in scene units.

Materials are small integer ids per texel (``int16``, ``0 .. M-1``), e.g. warp
0 / weft 1; :func:`material_count` gives ``M`` for each generator, which a
preset must cover with ``[[materials]]`` entries.

Generator parameters are frozen records (:class:`WeaveParams`, ...) that check
themselves on construction and raise :class:`~precompute.core.errors.InputError`;
:func:`~precompute.core.schema.record_problems` gives the same checks as a list,
so the preset validator can collect every problem before reporting (the
machinery lives in :mod:`precompute.core.schema`, the weave patterns in
:mod:`precompute.geometry.patterns`; both are re-exported here).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from types import MappingProxyType
from collections.abc import Mapping
from typing import Callable, Optional

import numpy as np

from ..core.images import _one_line
from ..core.errors import InputError
from .patterns import basket, pattern_from_spec, plain, satin, twill, validate_pattern
from ..core.schema import _is_int, _is_real, _numbers, coerce, describe, did_you_mean, param, Record, record_problems, Rule

__all__ = [
    "HeightfieldTile",
    "WeaveParams",
    "CorduroyParams",
    "PlaidParams",
    "VGrooveParams",
    "SineParams",
    "FlatParams",
    "ImageParams",
    "Generator",
    "GENERATORS",
    "plain",
    "twill",
    "satin",
    "basket",
    "pattern_from_spec",
    "validate_pattern",
    "weave",
    "corduroy",
    "plaid",
    "vgroove",
    "sine",
    "flat",
    "from_image",
    "image_info",
    "evaluate",
    "texel_centres",
    "validate_height",
    "validate_extent",
    "material_count",
    "tile_from_generator",
    "Rule",
    "Record",
    "param",
    "coerce",
    "describe",
    "record_problems",
    "did_you_mean",
]

# --------------------------------------------------------------------------
# Generator parameters. Defaults live here; the generator functions reuse them.
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class WeaveParams(Record):
    """Parameters of :func:`weave`.

    Attributes
    ----------
    pattern : tuple of tuple of int
        Interlacing matrix ``(R, C)``, 1 = warp over weft; one repeat per tile.
        Given as a matrix or a name (:func:`pattern_from_spec`).
    yarn_width : float
        Yarn width as a fraction of its spacing, in (0, 1]; below 1 leaves gaps
        down to the floor.
    yarn_height : float
        Crown height of a yarn lying on top at a crossing, as a fraction of the
        mean yarn spacing ``(X/C + Y/R) / 2``.
    crimp : float
        How far a yarn dips where it passes under: its crown there is
        ``yarn_height * (1 - crimp)``; in [0, 1).
    """

    _label = "weave"
    pattern: tuple = param(kind="pattern",
                           doc="0/1 interlacing matrix or name ('plain', 'twill 2/2', 'satin 5', 'basket 2')")
    yarn_width: float = param(0.8, kind="number", lo=0.0, hi=1.0, lo_open=True, doc="yarn width / yarn spacing")
    yarn_height: float = param(0.25, kind="number", lo=0.0, lo_open=True, doc="top crown height / mean yarn spacing")
    crimp: float = param(0.5, kind="number", lo=0.0, hi=1.0, hi_open=True,
                         doc="relative dip of a yarn where it passes under")


@dataclass(frozen=True)
class CorduroyParams(Record):
    """Parameters of :func:`corduroy`.

    Attributes
    ----------
    ridges : int
        Wales across the tile (along x), >= 1; the thesis uses one bump.
    depth : float
        Wale height as a fraction of the wale spacing ``X / ridges``, > 0.
    flat_fraction : float
        Fraction of each wale spacing that is flat groove floor, in [0, 1).
    """

    _label = "corduroy"
    ridges: int = param(1, kind="integer", lo=1, doc="wales across the tile")
    depth: float = param(0.3, kind="number", lo=0.0, lo_open=True, doc="wale height / wale spacing")
    flat_fraction: float = param(0.2, kind="number", lo=0.0, hi=1.0, hi_open=True, doc="flat groove / wale spacing")


@dataclass(frozen=True)
class PlaidParams(Record):
    """Parameters of :func:`plaid` (the pleated sweater knit of thesis Fig. 6.17).

    Attributes
    ----------
    pleats : int
        Pleats (rounded ribs running along y) across the tile, >= 1.
    pleat_depth : float
        Pleat height as a fraction of the pleat spacing ``X / pleats``, >= 0.
    stitches : tuple of int
        ``(nx, ny)`` knit stitches across the tile along x and y, each >= 1,
        multiples of the ``colours`` matrix size.
    knit_depth : float
        Stitch relief as a fraction of the stitch width ``X / nx``, >= 0.
    colours : tuple of tuple of int
        0/1 material matrix ``(rows along y, columns along x)`` repeated over
        the stitches: material id per stitch.
    """

    _label = "plaid"
    pleats: int = param(2, kind="integer", lo=1, doc="pleats across the tile")
    pleat_depth: float = param(0.15, kind="number", lo=0.0, doc="pleat height / pleat spacing")
    stitches: tuple = param((16, 8), kind="integer2", lo=1, doc="[nx, ny] stitches across the tile")
    knit_depth: float = param(0.3, kind="number", lo=0.0, doc="stitch relief / stitch width")
    colours: tuple = param(
        ((1, 1, 1, 1), (1, 0, 0, 0), (1, 0, 0, 0), (1, 0, 0, 0)),
        kind="matrix01",
        doc="0/1 material per stitch, repeated (rows along y)",
    )

    @staticmethod
    def _cross_problems(v):
        if "stitches" in v and "colours" in v:
            (nx, ny), rows, cols = v["stitches"], len(v["colours"]), len(v["colours"][0])
            if nx % cols or ny % rows:
                return [("stitches", f"must be multiples of the colours matrix size ({cols} columns, {rows} rows) "
                         f"so the tile repeats exactly, got [{nx}, {ny}]")]
        return []


@dataclass(frozen=True)
class VGrooveParams(Record):
    """Parameters of :func:`vgroove`: ``slope`` (dz/dx of the faces, >= 0)."""

    _label = "vgroove"
    slope: float = param(kind="number", lo=0.0, doc="dz/dx of both faces")


@dataclass(frozen=True)
class SineParams(Record):
    """Parameters of :func:`sine`.

    Attributes
    ----------
    amplitude : float
        Peak height in scene units (any sign).
    periods : tuple of int
        ``(px, py)`` whole periods across the tile, each >= 0; 0 makes the
        surface constant along that axis.
    """

    _label = "sine"
    amplitude: float = param(kind="number", doc="peak height, scene units")
    periods: tuple = param((1, 1), kind="integer2", lo=0, doc="[px, py] whole periods across the tile")


@dataclass(frozen=True)
class FlatParams(Record):
    """Parameters of :func:`flat`: ``height`` in scene units."""

    _label = "flat"
    height: float = param(0.0, kind="number", doc="constant height, scene units")


@dataclass(frozen=True)
class ImageParams(Record):
    """Parameters of :func:`from_image`.

    Attributes
    ----------
    file : str
        Image path (EXR, PNG, TIFF, anything OpenImageIO reads).
    height_scale : float
        Scene units per image unit (> 0); integer images are first normalized to [0, 1].
    channel : int
        Channel to read, >= 0.
    """

    _label = "image"
    file: str = param(kind="path", doc="image file (EXR/PNG/TIFF)")
    height_scale: float = param(1.0, kind="number", lo=0.0, lo_open=True, doc="scene units per image unit")
    channel: int = param(0, kind="integer", lo=0, doc="channel to read")


# --------------------------------------------------------------------------
# Tiles
# --------------------------------------------------------------------------


def validate_extent(extent, *, what: str = "heightfield") -> tuple:
    """``(X, Y)`` as floats, both finite and > 0.

    Raises
    ------
    InputError
        Not two numbers, non-finite or non-positive.
    """
    value, problems = _numbers(Rule("number", lo=0.0, lo_open=True), extent, 2, False)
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
        Non-numeric, not 2-D, smaller than 2×2, NaN/inf heights, or a bad extent.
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
        array of another shape, non-integer or outside ``0 .. 32767``.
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
        if material.min() < 0 or material.max() > np.iinfo(np.int16).max:
            raise InputError(f"heightfield {self.name!r}: material ids must be in 0..32767")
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


def _check_resolution(resolution) -> tuple:
    value, problems = _numbers(Rule("integer", lo=2), resolution, 2, True)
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
    h, w = _check_resolution(resolution)
    ex, ey = validate_extent(extent)
    x = (np.arange(w, dtype=np.float64) + 0.5) / w * ex
    y = (np.arange(h, dtype=np.float64) + 0.5) / h * ey
    return x, y


# --------------------------------------------------------------------------
# Analytic surfaces: (params, extent, x, y) -> (height, material), any shapes
# that broadcast. Periodicity comes from reducing positions modulo the period.
# --------------------------------------------------------------------------


def _ellipse(u):
    """Upper half of the unit ellipse profile: sqrt(1 - u²) for |u| < 1, else 0."""
    return np.sqrt(np.clip(1.0 - u * u, 0.0, None))


def _blend(a, b, t):
    """Cosine blend a → b over t in [0, 1): C1, flat at both ends (so floats stay level)."""
    return a + (b - a) * (0.5 - 0.5 * np.cos(np.pi * t))


def _eval_weave(p: WeaveParams, extent, x, y):
    pat = np.array(p.pattern, dtype=np.int8)
    rows, cols = pat.shape
    ex, ey = extent
    sx, sy = ex / cols, ey / rows  # warp spacing along x, weft spacing along y
    top = p.yarn_height * 0.5 * (sx + sy)  # crown of a yarn that lies on top at a crossing
    low = top * (1.0 - p.crimp)  # crown where it passes under

    # Yarn coordinates: warp c has its axis at gx == c, weft r at gy == r.
    gx = x / sx - 0.5
    gy = y / sy - 0.5
    nearest_x = np.floor(gx + 0.5)
    nearest_y = np.floor(gy + 0.5)
    warp = nearest_x.astype(np.int64) % cols
    weft = nearest_y.astype(np.int64) % rows
    # Distance from the yarn axis in units of the yarn half width.
    uw = np.abs(gx - nearest_x) * sx / (0.5 * p.yarn_width * sx)
    uf = np.abs(gy - nearest_y) * sy / (0.5 * p.yarn_width * sy)

    # Crimp: a warp's crown along y blends between its levels at the two
    # neighbouring crossings (top where it is over the weft, low where under);
    # likewise a weft along x.
    ky = np.floor(gy)
    ty = gy - ky
    ky = ky.astype(np.int64)
    level0 = np.where(pat[ky % rows, warp] == 1, top, low)
    level1 = np.where(pat[(ky + 1) % rows, warp] == 1, top, low)
    warp_crown = _blend(level0, level1, ty)
    kx = np.floor(gx)
    tx = gx - kx
    kx = kx.astype(np.int64)
    level0 = np.where(pat[weft, kx % cols] == 0, top, low)
    level1 = np.where(pat[weft, (kx + 1) % cols] == 0, top, low)
    weft_crown = _blend(level0, level1, tx)

    # Elliptic cross-sections standing on the floor z = 0: each yarn surface is
    # continuous (zero at its edge), so the top surface max(...) is too.
    hw = warp_crown * _ellipse(uw)
    hf = weft_crown * _ellipse(uf)
    height = np.maximum(hw, hf)
    # Equal heights (the floor in a gap, or crimp 0): the nearer yarn's colour.
    material = np.where(hw > hf, 0, np.where(hf > hw, 1, np.where(uw <= uf, 0, 1)))
    return height, material


def _eval_corduroy(p: CorduroyParams, extent, x, y):
    period = extent[0] / p.ridges
    u = np.mod(x / period, 1.0)  # phase in the wale spacing; groove at u = 0
    half = 0.5 * (1.0 - p.flat_fraction)
    height = p.depth * period * _ellipse(np.abs(u - 0.5) / half)
    return height + 0.0 * y, np.zeros(np.broadcast(x, y).shape, dtype=np.int16)


# A jersey stitch in its cell (a, b) in [0, 1)²: two yarn legs forming a V
# (closer together at the bottom, b = 0), each an elliptic ridge of half width
# _LEG_HALF leaning by _LEG_LEAN, fading to zero at the cell's top and bottom
# (sin πb) so neighbouring courses join without a step.
_LEG_HALF = 0.15
_LEG_LEAN = 0.15


def _eval_plaid(p: PlaidParams, extent, x, y):
    ex, ey = extent
    spacing = ex / p.pleats
    u = np.mod(x / spacing, 1.0)
    pleat = p.pleat_depth * spacing * _ellipse(np.abs(2.0 * u - 1.0))

    nx, ny = p.stitches
    width = ex / nx
    a = x / width
    ix = np.floor(a)
    a = a - ix
    b = y / (ey / ny)
    iy = np.floor(b)
    b = b - iy
    lean = _LEG_LEAN * (0.5 - b)
    left = _ellipse(np.abs(a - (0.25 + lean)) / _LEG_HALF)
    right = _ellipse(np.abs(a - (0.75 - lean)) / _LEG_HALF)
    loop = np.maximum(left, right) * np.sin(np.pi * b)
    height = pleat + p.knit_depth * width * loop

    colours = np.array(p.colours, dtype=np.int16)
    rows, cols = colours.shape
    material = colours[iy.astype(np.int64) % rows, ix.astype(np.int64) % cols]
    return height, material


def _eval_vgroove(p: VGrooveParams, extent, x, y):
    ex = extent[0]
    xm = np.mod(x, ex)  # exact for 0 <= x < X, so texel centres follow the formula bit for bit
    height = p.slope * np.abs(xm - 0.5 * ex)
    material = np.where(xm < 0.5 * ex, 0, 1)
    return height + 0.0 * y, material + np.zeros(np.shape(y), dtype=np.int16)


def _eval_sine(p: SineParams, extent, x, y):
    px, py = p.periods
    fx = np.sin(2.0 * np.pi * px * np.mod(x / extent[0], 1.0)) if px else 1.0
    fy = np.sin(2.0 * np.pi * py * np.mod(y / extent[1], 1.0)) if py else 1.0
    height = p.amplitude * fx * fy + 0.0 * x + 0.0 * y
    return height, np.zeros(np.shape(height), dtype=np.int16)


def _eval_flat(p: FlatParams, extent, x, y):
    shape = np.broadcast(x, y).shape
    return np.full(shape, p.height, dtype=np.float64), np.zeros(shape, dtype=np.int16)


# --------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Generator:
    """A heightfield generator.

    Attributes
    ----------
    name : str
        Preset name (``[heightfield] generator = name``).
    params : type
        Its parameter record class.
    materials : int
        Material ids it uses (``0 .. materials-1``).
    evaluate : callable or None
        ``(params, extent, x, y) -> (height, material)``; None for images.
    doc : str
        One line.
    """

    name: str
    params: type
    materials: int
    evaluate: Optional[Callable]
    doc: str


GENERATORS: Mapping = MappingProxyType({
    "weave": Generator("weave", WeaveParams, 2, _eval_weave, "woven cloth from an interlacing pattern; 0 warp, 1 weft"),
    "corduroy": Generator("corduroy", CorduroyParams, 1, _eval_corduroy, "rounded wales along y"),
    "plaid": Generator("plaid", PlaidParams, 2, _eval_plaid, "pleated knit with stitches and a two-colour pattern"),
    "vgroove": Generator("vgroove", VGrooveParams, 2, _eval_vgroove, "triangle wave along x; 0 left, 1 right face"),
    "sine": Generator("sine", SineParams, 1, _eval_sine, "product of sines"),
    "flat": Generator("flat", FlatParams, 1, _eval_flat, "constant height"),
    "image": Generator("image", ImageParams, 1, None, "heights from an image file"),
})


def _generator(name) -> Generator:
    gen = GENERATORS.get(name) if isinstance(name, str) else None
    if gen is None:
        raise InputError(f"unknown heightfield generator {name!r}{did_you_mean(name, GENERATORS)}; "
                         f"expected one of {', '.join(GENERATORS)}")
    return gen


def material_count(generator: str) -> int:
    """Number of material ids ``generator`` uses (a preset must define at least that many)."""
    return _generator(generator).materials


def _params(gen: Generator, params):
    if isinstance(params, gen.params):
        return params
    if not isinstance(params, Mapping):
        raise InputError(f"{gen.name}: parameters must be a {gen.params.__name__} or a mapping, got {describe(params)}")
    values, problems = record_problems(gen.params, params)
    if problems:
        raise InputError(f"{gen.name}: " + "; ".join(problems))
    return gen.params(**values)


def evaluate(generator: str, params, extent, x, y):
    """Evaluate a procedural generator's analytic surface at arbitrary points.

    Parameters
    ----------
    generator : str
        A key of :data:`GENERATORS` other than ``"image"``.
    params : record or Mapping
        Its parameters (e.g. :class:`WeaveParams` or ``{"pattern": "plain"}``).
    extent : sequence of 2 float
        ``(X, Y)`` tile size.
    x, y : array_like
        Positions in scene units, any shapes that broadcast; need not lie in
        the tile (periodic generators repeat).

    Returns
    -------
    height : numpy.ndarray
        float64, the broadcast shape.
    material : numpy.ndarray
        int16, the broadcast shape.
    """
    gen = _generator(generator)
    if gen.evaluate is None:
        raise InputError(f"{gen.name} heightfields have no analytic surface; sample the image with from_image")
    p = _params(gen, params)
    ext = validate_extent(extent)
    xb, yb = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    height, material = gen.evaluate(p, ext, xb, yb)
    height = np.array(np.broadcast_to(height, xb.shape), dtype=np.float64)
    material = np.array(np.broadcast_to(material, xb.shape), dtype=np.int16)
    return height, material


_CHUNK_TEXELS = 1 << 20  # rows are evaluated in blocks to bound the temporaries of large tiles


def _sample(gen: Generator, p, resolution, extent, *, periodic: bool = True, name: Optional[str] = None):
    h, w = _check_resolution(resolution)
    ext = validate_extent(extent)
    xs, ys = texel_centres((h, w), ext)
    height = np.empty((h, w), dtype=np.float64)
    material = np.empty((h, w), dtype=np.int16)
    step = max(1, _CHUNK_TEXELS // w)
    for i0 in range(0, h, step):
        yb = ys[i0:i0 + step, None]
        xb = xs[None, :]
        hh, mm = gen.evaluate(p, ext, *np.broadcast_arrays(xb, yb))
        height[i0:i0 + step] = hh
        material[i0:i0 + step] = mm
    return HeightfieldTile(height, material, ext, periodic, name or gen.name)


# --------------------------------------------------------------------------
# Generators
# --------------------------------------------------------------------------


def weave(pattern, resolution, extent, *, yarn_width=WeaveParams.yarn_width,
          yarn_height=WeaveParams.yarn_height, crimp=WeaveParams.crimp) -> HeightfieldTile:
    """Top surface of a woven cloth, one pattern repeat per tile (thesis 3.2).

    Warp yarns run along y (warp ``c`` centred at ``x = (c + 0.5) X / C``),
    weft yarns along x (weft ``r`` at ``y = (r + 0.5) Y / R``). Each yarn has
    an elliptic cross-section standing on the floor ``z = 0``; its crown is
    ``yarn_height · s`` (``s = (X/C + Y/R) / 2``) where it lies on top of a
    crossing and ``(1 - crimp)`` of that where it passes under, blended with a
    cosine in between, so yarns dip under each other and stay level along
    floats. Gaps between yarns (``yarn_width < 1``) go down to the floor.

    Parameters
    ----------
    pattern : array_like or str
        ``(R, C)`` 0/1 interlacing matrix, 1 = warp over weft at crossing
        ``(r, c)``; or a name for :func:`pattern_from_spec`.
    resolution : sequence of 2 int
        ``(H, W)`` texels, each >= 2.
    extent : sequence of 2 float
        ``(X, Y)`` scene units.
    yarn_width, yarn_height, crimp : float
        See :class:`WeaveParams`.

    Returns
    -------
    HeightfieldTile
        Heights in ``[0, yarn_height · s]``; material 0 where the warp is on
        top, 1 where the weft is (floor texels take the nearer yarn's id).
    """
    p = WeaveParams(pattern=pattern, yarn_width=yarn_width, yarn_height=yarn_height, crimp=crimp)
    return _sample(GENERATORS["weave"], p, resolution, extent)


def corduroy(resolution, extent, *, ridges=CorduroyParams.ridges, depth=CorduroyParams.depth,
             flat_fraction=CorduroyParams.flat_fraction) -> HeightfieldTile:
    """Corduroy: parallel rounded wales running along y (thesis Fig. 6.17: one bump per tile).

    With wale spacing ``P = X / ridges`` and phase ``u = (x / P) mod 1``, each
    wale is a half ellipse centred at ``u = 0.5``, ``(1 - flat_fraction) P``
    wide and ``depth · P`` high; the rest is flat groove at z = 0.

    Parameters
    ----------
    resolution : sequence of 2 int
        ``(H, W)`` texels.
    extent : sequence of 2 float
        ``(X, Y)`` scene units.
    ridges, depth, flat_fraction
        See :class:`CorduroyParams`.

    Returns
    -------
    HeightfieldTile
        Constant along y; one material (id 0).
    """
    p = CorduroyParams(ridges=ridges, depth=depth, flat_fraction=flat_fraction)
    return _sample(GENERATORS["corduroy"], p, resolution, extent)


def plaid(resolution, extent, *, pleats=PlaidParams.pleats, pleat_depth=PlaidParams.pleat_depth,
          stitches=PlaidParams.stitches, knit_depth=PlaidParams.knit_depth,
          colours=PlaidParams.colours) -> HeightfieldTile:
    """Pleated knit with a two-colour pattern (the "plaid" sweater of thesis Table 6.1 / Fig. 6.17).

    The surface is pleats plus stitches: ``pleats`` rounded ribs (half
    ellipses ``pleat_depth · X/pleats`` high, running along y) carry a grid of
    ``nx × ny`` jersey stitches, each two yarn legs forming a V (elliptic
    ridges fading out at the stitch's top and bottom), ``knit_depth · X/nx``
    high. The material id of each stitch comes from ``colours`` repeated over
    the stitch grid (row 0 = the bottom stitch row).

    Parameters
    ----------
    resolution : sequence of 2 int
        ``(H, W)`` texels; the thesis tile is 64 × 128.
    extent : sequence of 2 float
        ``(X, Y)`` scene units.
    pleats, pleat_depth, stitches, knit_depth, colours
        See :class:`PlaidParams`.

    Returns
    -------
    HeightfieldTile
        Materials 0 and 1.
    """
    p = PlaidParams(pleats=pleats, pleat_depth=pleat_depth, stitches=stitches, knit_depth=knit_depth, colours=colours)
    return _sample(GENERATORS["plaid"], p, resolution, extent)


def vgroove(resolution, extent, *, slope) -> HeightfieldTile:
    """V-grooves (thesis Fig. 6.14): ``h(x) = slope · |x − X/2|`` on ``[0, X]``, constant along y.

    Ridges at the tile edges, the valley in the middle; sampled exactly at the
    texel centres, so tests can compare against analytic shadows.

    Parameters
    ----------
    resolution : sequence of 2 int
        ``(H, W)`` texels.
    extent : sequence of 2 float
        ``(X, Y)`` scene units.
    slope : float
        dz/dx of both faces, >= 0.

    Returns
    -------
    HeightfieldTile
        Material 0 on the left face (``x < X/2``, normal leaning to +x),
        1 on the right face.
    """
    p = VGrooveParams(slope=slope)
    return _sample(GENERATORS["vgroove"], p, resolution, extent)


def sine(resolution, extent, *, amplitude, periods=SineParams.periods) -> HeightfieldTile:
    """``h = amplitude · sin(2π px x / X) · sin(2π py y / Y)``; a zero period count drops that factor.

    Parameters
    ----------
    resolution : sequence of 2 int
        ``(H, W)`` texels.
    extent : sequence of 2 float
        ``(X, Y)`` scene units.
    amplitude : float
        Peak height, scene units.
    periods : sequence of 2 int
        ``(px, py)`` whole periods across the tile, >= 0.

    Returns
    -------
    HeightfieldTile
        One material (id 0).
    """
    p = SineParams(amplitude=amplitude, periods=periods)
    return _sample(GENERATORS["sine"], p, resolution, extent)


def flat(resolution, extent, height=FlatParams.height) -> HeightfieldTile:
    """A flat tile at ``height`` (scene units), one material (id 0)."""
    p = FlatParams(height=height)
    return _sample(GENERATORS["flat"], p, resolution, extent)


def _open_image(path: str):
    import OpenImageIO as oiio  # bundled with Blender; imported late to keep this module light

    if not os.path.isfile(path):
        raise InputError(f"{path}: no such image file")
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise InputError(f"{path}: cannot read the image: {_one_line(oiio.geterror()) or 'unknown format'}")
    return oiio, inp


def image_info(path) -> tuple:
    """``(H, W, channels)`` of an image file, reading only its header.

    Raises
    ------
    InputError
        Missing, unreadable or empty image.
    """
    path = os.fspath(path)
    _, inp = _open_image(path)
    try:
        spec = inp.spec()
        h, w, c = int(spec.height), int(spec.width), int(spec.nchannels)
    finally:
        inp.close()
    if h <= 0 or w <= 0 or c <= 0:
        raise InputError(f"{path}: the image is empty ({w}×{h}, {c} channels)")
    return h, w, c


def from_image(path, extent, *, height_scale=ImageParams.height_scale, periodic=True,
               channel=ImageParams.channel) -> HeightfieldTile:
    """A heightfield tile read from an image (EXR, PNG, TIFF: anything OpenImageIO reads).

    Integer images are normalized to [0, 1] (code value / type maximum), float
    images taken as they are; both are then multiplied by ``height_scale``.
    The file's first scanline is the top of the tile (largest y): array row
    ``i`` is scanline ``H - 1 - i``, as Blender loads images bottom-up.

    Parameters
    ----------
    path : str or os.PathLike
        Image file; subimage 0, MIP level 0.
    extent : sequence of 2 float
        ``(X, Y)`` scene units.
    height_scale : float
        Scene units per image unit, > 0.
    periodic : bool
        Whether the image tiles seamlessly.
    channel : int
        Channel to read.

    Returns
    -------
    HeightfieldTile
        ``(H, W)`` of the image, one material (id 0), named after the file stem.

    Raises
    ------
    InputError
        One line naming the path: missing or unreadable file, empty or
        volume image, missing channel, NaN/inf heights, non-positive extent or scale.
    """
    path = os.fspath(path)
    ext = validate_extent(extent, what=path)
    if not _is_real(height_scale) or not math.isfinite(height_scale) or height_scale <= 0:
        raise InputError(f"{path}: height_scale must be a finite number > 0, got {describe(height_scale)}")
    if not _is_int(channel) or channel < 0:
        raise InputError(f"{path}: channel must be an integer >= 0, got {describe(channel)}")
    oiio, inp = _open_image(path)
    try:
        spec = inp.spec()
        h, w, c = int(spec.height), int(spec.width), int(spec.nchannels)
        if h <= 0 or w <= 0 or c <= 0:
            raise InputError(f"{path}: the image is empty ({w}×{h}, {c} channels)")
        if int(spec.depth) > 1:
            raise InputError(f"{path}: volume images are not heightfields (depth {spec.depth})")
        if channel >= c:
            raise InputError(f"{path}: has {c} channel{'s' if c != 1 else ''}, channel {channel} does not exist")
        data = inp.read_image(0, 0, channel, channel + 1, spec.format)  # native type, so ints normalize exactly
        if data is None:
            raise InputError(f"{path}: cannot read the pixels: {_one_line(inp.geterror() or oiio.geterror())}")
    finally:
        inp.close()
    data = np.asarray(data).reshape(h, w)
    if data.dtype.kind in "iu":
        values = data.astype(np.float64) / float(np.iinfo(data.dtype).max)
    else:
        values = data.astype(np.float64)
    height = values[::-1] * float(height_scale)  # first scanline = top of the tile
    height, ext = validate_height(height, ext, what=path)
    return HeightfieldTile(height, np.zeros((h, w), dtype=np.int16), ext, periodic,
                           os.path.splitext(os.path.basename(path))[0])


def tile_from_generator(name: str, params, resolution, extent, periodic, *,
                        tile_name: Optional[str] = None) -> HeightfieldTile:
    """Build a tile by generator name (used by presets).

    Parameters
    ----------
    name : str
        A key of :data:`GENERATORS`.
    params : record or Mapping
        The generator's parameter record or a mapping of its keys (defaults
        fill omitted ones).
    resolution : sequence of 2 int or None
        ``(H, W)``; for ``"image"`` None takes the image's size, otherwise it
        must equal it.
    extent : sequence of 2 float
        ``(X, Y)`` scene units.
    periodic : bool
        Stored on the tile.
    tile_name : str, optional
        Name for the tile (default: the generator, or the image's stem).

    Returns
    -------
    HeightfieldTile

    Raises
    ------
    InputError
        Unknown generator, bad parameters, resolution or extent.
    """
    gen = _generator(name)
    p = _params(gen, params)
    if gen.evaluate is not None:
        return _sample(gen, p, resolution, extent, periodic=periodic, name=tile_name)
    tile = from_image(p.file, extent, height_scale=p.height_scale, periodic=periodic, channel=p.channel)
    if resolution is not None and tuple(resolution) != tile.resolution:
        raise InputError(f"{p.file}: the image is {tile.resolution[0]}×{tile.resolution[1]} (H×W), "
                         f"the resolution asked for is {resolution[0]}×{resolution[1]}")
    if tile_name is not None:
        tile = HeightfieldTile(tile.height, tile.material, tile.extent, tile.periodic, tile_name)
    return tile

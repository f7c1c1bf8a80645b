"""Analytic surfaces of the procedural heightfield generators and their registry.

Each surface is ``(params, extent, x, y) -> (height, material)`` for any
shapes that broadcast; periodicity comes from reducing positions modulo the
period, so the textile surfaces continue across the tile's edges without a seam.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Optional

import numpy as np

from ...core.errors import InputError
from ...core.schema import describe, did_you_mean, record_problems
from .params import CorduroyParams, FlatParams, ImageParams, PlaidParams, SineParams, VGrooveParams, WeaveParams
from .tile import validate_extent

__all__ = ["Generator", "GENERATORS", "find_generator", "generator_params", "material_count", "evaluate"]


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


def find_generator(name) -> Generator:
    """The :class:`Generator` called ``name``.

    Raises
    ------
    InputError
        Unknown name (with a "did you mean" hint and the known names).
    """
    gen = GENERATORS.get(name) if isinstance(name, str) else None
    if gen is None:
        raise InputError(f"unknown heightfield generator {name!r}{did_you_mean(name, GENERATORS)}; "
                         f"expected one of {', '.join(GENERATORS)}")
    return gen


def material_count(generator: str) -> int:
    """Number of material ids ``generator`` uses (a preset must define at least that many)."""
    return find_generator(generator).materials


def generator_params(gen: Generator, params):
    """``params`` as ``gen``'s parameter record.

    Parameters
    ----------
    gen : Generator
    params : record or Mapping
        The record itself, or a mapping of its keys (defaults fill omitted ones).

    Raises
    ------
    InputError
        Neither a record nor a mapping, or every problem of the mapping's values.
    """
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
        Its parameters (e.g. :class:`~.params.WeaveParams` or ``{"pattern": "plain"}``).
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
    gen = find_generator(generator)
    if gen.evaluate is None:
        raise InputError(f"{gen.name} heightfields have no analytic surface; sample the image with from_image")
    p = generator_params(gen, params)
    ext = validate_extent(extent)
    xb, yb = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    height, material = gen.evaluate(p, ext, xb, yb)
    height = np.array(np.broadcast_to(height, xb.shape), dtype=np.float64)
    material = np.array(np.broadcast_to(material, xb.shape), dtype=np.int16)
    return height, material

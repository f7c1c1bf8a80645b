"""Stitch colour charts (thesis 9.2.3, Figs. 9.3 and 9.8): which palette colour each stitch replication has.

A chart is either

* a PNG (or any 8-bit image OpenImageIO reads), one pixel per stitch, or
* a TOML file ``rows = [[i, i, …], …]`` of palette indices, the top row first
  (as a chart is drawn; knitting starts at the bottom row).

Row 0 of a :class:`~.model.Chart` is the bottom row. The palette is the
preset's ``[[materials]]`` (their albedos, linear Rec.709): a TOML index is
a material index; each distinct colour of an image is matched to the
nearest material albedo (distance in linear RGB, the image decoded from
sRGB). An image with more distinct colours than the palette has, two image
colours that would take the same material, or an index outside the palette
are refused with one line. Without a palette (``palette=None``) an image's
own colours, in order of first appearance from the bottom row, are the palette.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from ..core.errors import InputError
from ..core.images import read_image
from .model import Chart

__all__ = ["MAX_CHART_SIDE", "MAX_CHART_COLOURS", "read_chart", "chart_from_rows", "chart_from_image",
           "srgb_to_linear"]

#: Largest number of stitches along either side of a chart.
MAX_CHART_SIDE = 4096
#: Most colours an image chart may have when it is its own palette.
MAX_CHART_COLOURS = 64
_IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".tga", ".jpg", ".jpeg")


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] → linear (the IEC 61966-2-1 curve)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _check_shape(h: int, w: int, source: str) -> None:
    if h < 1 or w < 1 or h > MAX_CHART_SIDE or w > MAX_CHART_SIDE:
        raise InputError(f"chart {source}: {w}×{h} stitches; a chart has 1..{MAX_CHART_SIDE} stitches a side")


def chart_from_rows(rows, palette, names=(), source: str = "chart") -> Chart:
    """A chart from a matrix of palette indices, top row first.

    Parameters
    ----------
    rows : sequence of sequence of int
        Rectangular, non-empty.
    palette : (P,3) float
        Linear colours.
    names : sequence of str
    source : str
        For messages.

    Raises
    ------
    InputError
        Not a rectangular matrix of integers, or an index outside 0..P−1.
    """
    if not isinstance(rows, list) or not rows or not all(isinstance(r, list) and r for r in rows):
        raise InputError(f"chart {source}: 'rows' must be a non-empty list of non-empty lists of palette indices")
    if len({len(r) for r in rows}) != 1:
        raise InputError(f"chart {source}: every row must have the same number of stitches "
                         f"(got {sorted({len(r) for r in rows})})")
    if not all(isinstance(v, int) and not isinstance(v, bool) for r in rows for v in r):
        raise InputError(f"chart {source}: palette indices must be integers")
    idx = np.array(rows, dtype=np.int64)[::-1]
    _check_shape(*idx.shape, source)
    pal = np.asarray(palette, dtype=np.float64).reshape(-1, 3)
    if idx.min() < 0 or idx.max() >= len(pal):
        bad = int(idx.max()) if idx.max() >= len(pal) else int(idx.min())
        raise InputError(f"chart {source}: palette index {bad} is not in the palette of {len(pal)} colour"
                         f"{'' if len(pal) == 1 else 's'} (0..{len(pal) - 1}: the preset's [[materials]])")
    return Chart(indices=idx, palette=pal, names=tuple(names), source=source)


def chart_from_image(pixels: np.ndarray, palette=None, names=(), source: str = "chart") -> Chart:
    """A chart from an image, one pixel per stitch (row 0 the bottom row, as :func:`read_image` gives it).

    Parameters
    ----------
    pixels : (H,W,C) float
        sRGB-encoded values in [0, 1]; C >= 3 (alpha ignored) or 1 (grey).
    palette : (P,3) float or None
        Linear colours to match the image's colours to; None: the image's own.
    names : sequence of str
        Palette names (with ``palette``).
    source : str

    Raises
    ------
    InputError
        More distinct colours than the palette, two colours matching one
        palette colour, or (without a palette) more than MAX_CHART_COLOURS.
    """
    px = np.asarray(pixels, dtype=np.float64)
    if px.ndim != 3 or px.shape[2] not in (1, 2, 3, 4):
        raise InputError(f"chart {source}: expected an RGB or grey image, got shape {px.shape}")
    _check_shape(px.shape[0], px.shape[1], source)
    rgb = np.repeat(px[..., :1], 3, axis=2) if px.shape[2] < 3 else px[..., :3]
    q = np.clip(np.rint(rgb * 255.0), 0, 255).astype(np.int64)
    code = (q[..., 0] << 16) | (q[..., 1] << 8) | q[..., 2]
    flat = code.reshape(-1)
    uniq, first, inverse = np.unique(flat, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # colours in order of first appearance
    rank = np.empty(len(uniq), np.int64)
    rank[order] = np.arange(len(uniq))
    colours = srgb_to_linear(np.stack([(uniq >> 16) & 255, (uniq >> 8) & 255, uniq & 255], axis=1)[order] / 255.0)
    idx = rank[inverse].reshape(code.shape)
    hexes = [f"#{int(u):06x}" for u in uniq[order]]
    if palette is None:
        if len(colours) > MAX_CHART_COLOURS:
            raise InputError(f"chart {source}: {len(colours)} colours; an image chart without a palette has at most "
                             f"{MAX_CHART_COLOURS}")
        return Chart(indices=idx, palette=colours, names=tuple(hexes), source=source)
    pal = np.asarray(palette, dtype=np.float64).reshape(-1, 3)
    if len(colours) > len(pal):
        raise InputError(f"chart {source}: {len(colours)} colours ({', '.join(hexes[:8])}"
                         f"{', …' if len(hexes) > 8 else ''}), more than the {len(pal)} of the palette "
                         f"(the preset's [[materials]])")
    nearest = np.argmin(np.sum((colours[:, None] - pal[None]) ** 2, axis=2), axis=1)
    taken = {}
    for c, p in enumerate(nearest):
        if p in taken:
            raise InputError(f"chart {source}: colours {hexes[taken[p]]} and {hexes[c]} are both closest to palette "
                             f"colour {p}{f' ({names[p]})' if p < len(names) else ''}; give each its own material")
        taken[p] = c
    return Chart(indices=nearest[idx], palette=pal, names=tuple(names), source=source)


def read_chart(path, palette=None, names=()) -> Chart:
    """Read a stitch chart from a TOML matrix or an image.

    Parameters
    ----------
    path : path-like
        ``.toml`` (``rows = [[…], …]``, top row first) or an image.
    palette : (P,3) float or None
        The preset's material albedos (linear); required for a TOML chart.
    names : sequence of str
        Palette names.

    Returns
    -------
    Chart

    Raises
    ------
    InputError
        Missing file, a file that is neither a chart TOML nor an image, or a
        chart that does not fit the palette (module notes).
    """
    p = Path(path).expanduser()
    source = p.name
    if not p.is_file():
        raise InputError(f"chart {p}: no such file")
    if p.suffix.lower() == ".toml":
        try:
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
            raise InputError(f"chart {p}: not a readable TOML chart ({type(e).__name__}: {e})") from None
        if set(doc) - {"rows", "description", "name"} or "rows" not in doc:
            raise InputError(f"chart {p}: a TOML chart holds 'rows' (and optionally 'name', 'description'), "
                             f"got keys {sorted(doc)}")
        if palette is None:
            raise InputError(f"chart {p}: a TOML chart needs a palette (the preset's [[materials]])")
        return chart_from_rows(doc["rows"], palette, names, source)
    if p.suffix.lower() not in _IMAGE_SUFFIXES:
        raise InputError(f"chart {p}: expected a PNG (or other image) or a .toml chart, got {p.suffix or 'no suffix'}")
    try:
        pixels = read_image(str(p))
    except InputError as e:
        raise InputError(f"chart {p}: not an image ({str(e).split(': ', 1)[-1]})") from None
    return chart_from_image(pixels, palette, names, source)

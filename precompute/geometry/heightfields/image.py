"""Heightfield tiles read from image files (EXR, PNG, TIFF: anything OpenImageIO reads)."""

from __future__ import annotations

import math
import os

import numpy as np

from ...core.errors import InputError
from ...core.limits import MAX_RESOLUTION
from ...core.images import one_line
from ...core.schema import describe, is_int, is_real
from ...core.signals import deferred_cancel
from .params import ImageParams
from .tile import HeightfieldTile, validate_extent, validate_height

__all__ = ["image_info", "from_image"]


def _open_image(path: str):
    with deferred_cancel():  # a cancel inside nanobind's type set-up aborts the process
        import OpenImageIO as oiio  # bundled with Blender; imported late to keep this module light

    if not os.path.isfile(path):
        raise InputError(f"{path}: no such image file")
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise InputError(f"{path}: cannot read the image: {one_line(oiio.geterror()) or 'unknown format'}")
    return oiio, inp


def image_info(path) -> tuple:
    """``(H, W, channels)`` of an image file, reading only its header.

    Raises
    ------
    InputError
        Missing, unreadable or empty image, or a side over
        :data:`~precompute.core.limits.MAX_RESOLUTION`.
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
    if h > MAX_RESOLUTION or w > MAX_RESOLUTION:
        raise InputError(f"{path}: the image is {w}×{h}; each side must be at most {MAX_RESOLUTION} texels")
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
        One line naming the path: missing or unreadable file, empty, volume
        or too large image (a side over MAX_RESOLUTION), missing channel,
        NaN/inf heights, non-positive extent or scale.
    """
    path = os.fspath(path)
    ext = validate_extent(extent, what=path)
    if not is_real(height_scale) or not math.isfinite(height_scale) or height_scale <= 0:
        raise InputError(f"{path}: height_scale must be a finite number > 0, got {describe(height_scale)}")
    if not is_int(channel) or channel < 0:
        raise InputError(f"{path}: channel must be an integer >= 0, got {describe(channel)}")
    oiio, inp = _open_image(path)
    try:
        spec = inp.spec()
        h, w, c = int(spec.height), int(spec.width), int(spec.nchannels)
        if h <= 0 or w <= 0 or c <= 0:
            raise InputError(f"{path}: the image is empty ({w}×{h}, {c} channels)")
        if h > MAX_RESOLUTION or w > MAX_RESOLUTION:
            raise InputError(f"{path}: the image is {w}×{h}; each side must be at most {MAX_RESOLUTION} texels")
        if int(spec.depth) > 1:
            raise InputError(f"{path}: volume images are not heightfields (depth {spec.depth})")
        if channel >= c:
            raise InputError(f"{path}: has {c} channel{'s' if c != 1 else ''}, channel {channel} does not exist")
        data = inp.read_image(0, 0, channel, channel + 1, spec.format)  # native type, so ints normalize exactly
        if data is None:
            raise InputError(f"{path}: cannot read the pixels: {one_line(inp.geterror() or oiio.geterror())}")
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

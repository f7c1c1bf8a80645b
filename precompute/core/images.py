"""Reading and writing images with OpenImageIO, in Loomlight's conventions.

Arrays are indexed bottom-up: row 0 is the bottom of the image (v = 0),
which is how Blender loads images and how tile UVs run. Files are written
top-down as every format expects, so arrays are flipped on the way in and
out. EXR files carry no time stamp, so the same data gives the same bytes.
"""

from __future__ import annotations

import os
from typing import Optional, Sequence

import numpy as np

from .errors import InputError

_TYPES = {"half": "half", "float": "float", "uint8": "uint8", "uint16": "uint16"}


def _oiio():
    import OpenImageIO as oiio

    return oiio


def _one_line(message: str) -> str:
    """OpenImageIO error text (often several lines) as one line for an InputError."""
    return "; ".join(line.strip() for line in str(message).splitlines() if line.strip())


def write_image(
    path: str,
    array: np.ndarray,
    *,
    dtype: str = "half",
    channels: Optional[Sequence[str]] = None,
    attributes: Optional[dict] = None,
) -> None:
    """Write an (H,W) or (H,W,C) array (bottom-up rows) to an image file.

    Parameters
    ----------
    path : str
        Output file; the format follows the extension (.exr, .png, .tif).
    array : (H,W) or (H,W,C) array
        Pixel data, row 0 at the bottom. For uint8/uint16 outputs, floats in
        [0, 1] are quantized.
    dtype : {"half", "float", "uint8", "uint16"}
        Pixel type in the file.
    channels : sequence of str, optional
        Channel names (EXR), e.g. ``["R", "G", "B"]`` or ``["Y"]``.
    attributes : dict, optional
        Extra string/number metadata stored in the header.
    """
    oiio = _oiio()
    a = np.asarray(array)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3:
        raise ValueError(f"image arrays are (H,W) or (H,W,C), got {a.shape}")
    h, w, c = a.shape
    if dtype in ("uint8", "uint16"):
        scale = 255.0 if dtype == "uint8" else 65535.0
        data = np.clip(np.rint(np.asarray(a, np.float64) * scale), 0, scale)
        data = data.astype(np.uint8 if dtype == "uint8" else np.uint16)
    else:
        data = np.asarray(a, dtype=np.float32)
    data = np.ascontiguousarray(data[::-1])
    spec = oiio.ImageSpec(w, h, c, _TYPES[dtype])
    if channels is not None:
        spec.channelnames = tuple(channels)
    if path.lower().endswith(".exr"):
        spec.attribute("compression", "zip")
    # OpenImageIO stamps the write time unless told otherwise; keep files reproducible.
    spec.attribute("DateTime", "")
    for k, v in (attributes or {}).items():
        spec.attribute(k, v)
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise InputError(f"cannot write {path}: {_one_line(oiio.geterror())}")
    try:
        if not out.open(path, spec):
            raise InputError(f"cannot write {path}: {_one_line(out.geterror())}")
        if not out.write_image(data):
            raise InputError(f"cannot write {path}: {_one_line(out.geterror())}")
    finally:
        out.close()


def read_image(path: str, *, normalize_integers: bool = True) -> np.ndarray:
    """Read an image file into an (H,W,C) float32 array with row 0 at the bottom.

    Parameters
    ----------
    path : str
    normalize_integers : bool
        Integer formats come back scaled to [0, 1] (OpenImageIO's float
        conversion); float formats keep their values.

    Returns
    -------
    (H,W,C) float32
    """
    oiio = _oiio()
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise InputError(f"{path}: cannot read image ({_one_line(oiio.geterror()) or 'unknown format'})")
    try:
        spec = inp.spec()
        if spec.width <= 0 or spec.height <= 0:
            raise InputError(f"{path}: empty image")
        data = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if data is None:
            raise InputError(f"{path}: cannot read image ({_one_line(inp.geterror())})")
    finally:
        inp.close()
    a = np.asarray(data, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    return np.ascontiguousarray(a[::-1])


def image_info(path: str) -> dict:
    """Header facts of an image file: size, channels, pixel type."""
    oiio = _oiio()
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise InputError(f"{path}: cannot read image ({_one_line(oiio.geterror())})")
    try:
        s = inp.spec()
        return {
            "width": s.width, "height": s.height, "channels": list(s.channelnames),
            "format": str(s.format),
        }
    finally:
        inp.close()

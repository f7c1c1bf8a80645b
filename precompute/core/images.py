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

from .atomic import WriteError, reason, replacing
from .errors import InputError
from .signals import deferred_cancel

#: The last bytes of every complete PNG: the IEND chunk's type and CRC.
_PNG_END = b"IEND\xaeB`\x82"
_TYPES = {"half": "half", "float": "float", "uint8": "uint8", "uint16": "uint16"}


def _oiio():
    with deferred_cancel():  # a cancel inside nanobind's type set-up aborts the process
        import OpenImageIO as oiio

    return oiio


def one_line(message: str) -> str:
    """OpenImageIO error text (often several lines) as one line for an InputError.

    Parameters
    ----------
    message : str
        E.g. ``oiio.geterror()``.

    Returns
    -------
    str
        The non-blank lines, stripped and joined by ``"; "``.
    """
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
        Written atomically; a symlink is replaced by a file (callers resolve
        links with :func:`~precompute.core.atomic.output_target`).
    array : (H,W) or (H,W,C) array
        Pixel data, row 0 at the bottom. For uint8/uint16 outputs, floats in
        [0, 1] are quantized.
    dtype : {"half", "float", "uint8", "uint16"}
        Pixel type in the file.
    channels : sequence of str, optional
        Channel names (EXR), e.g. ``["R", "G", "B"]`` or ``["Y"]``.
    attributes : dict, optional
        Extra string/number metadata stored in the header.

    Raises
    ------
    WriteError
        The file cannot be written (``cannot write PATH: REASON``); an
        existing file is left as it was.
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
    with replacing(path) as tmp:
        _write_spec(oiio, str(tmp), path, spec, data)
        if path.lower().endswith(".png"):
            check_written(tmp, path)  # OpenImageIO reports a PNG cut short by a full disk as written


def _write_spec(oiio, tmp: str, shown: str, spec, data: np.ndarray) -> None:
    """Write ``data`` with ``spec`` to ``tmp``; any OpenImageIO error raises :class:`WriteError` naming ``shown``."""
    out = oiio.ImageOutput.create(tmp)
    if out is None:
        raise WriteError(shown, first_line(oiio.geterror()) or "unknown image format")
    opened = False
    try:
        opened = out.open(tmp, spec)
        ok = opened and out.write_image(data)
        err = out.geterror()
    finally:
        closed = out.close() if opened else True
    err = err or (out.geterror() if not closed else "")
    if not ok or not closed or err:
        raise WriteError(shown, _disk_reason(tmp) or first_line(err) or "the image library reported a failure")


def _disk_reason(path: str) -> str:
    """Why the disk refuses more bytes at the end of ``path`` ("File too large", "No space left …"), or ""."""
    try:
        with open(path, "ab") as f:
            f.write(b"\0" * 65536)
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        return reason(exc)
    return ""


def first_line(message: str) -> str:
    """The first non-blank line of an OpenImageIO error text (they repeat one cause per row).

    Parameters
    ----------
    message : str

    Returns
    -------
    str
        Stripped; empty when ``message`` is blank.
    """
    return next((line.strip() for line in str(message).splitlines() if line.strip()), "")


def check_written(path, shown) -> None:
    """Check that the image file ``path``, written by someone else (Blender), decodes whole.

    Parameters
    ----------
    path : str or os.PathLike
        The file just written (a temporary sibling).
    shown : str or os.PathLike
        The output as the user named it, for the message.

    Raises
    ------
    WriteError
        The file is missing, cut short (a full disk) or does not decode.
    """
    oiio = _oiio()
    if str(path).lower().endswith(".png") and not _ends_with(path, _PNG_END):
        # Checked before decoding: libpng prints its own complaint about a cut-short file.
        raise WriteError(shown, _disk_reason(str(path)) or "the written PNG is incomplete")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise WriteError(shown, _disk_reason(str(path)) or first_line(oiio.geterror()) or "nothing was written")
    try:
        spec = inp.spec()
        data = inp.read_image(0, 0, 0, spec.nchannels, "float")
        err = inp.geterror()
    finally:
        inp.close()
    if data is None or err:
        raise WriteError(shown, _disk_reason(str(path)) or f"the written image is incomplete ({first_line(err)})")


def _ends_with(path, tail: bytes) -> bool:
    """Whether the file ``path`` ends with the bytes ``tail`` (False where it cannot be read)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            if f.tell() < len(tail):
                return False
            f.seek(-len(tail), os.SEEK_END)
            return f.read() == tail
    except OSError:
        return False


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
        raise InputError(f"{path}: cannot read image ({one_line(oiio.geterror()) or 'unknown format'})")
    try:
        spec = inp.spec()
        if spec.width <= 0 or spec.height <= 0:
            raise InputError(f"{path}: empty image")
        data = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if data is None:
            raise InputError(f"{path}: cannot read image ({one_line(inp.geterror())})")
    finally:
        inp.close()
    a = np.asarray(data, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    return np.ascontiguousarray(a[::-1])


def image_info(path: str) -> dict:
    """Header facts of an image file: size, channels, pixel type."""
    oiio = _oiio()
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise InputError(f"{path}: cannot read image ({one_line(oiio.geterror())})")
    try:
        s = inp.spec()
        return {
            "width": s.width, "height": s.height, "channels": list(s.channelnames),
            "format": str(s.format),
        }
    finally:
        inp.close()

"""Heightfield images: heights read from an Image data-block, written to and sized from files.

Blender stores image rows bottom-up; the heights here are top row first,
like the heightfield preset's image file (``[heightfield.image]``).
"""

from pathlib import Path

import numpy as np

from ...precompute.core import images
from ...precompute.core.errors import InputError


def image_heights(image) -> np.ndarray:
    """Heights of an image data-block, top row first.

    Parameters
    ----------
    image : bpy.types.Image

    Returns
    -------
    numpy.ndarray
        float32, shape (H, W): the red channel of ``Image.pixels`` (grey
        images have R = G = B), values as Blender stores them (bytes / 255 for
        8-bit images, no colour conversion), rows flipped because Blender
        stores them bottom-up.

    Raises
    ------
    InputError
        The image has no pixels (missing file) or non-finite values.
    """
    width, height = image.size
    channels = image.channels
    if width == 0 or height == 0 or channels == 0:
        raise InputError(f"image {image.name!r} has no pixels (is its file missing?)")
    buf = np.empty(width * height * channels, dtype=np.float32)
    image.pixels.foreach_get(buf)
    heights = np.ascontiguousarray(buf.reshape(height, width, channels)[::-1, :, 0])
    if not np.isfinite(heights).all():
        raise InputError(f"image {image.name!r} has non-finite pixel values")
    return heights


def write_height_exr(path: Path, heights: np.ndarray) -> None:
    """Write ``heights`` (float32, (H, W), top row first) as a one-channel (``Y``) float OpenEXR.

    Raises InputError when the file cannot be written.
    """
    # write_image takes rows bottom-up (and flips them back on the way out).
    images.write_image(str(path), np.asarray(heights, dtype=np.float32)[::-1], dtype="float", channels=("Y",))


def image_file_size(path: Path) -> tuple[int, int]:
    """(rows, columns) of an image file, read from its header (InputError if it cannot be read)."""
    info = images.image_info(str(path))
    return info["height"], info["width"]

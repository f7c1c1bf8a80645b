"""Names and packing rules of the bundle format (``docs/bundle-format.md``).

The constants name the directory and its manifest; the packing helpers lay
stacks of equally sized images out as one atlas image and per-entry values
of a vertex table out as a "table image". Writers and product codecs both
use them, so this module depends on nothing but numpy and the errors.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import BundleError

#: Value of the manifest's ``format`` key.
FORMAT = "loomlight-bundle"
#: Manifest schema version this code writes and reads.
SCHEMA = 1
#: File name of the manifest inside ``NAME.loom/``.
MANIFEST = "bundle.json"
#: Suffix of a bundle directory.
SUFFIX = ".loom"
#: Entries per row of a vertex-table image (:func:`to_table_image`).
TABLE_WIDTH = 1024


# ------------------------------------------------------------------ atlases
def atlas_layout(count: int) -> tuple[int, int]:
    """Tile grid of an atlas of ``count`` equally sized images.

    Parameters
    ----------
    count : int
        Number of images.

    Returns
    -------
    (int, int)
        (rows, columns): ``columns = ceil(sqrt(count))``, as few rows as hold them.
    """
    cols = int(np.ceil(np.sqrt(count)))
    rows = int(np.ceil(count / cols))
    return rows, cols


def to_atlas(stack: np.ndarray) -> np.ndarray:
    """Lay a stack of images out as one atlas.

    Parameters
    ----------
    stack : (N,H,W,C) array
        Equally sized images, any dtype.

    Returns
    -------
    (R·H, Q·W, C) array of the same dtype
        Tile k at tile row k // Q, column k % Q (rows bottom-up, as the
        images are); ``(R, Q) = atlas_layout(N)``; unused tiles are 0.
    """
    n, h, w, c = stack.shape
    rows, cols = atlas_layout(n)
    out = np.zeros((rows * h, cols * w, c), dtype=stack.dtype)
    for k in range(n):
        r, q = divmod(k, cols)
        out[r * h:(r + 1) * h, q * w:(q + 1) * w] = stack[k]
    return out


def from_atlas(atlas: np.ndarray, count: int, tile: tuple[int, int]) -> np.ndarray:
    """Inverse of :func:`to_atlas`.

    Parameters
    ----------
    atlas : (R·H, Q·W, C) array
    count : int
        N, images in the atlas.
    tile : (int, int)
        (H, W) of one image.

    Returns
    -------
    (N,H,W,C) array of the atlas's dtype

    Raises
    ------
    BundleError
        If the atlas does not have the size of ``count`` tiles of ``tile``.
    """
    h, w = tile
    rows, cols = atlas_layout(count)
    if atlas.shape[0] != rows * h or atlas.shape[1] != cols * w:
        raise BundleError(f"atlas of {atlas.shape[1]}×{atlas.shape[0]} does not hold {count} tiles of {w}×{h}")
    out = np.empty((count, h, w, atlas.shape[2]), dtype=atlas.dtype)
    for k in range(count):
        r, q = divmod(k, cols)
        out[k] = atlas[r * h:(r + 1) * h, q * w:(q + 1) * w]
    return out


# ------------------------------------------------------------- vertex tables
def table_width(count: int) -> int:
    """Columns of the table image of ``count`` entries: ``min(count, TABLE_WIDTH)``, at least 1."""
    return max(1, min(int(count), TABLE_WIDTH))


def to_table_image(values: np.ndarray) -> np.ndarray:
    """Lay per-entry values of a vertex table out as an image.

    Parameters
    ----------
    values : (T,C) or (T,) array

    Returns
    -------
    (ceil(T/W), W, C) array of the same dtype
        Entry e at row e // W, column e % W, ``W = table_width(T)``; the
        last row is zero padded.
    """
    v = np.asarray(values)
    if v.ndim == 1:
        v = v[:, None]
    t, c = v.shape
    w = table_width(t)
    rows = -(-t // w)
    out = np.zeros((rows * w, c), dtype=v.dtype)
    out[:t] = v
    return out.reshape(rows, w, c)


def from_table_image(image: np.ndarray, count: int) -> np.ndarray:
    """Inverse of :func:`to_table_image`.

    Parameters
    ----------
    image : (rows, W, C) or (rows, W) array
    count : int
        T, entries in the table.

    Returns
    -------
    (T,C) array of the image's dtype

    Raises
    ------
    BundleError
        If the image does not have rows of ``table_width(count)`` entries
        or holds fewer than ``count``.
    """
    a = np.asarray(image)
    if a.ndim == 2:
        a = a[..., None]
    w = table_width(count)
    if a.shape[1] != w or a.shape[0] * a.shape[1] < count:
        raise BundleError(f"table image of {a.shape[1]}×{a.shape[0]} does not hold {count} entries in rows of {w}")
    return a.reshape(-1, a.shape[2])[:count]


def per_sample_image(kind: str, shape, values: np.ndarray) -> np.ndarray:
    """Per-sample values of a mesh surface as the image that stores them.

    Parameters
    ----------
    kind : str
        ``"atlas"`` or ``"vertices"``.
    shape : tuple of int
        Sample shape: (rows, cols) of an atlas, (T,) of a vertex table.
    values : (T,...) array
        One row of C values per sample, T = prod(shape).

    Returns
    -------
    (rows, cols, C) array for an atlas, the table image (:func:`to_table_image`) for a vertex table.
    """
    t = int(np.prod(shape))
    v = np.asarray(values).reshape(t, -1)
    if kind == "atlas":
        return v.reshape(tuple(shape) + (v.shape[1],))
    return to_table_image(v)


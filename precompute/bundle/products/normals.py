"""Codec of the ``normals`` product: unit normals of a heightfield tile (RGB half EXR)."""

from __future__ import annotations

import numpy as np

from ..schema import Key

NAME = "normals"
FILENAME = "normals.exr"

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "file": Key("file", "unit normals, (H, W, 3), z up", channels=3, dtype="half", unit=True),
}


def write(writer, normals: np.ndarray) -> dict:
    """Write (H,W,3) unit normals as an RGB half EXR; return the manifest entry."""
    return {"file": writer.image(FILENAME, normals, dtype="half", channels=["R", "G", "B"])}


def read(bundle, entry: dict) -> np.ndarray:
    """(H,W,3) float32 unit normals (renormalized after the half precision of the file).

    Raises
    ------
    BundleError
        If the file is not 3 channels of the tile's size, holds non-finite
        values or a zero normal.
    """
    where = f"products.{NAME}.file"
    n = bundle.read_file(entry["file"], where=where, key=ENTRY["file"], size=bundle.tile_size).astype(np.float64)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    if not np.all(length > 0):
        bundle.fail(where, f"unit normals in {entry['file']}", f"{int(np.sum(length == 0))} zero normals")
    return (n / length).astype(np.float32)

"""Codec of the ``height`` product: the heights of a heightfield tile (one float EXR)."""

from __future__ import annotations

import numpy as np

from ..schema import Key

NAME = "height"
FILENAME = "height.exr"

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "file": Key("file", "heights in scene units, (H, W), channel `Y`", channels=1, dtype="float"),
}


def write(writer, height: np.ndarray) -> dict:
    """Write (H,W) heights as a float32 single-channel EXR; return the manifest entry."""
    return {"file": writer.image(FILENAME, np.asarray(height).astype(np.float32), dtype="float", channels=["Y"])}


def read(bundle, entry: dict) -> np.ndarray:
    """(H,W) float32 heights (finite; the size of the tile)."""
    return bundle.read_file(entry["file"], where=f"products.{NAME}.file", key=ENTRY["file"],
                            size=bundle.tile_size)[..., 0]

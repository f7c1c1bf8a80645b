"""Codec of the ``scatter_regions`` product: indirect-light maps per direction region (thesis 6.2, 6.5).

One RGB half atlas of the K maps plus the centres and the exponent in the
manifest entry.
"""

from __future__ import annotations

import numpy as np

from ...transport.scatter_regions import ScatterRegions
from ..layout import atlas_layout, to_atlas
from ..schema import Key
from .visibility import LAYOUT

NAME = "scatter_regions"
#: File name of the atlas.
FILENAME = "scatter_regions.exr"

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "file": Key("file", "atlas of the K indirect-light maps", channels=3, dtype="half",
                ranges=((0, None), (0, None), (0, None))),
    "centres": Key("vectors", "K region centres", unit=True),
    "exponent": Key("number", "region weight exponent", minimum=0),
    "layout": LAYOUT,
    "view": Key("vector", "view direction of the maps", required=False),
    "irradiance": Key("number", "irradiance of the light", required=False),
    "mean": Key("list", "tile average RGB per region", required=False, item=Key("numbers", length=3)),
}


def write(writer, regions: ScatterRegions) -> dict:
    """Write the maps as one atlas; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    regions : ScatterRegions
        ``maps`` (K,H,W,3) float32, ``centres`` (K,3) float64.

    Returns
    -------
    dict
    """
    k, h, w, _ = regions.maps.shape
    return {
        "file": writer.image(FILENAME, to_atlas(regions.maps), dtype="half", channels=["R", "G", "B"]),
        "centres": regions.centres.tolist(),
        "exponent": float(regions.exponent),
        "layout": {"tiles": int(k), "tile_size": [int(h), int(w)], "columns": atlas_layout(k)[1]},
        "view": [0.0, 0.0, 1.0],
        "irradiance": 1.0,
        "mean": regions.maps.reshape(k, -1, 3).mean(axis=1).tolist(),
    }


def read(bundle, entry: dict) -> ScatterRegions:
    """The :class:`~precompute.transport.scatter_regions.ScatterRegions` of a manifest entry.

    Parameters
    ----------
    bundle : Bundle
        Its ``tile["resolution"]`` gives (H, W) of each map.
    entry : dict

    Returns
    -------
    ScatterRegions
        ``maps`` (K,H,W,3) float32.
    """
    c = np.asarray(entry["centres"], dtype=np.float64)
    where = f"products.{NAME}.file"
    atlas = bundle.read_file(entry["file"], where=where, key=ENTRY["file"])
    maps = bundle.unpack_atlas(where, atlas, len(c), bundle.tile_size)
    return ScatterRegions(centres=c, exponent=float(entry["exponent"]), maps=maps.astype(np.float32))

"""Codec of the ``shadow_fractions`` product: region shadow fractions of a mesh tile's samples (thesis 7.2).

K regions packed four to an RGBA half image (region 4j + c is channel c of
``shadow_fractions_{j}.exr``), each image laid out like the surface samples.
"""

from __future__ import annotations

import numpy as np

from ...visibility.shadows.fractions import ShadowFractions
from ..layout import per_sample_image
from ..schema import Key
from .surface import KIND, SHAPE, read_per_sample

NAME = "shadow_fractions"

#: Schema of one packed image: four regions' fractions.
_PACKED = Key("file", "fractions of regions 4j … 4j + 3", channels=4, dtype="half",
              ranges=((0, 1), (0, 1), (0, 1), (0, 1)))

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "kind": KIND,
    "shape": SHAPE,
    "files": Key("list", "ceil(K/4) packed images", item=_PACKED),
    "centres": Key("vectors", "K region centres", unit=True),
    "exponent": Key("number", "region weight exponent", minimum=0),
    "regions": Key("int", "K", minimum=1),
    "packing": Key("str", "how regions map to channels", required=False),
}


def write(writer, fractions: ShadowFractions, *, surface) -> dict:
    """Write the packed fractions; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    fractions : ShadowFractions
        (T,K) fractions of the surface's samples.
    surface : Surface
        The samples' surface (its ``kind`` and ``shape`` give the image layout).

    Returns
    -------
    dict
    """
    kind = surface.kind
    shape = [int(x) for x in surface.shape]
    packed = fractions.pack(np.float16)  # (ceil(K/4), *shape, 4)
    files = []
    for j in range(packed.shape[0]):
        img = packed[j] if kind == "atlas" else per_sample_image(kind, shape, packed[j])
        files.append(writer.image(f"shadow_fractions_{j}.exr", img, dtype="half", channels=["R", "G", "B", "A"]))
    return {
        "kind": kind, "shape": shape, "files": files, "centres": fractions.centres.tolist(),
        "exponent": float(fractions.exponent), "regions": int(fractions.n_regions),
        "packing": "region 4j + c is channel c of files[j]",
    }


def read(bundle, entry: dict) -> ShadowFractions:
    """The :class:`~precompute.visibility.shadows.fractions.ShadowFractions` of the entry."""
    centres = np.asarray(entry["centres"], dtype=np.float64).reshape(-1, 3)
    k = len(centres)
    if entry["regions"] != k:
        bundle.fail(f"products.{NAME}.regions", f"{k} (the number of centres)", str(entry["regions"]))
    if len(entry["files"]) != -(-k // 4):
        bundle.fail(f"products.{NAME}.files", f"{-(-k // 4)} files (four regions each)", f"{len(entry['files'])} files")
    shape = tuple(entry["shape"])
    packed = [read_per_sample(bundle, entry, f, f"products.{NAME}.files[{j}]", _PACKED).reshape(shape + (4,))
              for j, f in enumerate(entry["files"])]
    return ShadowFractions.unpack(np.stack(packed), centres, float(entry["exponent"]))

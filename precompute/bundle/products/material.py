"""Codec of the ``material`` product: the micro BRDF maps of a heightfield tile.

``material.exr`` holds albedo (RGB) and the specular weight (A) as half;
``material_lobe.exr`` the lobe exponent (R) and the lobe flag (G, 1 for
Blinn-Phong) as float. The manifest entry lists the preset's materials too.
"""

from __future__ import annotations

import numpy as np

from ...core.microbrdf import MicroBRDF
from ..schema import Key

NAME = "material"

#: Schema of one material record (also the ``mesh_materials`` product's).
MATERIAL = Key("dict", "a material record", fields={
    "name": Key("str", "material name", required=False),
    "albedo": Key("numbers", "Lambert albedo RGB", length=3, minimum=0),
    "specular": Key("number", "specular coefficient ks", minimum=0),
    "exponent": Key("number", "lobe exponent", minimum=0),
    "lobe": Key("str", "lobe", choices=("phong", "blinn-phong")),
})

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "file": Key("file", "R, G, B = albedo, A = specular coefficient ks", channels=4, dtype="half",
                ranges=((0, 1), (0, 1), (0, 1), (0, None))),
    "lobe_file": Key("file", "R = lobe exponent, G = 1 for Blinn–Phong, 0 for Phong", channels=2, dtype="float",
                     ranges=((0, None), (0, 1))),
    "materials": Key("list", "the preset's materials in material-id order", item=MATERIAL),
}


def write(writer, brdf: MicroBRDF, *, materials: list) -> dict:
    """Write the maps of a per-texel micro BRDF; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    brdf : MicroBRDF
        ``albedo`` (H,W,3), ``specular``/``exponent`` (H,W) float32, ``blinn`` (H,W) bool.
    materials : list of dict
        The tile's material records as plain dicts (``name``, ``albedo``, ``specular``, ``exponent``, ``lobe``).

    Returns
    -------
    dict
    """
    mat = np.concatenate([brdf.albedo, brdf.specular[..., None]], axis=-1)
    lobe = np.stack([brdf.exponent, brdf.blinn.astype(np.float32)], axis=-1)
    return {
        "file": writer.image("material.exr", mat, dtype="half", channels=["R", "G", "B", "A"]),
        "lobe_file": writer.image("material_lobe.exr", lobe, dtype="float", channels=["R", "G"]),
        "materials": list(materials),
    }


def read(bundle, entry: dict) -> dict:
    """The maps: ``albedo`` (H,W,3), ``specular`` (H,W), ``exponent`` (H,W) float32, ``blinn`` (H,W) bool."""
    a = bundle.read_file(entry["file"], where=f"products.{NAME}.file", key=ENTRY["file"], size=bundle.tile_size)
    lobe = bundle.read_file(entry["lobe_file"], where=f"products.{NAME}.lobe_file", key=ENTRY["lobe_file"],
                            size=bundle.tile_size)
    return {
        "albedo": a[..., :3], "specular": a[..., 3],
        "exponent": lobe[..., 0], "blinn": lobe[..., 1] > 0.5,
    }

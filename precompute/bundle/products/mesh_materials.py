"""Codec of the ``mesh_materials`` product: the materials of a mesh tile, per material id (manifest only)."""

from __future__ import annotations

import numpy as np

from ..schema import Key
from .material import MATERIAL

NAME = "mesh_materials"

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "materials": Key("list", "micro BRDF per material id", item=MATERIAL),
    "names": Key("strs", "the mesh's material names (may be shorter, or hold empty names)"),
}


def write(writer, materials: list, *, names) -> dict:
    """The manifest entry of a mesh tile's materials (no files).

    Parameters
    ----------
    writer : BundleWriter
        Unused: the product lives in the manifest only.
    materials : list of dict
        Material records as plain dicts, index = material id.
    names : sequence of str
        The mesh's material names (may be shorter than ``materials`` or hold empty names).

    Returns
    -------
    dict
    """
    return {"materials": list(materials), "names": list(names)}


def read(bundle, entry: dict) -> dict:
    """Per material id: ``names`` (list of str), ``albedo`` (M,3), ``specular``, ``exponent`` (M,) float32,
    ``blinn`` (M,) bool, ``lobe`` (list of str) and ``materials`` (the manifest's dicts)."""
    mats = entry["materials"]
    names = list(entry.get("names") or [])
    names = [names[i] if i < len(names) and names[i] else (m.get("name") or f"material {i}")
             for i, m in enumerate(mats)]
    return {
        "names": names,
        "albedo": np.asarray([m["albedo"] for m in mats], dtype=np.float32).reshape(-1, 3),
        "specular": np.asarray([m["specular"] for m in mats], dtype=np.float32),
        "exponent": np.asarray([m["exponent"] for m in mats], dtype=np.float32),
        "blinn": np.asarray([m["lobe"] == "blinn-phong" for m in mats], dtype=bool),
        "lobe": [m["lobe"] for m in mats],
        "materials": mats,
    }

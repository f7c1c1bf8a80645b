"""Codec of the ``brdf`` product: a tabulated BRDF (thesis 6.5, 7.4.1) as two (L,V) float RGB EXRs."""

from __future__ import annotations

import numpy as np

from ...measure.gonio import BRDFTable
from ..schema import Key

NAME = "brdf"

#: Schema of one table image: L rows, V columns.
_TABLE = Key("file", "(L, V) RGB samples in 1/sr, without cos θ_l", channels=3, dtype="float",
             ranges=((0, None), (0, None), (0, None)))

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "lights": Key("vectors", "L light directions", unit=True),
    "views": Key("vectors", "V view directions", unit=True),
    "files": Key("dict", "the two tables", fields={"values": _TABLE, "direct": _TABLE}),
    "transparency": Key("numbers", "V fractions of light passing straight through", minimum=0),
    "bounces": Key("int", "scattering bounces", minimum=0),
    "shadowing": Key("str", "structure used for shadowing and masking", required=False),
    "resolution": Key("ints", "tile resolution or surface shape simulated", required=False, nullable=True),
    "sphere": Key("bool", "a BSDF over the whole sphere", required=False),
    "rays": Key("int", "rays per side of the ray grid", required=False, minimum=1),
}


def write(writer, table: BRDFTable, **details) -> dict:
    """Write the table; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    table : BRDFTable
        ``values`` and ``direct`` (L,V,3) float32.
    **details
        Further manifest keys of the entry (``shadowing``, ``resolution``, ``sphere``, ``rays`` …).

    Returns
    -------
    dict
    """
    return {
        "lights": table.lights.tolist(), "views": table.views.tolist(),
        "files": {
            "values": writer.image("brdf.exr", table.values, dtype="float", channels=["R", "G", "B"]),
            "direct": writer.image("brdf_direct.exr", table.direct, dtype="float", channels=["R", "G", "B"]),
        },
        "transparency": table.transparency.tolist(),
        "bounces": table.bounces,
        **details,
    }


def read(bundle, entry: dict) -> BRDFTable:
    """The :class:`~precompute.measure.gonio.BRDFTable`: ``lights`` (L,3), ``views`` (V,3), ``values`` (L,V,3)."""
    lights = np.asarray(entry["lights"], dtype=np.float64)
    views = np.asarray(entry["views"], dtype=np.float64)
    if len(entry["transparency"]) != len(views):
        bundle.fail(f"products.{NAME}.transparency", f"{len(views)} values (one per view)",
                    f"{len(entry['transparency'])} values")
    vals, direct = (bundle.read_file(entry["files"][key], where=f"products.{NAME}.files.{key}", key=_TABLE,
                                     size=(len(lights), len(views))) for key in ("values", "direct"))
    return BRDFTable(
        lights=lights, views=views, values=vals.astype(np.float32), direct=direct.astype(np.float32),
        transparency=np.asarray(entry["transparency"], dtype=np.float32), bounces=int(entry["bounces"]),
    )

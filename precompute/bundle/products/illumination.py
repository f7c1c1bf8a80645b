"""Codec of the ``illumination`` product: baked radiance maps of a heightfield tile for a few lights.

Per light two RGB half EXRs, ``light{i}_direct.exr`` and ``light{i}_total.exr``.
"""

from __future__ import annotations

import numpy as np

from ..schema import Key

NAME = "illumination"

#: Schema of a radiance map file.
_RADIANCE = Key("file", "radiance toward `view`, (H, W, 3)", channels=3, dtype="half",
                ranges=((0, None), (0, None), (0, None)))

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "view": Key("vector", "view direction of all maps"),
    "bounces": Key("int", "scattering bounces", minimum=0),
    "shadows": Key("str", "how shadows were found", required=False),
    "irradiance": Key("number", "irradiance of the light", required=False),
    "environment": Key("numbers", "environment radiance RGB", length=3, minimum=0),
    "maps": Key("list", "one per light", item=Key("dict", "the maps of one light", fields={
        "light": Key("vector", "light direction"),
        "direct": _RADIANCE,
        "total": _RADIANCE,
        "mean_direct": Key("numbers", "tile average RGB", length=3),
        "mean_total": Key("numbers", "tile average RGB", length=3),
    })),
}


def write(writer, maps, *, view, bounces: int, environment) -> dict:
    """Write the maps; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    maps : sequence of (light, result)
        Light direction (3,) and its transport result with ``direct`` and ``total`` (H,W,3) float32.
    view : (3,) float
        View direction of all maps (normalized here).
    bounces : int
    environment : (3,) float
        Environment radiance of the bake.

    Returns
    -------
    dict
    """
    entries = []
    for i, (light, res) in enumerate(maps):
        entries.append({
            "light": np.asarray(light).tolist(),
            "direct": writer.image(f"light{i}_direct.exr", res.direct, dtype="half", channels=["R", "G", "B"]),
            "total": writer.image(f"light{i}_total.exr", res.total, dtype="half", channels=["R", "G", "B"]),
            "mean_direct": res.direct.reshape(-1, 3).mean(axis=0).tolist(),
            "mean_total": res.total.reshape(-1, 3).mean(axis=0).tolist(),
        })
    v = np.asarray(view, dtype=np.float64)
    return {
        "view": list(map(float, v / np.linalg.norm(v))),
        "bounces": int(bounces), "shadows": "rays", "irradiance": 1.0,
        "environment": list(map(float, environment)), "maps": entries,
    }


def read(bundle, entry: dict) -> list:
    """A list of dicts with ``light``, ``view`` (3,) float64 and ``direct``, ``total`` (H,W,3) float32."""
    out = []
    for i, m in enumerate(entry["maps"]):
        out.append({
            "light": np.asarray(m["light"], dtype=np.float64),
            "view": np.asarray(entry["view"], dtype=np.float64),
            **{key: bundle.read_file(m[key], where=f"products.{NAME}.maps[{i}].{key}", key=_RADIANCE,
                                     size=bundle.tile_size) for key in ("direct", "total")},
        })
    return out

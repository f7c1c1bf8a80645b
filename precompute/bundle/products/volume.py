"""Codec of the ``volume`` product: a knit volume (thesis chapter 9), every mip level, as EXR atlases of z-slices.

Per level k (shape Z×Y×X) the files are atlases of its Z slices (slice k at
atlas tile k, the layout of :func:`~precompute.bundle.layout.to_atlas`;
each tile is one Y×X slice, row j = voxel row j):

* ``volume_{k}.exr`` — RGBA half: RGB the unit fibre direction, A the opacity;
* ``volume_{k}_ids.exr`` — RG float: R the material id, G the role (0 loop, 1 leg);
* ``volume_{k}_shadow.exr`` — RGBA half atlas of G·Z tiles, tile g·Z + z holding
  the shadow fractions of directions 4g … 4g + 3 of slice z (G = ceil(S/4));
* ``volume_{k}_scatter.exr`` — the same layout for the scattering factors (optional).

The chart, if any, is ``volume_chart.exr`` (one float channel: the palette
index of each stitch, row 0 the bottom row) with its palette in the manifest.
"""

from __future__ import annotations

import numpy as np

from ...volume.model import Chart, Volume, VolumeLevel
from ..layout import atlas_layout, to_atlas
from ..schema import Key

NAME = "volume"

_DIRECTION = Key("file", "atlas of Z slices: RGB unit fibre direction ((0,0,0) where empty), A opacity of one "
                 "voxel step", channels=4, dtype="half", ranges=((-1, 1), (-1, 1), (-1, 1), (0, 1)))
_IDS = Key("file", "atlas of Z slices: R material id, G role (0 loop, 1 leg)", channels=2, dtype="float",
           ranges=((0, None), (0, 1)))
_SHADOW = Key("file", "atlas of G·Z slices (tile g·Z + z: directions 4g … 4g+3 of slice z)", channels=4,
              dtype="half", ranges=((0, 1), (0, 1), (0, 1), (0, 1)), nullable=True)
_SCATTER = Key("file", "as `shadow`: shadowed + in-scattered light factor (9.3.3)", channels=4, dtype="half",
               ranges=((0, None), (0, None), (0, None), (0, None)), required=False, nullable=True)

_LEVEL = Key("dict", "one mip level", fields={
    "shape": Key("ints", "[Z, Y, X] voxels", length=3, minimum=1),
    "step": Key("number", "voxel z size: the path length the opacity is of", minimum=0),
    "direction": _DIRECTION,
    "ids": _IDS,
    "shadow": _SHADOW,
    "scatter": _SCATTER,
    "atlas": Key("dict", "atlas grid of the level's files: `tiles` (Z), `columns`", required=False),
})

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "bounds": Key("list", "[[x0, y0, z0], [x1, y1, z1]]: the box level 0 spans (x, y one period)", length=2,
                  item=Key("vector")),
    "directions": Key("vectors", "S shadow directions", unit=True),
    "levels": Key("list", "mip levels, level 0 first, down to 1×1×1", item=_LEVEL),
    "fibre_radius": Key("number", "length-weighted mean fibre radius of the opacity", minimum=0),
    "material_names": Key("strs", "name of material id k"),
    "stitches": Key("ints", "[columns, rows] of stitches in one period", length=2, minimum=1),
    "chart": Key("dict", "stitch colour chart", nullable=True, fields={
        "file": Key("file", "H×W palette indices, row 0 the bottom row", channels=1, dtype="float",
                    ranges=((0, None),)),
        "palette": Key("list", "P linear Rec.709 colours", item=Key("numbers", length=3, minimum=0)),
        "names": Key("strs", "P colour names"),
        "source": Key("str", "the chart file it was read from"),
    }),
    "parameters": Key("dict", "how it was built (grid, shadow rays, scatter)"),
    "layout": Key("str", "how voxels map to pixels", required=False),
}


def _groups(a: np.ndarray) -> np.ndarray:
    """(Z,Y,X,S) → (G·Z, Y, X, 4) tiles, tile g·Z + z = directions 4g … 4g+3 of slice z (zero padded)."""
    z, y, x, s = a.shape
    g = -(-s // 4)
    padded = np.zeros((z, y, x, 4 * g), dtype=np.float32)
    padded[..., :s] = a
    return padded.reshape(z, y, x, g, 4).transpose(3, 0, 1, 2, 4).reshape(g * z, y, x, 4)


def _ungroup(tiles: np.ndarray, z: int, s: int) -> np.ndarray:
    """Inverse of :func:`_groups`."""
    gz, y, x, _ = tiles.shape
    g = gz // z
    return tiles.reshape(g, z, y, x, 4).transpose(1, 2, 3, 0, 4).reshape(z, y, x, 4 * g)[..., :s]


def write(writer, volume: Volume) -> dict:
    """Write every level of ``volume`` as atlases of z-slices; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    volume : Volume

    Returns
    -------
    dict
        The manifest entry (bounds, directions, levels with their files, chart, parameters).
    """
    levels = []
    rgba = ["R", "G", "B", "A"]
    for k, lv in enumerate(volume.levels):
        z = lv.shape[0]
        dir_op = np.concatenate([lv.direction, lv.opacity[..., None]], axis=-1)
        ids = np.stack([lv.material, lv.role], axis=-1).astype(np.float32)
        entry = {
            "shape": list(lv.shape), "step": lv.step,
            "direction": writer.image(f"volume_{k}.exr", to_atlas(dir_op), dtype="half", channels=rgba),
            "ids": writer.image(f"volume_{k}_ids.exr", to_atlas(ids), dtype="float", channels=["R", "G"]),
            "shadow": None if lv.shadow is None else writer.image(
                f"volume_{k}_shadow.exr", to_atlas(_groups(lv.shadow)), dtype="half", channels=rgba),
        }
        if lv.scatter is not None:
            entry["scatter"] = writer.image(f"volume_{k}_scatter.exr", to_atlas(_groups(lv.scatter)), dtype="half",
                                            channels=rgba)
        entry["atlas"] = {"tiles": z, "columns": atlas_layout(z)[1]}
        levels.append(entry)
    chart = None
    if volume.chart is not None:
        c = volume.chart
        chart = {"file": writer.image("volume_chart.exr", c.indices.astype(np.float32)[..., None], dtype="float",
                                      channels=["Y"]),
                 "palette": c.palette.tolist(), "names": list(c.names), "source": c.source}
    return {
        "bounds": volume.bounds.tolist(),
        "directions": volume.directions.tolist(),
        "levels": levels,
        "fibre_radius": float(volume.fibre_radius),
        "material_names": list(volume.material_names),
        "stitches": [int(n) for n in volume.stitches],
        "chart": chart,
        # Timings go to the manifest's provenance (bake/volume.py), not here: the product's entry stays the
        # same for the same inputs and seed.
        "parameters": {k: v for k, v in volume.parameters.items() if k != "timings"},
        "layout": "per level: atlases of z-slices (slice z at tile z); shadow/scatter tile g*Z + z holds "
                  "directions 4g..4g+3",
    }


def read(bundle, entry: dict) -> Volume:
    """The :class:`~precompute.volume.model.Volume` of a manifest entry.

    Parameters
    ----------
    bundle : Bundle
    entry : dict
        The ``volume`` manifest entry.

    Returns
    -------
    Volume
        Every level, directions (Z,Y,X,3), opacity, material, role, shadow (Z,Y,X,S).
    """
    directions = np.asarray(entry["directions"], dtype=np.float64).reshape(-1, 3)
    s = len(directions)
    levels = []
    for k, le in enumerate(entry["levels"]):
        where = f"products.{NAME}.levels[{k}]"
        z, y, x = (int(n) for n in le["shape"])
        dir_op = bundle.unpack_atlas(where + ".direction",
                                     bundle.read_file(le["direction"], where=where + ".direction", key=_DIRECTION),
                                     z, (y, x))
        ids = bundle.unpack_atlas(where + ".ids", bundle.read_file(le["ids"], where=where + ".ids", key=_IDS),
                                  z, (y, x))
        grouped = {}
        for name, key in (("shadow", _SHADOW), ("scatter", _SCATTER)):
            f = le.get(name)
            if f is None:
                grouped[name] = None
                continue
            tiles = bundle.unpack_atlas(f"{where}.{name}", bundle.read_file(f, where=f"{where}.{name}", key=key),
                                        -(-s // 4) * z, (y, x))
            grouped[name] = _ungroup(tiles, z, s)
        material = np.rint(ids[..., 0])
        if material.min() < 0:
            bundle.fail(where + ".ids", "material ids >= 0", f"{int(material.min())}")
        levels.append(VolumeLevel(direction=dir_op[..., :3], opacity=np.clip(dir_op[..., 3], 0.0, 1.0),
                                  material=material.astype(np.int32),
                                  role=np.clip(np.rint(ids[..., 1]), 0, 1).astype(np.int8), step=float(le["step"]),
                                  shadow=None if grouped["shadow"] is None else np.clip(grouped["shadow"], 0, 1),
                                  scatter=grouped["scatter"]))
    chart = None
    ce = entry.get("chart")
    if ce is not None:
        img = bundle.read_file(ce["file"], where=f"products.{NAME}.chart.file", key=ENTRY["chart"].fields["file"])
        idx = np.rint(img[..., 0]).astype(np.int32)
        palette = np.asarray(ce["palette"], dtype=np.float32).reshape(-1, 3)
        if idx.min() < 0 or idx.max() >= len(palette):
            bundle.fail(f"products.{NAME}.chart.file", f"palette indices in 0..{len(palette) - 1}",
                        f"{int(idx.min())}..{int(idx.max())}")
        chart = Chart(indices=idx, palette=palette, names=tuple(ce["names"]), source=ce["source"])
    return Volume(levels=tuple(levels), bounds=np.asarray(entry["bounds"], dtype=np.float64),
                  directions=directions, fibre_radius=float(entry["fibre_radius"]),
                  material_names=tuple(entry["material_names"]), chart=chart,
                  stitches=tuple(entry["stitches"]), parameters=dict(entry["parameters"]))

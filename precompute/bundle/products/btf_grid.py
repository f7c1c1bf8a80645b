"""Codec of the ``btf_grid`` product: the BTF resampled onto the light × view grids, pre-filtered and packed.

What the "BTF Cloth" node group samples, made at bake time so applying the
material only loads one image (``precompute.shading.BTFCloth`` and
``precompute.shading.btf_atlas``: grids, levels, layout). One RGBA half
EXR; the manifest entry names the grids, the resolution and the number of
levels, from which the layout follows (checked against the file's size).
"""

from __future__ import annotations

from ...core.errors import InputError
from ...shading.btf_atlas import AtlasLayout
from ...shading.btf_cloth import GRID_PRODUCT, BTFCloth
from ..schema import Key

NAME = GRID_PRODUCT
#: File name of the prepared atlas.
FILENAME = "btf_grid.exr"

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "file": Key("file", "atlas of (G_v², G_l²+1) cells, each image's levels with a 1-texel periodic border; "
                "RGB premultiplied (1/sr; last column: ambient response), A = coverage",
                channels=4, dtype="half", ranges=((0, None), (0, None), (0, None), (0, 1))),
    "grid_lights": Key("int", "G_l, light-grid nodes per side", minimum=2),
    "grid_views": Key("int", "G_v, view-grid nodes per side", minimum=2),
    "resolution": Key("int", "R, texels per side of level 0", minimum=1),
    "levels": Key("int", "L, pre-filtered levels stored (R_k = ceil(R / 2^k))", minimum=1),
    "cell": Key("ints", "[C_w, C_h], texels of one cell", length=2, minimum=1),
    "origins": Key("list", "[x, y] of each level's slot in a cell", item=Key("ints", length=2, minimum=0)),
}


def layout_entry(layout: AtlasLayout) -> dict:
    """The manifest keys that describe ``layout`` (all but ``file``)."""
    return {"grid_lights": layout.grid_lights, "grid_views": layout.grid_views, "resolution": layout.resolution,
            "levels": layout.levels, "cell": list(layout.cell), "origins": [list(o) for o in layout.origins]}


def write(writer, model: BTFCloth) -> dict:
    """Write the model's atlas (``model.atlas()``) as an RGBA half EXR; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    model : BTFCloth
        Grids, levels (:attr:`BTFCloth.levels`) and tiles.

    Returns
    -------
    dict
    """
    return {"file": writer.image(FILENAME, model.atlas(), dtype="half", channels=["R", "G", "B", "A"]),
            **layout_entry(model.layout)}


def layout(bundle, entry: dict) -> AtlasLayout:
    """The :class:`~precompute.shading.btf_atlas.AtlasLayout` of an entry, its keys checked (no pixels read).

    Raises
    ------
    BundleError
        If the layout keys are inconsistent (``cell`` or ``origins`` not those of the grids and levels).
    """
    try:
        out = AtlasLayout(int(entry["grid_lights"]), int(entry["grid_views"]), int(entry["resolution"]),
                          int(entry["levels"]))
    except InputError as e:
        bundle.fail(f"products.{NAME}", "a consistent grid layout", str(e))
    for key, want in layout_entry(out).items():
        if entry.get(key) != want:
            bundle.fail(f"products.{NAME}.{key}", str(want), entry.get(key))
    return out


def read(bundle, entry: dict) -> BTFCloth:
    """The :class:`~precompute.shading.BTFCloth` stored in the entry (levels as stored, half precision).

    Raises
    ------
    BundleError
        If the layout keys are inconsistent or the file is not of the layout's size.
    """
    lay = layout(bundle, entry)
    atlas = bundle.read_file(entry["file"], where=f"products.{NAME}.file", key=ENTRY["file"], size=lay.shape)
    return BTFCloth.from_atlas(atlas, lay)

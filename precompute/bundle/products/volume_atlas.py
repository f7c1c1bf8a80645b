"""Codec of the ``volume_atlas`` product: the knit volume packed for the "Knit Volume" node group (issue 16).

Blender's shader nodes have no 3D textures; the group samples one float
image holding every level's interpolated fields (direction and opacity,
k_d and k_s, N and the loop weight, the shadow fractions in groups of four,
``precompute.volume.shade.level_fields``) packed by
``precompute.volume.shade.atlas`` with one-texel periodic borders, and a
1×L table of where each level lies. Both are made when the volume is
baked, for the bundle's own materials (the fields hold k_d, k_s and N), so
applying the material only loads two images; the entry names those
materials by :func:`materials_key`, and a material of other coefficients
is packed by the add-on instead.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from ...volume.shade import BASE_CHANNELS, KnitMaterials, atlas, level_fields, quantities
from ..schema import Key

NAME = "volume_atlas"
#: File names of the packed atlas and of its level table.
FILENAME = "volume_atlas.exr"
TABLE_FILENAME = "volume_atlas_levels.exr"

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "file": Key("file", "per level, Q rows of Z slice tiles of (Y+2)×(X+2) texels (1-texel periodic border); "
                        "levels stacked bottom-up, level 0 first", channels=4, dtype="float"),
    "table": Key("file", "1×L: per level (row offset o_k, X_k, Y_k, Z_k)", channels=4, dtype="float"),
    "groups": Key("int", "Q, RGBA groups per voxel (3 + ceil(S / 4))", minimum=1),
    "levels": Key("list", "[Z, Y, X] of each level, level 0 first", item=Key("ints", length=3, minimum=1)),
    "materials": Key("str", "materials_key of the k_d, k_s, N the fields hold (the bundle's mesh_materials)"),
}


@dataclass(frozen=True, eq=False)
class PackedVolume:
    """The stored atlas and level table.

    Attributes
    ----------
    image : (H, W, 4) float32
        H = Σ_k Q·(Y_k+2), W = max_k Z_k·(X_k+2), row 0 at the bottom.
    table : (1, L, 4) float32
        Per level (o_k, X_k, Y_k, Z_k).
    materials : str
        :func:`materials_key` of the coefficients packed.
    """

    image: np.ndarray
    table: np.ndarray
    materials: str


def materials_key(materials: KnitMaterials) -> str:
    """Eight hex digits of sha256 of k_d, k_s and N (float64 bytes): which materials an atlas holds."""
    data = b"".join(np.ascontiguousarray(a, dtype=np.float64).tobytes()
                    for a in (materials.diffuse, materials.specular, materials.exponent))
    return hashlib.sha256(data).hexdigest()[:8]


def atlas_size(groups: int, shapes) -> tuple:
    """(H, W) of the atlas of levels of ``shapes`` ([Z, Y, X] each) with ``groups`` RGBA groups."""
    return (sum(int(groups) * (int(y) + 2) for _, y, _ in shapes),
            max(int(z) * (int(x) + 2) for z, _, x in shapes))


def write(writer, volume, *, materials: KnitMaterials) -> dict:
    """Pack ``volume`` with ``materials`` and write the atlas and table as float RGBA EXRs; the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    volume : precompute.volume.Volume
    materials : KnitMaterials
        The coefficients of the bundle's materials (``KnitMaterials.from_dicts`` of ``mesh_materials``).

    Returns
    -------
    dict
    """
    image, table = atlas(level_fields(volume, materials))
    return {"file": writer.image(FILENAME, image, dtype="float", channels=["R", "G", "B", "A"]),
            "table": writer.image(TABLE_FILENAME, table, dtype="float", channels=["R", "G", "B", "A"]),
            "groups": int(quantities(volume)),
            "levels": [[int(n) for n in lv.shape] for lv in volume.levels],
            "materials": materials_key(materials)}


def check(bundle, entry: dict) -> tuple:
    """(H, W) of the atlas an entry describes, its keys checked against the ``volume`` product (no pixels read).

    Raises
    ------
    BundleError
        If the levels are not the volume's, or the groups not its shadow directions'.
    """
    vol = bundle.products.get("volume")
    if vol is not None:
        want = [list(lv["shape"]) for lv in vol["levels"]]
        if [list(s) for s in entry["levels"]] != want:
            bundle.fail(f"products.{NAME}.levels", str(want), entry["levels"])
        q = BASE_CHANNELS // 4 + -(-len(vol["directions"]) // 4)  # quantities() of the volume
        if int(entry["groups"]) != q:
            bundle.fail(f"products.{NAME}.groups", str(q), entry["groups"])
    if not entry["levels"]:
        bundle.fail(f"products.{NAME}.levels", "at least one level", entry["levels"])
    return atlas_size(entry["groups"], entry["levels"])


def read(bundle, entry: dict) -> PackedVolume:
    """The stored atlas, table and materials key (:class:`PackedVolume`).

    Raises
    ------
    BundleError
        If the keys disagree with the volume, or a file is not of the size they give.
    """
    size = check(bundle, entry)
    image = bundle.read_file(entry["file"], where=f"products.{NAME}.file", key=ENTRY["file"], size=size)
    table = bundle.read_file(entry["table"], where=f"products.{NAME}.table", key=ENTRY["table"],
                             size=(1, len(entry["levels"])))
    return PackedVolume(image, table, str(entry["materials"]))

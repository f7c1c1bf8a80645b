"""Codec of the ``visibility`` product.

Heightfield bundles: an atlas (:func:`~precompute.bundle.layout.to_atlas`)
of one RGBA float image per direction d_i — hit u, hit v, distance, hit
flag (thesis 6.1). Mesh bundles store their samples' visibility instead
(:mod:`.mesh_visibility`); :func:`write` and :func:`read` pick by the kind.
"""

from __future__ import annotations

import numpy as np

from ...visibility import HeightfieldVisibility
from ..layout import atlas_layout, to_atlas
from ..schema import Key
from . import mesh_visibility

NAME = "visibility"
FILENAME = "visibility.exr"

#: Schema of the atlas ``layout`` of a stack of equally sized tiles.
LAYOUT = Key("dict", "atlas layout", fields={
    "tiles": Key("int", "images in the atlas", minimum=1),
    "tile_size": Key("ints", "(H, W) of one image", length=2, minimum=1),
    "columns": Key("int", "tiles per atlas row", minimum=1),
})

#: Schema of the manifest entry of a heightfield bundle (``docs/bundle-format.md``).
ENTRY = {
    "file": Key("file", "atlas of N tiles: hit u, hit v, distance, hit flag", channels=4, dtype="float",
                ranges=((0, 1), (0, 1), (0, None), (0, 1))),
    "layout": LAYOUT,
}
#: Schema of the entry of a mesh bundle.
MESH_ENTRY = mesh_visibility.ENTRY


def write(writer, vis, *, surface=None) -> dict:
    """Write the visibility; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    vis : HeightfieldVisibility or SurfaceVisibility
        ``hit_uv`` (N,H,W,2), ``distance`` (N,H,W), ``escaped`` (N,H,W) of a heightfield;
        a mesh surface's visibility when ``surface`` is given.
    surface : Surface, optional
        The mesh surface the rays start from (mesh bundles only).

    Returns
    -------
    dict
    """
    if surface is not None:
        return mesh_visibility.write(writer, vis, surface)
    n, h, w = vis.hit_uv.shape[:3]
    stack = np.zeros((n, h, w, 4), np.float32)
    stack[..., :2] = np.nan_to_num(vis.hit_uv, nan=0.0)
    stack[..., 2] = vis.distance
    stack[..., 3] = (~vis.escaped).astype(np.float32)
    return {
        "file": writer.image(FILENAME, to_atlas(stack), dtype="float", channels=["R", "G", "B", "A"]),
        "layout": {"tiles": int(n), "tile_size": [int(h), int(w)], "columns": atlas_layout(n)[1]},
    }


def read(bundle, entry: dict):
    """The visibility of the entry.

    Returns
    -------
    HeightfieldVisibility or MeshVisibilityData
        Of a heightfield bundle (with the bundle's ``normals`` and
        ``height``), or of a mesh bundle's surface samples.
    """
    if bundle.is_mesh:
        return mesh_visibility.read(bundle, entry)
    where = f"products.{NAME}.file"
    atlas = bundle.read_file(entry["file"], where=where, key=ENTRY["file"])
    stack = bundle.unpack_atlas(where, atlas, len(bundle.directions), bundle.tile_size)
    hit = stack[..., 3] > 0.5
    uv = stack[..., :2].copy()
    uv[~hit] = np.nan
    return HeightfieldVisibility(
        directions=bundle.directions,
        hit_uv=uv.astype(np.float32),
        escaped=~hit,
        distance=stack[..., 2].astype(np.float32),
        normals=bundle.normals,
        height=bundle.height.astype(np.float64),
        extent=np.asarray(bundle.tile["extent"], dtype=np.float64),
        periodic=bool(bundle.tile["periodic"]),
        direction_set=bundle.direction_set,
    )

"""Codec of the ``svbrdf_grid`` product: the SVBRDF prepared for the "SVBRDF Cloth" node group (issue 16).

What the group samples, made when the SVBRDF is fitted so applying the
material only loads one image: every fitted level's view table resampled
at the nodes of a G×G view grid, the ambient responses there and the
Lafortune parameters, all in one float RGBA mip-chain atlas
(``precompute.shading.SVBRDFCloth.from_svbrdf`` and ``.atlas()``; layout
``precompute.shading.SVBRDFAtlas``). The manifest entry names the grid,
the resolution and the parameter pages, from which the layout follows
(checked against the file's size and the ``svbrdf`` product's lobes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...shading.svbrdf_cloth import SVBRDFAtlas, SVBRDFCloth, parameter_pages
from ..schema import Key

NAME = "svbrdf_grid"
#: File name of the prepared atlas (``svbrdf_`` like the fit's files: a refit replaces it).
FILENAME = "svbrdf_grid.exr"

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "file": Key("file", "atlas of pages of R × 2R texels, each a mip chain of every fitted level: T at the view "
                        "nodes (G² pages), the ambient response there (G²), then the parameter pages",
                channels=4, dtype="float"),
    "grid_views": Key("int", "G, view-grid nodes per side", minimum=2),
    "resolution": Key("int", "R, entries per side of level 0 (a power of two)", minimum=1),
    "pages": Key("strs", "the parameter pages in order: rho, tangent, binormal, normal, then per lobe C_x … N"),
    "size": Key("ints", "[W, H], texels of the atlas", length=2, minimum=1),
}


@dataclass(frozen=True, eq=False)
class PreparedSVBRDF:
    """The stored atlas and its layout.

    Attributes
    ----------
    layout : precompute.shading.SVBRDFAtlas
    atlas : (H, W, 4) float32
        ``SVBRDFCloth.atlas()`` as stored, row 0 at the bottom.
    """

    layout: SVBRDFAtlas
    atlas: np.ndarray


def layout_entry(layout: SVBRDFAtlas) -> dict:
    """The manifest keys that describe ``layout`` (all but ``file``)."""
    return {"grid_views": int(layout.grid_views), "resolution": int(layout.resolution),
            "pages": list(layout.pages), "size": [int(x) for x in layout.size]}


def write(writer, model: SVBRDFCloth) -> dict:
    """Write ``model.atlas()`` as a float RGBA EXR; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    model : SVBRDFCloth
        The fitted SVBRDF prepared for a view grid (``SVBRDFCloth.from_svbrdf``).

    Returns
    -------
    dict
    """
    return {"file": writer.image(FILENAME, model.atlas(), dtype="float", channels=["R", "G", "B", "A"]),
            **layout_entry(model.layout)}


def layout(bundle, entry: dict) -> SVBRDFAtlas:
    """The :class:`~precompute.shading.SVBRDFAtlas` of an entry, its keys checked (no pixels read).

    The pages must be those of the bundle's ``svbrdf`` product (its lobes) and the resolution its
    resolution, where the bundle has one; ``size`` must be the layout's.

    Raises
    ------
    BundleError
        If the keys disagree with each other or with the ``svbrdf`` product.
    """
    fit = bundle.products.get("svbrdf")
    if fit is not None:
        want = list(parameter_pages(int(fit["lobes"])))
        if list(entry["pages"]) != want:
            bundle.fail(f"products.{NAME}.pages", str(want), entry["pages"])
        if int(entry["resolution"]) != int(fit["resolution"]):
            bundle.fail(f"products.{NAME}.resolution", str(fit["resolution"]), entry["resolution"])
    out = SVBRDFAtlas(int(entry["resolution"]), int(entry["grid_views"]), tuple(entry["pages"]))
    if list(entry["size"]) != list(out.size):
        bundle.fail(f"products.{NAME}.size", str(list(out.size)), entry["size"])
    return out


def read(bundle, entry: dict) -> PreparedSVBRDF:
    """The stored atlas and its layout (:class:`PreparedSVBRDF`).

    Raises
    ------
    BundleError
        If the layout keys are inconsistent or the file is not of the layout's size.
    """
    lay = layout(bundle, entry)
    w, h = lay.size
    atlas = bundle.read_file(entry["file"], where=f"products.{NAME}.file", key=ENTRY["file"], size=(h, w))
    return PreparedSVBRDF(lay, atlas)

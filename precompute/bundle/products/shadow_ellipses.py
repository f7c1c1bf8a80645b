"""Codec of the ``shadow_ellipses`` product: per-texel shadow ellipses (thesis 6.3) as two RGB half EXRs."""

from __future__ import annotations

from ...visibility.shadows.ellipses import ShadowEllipses
from ..schema import Key

NAME = "shadow_ellipses"

#: Schema of one of the two ellipse images.
_IMAGE = Key("file", "`ellipse_0.exr` (c_x, c_y, r1), `ellipse_1.exr` (a_x, a_y, r2)", channels=3, dtype="half")

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "files": Key("list", "the two packed ellipse images", length=2, item=_IMAGE),
    "agreement": Key("dict", "how well the ellipses match the interpolated visibility", required=False),
}


def write(writer, ellipses: ShadowEllipses, *, agreement: dict) -> dict:
    """Write the packed ellipses; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    ellipses : ShadowEllipses
        Packed by :meth:`ShadowEllipses.packed` into two (H,W,3) images.
    agreement : dict
        How well the ellipses agree with the traced visibility (``as_dict()`` of the check).

    Returns
    -------
    dict
    """
    e0, e1 = ellipses.packed()
    return {
        "files": [writer.image("ellipse_0.exr", e0, dtype="half", channels=["R", "G", "B"]),
                  writer.image("ellipse_1.exr", e1, dtype="half", channels=["R", "G", "B"])],
        "agreement": agreement,
    }


def read(bundle, entry: dict) -> ShadowEllipses:
    """The :class:`~precompute.visibility.shadows.ellipses.ShadowEllipses` of the entry."""
    e0, e1 = (bundle.read_file(f, where=f"products.{NAME}.files[{i}]", key=_IMAGE, size=bundle.tile_size)
              for i, f in enumerate(entry["files"]))
    return ShadowEllipses.from_packed(e0, e1)

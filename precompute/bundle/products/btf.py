"""Codec of the ``btf`` product: a mesh tile's BTF (thesis 7.4.2) as one RGBA half atlas."""

from __future__ import annotations

import numpy as np

from ...measure.btf import BTF
from ..layout import atlas_layout, to_atlas
from ..schema import Key

NAME = "btf"
#: File name of the BTF atlas.
FILENAME = "btf.exr"

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "file": Key("file", "atlas of V·L RGBA images, view-major; RGB premultiplied, A = coverage", channels=4,
                dtype="half", ranges=((0, None), (0, None), (0, None), (0, 1))),
    "lights": Key("vectors", "L light directions", unit=True),
    "views": Key("vectors", "V view directions", unit=True),
    "resolution": Key("int", "R, pixels per side of one image", minimum=1),
    "bounces": Key("int", "scattering bounces", minimum=0),
    "sphere": Key("bool", "lights and views over the whole sphere"),
    "period": Key("numbers", "the tile period [px, py]", length=2, nullable=True),
    "layout": Key("dict", "atlas layout (`tiles`, `tile_size`, `columns`, `order`)"),
    "units": Key("str", "what the values mean", required=False),
    "mean_alpha": Key("number", "mean coverage", minimum=0),
}


def write(writer, btf: BTF) -> dict:
    """Write the BTF as one RGBA half atlas; return its manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    btf : BTF
        Images (V,L,R,R,4) float32; image (view j, light i) becomes atlas
        tile k = j·L + i (layout of :func:`~precompute.bundle.layout.to_atlas`).

    Returns
    -------
    dict
        The manifest entry (file, directions, resolution, layout, units …).
    """
    v, l, r = len(btf.views), len(btf.lights), btf.resolution
    stack = btf.images.reshape(v * l, r, r, 4)
    return {
        "file": writer.image(FILENAME, to_atlas(stack), dtype="half", channels=["R", "G", "B", "A"]),
        "lights": btf.lights.tolist(),
        "views": btf.views.tolist(),
        "resolution": int(r),
        "bounces": int(btf.bounces),
        "sphere": bool(btf.sphere),
        "period": None if btf.period is None else [float(x) for x in btf.period],
        "layout": {"tiles": int(v * l), "tile_size": [int(r), int(r)], "columns": atlas_layout(v * l)[1],
                   "order": "view-major"},
        "units": "1/sr, without cos(theta_l); RGB premultiplied by alpha = coverage",
        "mean_alpha": float(btf.images[..., 3].mean()),
    }


def read(bundle, entry: dict) -> BTF:
    """The :class:`~precompute.measure.btf.BTF` of a manifest entry.

    Parameters
    ----------
    bundle : Bundle
        The bundle the entry belongs to (its files are read with ``read_file``).
    entry : dict
        The ``btf`` manifest entry.

    Returns
    -------
    BTF
        ``images`` (V,L,R,R,4) float32.
    """
    lights = np.asarray(entry["lights"], dtype=np.float64).reshape(-1, 3)
    views = np.asarray(entry["views"], dtype=np.float64).reshape(-1, 3)
    r = int(entry["resolution"])
    where = f"products.{NAME}.file"
    atlas = bundle.read_file(entry["file"], where=where, key=ENTRY["file"])
    stack = bundle.unpack_atlas(where, atlas, len(views) * len(lights), (r, r))
    period = entry.get("period")
    return BTF(lights=lights, views=views, images=stack.reshape(len(views), len(lights), r, r, 4),
               bounces=int(entry.get("bounces", 0)), sphere=bool(entry.get("sphere", False)),
               period=None if period is None else np.asarray(period, dtype=np.float64))

"""Codec of the ``curvature_ellipses`` product: the five-ellipse curvature model (thesis 6.4).

Each of ``base``, ``d_dx`` and ``d_dy`` ((H,W,6) parameters) is stored as
two float RGB EXRs, parameters 0–2 and 3–5.
"""

from __future__ import annotations

import numpy as np

from ...visibility.shadows.curvature import CurvatureEllipses
from ..schema import Key

NAME = "curvature_ellipses"
PARTS = ("base", "d_dx", "d_dy")

#: Schema of one part: two images, parameters 0–2 and 3–5.
_PART = Key("list", "parameters 0–2 and 3–5", length=2,
            item=Key("file", "three ellipse parameters", channels=3, dtype="float"))

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "step": Key("number", "curvature step of the fits (1/scene unit)"),
    "files": Key("dict", "the two images of each part", fields={key: _PART for key in PARTS}),
}


def write(writer, curvature: CurvatureEllipses) -> dict:
    """Write the three parameter maps; return the manifest entry (``step`` and ``files`` per part)."""
    files = {}
    for key in PARTS:
        arr = getattr(curvature, key)
        files[key] = [
            writer.image(f"curvature_{key}_0.exr", arr[..., 0:3], dtype="float", channels=["R", "G", "B"]),
            writer.image(f"curvature_{key}_1.exr", arr[..., 3:6], dtype="float", channels=["R", "G", "B"]),
        ]
    return {"step": curvature.step, "files": files}


def read(bundle, entry: dict) -> CurvatureEllipses:
    """The :class:`~precompute.visibility.shadows.curvature.CurvatureEllipses` of the entry."""
    parts = {}
    for key in PARTS:
        parts[key] = np.concatenate([
            bundle.read_file(f, where=f"products.{NAME}.files.{key}[{i}]", key=_PART.item, size=bundle.tile_size)
            for i, f in enumerate(entry["files"][key])], axis=-1)
    return CurvatureEllipses(step=float(entry["step"]), **parts)

"""``inspect --deep``: read every pixel of every file of a bundle and check it against the format.

:func:`deep_check` reads each file listed in the manifest's ``files`` table
in full (a truncated EXR fails here, while its header still reads), checks
its size and channel count against the table, that every value is finite,
that the values of each product file lie in the ranges its codec's schema
documents (``Key.ranges``, ``Key.unit``), and finally decodes every product.
Each problem is one line; the check goes on past the first.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import BundleError
from . import products as codecs
from .schema import UNIT_TOLERANCE, Key, channel_count, entry_files, problem, span

@dataclass
class DeepReport:
    """What :func:`deep_check` found.

    Attributes
    ----------
    files : int
        Files read.
    pixels : int
        Pixels read, all files together.
    problems : list of str
        One line per problem (empty when the bundle is sound).
    """

    files: int = 0
    pixels: int = 0
    problems: list = field(default_factory=list)


def deep_check(b) -> DeepReport:
    """Read every pixel of bundle ``b`` and check it (see the module notes).

    Parameters
    ----------
    b : Bundle
        An opened bundle (its manifest already passed the schema).

    Returns
    -------
    DeepReport
    """
    report = DeepReport()
    images = {}
    for fname, meta in b.manifest["files"].items():
        img = _read(b, fname, meta, report)
        if img is not None:
            images[fname] = img
    for name, entry in b.products.items():
        for where, fname, key in entry_files(entry, codecs.entry_keys(name, b.is_mesh), f"products.{name}"):
            if fname in images:
                report.problems.extend(_range_problems(b, where, fname, key, images[fname]))
    if report.problems:
        return report  # decoding would only repeat these problems, through every product that uses the files
    for name in b.products:
        try:
            b.product(name)
        except BundleError as e:
            report.problems.append(str(e))
    report.problems.extend(_material_id_problems(b))
    return report


def _read(b, fname: str, meta: dict, report: DeepReport):
    """All pixels of one file, or None after recording why they cannot be used."""
    p = b.path / fname
    if not p.is_file():
        report.problems.append(f"{b.path}: missing file {fname}")
        return None
    shape = list(meta["shape"]) + ([] if len(meta["shape"]) == 3 else [1])
    try:
        # The header first: a file that is not the recorded size is not read (nor its memory taken).
        header = list(b.header_shape(fname))
        if header != shape:
            raise problem(b.path, f"files.{fname}.shape", f"{header} as {fname} is", str(meta["shape"]))
        img = b.pixels(fname)
    except BundleError as e:
        report.problems.append(str(e))
        return None
    report.files += 1
    report.pixels += img.shape[0] * img.shape[1]
    bad = int(np.count_nonzero(~np.isfinite(img)))
    if bad:
        report.problems.append(str(problem(b.path, f"files.{fname}", f"finite values in {fname}",
                                           f"{bad} NaN or infinite values")))
        return None
    return img


def _range_problems(b, where: str, fname: str, key: Key, img: np.ndarray) -> list:
    """One line per channel of ``img`` outside the documented range of ``key`` (and for non-unit vectors)."""
    out = []
    if key.channels and img.shape[2] != key.channels:
        return [str(problem(b.path, where, f"{fname} with {channel_count(key.channels)}", channel_count(img.shape[2])))]
    for c, (low, high) in enumerate(key.ranges):
        v = img[..., c]
        outside = np.count_nonzero((v < low) if low is not None else np.zeros(v.shape, bool))
        outside += np.count_nonzero((v > high) if high is not None else np.zeros(v.shape, bool))
        if outside:
            out.append(str(problem(b.path, where, f"channel {c} of {fname} in {span((low, high))}",
                                   f"{outside} values outside, {float(v.min()):g} … {float(v.max()):g}")))
    if key.unit:
        length = np.linalg.norm(img[..., :3].astype(np.float64), axis=-1)
        off = int(np.count_nonzero(np.abs(length - 1.0) > UNIT_TOLERANCE))
        if off:
            out.append(str(problem(b.path, where, f"unit vectors in {fname}",
                                   f"{off} of length {float(length.min()):.3g} … {float(length.max()):.3g}")))
    return out


def _material_id_problems(b) -> list:
    """A mesh bundle's samples must name materials that ``mesh_materials`` lists."""
    if "surface" not in b.products or "mesh_materials" not in b.products:
        return []
    try:
        s = b.surface
    except BundleError:
        return []  # reported with the surface product
    count = len(b.products["mesh_materials"]["materials"])
    ids = s.material[s.valid]
    bad = int(np.count_nonzero((ids < 0) | (ids >= count)))
    if not bad:
        return []
    return [str(problem(b.path, "products.surface.files.material", f"material ids in 0 … {count - 1}",
                        f"{bad} samples with ids {int(ids.min())} … {int(ids.max())}"))]

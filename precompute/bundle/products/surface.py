"""Codec of the ``surface`` product: the surface samples of a mesh tile (thesis 7.1).

An atlas surface is stored as images of the atlas, a vertex table of T
entries as table images (:func:`~precompute.bundle.layout.to_table_image`):
``surface_position.exr`` (x, y, z, sample flag), ``surface_normal.exr``
(x, y, z) and ``surface_material.exr`` (material id, area).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..layout import per_sample_image, table_width
from ..schema import Key

NAME = "surface"

#: Schema of the sample ``kind`` and ``shape`` keys (also of ``shadow_fractions``).
KIND = Key("str", "`atlas` or `vertices`", choices=("atlas", "vertices"))
SHAPE = Key("ints", "atlas (rows, cols), vertex table (T,)", length=(1, 2), minimum=1)

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "kind": KIND,
    "shape": SHAPE,
    "samples": Key("int", "count of real samples", minimum=0),
    "files": Key("dict", "the per-sample images", fields={
        "position": Key("file", "x, y, z, sample flag (1 sample, 2 gutter, 0 empty)", channels=4, dtype="float",
                        ranges=((None, None), (None, None), (None, None), (0, 2))),
        "normal": Key("file", "unit smooth normal (0 for empty texels)", channels=3, dtype="half"),
        "material": Key("file", "material id, area", channels=2, dtype="float", ranges=((0, None), (0, None))),
    }),
    "channels": Key("dict", "what the channels hold", required=False),
    "layout": Key("dict", "atlas shape, or `table_width` and `entries`"),
}


@dataclass(repr=False, eq=False)
class SurfaceData:
    """The surface discretization of a mesh bundle (``Bundle.surface``).

    Attributes
    ----------
    kind : str
        ``"atlas"`` or ``"vertices"``.
    shape : tuple
        (rows, cols) of the atlas, (T,) of the vertex table.
    positions : (T,3) float32
        Tile-space point of each sample (gutter texels: their source's).
    normals : (T,3) float32
        Unit smooth normals.
    material : (T,) int32
        Material id per sample.
    sample : (T,) int8
        1 for samples (they cast rays), 2 for atlas gutter texels (copies
        of their nearest sample), 0 for empty texels.
    area : (T,) float32
        Surface area each sample stands for.
    """

    kind: str
    shape: tuple
    positions: np.ndarray
    normals: np.ndarray
    material: np.ndarray
    sample: np.ndarray
    area: np.ndarray

    def __post_init__(self):
        self.shape = tuple(self.shape)

    @property
    def n_samples(self) -> int:
        """T, the number of entries (samples, gutter and empty texels)."""
        return int(np.prod(self.shape))

    @property
    def valid(self) -> np.ndarray:
        """(T,) bool: the entries that are samples."""
        return self.sample == 1

    def __repr__(self) -> str:
        return f"<SurfaceData {self.kind} {self.shape}>"


def write(writer, surface) -> dict:
    """Write a mesh surface's samples; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    surface : Surface
        Atlas or vertex-table surface (:mod:`precompute.surfaces`).

    Returns
    -------
    dict
    """
    t = surface.n_samples
    kind = surface.kind
    shape = [int(x) for x in surface.shape]
    flag = np.where(surface.valid, 1.0, np.where(surface.gutter, 2.0, 0.0)).astype(np.float32)
    pos = np.concatenate([surface.positions.astype(np.float32), flag[:, None]], axis=1)
    mat = np.stack([surface.material.astype(np.float32), surface.area.astype(np.float32)], axis=1)
    return {
        "kind": kind, "shape": shape, "samples": int(np.count_nonzero(surface.valid)),
        "files": {
            "position": writer.image("surface_position.exr", per_sample_image(kind, shape, pos), dtype="float",
                                     channels=["R", "G", "B", "A"]),
            "normal": writer.image("surface_normal.exr", per_sample_image(kind, shape, surface.normals),
                                   dtype="half", channels=["R", "G", "B"]),
            "material": writer.image("surface_material.exr", per_sample_image(kind, shape, mat), dtype="float",
                                     channels=["R", "G"]),
        },
        "channels": {"position": "x, y, z, sample flag (1 sample, 2 gutter, 0 empty)", "normal": "x, y, z",
                     "material": "material id, area"},
        "layout": ({"atlas": shape} if kind == "atlas" else
                   {"table_width": int(table_width(t)), "entries": int(t)}),
    }


def read_per_sample(bundle, entry: dict, filename: str, where: str, key: Key) -> np.ndarray:
    """A per-sample image of a mesh product as (T, C).

    Parameters
    ----------
    bundle : Bundle
    entry : dict
        A checked manifest entry with ``kind`` and ``shape`` (surface, shadow fractions).
    filename : str
        The image, a file of the bundle.
    where : str
        Dotted manifest path of the file's name (``"products.surface.files.normal"``).
    key : Key
        The file's schema (C = ``key.channels``).

    Returns
    -------
    (T, C) float32

    Raises
    ------
    BundleError
        If the image is not the atlas of the entry's shape, or the table
        image of its T entries (:func:`~precompute.bundle.layout.table_width` wide).
    """
    shape = tuple(entry["shape"])
    t = int(np.prod(shape))
    atlas = entry["kind"] == "atlas"
    if atlas != (len(shape) == 2):
        bundle.fail(where.split(".files")[0] + ".shape", f"the shape of {'an atlas' if atlas else 'a vertex table'}",
                    str(list(shape)))
    size = shape if atlas else (-(-t // table_width(t)), table_width(t))
    img = bundle.read_file(filename, where=where, key=key, size=size)
    return img.reshape(-1, img.shape[2])[:t]


def read(bundle, entry: dict) -> SurfaceData:
    """The :class:`SurfaceData` of the entry (normals renormalized, zero where a texel is empty)."""
    files = ENTRY["files"].fields
    pos, nrm, mat = (read_per_sample(bundle, entry, entry["files"][key], f"products.{NAME}.files.{key}", files[key])
                     for key in ("position", "normal", "material"))
    nrm = nrm.astype(np.float64)
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.where(ln > 0, nrm / np.where(ln > 0, ln, 1.0), 0.0).astype(np.float32)
    return SurfaceData(kind=entry["kind"], shape=tuple(int(x) for x in entry["shape"]),
                       positions=pos[:, :3].astype(np.float32), normals=nrm,
                       material=np.rint(mat[:, 0]).astype(np.int32),
                       sample=np.rint(pos[:, 3]).astype(np.int8), area=mat[:, 1].astype(np.float32))

"""The ``visibility`` product of a mesh bundle: per sample and direction, where the ray went (thesis 7.2).

Atlas surfaces: an atlas (:func:`~precompute.bundle.layout.to_atlas`) of
one RGBA float image per direction — hit atlas u, v, distance, flag.
Vertex tables: one (N,T) RGB float image — hit table entry (the vertex
nearest to the hit), distance, flag. Flag: 1 hit, 0 escaped, -1 not traced.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ...visibility.mesh import blocked_fraction
from ...visibility.scenes import MAX_REENTRIES
from ..layout import atlas_layout, to_atlas
from ..schema import Key


#: Schema of the ``visibility`` entry of a mesh bundle (``docs/bundle-format.md``).
ENTRY = {
    "kind": Key("str", "the surface samples' discretization", choices=("atlas", "vertices")),
    "shape": Key("ints", "sample shape: atlas (rows, cols), vertex table (T,)", length=(1, 2), minimum=1),
    "file": Key("file", "atlas: RGBA tiles of hit u, v, distance, flag; table: (N, T) RGB of hit entry, distance, "
                "flag", dtype="float"),
    "layout": Key("dict", "atlas layout, or rows/columns of the table image"),
    "channels": Key("str", "what the channels hold", required=False),
    "capped": Key("int", "rays that ran out of re-entries", minimum=0),
    "max_reentries": Key("int", "the re-entry cap", minimum=0),
}


@dataclass(repr=False, eq=False)
class MeshVisibilityData:
    """The visibility of a mesh bundle's surface samples (``Bundle.visibility`` of a mesh bundle).

    Attributes
    ----------
    kind : str
        ``"atlas"`` or ``"vertices"``.
    directions : (N,3) float64
    shape : tuple
        Sample shape (T = prod(shape)).
    hit, escaped, traced : (N,T) bool
        The ray of sample p along d_i hit the geometry / left it / was cast
        at all (samples only, above the tangent plane).
    distance : (N,T) float32
        Distance to the hit (or to where an escaped ray left the slab).
    hit_uv : (N,T,2) float32 or None
        Atlas: atlas UV of each hit (NaN where there is none).
    hit_entry : (N,T) int64 or None
        Vertex table: the table entry nearest to each hit (-1 where none).
    normals : (T,3) float32
        Sample normals (for :meth:`ShadowFractions.fit`).
    direction_set : DirectionSet or None
    """

    kind: str
    directions: np.ndarray
    shape: tuple
    hit: np.ndarray
    escaped: np.ndarray
    traced: np.ndarray
    distance: np.ndarray
    normals: np.ndarray
    hit_uv: Optional[np.ndarray] = None
    hit_entry: Optional[np.ndarray] = None
    direction_set: object = None

    def __post_init__(self):
        self.shape = tuple(self.shape)

    def blocked_fraction(self) -> np.ndarray:
        """(T,) float32: fraction of the traced rays of each sample that hit something."""
        return blocked_fraction(self.hit, self.traced)

    def __repr__(self) -> str:
        return f"<MeshVisibilityData {self.kind} {len(self.directions)} directions × {self.shape}>"


def write(writer, vis, surface) -> dict:
    """Write a mesh surface's visibility; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    vis : SurfaceVisibility
        ``face`` (N,T) int32, ``barycentric`` (N,T,2), ``distance`` (N,T), ``traced`` (N,T) bool.
    surface : Surface
        The surface the rays start from (atlas UVs or nearest table entries of the hits).

    Returns
    -------
    dict
    """
    t = surface.n_samples
    kind = surface.kind
    shape = [int(x) for x in surface.shape]
    n = len(vis.directions)
    hit = vis.face >= 0
    flag = np.where(hit, 1.0, np.where(vis.traced, 0.0, -1.0)).astype(np.float32)  # (N,T)
    di, si = np.nonzero(hit)
    face = vis.face[di, si].astype(np.int64)
    bary = vis.barycentric[di, si].astype(np.float64)
    if kind == "atlas":
        stack = np.zeros((n, t, 4), np.float32)
        stack[di, si, :2] = surface.atlas_uv(face, bary)
        stack[..., 2] = vis.distance
        stack[..., 3] = flag
        img = to_atlas(stack.reshape((n,) + tuple(shape) + (4,)))
        channels = ["R", "G", "B", "A"]
        layout = {"tiles": n, "tile_size": shape, "columns": atlas_layout(n)[1]}
        meaning = "hit atlas u, hit atlas v, distance, flag (1 hit, 0 escaped, -1 not traced)"
    else:
        img = np.zeros((n, t, 3), np.float32)
        img[di, si, 0] = surface.nearest(face, bary)  # exact in float32 below 2^24 entries
        img[..., 1] = vis.distance
        img[..., 2] = flag
        channels = ["R", "G", "B"]
        layout = {"rows": "directions", "columns": "table entries"}
        meaning = "hit table entry (nearest vertex), distance, flag (1 hit, 0 escaped, -1 not traced)"
    return {
        "kind": kind, "shape": shape, "file": writer.image("visibility.exr", img, dtype="float", channels=channels),
        "layout": layout, "channels": meaning, "capped": int(vis.capped),
        "max_reentries": MAX_REENTRIES,
    }


def read(bundle, entry: dict) -> MeshVisibilityData:
    """The :class:`MeshVisibilityData` of the entry (sample normals from ``bundle.surface``)."""
    n = len(bundle.directions)
    shape = tuple(entry["shape"])
    t = int(np.prod(shape))
    where = "products.visibility.file"
    atlas = entry["kind"] == "atlas"
    if atlas != (len(shape) == 2):
        bundle.fail("products.visibility.shape", f"the shape of {'an atlas' if atlas else 'a vertex table'}",
                    str(list(shape)))
    img = bundle.read_file(entry["file"], where=where, key=Key("file", channels=4 if atlas else 3),
                           size=None if atlas else (n, t))
    if atlas:
        stack = bundle.unpack_atlas(where, img, n, shape).reshape(n, t, 4)
        flag = stack[..., 3]
        dist = stack[..., 2]
    else:
        stack = img.reshape(n, t, -1)
        flag = stack[..., 2]
        dist = stack[..., 1]
    hit = flag > 0.5
    traced = flag > -0.5
    hit_uv = hit_entry = None
    if entry["kind"] == "atlas":
        hit_uv = stack[..., :2].astype(np.float32).copy()
        hit_uv[~hit] = np.nan
    else:
        hit_entry = np.where(hit, np.rint(stack[..., 0]), -1).astype(np.int64)
    return MeshVisibilityData(kind=entry["kind"], directions=bundle.directions, shape=shape, hit=hit,
                              escaped=traced & ~hit, traced=traced, distance=dist.astype(np.float32),
                              normals=bundle.surface.normals, hit_uv=hit_uv, hit_entry=hit_entry,
                              direction_set=bundle.direction_set)

"""The Embree scenes visibility rays are traced in, one per surface kind (thesis 6.2.1, 7.2, 7.3).

* a heightfield: its grid mesh through the texel centres as it is
  (:func:`heightfield_scene`), periodic with the tile extent;
* a mesh surface (atlas, vertex table): the prepared mesh with each
  triangle of a periodic tile moved by whole periods so that its centroid
  lies in the base period (:func:`mesh_scene`). The geometry is the same
  periodic pattern, but it overhangs the base period by at most half a
  triangle, so the 3×3 replicated block holds every triangle a ray can meet
  before it re-enters (a tube mesh that continues far into the next period
  would otherwise lose its overhang near the block border). Periodic rays
  re-enter at most :data:`MAX_REENTRIES` times; a ray still inside the
  geometry after that counts as escaped (it runs along a horizontal channel
  of the pattern).

:func:`surface_scene` picks the one of a :class:`~precompute.surfaces.Surface`.
"""

from __future__ import annotations

import numpy as np

from ..core.raycast import TileScene
from ..surfaces import Surface
from ..surfaces.heightfield import heightfield_mesh, validate_heightfield

__all__ = ["MAX_REENTRIES", "heightfield_scene", "mesh_scene", "surface_scene"]

#: Re-entry cap of periodic rays of mesh surfaces (thesis 9.3.1).
MAX_REENTRIES = 50


def heightfield_scene(height, extent, periodic: bool = True) -> TileScene:
    """The Embree scene of a heightfield tile (see :func:`heightfield_mesh`)."""
    h, e = validate_heightfield(height, extent)
    verts, faces = heightfield_mesh(h, e, periodic)
    return TileScene(verts, faces, period=e if periodic else None)


def mesh_scene(mesh, *, replicas: int = 3) -> TileScene:
    """The Embree scene of a prepared mesh tile, with triangles moved into the base period.

    Face k of the scene is face k of ``mesh`` (same corner order, so Embree
    barycentrics refer to the mesh's triangles).

    Parameters
    ----------
    mesh : MeshTile
    replicas : int
        Copies per axis of a periodic tile.

    Returns
    -------
    TileScene
    """
    v = mesh.vertices[mesh.faces]  # (F,3,3)
    if mesh.period is not None:
        p = np.asarray(mesh.period, dtype=np.float64)
        c = v[:, :, :2].mean(axis=1)
        shift = np.floor(c / p) * p  # (F,2)
        v = v.copy()
        v[:, :, :2] -= shift[:, None, :]
        return TileScene(v.reshape(-1, 3), np.arange(3 * len(v)).reshape(-1, 3), period=p,
                         origin=(0.0, 0.0), replicas=replicas)
    return TileScene(v.reshape(-1, 3), np.arange(3 * len(v)).reshape(-1, 3), period=None)


def surface_scene(surface: Surface) -> TileScene:
    """The scene of a surface's visibility: the heightfield's grid mesh, or :func:`mesh_scene` of its mesh."""
    if surface.kind == "heightfield":
        return TileScene(surface.mesh.vertices, surface.mesh.faces, period=surface.mesh.period)
    return mesh_scene(surface.mesh)

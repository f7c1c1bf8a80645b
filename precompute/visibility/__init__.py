"""Visibility of micro geometry: which surface point each ray from a sample sees (thesis 6.2.1, 7.2, 7.3).

* :mod:`.trace` — the one visibility trace of every surface kind;
* :mod:`.scenes` — the Embree scene of each surface kind;
* :mod:`.heightfield_tile` — visibility textures S_i of a heightfield
  (:func:`heightfield`, :class:`HeightfieldVisibility`);
* :mod:`.mesh` — visibility of the samples of any
  :class:`~precompute.surfaces.Surface` (:func:`~.mesh.surface_visibility`),
  as general mesh tiles need it;
* :mod:`.shadows` — shadows derived from visibility: toward one light at
  any surface, ellipses, curvature ellipses, region fractions.

``precompute.visibility.heightfield(...)`` is public API. The heightfield
discretization (mesh, normals, texel positions, ray origins) lives in
:mod:`precompute.surfaces.heightfield` and is re-exported here, where the
add-on, the benchmarks and the bake have always found it.
"""

from __future__ import annotations

from ..surfaces.heightfield import (
    ORIGIN_LIFT,
    heightfield_mesh,
    heightfield_normals,
    ray_origins,
    texel_positions,
    texel_uv,
    validate_heightfield,
)
from .heightfield_tile import HeightfieldVisibility, heightfield
from .scenes import MAX_REENTRIES, heightfield_scene, mesh_scene, surface_scene

__all__ = [
    "MAX_REENTRIES",
    "ORIGIN_LIFT",
    "HeightfieldVisibility",
    "heightfield",
    "heightfield_mesh",
    "heightfield_normals",
    "heightfield_scene",
    "mesh_scene",
    "ray_origins",
    "surface_scene",
    "texel_positions",
    "texel_uv",
    "validate_heightfield",
]

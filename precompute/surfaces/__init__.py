"""Discretizations of micro geometry for light transport (thesis 6.2, 7.2, 7.3).

Modules: :mod:`.protocol` (the :class:`Surface` record and its lookups),
:mod:`.sampling` (how densely a mesh is sampled, chosen from its curvature),
:mod:`.heightfield` (heightfield texels, normals and grid mesh),
:mod:`.prepare` (mesh checks and preparation, smooth normals, periodic
twins), :mod:`.atlas` (texture atlases), :mod:`.vertex_table` (vertex tables).

See :mod:`.protocol` for the three kinds (heightfield 6.2, atlas 7.2, vertex
table 7.3) and their lookups.
"""

from __future__ import annotations

from ..core.errors import InputError
from ..geometry.tile import MeshTile
from .atlas import UV_MODES, atlas_surface, mesh_uv_problem
from .heightfield import heightfield_surface
from .prepare import DEFAULT_TOL, MAX_EXTENT_PERIODS, periodic_twins, prepare_mesh, vertex_normals
from .protocol import KINDS, Surface
from .sampling import AUTO_MAX_TURN_DEG, SAMPLING_RULES, SurfaceSampling, sample_surface
from .vertex_table import refine, vertex_surface

__all__ = ["AUTO_MAX_TURN_DEG", "DEFAULT_TOL", "KINDS", "MAX_EXTENT_PERIODS", "SAMPLING_RULES", "Surface",
           "SurfaceSampling", "UV_MODES", "atlas_surface", "heightfield_surface", "make_surface", "mesh_uv_problem",
           "periodic_twins", "prepare_mesh", "refine", "sample_surface", "vertex_normals", "vertex_surface"]


def make_surface(mesh: MeshTile, kind: str = "atlas", **options) -> Surface:
    """:func:`atlas_surface` or :func:`vertex_surface` by name (``kind`` in :data:`KINDS`)."""
    if kind == "atlas":
        return atlas_surface(mesh, **options)
    if kind == "vertices":
        return vertex_surface(mesh, **options)
    raise InputError(f"surface kind must be one of {', '.join(KINDS)}, got {kind!r}")

"""Mesh tile files by suffix: :func:`read_mesh` and :func:`write_mesh` for PLY and OBJ."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from ..core.errors import InputError
from ..core.limits import MAX_TILE_FILE_BYTES
from ..geometry.tile import MeshTile
from .conventions import MalformedFile
from .obj import parse_obj, write_obj
from .ply import parse_ply, write_ply
from .reading import read_limited

__all__ = ["MESH_SUFFIXES", "read_mesh", "write_mesh"]

#: File suffixes :func:`read_mesh` and :func:`write_mesh` understand.
MESH_SUFFIXES = (".ply", ".obj")


def write_mesh(path, mesh: MeshTile) -> Path:
    """:func:`write_ply` or :func:`write_obj` by the suffix of ``path``.

    Raises
    ------
    InputError
        Any other suffix.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".ply":
        return write_ply(path, mesh)
    if suffix == ".obj":
        return write_obj(path, mesh)
    raise InputError(f"{path}: unknown mesh format {suffix or '(no suffix)'!r}; use .ply or .obj")


def read_mesh(path, period=None, *, name: Optional[str] = None) -> MeshTile:
    """Read a PLY (ASCII or binary) or OBJ file into a :class:`MeshTile`.

    Polygons are triangulated as fans. Normals are kept when every vertex
    has one (PLY ``nx ny nz``; OBJ ``vn`` referenced by the faces), else
    left None; per-corner texture coordinates likewise (PLY ``texcoord``,
    OBJ ``vt``). Material ids come from PLY ``material_index`` (or
    ``material``) and the ``comment loomlight material`` lines; for OBJ from
    the sidecar's names, else in order of first ``usemtl``.

    Parameters
    ----------
    path : str or os.PathLike
        ``.ply`` or ``.obj``.
    period : (2,) float, optional
        Overrides the period recorded in the file (PLY comment, OBJ sidecar);
        without either the mesh is not periodic (None).
    name : str, optional
        Mesh name; default the file's stem.

    Raises
    ------
    InputError
        Missing, unreadable or malformed file (with what and where), or one
        over a limit of :mod:`precompute.core.limits` (file size, vertex,
        face and polygon counts, material ids, coordinates).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(f"{path}: unknown mesh format {suffix or '(no suffix)'!r}; use .ply or .obj")
    data = read_limited(path, MAX_TILE_FILE_BYTES, "mesh file")
    try:
        if suffix == ".ply":
            parts = parse_ply(data)
        else:
            parts = parse_obj(data, path)
    except MalformedFile as exc:
        raise InputError(f"{path}: malformed {suffix[1:].upper()} file: {exc}") from None
    if period is not None:
        parts["period"] = period
    try:
        return MeshTile(name=name or path.stem, **parts)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None

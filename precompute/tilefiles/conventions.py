"""What the PLY and OBJ readers and writers share: the parse error, storable material names."""

from __future__ import annotations

import re

from ..core.errors import InputError
from ..geometry.tile import MeshTile

__all__ = ["MalformedFile", "storable_material_names"]

_NAME_OK = re.compile(r"[^\x00-\x1f\x7f]+\Z")


class MalformedFile(Exception):
    """A parse problem; :func:`~precompute.tilefiles.read_mesh` turns it into an InputError naming the path."""


def storable_material_names(mesh: MeshTile) -> tuple:
    """``mesh.material_names``, checked to fit a PLY comment or an OBJ ``usemtl`` line.

    Raises
    ------
    InputError
        A name that is empty, has surrounding spaces or control characters.
    """
    for k, n in enumerate(mesh.material_names):
        if not _NAME_OK.match(n) or n != n.strip():
            raise InputError(f"mesh {mesh.name!r}: material {k} name {n!r} cannot be stored "
                             f"(empty, surrounding spaces or control characters)")
    return mesh.material_names

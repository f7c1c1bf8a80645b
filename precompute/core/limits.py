"""Size limits of everything a user feeds in, checked before anything is allocated.

One place for every bound a reader or validator enforces; ``docs/presets.md``
and ``docs/tile-files.md`` state the same numbers (a test keeps them in
step). A value over a limit is refused with one line naming the file, never
a ``MemoryError`` or an hour of work on a typo such as a material id of
2³¹−1.

The helpers raise :class:`~precompute.core.errors.InputError` naming the
file or option. Record fields (presets, generator and yarn parameters) state
their bounds as ``param(lo=…, hi=…)`` with these constants.
"""

from __future__ import annotations

import math
import os

from .errors import InputError

__all__ = [
    "MAX_MATERIALS", "MAX_NESTING", "MAX_RESOLUTION", "MAX_DIRECTIONS", "MAX_BOUNCES", "MAX_EXPONENT",
    "MAX_MESH_VERTICES", "MAX_MESH_FACES", "MAX_POLYGON_VERTICES", "MAX_STRAND_POINTS", "MAX_COORDINATE",
    "MIN_EXTENT", "MAX_PRESET_BYTES", "MAX_DRAFT_THREADS", "MAX_DRAFT_SHAFTS", "MAX_DRAFT_BYTES",
    "MAX_TILE_FILE_BYTES", "MAX_MEMORY_GIB",
    "check_file_size", "nesting_depth", "check_nesting", "memory_gib",
]

#: Material ids are ``0 .. MAX_MATERIALS - 1`` (presets, PLY/OBJ faces, strands, heightfield texels).
MAX_MATERIALS = 256
#: Deepest nesting of arrays/tables in a preset (TOML text and data given to ``from_dict``); presets need 3.
MAX_NESTING = 32
#: Largest side, in texels, of a heightfield: a preset's ``resolution`` and a height image.
MAX_RESOLUTION = 4096
#: Most directions of any direction set: ``directions``, BRDF/BTF light and view counts, shadow regions.
MAX_DIRECTIONS = 1 << 16
#: Most indirect bounces of a bake.
MAX_BOUNCES = 64
#: Largest specular lobe exponent of a micro BRDF (float32 in bundles; a cosine to this power is already a spike).
MAX_EXPONENT = 1e6
#: Most vertices a PLY/OBJ tile mesh may declare or hold.
MAX_MESH_VERTICES = 1 << 24
#: Most faces (PLY elements, or triangles after fans) a tile mesh may declare or hold.
MAX_MESH_FACES = 1 << 24
#: Most corners of one PLY/OBJ polygon.
MAX_POLYGON_VERTICES = 1024
#: Most points of all strands of one strands JSON file together, and of one yarn's sweep.
MAX_STRAND_POINTS = 1 << 24
#: Largest magnitude of a coordinate, period, extent or radius in scene units: products of
#: two stay far from float64 overflow, so normals and areas stay finite.
MAX_COORDINATE = 1e6
#: Smallest extent or period of a tile in scene units: finer tiles give normals that underflow.
MIN_EXTENT = 1e-6
#: Largest preset file, in bytes.
MAX_PRESET_BYTES = 1 << 20
#: Most warp threads and most picks of a WIF weaving draft (the tile is one repeat of them).
MAX_DRAFT_THREADS = 1024
#: Most shafts and most treadles of a WIF weaving draft.
MAX_DRAFT_SHAFTS = 256
#: Largest WIF weaving draft, in bytes.
MAX_DRAFT_BYTES = 1 << 22
#: Largest PLY, OBJ (with sidecar) or strands JSON file, in bytes.
MAX_TILE_FILE_BYTES = 1 << 31
#: Largest memory budget (``--max-memory``, ``$LOOMLIGHT_MAX_MEMORY``), in GiB.
MAX_MEMORY_GIB = 1 << 20


def check_file_size(path, limit: int, what: str = "file") -> int:
    """Refuse a file larger than ``limit`` bytes before reading it.

    Parameters
    ----------
    path : str or os.PathLike
    limit : int
        Bytes.
    what : str
        The kind of file, for the message.

    Returns
    -------
    int
        The file's size in bytes (0 when it cannot be stat'ed: the read that
        follows reports why).

    Raises
    ------
    InputError
        The file is larger than ``limit``.
    """
    try:
        size = os.stat(path).st_size
    except OSError:
        return 0
    if size > limit:
        raise InputError(f"{path}: a {what} of {size} bytes is larger than the limit of {limit} bytes")
    return size


def nesting_depth(value, limit: int = MAX_NESTING) -> int:
    """Depth of nested lists/tuples/dicts in parsed data, counted without recursion.

    Parameters
    ----------
    value : object
        Parsed TOML or JSON (dicts, lists, scalars).
    limit : int
        Stop counting once deeper than this (the result is then ``limit + 1``).

    Returns
    -------
    int
        0 for a scalar, 1 for a flat list or table, and so on.
    """
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        depth += 1
        if depth > limit:
            return limit + 1
        deepest = max(deepest, depth)
        stack.extend((c, depth) for c in children)
    return deepest


def check_nesting(text: str, what: str, limit: int = MAX_NESTING) -> None:
    """Refuse TOML or JSON text whose brackets nest deeper than ``limit``, before it is parsed.

    Python's TOML and JSON parsers recurse once per level and fail with a
    ``RecursionError`` a few hundred levels down. Brackets inside strings and
    comments are skipped.

    Parameters
    ----------
    text : str
        The whole document.
    what : str
        The file, for the message.
    limit : int

    Raises
    ------
    InputError
        Nested deeper than ``limit``.
    """
    if text.count("[") + text.count("{") <= limit:
        return  # cannot nest deeper than the number of openers
    depth, deepest, i, n = 0, 0, 0, len(text)
    while i < n:
        c = text[i]
        if c in "\"'":
            quote = text[i:i + 3] if text[i:i + 3] in ('"""', "'''") else c
            j = i + len(quote)
            while j < n and text[j:j + len(quote)] != quote:
                j += 2 if (c == '"' and text[j] == "\\") else 1
                if len(quote) == 1 and j < n and text[j] == "\n":
                    break
            i = j + len(quote)
            continue
        if c == "#":
            nl = text.find("\n", i)
            i = n if nl < 0 else nl + 1
            continue
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
            if deepest > limit:
                raise InputError(f"{what}: arrays and tables are nested deeper than the limit of {limit} levels")
        elif c in "]}":
            depth = max(depth - 1, 0)
        i += 1


def memory_gib(value, what: str = "--max-memory") -> float:
    """A memory budget in GiB: a finite number in ``(0, MAX_MEMORY_GIB]``.

    Parameters
    ----------
    value : float or str
        As given on the command line or in the environment.
    what : str
        Where it came from, for the message.

    Raises
    ------
    InputError
        Not a number, NaN, infinite, ≤ 0 or above :data:`MAX_MEMORY_GIB`.
    """
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number of GiB, got {value!r}") from None
    if not math.isfinite(x) or x <= 0 or x > MAX_MEMORY_GIB:
        raise InputError(f"{what} must be a number of GiB in (0, {MAX_MEMORY_GIB}], got {value!r}")
    return x

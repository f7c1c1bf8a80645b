"""The documented schema of ``bundle.json``, written once and checked on every read.

A schema is a mapping of manifest key → :class:`Key`. The top level
(:data:`MANIFEST_KEYS`, :data:`TILE_KEYS`, :data:`MESH_TILE_KEYS`,
:data:`DIRECTION_KEYS`, :data:`FILE_KEYS`) lives here; each product codec
(:mod:`precompute.bundle.products`) holds the schema of its own entry as
``ENTRY``. :func:`check` walks a value against a key and raises one
:class:`~precompute.core.errors.BundleError` line naming the bundle and the
entry; :func:`markdown_table` renders a schema as the table that
``docs/bundle-format.md`` shows (a test keeps the two in step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Mapping, Optional

from ..core.errors import BundleError
from .layout import FORMAT, MANIFEST, SCHEMA

#: Pixel types a bundle's EXR files may have.
DTYPES = ("half", "float")
#: Largest deviation of a stored unit vector's length from 1 (half-float files leave ~1e-3).
UNIT_TOLERANCE = 0.02


@dataclass(frozen=True)
class Key:
    """What one manifest key must hold.

    Attributes
    ----------
    kind : str
        ``"int"``, ``"number"``, ``"bool"``, ``"str"``, ``"vector"`` (3
        finite numbers), ``"numbers"`` (a list of finite numbers), ``"ints"``,
        ``"vectors"`` (a non-empty list of vectors), ``"strs"``, ``"dict"``
        (with ``fields``, or free), ``"list"`` (of ``item``), ``"file"`` (a
        file of the bundle) or ``"any"``.
    doc : str
        One line for the documentation table.
    required : bool
        Whether the key must be present.
    nullable : bool
        Whether ``null`` is allowed.
    length : int or tuple of int, optional
        Allowed lengths of a list.
    minimum : float, optional
        Lower bound of a number (and of each element of ``numbers``/``ints``).
    choices : tuple of str
        Allowed values of a string.
    item : Key, optional
        Key of each element of a ``"list"``.
    fields : mapping of str to Key, optional
        Keys of a ``"dict"``; ``None`` for a free dict.
    channels : int, optional
        Channels of a ``"file"`` (None: checked by the codec).
    dtype : str, optional
        Pixel type of a ``"file"`` in the manifest's ``files`` table.
    ranges : tuple of (float, float)
        Per channel of a ``"file"``: the documented value range
        (checked by ``inspect --deep``); empty for finite values only.
    unit : bool
        A ``"file"`` whose first three channels are unit vectors, or
        ``"vectors"`` of unit length (within :data:`UNIT_TOLERANCE`).
    """

    kind: str
    doc: str = ""
    required: bool = True
    nullable: bool = False
    length: object = None
    minimum: Optional[float] = None
    choices: tuple = ()
    item: Optional["Key"] = None
    fields: Optional[Mapping[str, "Key"]] = None
    channels: Optional[int] = None
    dtype: Optional[str] = None
    ranges: tuple = field(default=())
    unit: bool = False

    def describe(self) -> str:
        """What the key must hold, in words (``"an integer ≥ 1"``, ``"a list of 3 numbers"`` …)."""
        low = "" if self.minimum is None else f" ≥ {self.minimum:g}"
        lengths = self.length if isinstance(self.length, tuple) else (self.length,)
        count = "" if self.length is None else " or ".join(str(n) for n in lengths) + " "
        words = {
            "int": f"an integer{low}", "number": f"a finite number{low}", "bool": "true or false",
            "str": (("one of " if len(self.choices) > 1 else "") + ", ".join(repr(c) for c in self.choices)
                    if self.choices else "a string"),
            "vector": "a list of 3 finite numbers", "numbers": f"a list of {count}finite numbers{low}",
            "ints": f"a list of {count}integers{low}", "strs": f"a list of {count}strings",
            "vectors": f"a non-empty list of {count}{'unit ' if self.unit else ''}3-vectors", "dict": "an object",
            "list": (f"a list of {count}objects" if self.item is not None and self.item.kind == "dict" else
                     f"a list of {count}items" + (f" ({self.item.describe()})" if self.item else "")),
            "file": (f"the name of a {self.dtype or ''} EXR of the bundle"
                     + (f" with {channel_count(self.channels)}" if self.channels else "")
                     + (f", values in {', '.join(span(r) for r in self.ranges)}" if self.ranges else "")
                     + (", unit vectors" if self.unit else "")).replace("  ", " "),
            "any": "any value",
        }[self.kind]
        return words + (" or null" if self.nullable else "")


def channel_count(n: int) -> str:
    """``"1 channel"``, ``"3 channels"``."""
    return f"{n} channel{'' if n == 1 else 's'}"


def span(r) -> str:
    """A value range ``(low, high)`` in words: ``(0, None)`` is ``[0, ∞)``, None meaning unbounded."""
    low, high = r
    return f"{'(-∞' if low is None else f'[{low:g}'}, {'∞)' if high is None else f'{high:g}]'}"


def problem(bundle, where: str, expected: str, got) -> BundleError:
    """The one-line error of a manifest entry.

    Parameters
    ----------
    bundle : path-like
        The bundle directory.
    where : str
        Dotted path of the entry (``"products.normals.file"``).
    expected : str
        What the entry must be.
    got : str
        What it is, in words (pass a raw value through :func:`shown`).

    Returns
    -------
    BundleError
        ``"{bundle}: bundle.json entry '{where}': expected {expected}, got {got}"``.
    """
    return BundleError(f"{bundle}: {MANIFEST} entry '{where}': expected {expected}, got {got}")


def shown(value) -> str:
    """A value as at most 60 characters of one line (what a :func:`problem` message shows)."""
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "…"


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_list_length(bundle, where: str, value, key: Key) -> None:
    if key.length is None:
        return
    allowed = key.length if isinstance(key.length, tuple) else (key.length,)
    if len(value) not in allowed:
        raise problem(bundle, where, key.describe(), f"{len(value)} values")


def _scalar_ok(value, key: Key) -> bool:
    """Whether a scalar of kind int/number/bool/str/vector/numbers/ints/strs/vectors fits ``key``."""
    k, low = key.kind, key.minimum
    if k == "int":
        return _is_int(value) and (low is None or value >= low)
    if k == "number":
        return _is_number(value) and (low is None or value >= low)
    if k == "bool":
        return isinstance(value, bool)
    if k == "str":
        return isinstance(value, str) and (not key.choices or value in key.choices)
    if k == "vector":
        return isinstance(value, list) and len(value) == 3 and all(_is_number(x) for x in value)
    if k in ("numbers", "ints"):
        ok = _is_int if k == "ints" else _is_number
        return isinstance(value, list) and all(ok(x) and (low is None or x >= low) for x in value)
    if k == "strs":
        return isinstance(value, list) and all(isinstance(x, str) for x in value)
    if k == "vectors":
        return (isinstance(value, list) and len(value) > 0
                and all(isinstance(v, list) and len(v) == 3 and all(_is_number(x) for x in v)
                        and (not key.unit or abs(math.hypot(*v) - 1.0) <= UNIT_TOLERANCE) for v in value))
    raise ValueError(f"unknown schema kind {k!r}")


def check(bundle, where: str, value, key: Key, files: Mapping) -> None:
    """Check ``value`` against ``key``; raise a :func:`problem` for the first thing that is wrong.

    Parameters
    ----------
    bundle : path-like
        The bundle directory (for the message).
    where : str
        Dotted path of ``value`` in the manifest.
    value : object
        The parsed JSON value.
    key : Key
    files : mapping
        The manifest's ``files`` table: a ``"file"`` must be listed there
        with the key's ``dtype``.

    Raises
    ------
    BundleError
    """
    if value is None and key.nullable:
        return
    k = key.kind
    if k == "any":
        return
    if k == "dict":
        if not isinstance(value, dict):
            raise problem(bundle, where, key.describe(), shown(value))
        if key.fields is not None:
            check_fields(bundle, where, value, key.fields, files)
        return
    if k == "list":
        if not isinstance(value, list):
            raise problem(bundle, where, key.describe(), shown(value))
        _check_list_length(bundle, where, value, key)
        for i, v in enumerate(value):
            check(bundle, f"{where}[{i}]", v, key.item, files)
        return
    if k == "file":
        check_name(bundle, where, value)
        if value not in files:
            raise problem(bundle, where, "a file listed under 'files'", shown(value))
        if key.dtype and files[value].get("dtype") != key.dtype:
            raise problem(bundle, f"files.{value}.dtype", repr(key.dtype), shown(files[value].get("dtype")))
        return
    if not _scalar_ok(value, key):
        raise problem(bundle, where, key.describe(), shown(value))
    if isinstance(value, list):
        _check_list_length(bundle, where, value, key)


def check_fields(bundle, where: str, value: dict, fields: Mapping[str, Key], files: Mapping) -> None:
    """Check the keys of a dict against ``fields`` (missing required keys, each value); extra keys are allowed."""
    for name, key in fields.items():
        path = f"{where}.{name}" if where else name
        if name not in value:
            if key.required:
                raise problem(bundle, path, key.describe(), "nothing (the key is missing)")
            continue
        check(bundle, path, value[name], key, files)


def check_name(bundle, where: str, name) -> None:
    """A file name must be a plain name inside the bundle: no folders, no ``..``, not absolute.

    Raises
    ------
    BundleError
    """
    plain = (isinstance(name, str) and name not in ("", ".", "..") and "/" not in name and "\\" not in name
             and "\0" not in name and ":" not in name and not name.startswith("~"))
    if not plain:
        raise problem(bundle, where, "a plain file name inside the bundle", shown(name))


def check_inside(bundle: Path, name: str) -> None:
    """A file of the bundle that is a symbolic link must point inside the bundle.

    Raises
    ------
    BundleError
    """
    p = bundle / name
    if not p.is_symlink():
        return
    root = bundle.resolve()
    target = p.resolve()
    if root not in target.parents:
        raise problem(bundle, f"files.{name}", "a file inside the bundle", f"a link to {target}")


def files_of(value, key: Key, where: str) -> Iterator[tuple[str, str, Key]]:
    """(dotted path, file name, key) of every ``"file"`` in a checked value.

    Parameters
    ----------
    value : object
        A manifest value that :func:`check` accepted against ``key``.
    key : Key
    where : str
        Its dotted path.
    """
    if value is None:
        return
    if key.kind == "file":
        yield where, value, key
    elif key.kind == "list" and key.item is not None:
        for i, v in enumerate(value):
            yield from files_of(v, key.item, f"{where}[{i}]")
    elif key.kind == "dict" and key.fields is not None:
        for name, k in key.fields.items():
            if name in value:
                yield from files_of(value[name], k, f"{where}.{name}")


def entry_files(entry: dict, keys: Mapping[str, Key], where: str) -> Iterator[tuple[str, str, Key]]:
    """(dotted path, file name, key) of every file of a checked product entry."""
    yield from files_of(entry, Key("dict", fields=keys), where)


# ------------------------------------------------------------ the top level
FILE_KEYS = {
    "shape": Key("ints", "(H, W) or (H, W, C) of the array written", length=(2, 3), minimum=1),
    "dtype": Key("str", "pixel type", choices=DTYPES),
    "channels": Key("strs", "EXR channel names, C of them", nullable=True),
}

TILE_KEYS = {
    "resolution": Key("ints", "[H, W] texels", length=2, minimum=1),
    "extent": Key("numbers", "[x, y] in scene units", length=2, minimum=0),
    "periodic": Key("bool", "whether the tile repeats"),
}

MESH_TILE_KEYS = {
    "resolution": Key("ints", "atlas [R, R], [1, T] for a vertex table, [0, 0] without surface samples",
                      length=2, minimum=0),
    "extent": Key("numbers", "the period [px, py]", length=2, minimum=0),
    "periodic": Key("bool", "always true"),
    "discretization": Key("str", "surface samples of the indirect light", choices=("vertices", "atlas"),
                          nullable=True),
    "vertices": Key("int", "vertex count", minimum=0),
    "faces": Key("int", "triangle count", minimum=0),
    "z_range": Key("numbers", "lowest and highest point", length=2),
    "units": Key("str", "`m` when the extent is metres (a preset in textile units); absent: unnamed tile units",
                 required=False, choices=("m",)),
}

DIRECTION_KEYS = {
    "domain": Key("str", "where the directions lie", choices=("sphere", "hemisphere")),
    "method": Key("str", "`fibonacci`, `hammersley` or `custom` (made from `vectors`)"),
    "count": Key("int", "N (may be left out of a `custom` set)", required=False, minimum=1),
    "vectors": Key("vectors", "N directions in texture order", unit=True),
}

MANIFEST_KEYS = {
    "format": Key("str", "always `loomlight-bundle`", choices=(FORMAT,)),
    "schema": Key("int", f"`{SCHEMA}`; readers refuse other values"),
    "name": Key("str", "bundle name", required=False),
    "kind": Key("str", "`heightfield` or `mesh`", required=False, choices=("heightfield", "mesh")),
    "tile": Key("dict", "the tile (below)"),
    "directions": Key("dict", "the direction set of the visibility textures", required=False,
                      fields=DIRECTION_KEYS),
    "products": Key("dict", "product name → its entry (one table per product below)"),
    "files": Key("dict", "file name → its `shape`, `dtype`, `channels`"),
    "parameters": Key("dict", "the bake settings used", required=False),
    "statistics": Key("dict", "figures of the bake", required=False),
    "provenance": Key("dict", "tool, version, seed, timings (seconds per stage), source", required=False,
                      fields={"timings": Key("dict", "stage → seconds", required=False),
                              "version": Key("str", "Loomlight version that wrote the bundle", required=False)}),
}


def markdown_table(keys: Mapping[str, Key]) -> str:
    """A schema as a Markdown table (key, must hold, meaning), the form ``docs/bundle-format.md`` shows.

    Parameters
    ----------
    keys : mapping of str to Key

    Returns
    -------
    str
        Lines ``| key | must hold | meaning |``; optional keys are marked.
    """
    rows = ["| key | must hold | meaning |", "|---|---|---|"]
    for path, key in _rows(keys, ""):
        rows.append(f"| `{path}` | {key.describe()}{'' if key.required else ' (optional)'} | {key.doc} |")
    return "\n".join(rows)


def _rows(keys: Mapping[str, Key], prefix: str):
    for name, key in keys.items():
        path = f"{prefix}{name}"
        yield path, key
        if key.kind == "dict" and key.fields:
            yield from _rows(key.fields, path + ".")
        if key.kind == "list" and key.item is not None and key.item.kind == "dict" and key.item.fields:
            yield from _rows(key.item.fields, path + "[].")

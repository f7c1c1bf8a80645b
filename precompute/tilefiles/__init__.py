"""Tile files: meshes (PLY, OBJ) and strand polylines (JSON) with their period.

A periodic tile only makes sense with its period, which plain PLY and OBJ
cannot express, so Loomlight records it next to the geometry (the
conventions are documented in ``docs/tile-files.md``):

* **PLY** (binary little-endian when written; ASCII and both binary byte
  orders read): vertex ``x y z`` (double) and, when known, ``nx ny nz``
  (float); face ``vertex_indices`` (list uchar int), ``material_index`` (int)
  and, when known, ``texcoord`` (list uchar float: ``u0 v0 u1 v1 u2 v2``, one
  pair per corner). The header carries ``comment loomlight period PX PY`` and
  one ``comment loomlight material K NAME`` per material name. Everything is
  in the one file; PLY gets no sidecar.
* **OBJ**: ``v`` / ``vn`` (one normal per vertex, same index) / ``vt`` (unique
  corner coordinates) / ``f a/t/n``, faces grouped by ``usemtl NAME``, and a
  JSON sidecar ``TILE.obj.json`` = ``{"period": [px, py], "materials": [...]}``
  (``period`` is ``null`` for an isolated mesh) that gives the period and the
  material id of every ``usemtl`` name.
* **Strands JSON**: ``{"period": [px, py], "strands": [{"points": [[x, y, z],
  …], "radius": r, "material": k, "yarn": j}, …]}``.

Every writer is atomic: the bytes go to a temporary sibling that is renamed
over the target at the end, so a failure leaves nothing (and no half file).
:class:`Staging` does the same for several files at once. The same mesh
gives the same bytes.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from itertools import count
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from ..core.errors import InputError
from ..geometry.tile import ClothTile, MeshTile, Strand
from ..geometry.yarn import bezier_points

__all__ = [
    "Staging",
    "write_ply",
    "write_obj",
    "write_mesh",
    "ply_bytes",
    "obj_bytes",
    "read_mesh",
    "sidecar_path",
    "StrandSet",
    "strands_document",
    "strands_bytes",
    "write_strands_json",
    "read_strands_json",
    "MESH_SUFFIXES",
]

#: File suffixes :func:`read_mesh` and :func:`write_mesh` understand.
MESH_SUFFIXES = (".ply", ".obj")
#: Samples per Bézier segment when a tile without strands is written as strands.
CURVE_SAMPLES = 16

_tmp_counter = count()


# ------------------------------------------------------------ atomic writes
class Staging:
    """Write several files so that either all of them appear or none.

    Use :meth:`temp` for a temporary sibling of each final path (same folder,
    same suffix, so format detection by extension still works), write into
    it, and leave the ``with`` block: on success every temporary file is
    renamed over its target, on an exception every one is removed.

    Examples
    --------
    >>> with Staging() as stage:                            # doctest: +SKIP
    ...     stage.temp("tile.ply").write_bytes(data)
    """

    def __init__(self):
        self._pairs: list = []

    def temp(self, final) -> Path:
        """A fresh temporary path next to ``final``, renamed to it on commit."""
        final = Path(final)
        tmp = final.with_name(f".{final.name}.{os.getpid()}-{next(_tmp_counter)}.tmp{final.suffix}")
        self._pairs.append((tmp, final))
        return tmp

    def write_bytes(self, final, data: bytes) -> None:
        """Stage ``data`` for ``final``."""
        tmp = self.temp(final)
        try:
            with open(tmp, "wb") as fh:
                fh.write(data)
        except OSError as exc:
            raise InputError(f"cannot write {final}: {exc.strerror}") from None

    def commit(self) -> None:
        """Rename every temporary file over its target."""
        try:
            for tmp, final in self._pairs:
                if not tmp.exists():
                    raise InputError(f"cannot write {final}: nothing was written")
            for tmp, final in self._pairs:
                os.replace(tmp, final)
        except OSError as exc:
            self.abort()
            raise InputError(f"cannot write {exc.filename}: {exc.strerror}") from None
        self._pairs = []

    def abort(self) -> None:
        """Remove every temporary file (targets are left as they were)."""
        for tmp, _ in self._pairs:
            try:
                tmp.unlink()
            except FileNotFoundError:
                pass
        self._pairs = []

    def __enter__(self) -> "Staging":
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.abort()
        return False


def _write_atomic(files: dict) -> None:
    with Staging() as stage:
        for path, data in files.items():
            stage.write_bytes(path, data)


# ------------------------------------------------------------ PLY
_NAME_OK = re.compile(r"[^\x00-\x1f\x7f]+\Z")


def _material_names(mesh: MeshTile) -> tuple:
    for k, n in enumerate(mesh.material_names):
        if not _NAME_OK.match(n) or n != n.strip():
            raise InputError(f"mesh {mesh.name!r}: material {k} name {n!r} cannot be stored "
                             f"(empty, surrounding spaces or control characters)")
    return mesh.material_names


def _num(x: float) -> str:
    """Shortest exact text of a float (Python's repr)."""
    return repr(float(x))


def ply_bytes(mesh: MeshTile) -> bytes:
    """The binary little-endian PLY file of ``mesh`` (see the module docstring).

    Parameters
    ----------
    mesh : MeshTile

    Returns
    -------
    bytes
        Deterministic: the same mesh gives the same bytes.
    """
    names = _material_names(mesh)
    v, f = mesh.vertices, mesh.faces
    has_n, has_uv = mesh.normals is not None, mesh.uv is not None
    lines = ["ply", "format binary_little_endian 1.0", "comment made by loomlight"]
    if mesh.period is not None:
        lines.append(f"comment loomlight period {_num(mesh.period[0])} {_num(mesh.period[1])}")
    lines += [f"comment loomlight material {k} {n}" for k, n in enumerate(names)]
    lines += [f"element vertex {len(v)}", "property double x", "property double y", "property double z"]
    if has_n:
        lines += ["property float nx", "property float ny", "property float nz"]
    lines += [f"element face {len(f)}", "property list uchar int vertex_indices", "property int material_index"]
    if has_uv:
        lines.append("property list uchar float texcoord")
    lines.append("end_header")
    header = ("\n".join(lines) + "\n").encode("utf-8")

    vdt = [("p", "<f8", (3,))] + ([("n", "<f4", (3,))] if has_n else [])
    vert = np.zeros(len(v), dtype=np.dtype(vdt))
    vert["p"] = v
    if has_n:
        vert["n"] = mesh.normals
    fdt = [("c", "u1"), ("i", "<i4", (3,)), ("m", "<i4")] + ([("tc", "u1"), ("uv", "<f4", (6,))] if has_uv else [])
    face = np.zeros(len(f), dtype=np.dtype(fdt))
    face["c"] = 3
    if len(v) > np.iinfo(np.int32).max:
        raise InputError(f"mesh {mesh.name!r}: too many vertices for a PLY file")
    face["i"] = f
    face["m"] = mesh.face_material
    if has_uv:
        face["tc"] = 6
        face["uv"] = mesh.uv.reshape(len(f), 6)
    return header + vert.tobytes() + face.tobytes()


def write_ply(path, mesh: MeshTile) -> Path:
    """Write ``mesh`` as a binary little-endian PLY file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
    mesh : MeshTile
        Its period and material names go into header comments.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InputError
        The file cannot be written (nothing is left behind) or a material
        name cannot be stored.
    """
    path = Path(path)
    _write_atomic({path: ply_bytes(mesh)})
    return path


# ------------------------------------------------------------ OBJ
def sidecar_path(path) -> Path:
    """The JSON sidecar of an OBJ file: ``TILE.obj`` → ``TILE.obj.json``."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def _usemtl_token(mesh_names: tuple, k: int) -> str:
    """The ``usemtl`` name of material id k: its name with whitespace as ``_``, or ``material_K``."""
    if k < len(mesh_names):
        return re.sub(r"\s", "_", mesh_names[k])
    return f"material_{k}"


def obj_bytes(mesh: MeshTile) -> tuple:
    """The OBJ file of ``mesh`` and its JSON sidecar.

    Returns
    -------
    obj : bytes
        ``v``/``vn``/``vt``/``f`` lines, faces grouped by material (``usemtl``)
        in id order, each group in face order. Coordinates are written with
        17 significant digits (exact for float64).
    sidecar : bytes
        ``{"period": [px, py] or null, "materials": [names...]}``.
    """
    names = _material_names(mesh)
    obj_name = re.sub(r"\s", "_", mesh.name) or "tile"
    out = ["# made by loomlight", f"o {obj_name}"]
    v = mesh.vertices
    out += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in v.tolist()]
    has_n, has_uv = mesh.normals is not None, mesh.uv is not None
    if has_n:
        out += [f"vn {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.normals.astype(np.float64).tolist()]
    if has_uv:
        corners = mesh.uv.reshape(-1, 2)
        uniq, inverse = np.unique(corners, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1, 3)
        out += [f"vt {u:.9g} {w:.9g}" for u, w in uniq.astype(np.float64).tolist()]
    fm = mesh.face_material
    faces = mesh.faces + 1
    for k in sorted(set(fm.tolist())):
        out.append(f"usemtl {_usemtl_token(names, k)}")
        for fi in np.nonzero(fm == k)[0].tolist():
            a = faces[fi].tolist()
            if has_uv:
                t = (inverse[fi] + 1).tolist()
                corners_txt = [f"{a[c]}/{t[c]}/{a[c]}" if has_n else f"{a[c]}/{t[c]}" for c in range(3)]
            elif has_n:
                corners_txt = [f"{a[c]}//{a[c]}" for c in range(3)]
            else:
                corners_txt = [str(a[c]) for c in range(3)]
            out.append("f " + " ".join(corners_txt))
    obj = ("\n".join(out) + "\n").encode("utf-8")
    side = {"period": None if mesh.period is None else [float(mesh.period[0]), float(mesh.period[1])],
            "materials": list(names)}
    sidecar = (json.dumps(side, indent=1) + "\n").encode("utf-8")
    return obj, sidecar


def write_obj(path, mesh: MeshTile) -> Path:
    """Write ``mesh`` as an OBJ file plus its sidecar ``PATH.json``, atomically (both or neither).

    Parameters
    ----------
    path : str or os.PathLike
    mesh : MeshTile

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    obj, side = obj_bytes(mesh)
    _write_atomic({path: obj, sidecar_path(path): side})
    return path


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


# ------------------------------------------------------------ reading
class _Malformed(Exception):
    """Internal: a parse problem, turned into InputError with the path."""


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
        Missing, unreadable or malformed file (with what and where).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(f"{path}: unknown mesh format {suffix or '(no suffix)'!r}; use .ply or .obj")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the file: {exc.strerror}") from None
    try:
        if suffix == ".ply":
            parts = _parse_ply(data)
        else:
            parts = _parse_obj(data, path)
    except _Malformed as exc:
        raise InputError(f"{path}: malformed {suffix[1:].upper()} file: {exc}") from None
    if period is not None:
        parts["period"] = period
    try:
        return MeshTile(name=name or path.stem, **parts)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


@dataclass
class _Prop:
    name: str
    dtype: str
    count_dtype: Optional[str] = None  # a list property


@dataclass
class _Element:
    name: str
    count: int
    props: list


def _ply_type(t: str, where: str) -> str:
    if t not in _PLY_TYPES:
        raise _Malformed(f"{where}: unknown property type {t!r}")
    return _PLY_TYPES[t]


def _parse_ply_header(data: bytes):
    end = re.search(rb"end_header[ \t]*\r?\n", data)
    if not data.startswith(b"ply") or end is None:
        raise _Malformed("no 'ply' magic line or no 'end_header'")
    try:
        text = data[:end.start()].decode("utf-8")  # ASCII, but material names may be UTF-8
    except UnicodeDecodeError:
        raise _Malformed("the header is not text") from None
    fmt, comments, elements = None, [], []
    for n, line in enumerate(text.splitlines()[1:], start=2):
        words = line.split()
        if not words:
            continue
        head = words[0]
        where = f"header line {n}"
        if head == "format":
            if len(words) != 3 or words[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise _Malformed(f"{where}: unsupported format {' '.join(words[1:])!r}")
            fmt = words[1]
        elif head in ("comment", "obj_info"):
            comments.append(line.split(None, 1)[1] if len(words) > 1 else "")
        elif head == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise _Malformed(f"{where}: expected 'element NAME COUNT'")
            elements.append(_Element(words[1], int(words[2]), []))
        elif head == "property":
            if not elements:
                raise _Malformed(f"{where}: property before any element")
            if len(words) == 5 and words[1] == "list":
                elements[-1].props.append(_Prop(words[4], _ply_type(words[3], where), _ply_type(words[2], where)))
            elif len(words) == 3:
                elements[-1].props.append(_Prop(words[2], _ply_type(words[1], where)))
            else:
                raise _Malformed(f"{where}: expected 'property TYPE NAME' or 'property list CT T NAME'")
        else:
            raise _Malformed(f"{where}: unknown keyword {head!r}")
    if fmt is None:
        raise _Malformed("no 'format' line")
    return fmt, comments, elements, end.end()


def _read_binary_element(buf: memoryview, pos: int, el: _Element, order: str):
    """(dict of arrays / lists of arrays, new pos) for one binary element."""
    if el.count == 0:
        return {p.name: np.zeros((0,), p.dtype) for p in el.props}, pos
    # Fast path: guess each list's length from the first record and read all
    # records as one structured array; checked against every record's counts.
    try:
        fields_, off = [], pos
        for k, p in enumerate(el.props):
            if p.count_dtype is None:
                fields_.append((f"f{k}", order + p.dtype))
                off += np.dtype(p.dtype).itemsize
            else:
                n = int(np.frombuffer(buf, order + p.count_dtype, 1, off)[0])
                fields_.append((f"c{k}", order + p.count_dtype))
                fields_.append((f"f{k}", order + p.dtype, (n,)))
                off += np.dtype(p.count_dtype).itemsize + n * np.dtype(p.dtype).itemsize
        dt = np.dtype(fields_)
        nbytes = dt.itemsize * el.count
        if pos + nbytes > len(buf):
            raise ValueError
        rec = np.frombuffer(buf, dt, el.count, pos)
        ok = all(p.count_dtype is None or np.all(rec[f"c{k}"] == rec.dtype[f"f{k}"].shape[0])
                 for k, p in enumerate(el.props))
        if ok:
            return {p.name: np.array(rec[f"f{k}"]) for k, p in enumerate(el.props)}, pos + nbytes
    except (ValueError, IndexError):
        pass
    # Slow path: records one by one (mixed polygon sizes).
    out = {p.name: [] for p in el.props}
    try:
        for _ in range(el.count):
            for p in el.props:
                if p.count_dtype is None:
                    out[p.name].append(np.frombuffer(buf, order + p.dtype, 1, pos)[0])
                    pos += np.dtype(p.dtype).itemsize
                else:
                    n = int(np.frombuffer(buf, order + p.count_dtype, 1, pos)[0])
                    pos += np.dtype(p.count_dtype).itemsize
                    out[p.name].append(np.frombuffer(buf, order + p.dtype, n, pos).copy())
                    pos += n * np.dtype(p.dtype).itemsize
    except ValueError:
        raise _Malformed(f"the file ends inside element {el.name!r}") from None
    return {p.name: (np.array(out[p.name]) if p.count_dtype is None else out[p.name]) for p in el.props}, pos


def _read_ascii_elements(body: bytes, elements: list):
    try:
        tokens = body.decode("ascii").split()
    except UnicodeDecodeError:
        raise _Malformed("ASCII data holds non-ASCII bytes") from None
    pos, result = 0, {}
    for el in elements:
        try:
            if all(p.count_dtype is None for p in el.props):
                k = len(el.props)
                chunk = tokens[pos:pos + k * el.count]
                if len(chunk) < k * el.count:
                    raise _Malformed(f"the file ends inside element {el.name!r}")
                arr = np.array(chunk, dtype=np.float64).reshape(el.count, k) if el.count else np.zeros((0, k))
                pos += k * el.count
                result[el.name] = {p.name: arr[:, j] for j, p in enumerate(el.props)}
                continue
            out = {p.name: [] for p in el.props}
            for _ in range(el.count):
                for p in el.props:
                    if p.count_dtype is None:
                        out[p.name].append(float(tokens[pos]))
                        pos += 1
                    else:
                        n = int(tokens[pos])
                        vals = tokens[pos + 1:pos + 1 + n]
                        if len(vals) < n:
                            raise IndexError
                        out[p.name].append(np.array(vals, dtype=np.float64))
                        pos += 1 + n
            result[el.name] = {k: (v if el.props[i].count_dtype is not None else np.array(v))
                               for i, (k, v) in enumerate(out.items())}
        except IndexError:
            raise _Malformed(f"the file ends inside element {el.name!r}") from None
        except ValueError:
            raise _Malformed(f"element {el.name!r} holds a value that is not a number") from None
    return result


def _parse_ply(data: bytes) -> dict:
    fmt, comments, elements, start = _parse_ply_header(data)
    if fmt == "ascii":
        values = _read_ascii_elements(data[start:], elements)
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        buf, pos, values = memoryview(data), start, {}
        for el in elements:
            values[el.name], pos = _read_binary_element(buf, pos, el, order)
    period, names = None, {}
    for c in comments:
        w = c.split(None, 3)
        if len(w) >= 2 and w[0] == "loomlight" and w[1] == "period":
            try:
                period = (float(w[2]), float(w[3]))
            except (IndexError, ValueError):
                raise _Malformed(f"bad comment {c!r}; expected 'loomlight period PX PY'") from None
        elif len(w) >= 2 and w[0] == "loomlight" and w[1] == "material":
            if len(w) < 4 or not w[2].isdigit():
                raise _Malformed(f"bad comment {c!r}; expected 'loomlight material K NAME'")
            names[int(w[2])] = w[3].strip()
    if "vertex" not in values or not all(k in values["vertex"] for k in "xyz"):
        raise _Malformed("no vertex element with x, y, z")
    vx = values["vertex"]
    vertices = np.stack([np.asarray(vx[k], np.float64) for k in "xyz"], axis=1)
    normals = None
    if all(k in vx for k in ("nx", "ny", "nz")):
        normals = np.stack([np.asarray(vx[k], np.float64) for k in ("nx", "ny", "nz")], axis=1)
    fv = values.get("face", {})
    idx_name = "vertex_indices" if "vertex_indices" in fv else ("vertex_index" if "vertex_index" in fv else None)
    if "face" in values and idx_name is None:
        raise _Malformed("face element without vertex_indices")
    polys = fv.get(idx_name, np.zeros((0, 3))) if idx_name else np.zeros((0, 3))
    mat_name = next((k for k in ("material_index", "material") if k in fv), None)
    mats = np.asarray(fv[mat_name]) if mat_name else None
    tcs = fv.get("texcoord")
    faces, face_mat, uv = _triangulate(polys, mats, tcs, "face")
    names_t = tuple(names.get(k, f"material_{k}") for k in range(max(names) + 1)) if names else ()
    return dict(vertices=vertices, faces=faces, period=period, face_material=face_mat,
                normals=normals, uv=uv, material_names=names_t)


def _triangulate(polys, mats, tcs, what: str):
    """Fans of PLY polygons: (faces, face materials, per-corner uv or None).

    ``polys`` is an (P, n) array (all polygons of n vertices) or a list of
    1-D arrays (mixed sizes); ``tcs`` likewise with 2 n numbers each.
    """
    if isinstance(polys, np.ndarray):
        groups = [(np.arange(len(polys)), polys, tcs)] if len(polys) else []
    else:
        sizes = np.array([len(p) for p in polys], dtype=np.int64)
        groups = []
        for n in sorted(set(sizes.tolist())):
            sel = np.nonzero(sizes == n)[0]
            groups.append((sel, np.array([polys[i] for i in sel]).reshape(len(sel), n),
                           None if tcs is None else [tcs[i] for i in sel]))
    face_parts, src_parts, uv_parts = [], [], []
    for sel, idx, tc in groups:
        n = idx.shape[1]
        if n < 3:
            raise _Malformed(f"a {what} with fewer than 3 vertices")
        if not np.all(idx == np.round(idx)):
            raise _Malformed("vertex indices must be integers")
        fan = np.array([(0, k, k + 1) for k in range(1, n - 1)])
        face_parts.append(idx.astype(np.int64)[:, fan].reshape(-1, 3))
        src_parts.append(np.repeat(sel, n - 2))
        if tcs is not None:
            sizes = {len(t) for t in tc}
            if sizes != {2 * n}:
                raise _Malformed(f"a {what} of {n} vertices needs {2 * n} texcoord numbers, "
                                 f"got {sorted(sizes - {2 * n})[0]}")
            t = np.asarray(np.array([np.asarray(x) for x in tc]), np.float64).reshape(len(sel), n, 2)
            uv_parts.append(t[:, fan].reshape(-1, 3, 2))
    if not face_parts:
        return np.zeros((0, 3), np.int64), None if mats is None else np.zeros(0, np.int64), \
            (None if tcs is None else np.zeros((0, 3, 2)))
    src = np.concatenate(src_parts)
    order = np.argsort(src, kind="stable")  # keep the file's polygon order
    faces = np.concatenate(face_parts)[order]
    src = src[order]
    uv = np.concatenate(uv_parts)[order] if tcs is not None else None
    face_mat = None
    if mats is not None:
        m = np.asarray(mats, dtype=np.float64)
        if np.any(m < 0) or not np.all(m == np.round(m)):
            raise _Malformed("material ids must be integers >= 0")
        face_mat = m.astype(np.int64)[src]
    return faces, face_mat, uv


def _parse_obj(data: bytes, path: Path) -> dict:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _Malformed(f"not UTF-8 text (byte {exc.start})") from None
    v, vn, vt = [], [], []
    faces, corner_t, corner_n, face_mtl = [], [], [], []
    mtl_order: dict = {}
    current = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        words = line.split()
        head = words[0]
        try:
            if head == "v":
                if len(words) < 4:
                    raise ValueError
                v.append([float(w) for w in words[1:4]])
            elif head == "vn":
                if len(words) < 4:
                    raise ValueError
                vn.append([float(w) for w in words[1:4]])
            elif head == "vt":
                if len(words) < 2:
                    raise ValueError
                vt.append([float(words[1]), float(words[2]) if len(words) > 2 else 0.0])
            elif head == "f":
                refs = [_obj_ref(w, len(v), len(vt), len(vn), lineno) for w in words[1:]]
                if len(refs) < 3:
                    raise _Malformed(f"line {lineno}: a face needs at least 3 vertices")
                if current is None:
                    current = ""
                    mtl_order.setdefault(current, len(mtl_order))
                for k in range(1, len(refs) - 1):
                    tri = (refs[0], refs[k], refs[k + 1])
                    faces.append([r[0] for r in tri])
                    corner_t.append([r[1] for r in tri])
                    corner_n.append([r[2] for r in tri])
                    face_mtl.append(current)
            elif head == "usemtl":
                current = line.split(None, 1)[1].strip() if len(words) > 1 else ""
                mtl_order.setdefault(current, len(mtl_order))
            # o, g, s, mtllib, l, p and anything else: ignored
        except ValueError:
            raise _Malformed(f"line {lineno}: expected numbers in {raw.strip()[:60]!r}") from None
    side = sidecar_path(path)
    period, side_names = None, None
    if side.is_file():
        try:
            doc = json.loads(side.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise _Malformed(f"sidecar {side.name} is not readable JSON ({exc})") from None
        if not isinstance(doc, dict) or not isinstance(doc.get("materials", []), list):
            raise _Malformed(f"sidecar {side.name}: expected {{\"period\": [px, py], \"materials\": [...]}}")
        period = doc.get("period")
        side_names = [str(n) for n in doc.get("materials", [])]
    names = list(side_names or [])
    token_id = {_usemtl_token(tuple(names), k): k for k in range(len(names))}
    ids = {}
    next_id = len(names)
    for tok in sorted(mtl_order, key=mtl_order.get):
        m = re.fullmatch(r"material_(\d+)", tok)
        if tok in token_id:
            ids[tok] = token_id[tok]
        elif m and side_names is not None:
            ids[tok] = int(m.group(1))
        elif side_names is None:
            ids[tok] = len(names)
            names.append(tok or "default")
        else:
            ids[tok] = next_id
            next_id += 1
    face_arr = np.array(faces, dtype=np.int64).reshape(-1, 3)
    fm = np.array([ids[t] for t in face_mtl], dtype=np.int64)
    normals = None
    cn = np.array(corner_n, dtype=np.int64).reshape(-1, 3)
    if len(vn) and len(cn) and np.all(cn >= 0):
        acc = np.zeros((len(v), 3))
        np.add.at(acc, face_arr.ravel(), np.asarray(vn, np.float64)[cn.ravel()])
        used = np.zeros(len(v), bool)
        used[face_arr.ravel()] = True
        acc[~used] = (0.0, 0.0, 1.0)
        length = np.linalg.norm(acc, axis=1, keepdims=True)
        normals = np.where(length > 0, acc / np.where(length > 0, length, 1), (0.0, 0.0, 1.0))
    uv = None
    ct = np.array(corner_t, dtype=np.int64).reshape(-1, 3)
    if len(vt) and len(ct) and np.all(ct >= 0):
        uv = np.asarray(vt, np.float64)[ct]
    return dict(vertices=np.array(v, np.float64).reshape(-1, 3), faces=face_arr, period=period,
                face_material=fm, normals=normals, uv=uv, material_names=tuple(names))


def _obj_ref(word: str, nv: int, nt: int, nn: int, lineno: int):
    """(v, t, n) 0-based indices of one ``f`` corner (-1 where absent)."""
    parts = word.split("/")
    if len(parts) > 3 or not parts[0]:
        raise _Malformed(f"line {lineno}: bad face corner {word!r}")
    out = []
    for part, n, what in zip(parts + [""] * (3 - len(parts)), (nv, nt, nn), ("vertex", "texture", "normal")):
        if part == "":
            out.append(-1)
            continue
        try:
            i = int(part)
        except ValueError:
            raise _Malformed(f"line {lineno}: bad face corner {word!r}") from None
        j = i - 1 if i > 0 else n + i
        if i == 0 or not 0 <= j < n:
            raise _Malformed(f"line {lineno}: {what} index {i} out of range (1..{n} so far)")
        out.append(j)
    return tuple(out)


# ------------------------------------------------------------ strands JSON
@dataclass(frozen=True, eq=False)
class StrandSet:
    """What a strands JSON file holds.

    Attributes
    ----------
    period : (2,) float64 or None
    strands : tuple of Strand
        Read back as open polylines (``shift`` None): the file does not
        record the periodic continuation.
    """

    period: Optional[np.ndarray]
    strands: tuple


def strands_document(tile: ClothTile, samples: int = CURVE_SAMPLES) -> dict:
    """The strands JSON document of a tile (plain JSON types).

    One entry per strand of ``tile``; a tile without strands gives one entry
    per yarn centreline, sampled at ``samples`` points per Bézier segment,
    with the material of its first segment. The last point of a periodic
    strand is not repeated (as in :class:`~precompute.geometry.tile.Strand`).
    """
    entries = []
    if tile.strands:
        for s in tile.strands:
            entries.append({"points": s.points.tolist(), "radius": float(s.radius),
                            "material": int(s.material), "yarn": int(s.yarn)})
    else:
        for y in tile.yarns:
            pts = bezier_points(y, samples)
            entries.append({"points": pts.tolist(), "radius": float(y.radius),
                            "material": int(y.materials[0]), "yarn": int(y.yarn)})
    return {"period": [float(tile.period[0]), float(tile.period[1])], "strands": entries}


def strands_bytes(tile: ClothTile) -> bytes:
    """The strands JSON file of ``tile`` (compact, deterministic), see :func:`strands_document`."""
    doc = strands_document(tile)
    return (json.dumps(doc, separators=(",", ":"), allow_nan=False) + "\n").encode("utf-8")


def write_strands_json(path, tile: ClothTile) -> Path:
    """Write the strands of ``tile`` as JSON (see :func:`strands_document`), atomically.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    _write_atomic({path: strands_bytes(tile)})
    return path


def read_strands_json(path) -> StrandSet:
    """Read a strands JSON file.

    Raises
    ------
    InputError
        Missing or unreadable file, not JSON, or not the schema
        ``{"period": [px, py], "strands": [{"points", "radius", "material", "yarn"}, …]}``.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the file: {exc.strerror}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a JSON file ({exc})") from None
    if not isinstance(doc, dict) or set(doc) != {"period", "strands"} or not isinstance(doc["strands"], list):
        raise InputError(f"{path}: expected {{\"period\": [px, py], \"strands\": [...]}}")
    strands = []
    for k, s in enumerate(doc["strands"]):
        if not isinstance(s, dict) or set(s) != {"points", "radius", "material", "yarn"}:
            raise InputError(f"{path}: strands[{k}] must have exactly points, radius, material, yarn")
        if not all(isinstance(s[key], int) and not isinstance(s[key], bool) for key in ("material", "yarn")):
            raise InputError(f"{path}: strands[{k}]: material and yarn must be integers")
        try:
            strands.append(Strand(points=np.array(s["points"], dtype=np.float64), radius=s["radius"],
                                  material=s["material"], yarn=s["yarn"]))
        except (InputError, TypeError, ValueError) as exc:
            raise InputError(f"{path}: strands[{k}]: {exc}") from None
    period = doc["period"]
    if period is not None:
        p = np.array(period, dtype=np.float64) if isinstance(period, list) else np.zeros(0)
        if p.shape != (2,) or not np.all(np.isfinite(p)) or np.any(p <= 0):
            raise InputError(f"{path}: period must be two positive numbers, got {period!r}")
        p.setflags(write=False)
        period = p
    return StrandSet(period=period, strands=tuple(strands))

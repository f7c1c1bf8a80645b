"""PLY tile files: binary little-endian when written; ASCII and both binary byte orders read.

Vertex ``x y z`` (double) and, when known, ``nx ny nz`` (float); face
``vertex_indices`` (list uchar int), ``material_index`` (int) and, when known,
``texcoord`` (list uchar float: one ``u v`` pair per corner). The header
carries ``comment loomlight period PX PY`` and one ``comment loomlight
material K NAME`` per material name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.limits import MAX_MATERIALS, MAX_MESH_FACES, MAX_MESH_VERTICES, MAX_POLYGON_VERTICES
from ..geometry.tile import MeshTile
from .conventions import MalformedFile, storable_material_names
from .staging import write_atomic

__all__ = ["ply_bytes", "write_ply", "parse_ply"]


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
    names = storable_material_names(mesh)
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
    write_atomic({path: ply_bytes(mesh)})
    return path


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
        raise MalformedFile(f"{where}: unknown property type {t!r}")
    return _PLY_TYPES[t]


def _parse_ply_header(data: bytes):
    end = re.search(rb"end_header[ \t]*\r?\n", data)
    if not data.startswith(b"ply") or end is None:
        raise MalformedFile("no 'ply' magic line or no 'end_header'")
    try:
        text = data[:end.start()].decode("utf-8")  # ASCII, but material names may be UTF-8
    except UnicodeDecodeError:
        raise MalformedFile("the header is not text") from None
    fmt, comments, elements = None, [], []
    for n, line in enumerate(text.splitlines()[1:], start=2):
        words = line.split()
        if not words:
            continue
        head = words[0]
        where = f"header line {n}"
        if head == "format":
            if len(words) != 3 or words[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise MalformedFile(f"{where}: unsupported format {' '.join(words[1:])!r}")
            fmt = words[1]
        elif head in ("comment", "obj_info"):
            comments.append(line.split(None, 1)[1] if len(words) > 1 else "")
        elif head == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise MalformedFile(f"{where}: expected 'element NAME COUNT'")
            limit = MAX_MESH_VERTICES if words[1] == "vertex" else MAX_MESH_FACES
            if int(words[2]) > limit:
                raise MalformedFile(f"{where}: {words[2]} {words[1]} elements, more than the limit of {limit}")
            elements.append(_Element(words[1], int(words[2]), []))
        elif head == "property":
            if not elements:
                raise MalformedFile(f"{where}: property before any element")
            if len(words) == 5 and words[1] == "list":
                elements[-1].props.append(_Prop(words[4], _ply_type(words[3], where), _ply_type(words[2], where)))
            elif len(words) == 3:
                elements[-1].props.append(_Prop(words[2], _ply_type(words[1], where)))
            else:
                raise MalformedFile(f"{where}: expected 'property TYPE NAME' or 'property list CT T NAME'")
        else:
            raise MalformedFile(f"{where}: unknown keyword {head!r}")
    if fmt is None:
        raise MalformedFile("no 'format' line")
    return fmt, comments, elements, end.end()


def _list_length(value, el: _Element) -> int:
    """The length of one list property, in ``0 ..`` :data:`~precompute.core.limits.MAX_POLYGON_VERTICES`."""
    try:
        n = int(value)
    except ValueError:
        raise MalformedFile(f"element {el.name!r} holds a list length that is not an integer") from None
    if not 0 <= n <= MAX_POLYGON_VERTICES:
        raise MalformedFile(f"element {el.name!r} holds a list of {n} values; lists hold 0..{MAX_POLYGON_VERTICES}")
    return n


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
                n = _list_length(np.frombuffer(buf, order + p.count_dtype, 1, off)[0], el)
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
                    n = _list_length(np.frombuffer(buf, order + p.count_dtype, 1, pos)[0], el)
                    pos += np.dtype(p.count_dtype).itemsize
                    out[p.name].append(np.frombuffer(buf, order + p.dtype, n, pos).copy())
                    pos += n * np.dtype(p.dtype).itemsize
    except ValueError:
        raise MalformedFile(f"the file ends inside element {el.name!r}") from None
    return {p.name: (np.array(out[p.name]) if p.count_dtype is None else out[p.name]) for p in el.props}, pos


def _read_ascii_elements(body: bytes, elements: list):
    try:
        tokens = body.decode("ascii").split()
    except UnicodeDecodeError:
        raise MalformedFile("ASCII data holds non-ASCII bytes") from None
    pos, result = 0, {}
    for el in elements:
        try:
            if all(p.count_dtype is None for p in el.props):
                k = len(el.props)
                chunk = tokens[pos:pos + k * el.count]
                if len(chunk) < k * el.count:
                    raise MalformedFile(f"the file ends inside element {el.name!r}")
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
                        n = _list_length(tokens[pos], el)
                        vals = tokens[pos + 1:pos + 1 + n]
                        if len(vals) < n:
                            raise IndexError
                        out[p.name].append(np.array(vals, dtype=np.float64))
                        pos += 1 + n
            result[el.name] = {k: (v if el.props[i].count_dtype is not None else np.array(v))
                               for i, (k, v) in enumerate(out.items())}
        except IndexError:
            raise MalformedFile(f"the file ends inside element {el.name!r}") from None
        except ValueError:
            raise MalformedFile(f"element {el.name!r} holds a value that is not a number") from None
    return result


def parse_ply(data: bytes) -> dict:
    """The :class:`~precompute.geometry.tile.MeshTile` fields of a PLY file's bytes.

    Returns
    -------
    dict
        ``vertices`` (V,3) float64, ``faces`` (F,3) int64 (polygons as fans),
        ``period`` (2 floats or None), ``face_material`` (F,) int64 or None,
        ``normals`` (V,3) float64 or None, ``uv`` (F,3,2) float64 or None,
        ``material_names``.

    Raises
    ------
    MalformedFile
        What is wrong and where.
    """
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
                raise MalformedFile(f"bad comment {c!r}; expected 'loomlight period PX PY'") from None
        elif len(w) >= 2 and w[0] == "loomlight" and w[1] == "material":
            if len(w) < 4 or not w[2].isdigit():
                raise MalformedFile(f"bad comment {c!r}; expected 'loomlight material K NAME'")
            if int(w[2]) >= MAX_MATERIALS:
                raise MalformedFile(f"comment {c[:60]!r}: material id {w[2]} is outside 0..{MAX_MATERIALS - 1}")
            names[int(w[2])] = w[3].strip()
    if "vertex" not in values or not all(k in values["vertex"] for k in "xyz"):
        raise MalformedFile("no vertex element with x, y, z")
    vx = values["vertex"]
    vertices = np.stack([np.asarray(vx[k], np.float64) for k in "xyz"], axis=1)
    normals = None
    if all(k in vx for k in ("nx", "ny", "nz")):
        normals = np.stack([np.asarray(vx[k], np.float64) for k in ("nx", "ny", "nz")], axis=1)
    fv = values.get("face", {})
    idx_name = "vertex_indices" if "vertex_indices" in fv else ("vertex_index" if "vertex_index" in fv else None)
    if "face" in values and idx_name is None:
        raise MalformedFile("face element without vertex_indices")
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
            raise MalformedFile(f"a {what} with fewer than 3 vertices")
        if not np.all(idx == np.round(idx)) or not np.all(np.abs(idx) <= MAX_MESH_VERTICES):
            raise MalformedFile(f"vertex indices must be integers in 0..{MAX_MESH_VERTICES - 1}")
        fan = np.array([(0, k, k + 1) for k in range(1, n - 1)])
        face_parts.append(idx.astype(np.int64)[:, fan].reshape(-1, 3))
        src_parts.append(np.repeat(sel, n - 2))
        if tcs is not None:
            sizes = {len(t) for t in tc}
            if sizes != {2 * n}:
                raise MalformedFile(f"a {what} of {n} vertices needs {2 * n} texcoord numbers, "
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
        if not np.all((m >= 0) & (m < MAX_MATERIALS)) or not np.all(m == np.round(m)):
            raise MalformedFile(f"material ids must be integers in 0..{MAX_MATERIALS - 1}")
        face_mat = m.astype(np.int64)[src]
    return faces, face_mat, uv

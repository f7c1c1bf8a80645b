"""OBJ tile files with a JSON sidecar ``TILE.obj.json`` for the period and the material names.

``v`` / ``vn`` (one normal per vertex, same index) / ``vt`` (unique corner
coordinates) / ``f a/t/n``, faces grouped by ``usemtl NAME``; the sidecar is
``{"period": [px, py] or null, "materials": [...]}``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from ..core.limits import MAX_MATERIALS, MAX_MESH_FACES, MAX_MESH_VERTICES, MAX_POLYGON_VERTICES
from ..core.vectors import normalized_or
from ..geometry.tile import MeshTile
from .conventions import MalformedFile, storable_material_names
from .staging import write_atomic

__all__ = ["sidecar_path", "obj_bytes", "write_obj", "parse_obj"]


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
    names = storable_material_names(mesh)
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
    write_atomic({path: obj, sidecar_path(path): side})
    return path


def parse_obj(data: bytes, path: Path) -> dict:
    """The :class:`~precompute.geometry.tile.MeshTile` fields of an OBJ file's bytes and its sidecar.

    Parameters
    ----------
    data : bytes
        The OBJ file.
    path : Path
        Where it lies; the sidecar ``PATH.json`` is read when it exists.

    Returns
    -------
    dict
        As :func:`~precompute.tilefiles.ply.parse_ply`; material ids from the
        sidecar's names, else in order of first ``usemtl``.

    Raises
    ------
    MalformedFile
        What is wrong and on which line.
    """
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MalformedFile(f"not UTF-8 text (byte {exc.start})") from None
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
                if len(v) >= MAX_MESH_VERTICES:
                    raise MalformedFile(f"line {lineno}: more than the limit of {MAX_MESH_VERTICES} vertices")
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
                if len(words) - 1 > MAX_POLYGON_VERTICES:
                    raise MalformedFile(f"line {lineno}: a face of {len(words) - 1} vertices; "
                                        f"the limit is {MAX_POLYGON_VERTICES}")
                refs = [_obj_ref(w, len(v), len(vt), len(vn), lineno) for w in words[1:]]
                if len(refs) < 3:
                    raise MalformedFile(f"line {lineno}: a face needs at least 3 vertices")
                if len(faces) + len(refs) - 2 > MAX_MESH_FACES:
                    raise MalformedFile(f"line {lineno}: more than the limit of {MAX_MESH_FACES} triangles")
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
            raise MalformedFile(f"line {lineno}: expected numbers in {raw.strip()[:60]!r}") from None
    period, side_names = _read_sidecar(sidecar_path(path))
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
            if ids[tok] >= MAX_MATERIALS:
                raise MalformedFile(f"usemtl {tok}: material id {ids[tok]} is outside 0..{MAX_MATERIALS - 1}")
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
        normals = normalized_or(acc, np.array([0.0, 0.0, 1.0]), eps=0.0)
    uv = None
    ct = np.array(corner_t, dtype=np.int64).reshape(-1, 3)
    if len(vt) and len(ct) and np.all(ct >= 0):
        uv = np.asarray(vt, np.float64)[ct]
    return dict(vertices=np.array(v, np.float64).reshape(-1, 3), faces=face_arr, period=period,
                face_material=fm, normals=normals, uv=uv, material_names=tuple(names))


def _read_sidecar(side: Path) -> tuple:
    """``(period or None, material names or None)`` of an OBJ sidecar; ``(None, None)`` when there is none.

    Raises
    ------
    MalformedFile
        Not JSON (nested too deeply included), or not ``{"period": [px, py] or null, "materials": [names]}`` with two
        positive numbers and at most :data:`~precompute.core.limits.MAX_MATERIALS`
        strings.
    """
    if not side.is_file():
        return None, None
    expected = f"sidecar {side.name}: expected {{\"period\": [px, py] or null, \"materials\": [names]}}"
    try:
        doc = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise MalformedFile(f"sidecar {side.name} is not readable JSON ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("materials", []), list):
        raise MalformedFile(expected)
    period = doc.get("period")
    if period is not None:
        if not (isinstance(period, list) and len(period) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in period)):
            raise MalformedFile(f"{expected}; period is {json.dumps(period)[:40]}")
        period = [float(x) for x in period]
    names = doc.get("materials", [])
    if len(names) > MAX_MATERIALS or not all(isinstance(n, str) for n in names):
        raise MalformedFile(f"{expected}; materials must be at most {MAX_MATERIALS} strings")
    return period, list(names)


def _obj_ref(word: str, nv: int, nt: int, nn: int, lineno: int):
    """(v, t, n) 0-based indices of one ``f`` corner (-1 where absent)."""
    parts = word.split("/")
    if len(parts) > 3 or not parts[0]:
        raise MalformedFile(f"line {lineno}: bad face corner {word!r}")
    out = []
    for part, n, what in zip(parts + [""] * (3 - len(parts)), (nv, nt, nn), ("vertex", "texture", "normal")):
        if part == "":
            out.append(-1)
            continue
        try:
            i = int(part)
        except ValueError:
            raise MalformedFile(f"line {lineno}: bad face corner {word!r}") from None
        j = i - 1 if i > 0 else n + i
        if i == 0 or not 0 <= j < n:
            raise MalformedFile(f"line {lineno}: {what} index {i} out of range (1..{n} so far)")
        out.append(j)
    return tuple(out)

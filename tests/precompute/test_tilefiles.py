"""Tile files: PLY/OBJ meshes and strands JSON, checked against readers written here."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from precompute import tilefiles
from precompute.core.errors import InputError
from precompute.geometry.tile import ClothTile, MeshTile, Strand, YarnCurve
from precompute.geometry.bezier import polyline_curve
from precompute.geometry.tube import tube_mesh


def strand(k, shift=True):
    x = 0.25 + 0.5 * k
    pts = np.stack([np.full(6, x), np.arange(6) / 6.0, 0.05 * np.sin(np.arange(6))], 1)
    return Strand(pts, 0.1, k % 2, k, (0.0, 1.0, 0.0) if shift else None)


@pytest.fixture(scope="module")
def mesh() -> MeshTile:
    return tube_mesh([strand(0), strand(1, shift=False)], sides=5, period=(1.0, 1.0),
                     material_names=("warp yarn", "wéft"), name="t")


def parse_ply_header(data: bytes):
    """A PLY header read by hand: (format, comments, [(element, count, [(type, name) or (list, ct, t, name)])], body)."""
    head, body = data.split(b"end_header\n", 1)
    lines = head.decode("utf-8").split("\n")
    assert lines[0] == "ply"
    fmt, comments, elements = None, [], []
    for line in lines[1:]:
        w = line.split()
        if not w:
            continue
        if w[0] == "format":
            fmt = w[1]
        elif w[0] == "comment":
            comments.append(line[len("comment "):])
        elif w[0] == "element":
            elements.append((w[1], int(w[2]), []))
        elif w[0] == "property":
            elements[-1][2].append(tuple(w[1:]))
    return fmt, comments, elements, body


# --------------------------------------------------------------------------- PLY


def test_ply_layout_read_by_hand(tmp_path, mesh):
    path = tilefiles.write_ply(tmp_path / "t.ply", mesh)
    fmt, comments, elements, body = parse_ply_header(path.read_bytes())
    assert fmt == "binary_little_endian"
    assert "loomlight period 1.0 1.0" in comments
    assert "loomlight material 0 warp yarn" in comments and "loomlight material 1 wéft" in comments
    (vname, nv, vprops), (fname, nf, fprops) = elements
    assert (vname, nv, fname, nf) == ("vertex", mesh.n_vertices, "face", mesh.n_faces)
    assert vprops == [("double", "x"), ("double", "y"), ("double", "z"), ("float", "nx"), ("float", "ny"), ("float", "nz")]
    assert fprops == [("list", "uchar", "int", "vertex_indices"), ("int", "material_index"),
                      ("list", "uchar", "float", "texcoord")]
    vsize, fsize = 3 * 8 + 3 * 4, 1 + 3 * 4 + 4 + 1 + 6 * 4
    assert len(body) == nv * vsize + nf * fsize
    xyz = struct.unpack_from("<3d", body, 0)
    assert xyz == tuple(mesh.vertices[0])
    n0 = np.array(struct.unpack_from("<3f", body, 24))
    assert np.array_equal(n0, mesh.normals[0])
    f0 = body[nv * vsize:]
    for k in (0, nf - 1):
        rec = f0[k * fsize:(k + 1) * fsize]
        count, a, b, c, m, tcount = struct.unpack_from("<B3iiB", rec, 0)
        uv = struct.unpack_from("<6f", rec, 18)
        assert (count, tcount) == (3, 6)
        assert (a, b, c) == tuple(mesh.faces[k]) and m == mesh.face_material[k]
        assert np.array_equal(np.array(uv, np.float32), mesh.uv[k].reshape(6))


def test_ply_round_trip_is_exact_and_bytes_deterministic(tmp_path, mesh):
    a = tilefiles.write_ply(tmp_path / "a.ply", mesh)
    b = tilefiles.write_ply(tmp_path / "b.ply", mesh)
    assert a.read_bytes() == b.read_bytes() == tilefiles.ply_bytes(mesh)
    back = tilefiles.read_mesh(a)
    assert back.name == "a"
    assert np.array_equal(back.vertices, mesh.vertices) and np.array_equal(back.faces, mesh.faces)
    assert np.array_equal(back.normals, mesh.normals) and np.array_equal(back.uv, mesh.uv)
    assert np.array_equal(back.face_material, mesh.face_material)
    assert np.array_equal(back.period, mesh.period) and back.material_names == mesh.material_names
    assert np.array_equal(tilefiles.read_mesh(a, period=(2.0, 3.0)).period, (2.0, 3.0))


def test_ply_without_period_normals_or_uv(tmp_path):
    m = MeshTile(np.eye(3), [[0, 1, 2]], None)
    back = tilefiles.read_mesh(tilefiles.write_ply(tmp_path / "m.ply", m))
    assert back.period is None and back.normals is None and back.uv is None and back.material_names == ()
    assert "comment loomlight period" not in (tmp_path / "m.ply").read_bytes().split(b"end_header")[0].decode()
    assert not list(tmp_path.glob("*.json"))  # PLY carries everything itself: no sidecar


ASCII_PLY = """\
ply
format ascii 1.0
comment loomlight period 2 0.5
comment loomlight material 1 second
element vertex 5
property float x
property float y
property float z
element edge 1
property int vertex1
property int vertex2
element face 2
property list uchar int vertex_indices
property uchar material
end_header
0 0 0
1 0 0
1 1 0
0 1 0
0.5 0.5 1
0 1
4 0 1 2 3 1
3 0 1 4 0
"""


def test_ascii_ply_with_polygons_and_other_elements(tmp_path):
    p = tmp_path / "a.ply"
    p.write_text(ASCII_PLY)
    m = tilefiles.read_mesh(p)
    assert m.n_vertices == 5 and m.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 1, 4]]
    assert m.face_material.tolist() == [1, 1, 0]
    assert m.normals is None and m.uv is None
    assert np.array_equal(m.period, (2.0, 0.5)) and m.material_names == ("material_0", "second")


def test_big_endian_binary_ply_with_mixed_polygons(tmp_path):
    header = ("ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
              "property float z\nelement face 2\nproperty list uchar uint vertex_indices\n"
              "property list uchar float texcoord\nend_header\n").encode()
    verts = struct.pack(">12f", 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0)
    faces = (struct.pack(">B4I", 4, 0, 1, 2, 3) + struct.pack(">B8f", 8, 0, 0, 1, 0, 1, 1, 0, 1)
             + struct.pack(">B3I", 3, 0, 2, 3) + struct.pack(">B6f", 6, 0, 0, 1, 1, 0, 1))
    p = tmp_path / "be.ply"
    p.write_bytes(header + verts + faces)
    m = tilefiles.read_mesh(p)
    assert m.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 2, 3]]
    assert m.uv[1].tolist() == [[0, 0], [1, 1], [0, 1]] and m.uv[2].tolist() == [[0, 0], [1, 1], [0, 1]]
    assert m.period is None


@pytest.mark.parametrize("mutate,message", [
    (lambda d: d[:-7], "malformed PLY file: the file ends inside element 'face'"),
    (lambda d: d.replace(b"end_header", b"end_headr"), "no 'ply' magic line or no 'end_header'"),
    (lambda d: d.replace(b"binary_little_endian", b"binary_middle_endian"), "unsupported format"),
    (lambda d: d.replace(b"property double x", b"property doubel x"), "unknown property type 'doubel'"),
    (lambda d: b"plx" + d[3:], "no 'ply' magic line"),
])
def test_malformed_ply_is_a_clear_input_error(tmp_path, mesh, mutate, message):
    p = tmp_path / "bad.ply"
    p.write_bytes(mutate(tilefiles.ply_bytes(mesh)))
    with pytest.raises(InputError, match=message) as info:
        tilefiles.read_mesh(p)
    assert str(info.value).startswith(str(p)) and "\n" not in str(info.value)


def test_face_indices_out_of_range(tmp_path):
    p = tmp_path / "bad.ply"
    p.write_text(ASCII_PLY.replace("3 0 1 4 0", "3 0 1 9 0"))
    with pytest.raises(InputError, match="face indices outside 0..4"):
        tilefiles.read_mesh(p)


# --------------------------------------------------------------------------- OBJ


def parse_obj(text: str):
    v, vn, vt, faces, mtl = [], [], [], [], []
    current = None
    for line in text.splitlines():
        w = line.split()
        if not w or w[0].startswith("#"):
            continue
        if w[0] == "v":
            v.append([float(x) for x in w[1:]])
        elif w[0] == "vn":
            vn.append([float(x) for x in w[1:]])
        elif w[0] == "vt":
            vt.append([float(x) for x in w[1:]])
        elif w[0] == "usemtl":
            current = w[1]
        elif w[0] == "f":
            faces.append([tuple(int(i) for i in c.split("/")) for c in w[1:]])
            mtl.append(current)
    return np.array(v), np.array(vn), np.array(vt), faces, mtl


def test_obj_lines_and_sidecar(tmp_path, mesh):
    path = tilefiles.write_obj(tmp_path / "t.obj", mesh)
    v, vn, vt, faces, mtl = parse_obj(path.read_text())
    assert np.array_equal(v, mesh.vertices)  # 17 significant digits: exact
    assert np.allclose(vn, mesh.normals, atol=1e-7)
    order = np.argsort(mesh.face_material, kind="stable")
    assert len(faces) == mesh.n_faces and all(len(f) == 3 and all(len(c) == 3 for c in f) for f in faces)
    got = np.array([[c[0] - 1 for c in f] for f in faces])
    assert np.array_equal(got, mesh.faces[order])
    assert all(c[0] == c[2] for f in faces for c in f)  # vn shares the vertex index
    uv = np.array([[vt[c[1] - 1] for c in f] for f in faces])
    assert np.allclose(uv, mesh.uv[order], atol=1e-7)
    names = ["warp_yarn", "wéft"]
    assert mtl == [names[k] for k in mesh.face_material[order]]
    side = json.loads((tmp_path / "t.obj.json").read_text())
    assert side == {"period": [1.0, 1.0], "materials": ["warp yarn", "wéft"]}


def test_obj_round_trip_and_determinism(tmp_path, mesh):
    a = tilefiles.write_obj(tmp_path / "a.obj", mesh)
    tilefiles.write_obj(tmp_path / "b.obj", mesh)
    assert a.read_bytes() == (tmp_path / "b.obj").read_bytes()
    back = tilefiles.read_mesh(a)
    order = np.argsort(mesh.face_material, kind="stable")
    assert np.array_equal(back.vertices, mesh.vertices)
    assert np.array_equal(back.faces, mesh.faces[order])
    assert np.array_equal(back.face_material, mesh.face_material[order])
    assert np.allclose(back.normals, mesh.normals, atol=1e-6) and np.allclose(back.uv, mesh.uv[order], atol=1e-6)
    assert np.array_equal(back.period, (1.0, 1.0)) and back.material_names == mesh.material_names


def test_foreign_obj_polygons_negative_indices_no_sidecar(tmp_path):
    p = tmp_path / "q.obj"
    p.write_text("# a quad and a triangle\nmtllib x.mtl\no q\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                 "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\ns off\nusemtl red\nf 1/1 2/2 3/3 4/4\n"
                 "usemtl blue\nf -4/-4 -2/-2 -1/-1\nl 1 2\n")
    m = tilefiles.read_mesh(p)
    assert m.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 2, 3]]
    assert m.face_material.tolist() == [0, 0, 1] and m.material_names == ("red", "blue")
    assert m.normals is None and m.uv[1].tolist() == [[0, 0], [1, 1], [0, 1]]
    assert m.period is None
    assert np.array_equal(tilefiles.read_mesh(p, period=(1, 1)).period, (1.0, 1.0))


@pytest.mark.parametrize("text,message", [
    ("v 0 0 0\nv 1 0 x\n", "line 2: expected numbers"),
    ("v 0 0 0\nv 1 0 0\nf 1 2\n", "line 3: a face needs at least 3 vertices"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4: vertex index 4 out of range"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/a 2 3\n", "line 4: bad face corner '1/a'"),
])
def test_malformed_obj(tmp_path, text, message):
    p = tmp_path / "bad.obj"
    p.write_text(text)
    with pytest.raises(InputError, match=message):
        tilefiles.read_mesh(p)


def test_missing_and_unknown_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        tilefiles.read_mesh(tmp_path / "none.ply")
    with pytest.raises(InputError, match="unknown mesh format '.stl'"):
        tilefiles.read_mesh(tmp_path / "x.stl")
    with pytest.raises(InputError, match="use .ply or .obj"):
        tilefiles.write_mesh(tmp_path / "x.stl", MeshTile(np.eye(3), [[0, 1, 2]], None))


# --------------------------------------------------------------------------- atomic writes


def test_a_failed_write_leaves_nothing(tmp_path, mesh):
    with pytest.raises(InputError, match="cannot write"):
        tilefiles.write_obj(tmp_path / "missing-dir" / "t.obj", mesh)
    target = tmp_path / "keep.ply"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with tilefiles.Staging() as stage:
            stage.write_bytes(target, b"new")
            stage.write_bytes(tmp_path / "other.json", b"{}")
            raise RuntimeError("boom")
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["keep.ply"]
    bad = MeshTile(np.eye(3), [[0, 1, 2]], None, material_names=("two\nlines",))
    with pytest.raises(InputError, match="cannot be stored"):
        tilefiles.write_ply(tmp_path / "bad.ply", bad)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.ply"]


# --------------------------------------------------------------------------- strands JSON


def test_strands_json_schema_and_round_trip(tmp_path):
    strands = (strand(0), strand(1, shift=False))
    tile = ClothTile("weave", (1.0, 1.0), (), strands, ("a", "b"), "t")
    path = tilefiles.write_strands_json(tmp_path / "s.json", tile)
    doc = json.loads(path.read_text())
    assert set(doc) == {"period", "strands"} and doc["period"] == [1.0, 1.0]
    assert len(doc["strands"]) == 2
    for entry, s in zip(doc["strands"], strands):
        assert set(entry) == {"points", "radius", "material", "yarn", "shift" if s.shift is not None else "closed"}
        assert np.array_equal(np.array(entry["points"]), s.points)
        assert (entry["radius"], entry["material"], entry["yarn"]) == (s.radius, s.material, s.yarn)
    assert doc["strands"][0]["shift"] == [0.0, 1.0, 0.0] and doc["strands"][1]["closed"] is False
    back = tilefiles.read_strands_json(path)
    assert np.array_equal(back.period, (1.0, 1.0))
    assert all(np.array_equal(a.points, b.points) for a, b in zip(back.strands, strands))
    assert np.array_equal(back.strands[0].shift, (0.0, 1.0, 0.0)) and back.strands[1].shift is None
    assert path.read_bytes() == tilefiles.write_strands_json(tmp_path / "s2.json", tile).read_bytes()


def test_strands_json_of_a_tile_without_strands_samples_the_yarns(tmp_path):
    pts = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.1], [1.0, 0.0, 0.0]])
    periodic = polyline_curve(pts[:2], 0.1, 0, materials=[1, 1], shift=(1.0, 0.0, 0.0))
    open_ = YarnCurve(polyline_curve(pts, 0.05, 1).control, 0.05, 1, [0, 0])
    tile = ClothTile("yarn", (1.0, 1.0), (periodic, open_), (), ("a", "b"), "y")
    doc = json.loads(tilefiles.write_strands_json(tmp_path / "y.json", tile).read_text())
    a, b = doc["strands"]
    assert len(a["points"]) == 2 * tilefiles.CURVE_SAMPLES and a["material"] == 1 and a["yarn"] == 0
    assert len(b["points"]) == 2 * tilefiles.CURVE_SAMPLES + 1 and b["points"][-1] == [1.0, 0.0, 0.0]
    assert b["radius"] == 0.05


@pytest.mark.parametrize("doc,message", [
    ("[1]", "expected"),
    ('{"period": [1, 1], "strands": [{"points": [[0, 0, 0]], "radius": 0.1, "material": 0, "yarn": 0}]}',
     r"strands\[0\]: strand of yarn 0: needs at least 2 points"),
    ('{"period": [1, 1], "strands": [{"points": [[0, 0, 0], [1, 0, 0]], "radius": 0.1, "material": 0}]}',
     "must have points, radius, material, yarn"),
    ('{"period": [1, -1], "strands": []}', "period must be two positive numbers"),
    ("{not json", "not a JSON file"),
])
def test_bad_strands_json(tmp_path, doc, message):
    p = tmp_path / "s.json"
    p.write_text(doc)
    with pytest.raises(InputError, match=message):
        tilefiles.read_strands_json(p)

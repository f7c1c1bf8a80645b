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
  …], "radius": r, "material": k, "yarn": j, "shift": [sx, sy, 0] | "closed":
  bool}, …]}``.
* **WIF** weaving drafts (read only): threading, tie-up, treadling or
  liftplan and thread colours → an interlacing matrix (:func:`read_wif`).

Every writer is atomic: the bytes go to a temporary sibling that is renamed
over the target at the end, so a failure leaves nothing (and no half file).
:class:`Staging` does the same for several files at once. The same mesh
gives the same bytes.

Modules: :mod:`.meshes` (by suffix), :mod:`.ply`, :mod:`.obj`,
:mod:`.strands`, :mod:`.wif`, :mod:`.staging` (atomic writes),
:mod:`.reading` (size-checked reads), :mod:`.conventions`.
"""

from .meshes import MESH_SUFFIXES, read_mesh, write_mesh
from .obj import obj_bytes, sidecar_path, write_obj
from .ply import ply_bytes, write_ply
from .staging import Staging
from .strands import CURVE_SAMPLES, StrandSet, read_strands_json, strands_bytes, strands_document, write_strands_json
from .wif import WifDraft, parse_wif, read_wif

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
    "WifDraft",
    "parse_wif",
    "read_wif",
    "MESH_SUFFIXES",
    "CURVE_SAMPLES",
]

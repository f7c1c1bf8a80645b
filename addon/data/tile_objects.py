"""Tiles as Blender objects, and back: the bpy <-> numpy conversion of cloth tiles.

A tile made by the ``loomlight.add_*`` operators is an empty named after the
tile with two children: a mesh object (the tile's triangle mesh, one material
slot per material id, the per-corner UVs in the UV map ``"UVMap"``) and, for
weaves and knits, a curve object with the yarn centrelines as Bézier splines
(bevel depth 1 and per-point radius = yarn radius, so the curve shows the
yarns' thickness; hidden in renders). All three carry the custom properties

``loomlight_period``
    ``(px, py)``, the tile's period in scene units (tile space, see
    ``ARCHITECTURE.md``); absent on a tile that does not repeat (a
    non-periodic heightfield);
``loomlight_kind``
    ``"weave"``, ``"knit"`` or ``"heightfield"``;
``loomlight_params``
    the parameters the tile was made with, as a JSON string.

:func:`mesh_tile_from_object` reads such a mesh object back into a
:class:`~precompute.geometry.tile.MeshTile` — also after it was edited by
hand — so a tile modelled in Blender can be baked later with its period.
"""

import json

import bpy
import numpy as np

from ...precompute.core.errors import InputError
from ...precompute.geometry.tile import MeshTile
from .tile_materials import MATERIAL_NAME_PROP

PERIOD_PROP = "loomlight_period"
KIND_PROP = "loomlight_kind"
PARAMS_PROP = "loomlight_params"
UV_MAP = "UVMap"


# ---------------------------------------------------------------------------
# numpy -> bpy


def mesh_from_tile(tile: MeshTile, name: str) -> bpy.types.Mesh:
    """A new mesh data-block with the tile's triangles, material indices and UVs.

    Loops follow ``tile.faces`` (loop ``3 f + k`` is corner k of face f), so
    the per-corner UVs go in unchanged. No validation that could drop or
    reorder faces: the counts equal the tile's.
    """
    verts = np.ascontiguousarray(tile.vertices, dtype=np.float32)
    faces = np.ascontiguousarray(tile.faces, dtype=np.int32)
    n_faces = len(faces)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(verts))
    mesh.vertices.foreach_set("co", verts.ravel())
    mesh.loops.add(3 * n_faces)
    mesh.loops.foreach_set("vertex_index", faces.ravel())
    mesh.polygons.add(n_faces)
    mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * n_faces, 3, dtype=np.int32))
    mesh.polygons.foreach_set("material_index", np.ascontiguousarray(tile.face_material, dtype=np.int32))
    mesh.polygons.foreach_set("use_smooth", np.ones(n_faces, dtype=bool))
    if tile.uv is not None:
        layer = mesh.uv_layers.new(name=UV_MAP)
        layer.uv.foreach_set("vector", np.ascontiguousarray(tile.uv, dtype=np.float32).ravel())
    mesh.update(calc_edges=True)
    return mesh


def curve_from_yarns(yarns, strands, name: str, materials=()) -> bpy.types.Curve:
    """A new curve data-block with one Bézier spline per yarn centreline.

    Spline k has the yarn's S + 1 segment end points; the inner control points
    become free handles (the outer handles mirror the inner ones). A periodic
    yarn is not cyclic: it continues in the next tile, shifted. Each point's
    radius is the yarn radius and the bevel depth is 1, so the bevelled curve
    is as thick as the yarn. Without yarns, the strands become poly splines.
    ``materials`` become the curve's slots (before the splines' material
    indices are set, which Blender clamps to the slots).
    """
    curve = bpy.data.curves.new(name, type='CURVE')
    for mat in materials:
        curve.materials.append(mat)
    curve.dimensions = '3D'
    curve.bevel_mode = 'ROUND'
    curve.bevel_depth = 1.0
    curve.bevel_resolution = 2
    curve.use_fill_caps = True
    for yarn in yarns:
        control = np.asarray(yarn.control, dtype=np.float64)
        n_seg = len(control)
        spline = curve.splines.new('BEZIER')
        spline.bezier_points.add(n_seg)  # a new spline has one point
        co = np.concatenate([control[:, 0], control[-1:, 3]])
        right = np.concatenate([control[:, 1], 2 * control[-1:, 3] - control[-1:, 2]])
        left = np.concatenate([2 * control[:1, 0] - control[:1, 1], control[:, 2]])
        points = spline.bezier_points
        points.foreach_set("co", co.astype(np.float32).ravel())
        for attr in ("handle_left_type", "handle_right_type"):
            for p in points:
                setattr(p, attr, 'FREE')
        points.foreach_set("handle_left", left.astype(np.float32).ravel())
        points.foreach_set("handle_right", right.astype(np.float32).ravel())
        points.foreach_set("radius", np.full(n_seg + 1, yarn.radius, dtype=np.float32))
        spline.material_index = int(yarn.materials[0])
        spline.resolution_u = 8
    if not yarns:
        for strand in strands:
            pts = np.asarray(strand.points, dtype=np.float64)
            spline = curve.splines.new('POLY')
            spline.points.add(len(pts) - 1)
            spline.points.foreach_set("co", np.hstack([pts, np.ones((len(pts), 1))]).astype(np.float32).ravel())
            spline.points.foreach_set("radius", np.full(len(pts), strand.radius, dtype=np.float32))
            spline.material_index = int(strand.material)
    return curve


def _tag(obj, period, kind: str, params_json: str) -> None:
    if period is not None:
        obj[PERIOD_PROP] = [float(period[0]), float(period[1])]
    obj[KIND_PROP] = kind
    obj[PARAMS_PROP] = params_json


def link_tile(context, *, name: str, kind: str, mesh_tile: MeshTile, period, params: dict, materials,
              yarns=(), strands=()) -> tuple:
    """Create the tile's objects in the active collection, at the 3D cursor.

    Parameters
    ----------
    context : bpy.types.Context
    name : str
        Tile name: the empty's name; the children are ``"<name> Mesh"`` and ``"<name> Yarns"``.
    kind : str
        ``"weave"``, ``"knit"`` or ``"heightfield"``.
    mesh_tile : MeshTile
    period : (2,) float or None
        None for a tile that does not repeat (no ``loomlight_period``).
    params : dict
        JSON-ready parameters, stored as ``loomlight_params``.
    materials : sequence of bpy.types.Material
        Material id k is ``materials[k]`` (one slot each, on mesh and curve).
    yarns, strands : sequences of YarnCurve / Strand
        Centrelines for the curve object; none: no curve object.

    Returns
    -------
    (empty, mesh_object, curve_object or None)
    """
    params_json = json.dumps(params, sort_keys=True)
    collection = context.collection or context.scene.collection
    created = []
    try:
        mesh = mesh_from_tile(mesh_tile, f"{name} Mesh")
        for mat in materials:
            mesh.materials.append(mat)
        empty = bpy.data.objects.new(name, None)
        created.append(empty)
        empty.empty_display_type = 'PLAIN_AXES'
        if period is not None:
            size = float(max(period))
        else:
            size = float(np.ptp(mesh_tile.vertices[:, :2], axis=0).max()) if mesh_tile.n_vertices else 1.0
        empty.empty_display_size = max(0.25 * size, 1e-3)
        empty.location = context.scene.cursor.location
        mesh_obj = bpy.data.objects.new(f"{name} Mesh", mesh)
        created.append(mesh_obj)
        curve_obj = None
        if yarns or strands:
            curve = curve_from_yarns(yarns, strands, f"{name} Yarns", materials)
            curve_obj = bpy.data.objects.new(f"{name} Yarns", curve)
            created.append(curve_obj)
            curve_obj.hide_render = True  # a modelling guide; the mesh is what renders and bakes
        for obj in created:
            _tag(obj, period, kind, params_json)
            collection.objects.link(obj)
            if obj is not empty:
                obj.parent = empty
        for obj in context.view_layer.objects:
            obj.select_set(False)
        for obj in created:
            obj.select_set(True)
        context.view_layer.objects.active = mesh_obj
    except BaseException:
        for obj in created:
            data = obj.data
            bpy.data.objects.remove(obj)
            if data is not None and data.users == 0:
                (bpy.data.meshes if isinstance(data, bpy.types.Mesh) else bpy.data.curves).remove(data)
        raise
    return empty, mesh_obj, curve_obj


# ---------------------------------------------------------------------------
# bpy -> numpy


def object_period(obj):
    """``(px, py)`` from the object's ``loomlight_period`` (or its mesh's).

    None for a Loomlight tile made without a period (it has ``loomlight_kind``
    but no ``loomlight_period``: a non-periodic heightfield). InputError if
    the property is bad, or missing on any other object.
    """
    for owner in (obj, getattr(obj, "data", None)):
        if owner is not None and PERIOD_PROP in owner:
            raw = owner[PERIOD_PROP]
            try:
                period = tuple(float(v) for v in raw)
            except TypeError:
                period = ()
            if len(period) != 2 or not all(np.isfinite(period)) or min(period) <= 0:
                raise InputError(f"object {obj.name!r}: {PERIOD_PROP} must be two positive numbers (px, py), "
                                 f"got {list(raw) if hasattr(raw, '__len__') else raw!r}")
            return period
    if KIND_PROP in obj:
        return None
    raise InputError(f"object {obj.name!r} has no tile period: it needs the custom property {PERIOD_PROP} = (px, py) "
                     f"(tiles made with Add > Loomlight Cloth Tile have it)")


def mesh_tile_from_object(obj, *, depsgraph=None) -> MeshTile:
    """Read a tile's mesh object back into a :class:`MeshTile`.

    Works on objects made by the ``loomlight.add_*`` operators, also after a
    hand edit (moved vertices, added or removed faces): n-gons are
    triangulated (``Mesh.loop_triangles``), the period comes from the
    ``loomlight_period`` custom property.

    Parameters
    ----------
    obj : bpy.types.Object
        A mesh object with ``loomlight_period``.
    depsgraph : bpy.types.Depsgraph, optional
        When given, the evaluated mesh (modifiers applied) is read; otherwise
        the object's own mesh data (edit-mode changes are flushed first).

    Returns
    -------
    MeshTile
        vertices (V,3) float64 in the object's local space (tile space);
        faces (T,3) from the loop triangles; face_material from the faces'
        material indices (clamped to the slots); uv (T,3,2) from the active
        UV map, None without one; material_names from the slots (the tile's
        own name stored on a Loomlight material, else the material's name,
        ``""`` for an empty slot); name the object's name; normals None.

    Raises
    ------
    InputError
        Not a mesh object, or no (valid) period: every object needs
        ``loomlight_period`` except tiles made by the operators as
        non-periodic (``period`` None then).
    """
    if obj is None or obj.type != 'MESH':
        kind = "nothing" if obj is None else f"a {obj.type.lower()} object"
        raise InputError(f"a tile must be a mesh object, got {kind}"
                         + (f" ({obj.name!r})" if obj is not None else ""))
    period = object_period(obj)  # before reading any mesh: fail early
    evaluated = temporary = None
    if depsgraph is not None:
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
    elif obj.mode == 'EDIT':
        # In edit mode the mesh's layers are not accessible: read a flushed copy.
        obj.update_from_editmode()
        mesh = temporary = obj.data.copy()
    else:
        mesh = obj.data
    try:
        mesh.calc_loop_triangles()
        n_verts, n_tris = len(mesh.vertices), len(mesh.loop_triangles)
        co = np.empty(3 * n_verts, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
        tri_verts = np.empty(3 * n_tris, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", tri_verts)
        tri_loops = np.empty(3 * n_tris, dtype=np.int32)
        mesh.loop_triangles.foreach_get("loops", tri_loops)
        tri_mat = np.empty(n_tris, dtype=np.int32)
        mesh.loop_triangles.foreach_get("material_index", tri_mat)
        uv = None
        layer = mesh.uv_layers.active
        if layer is not None:
            loop_uv = np.empty(2 * len(mesh.loops), dtype=np.float32)
            layer.uv.foreach_get("vector", loop_uv)
            uv = loop_uv.reshape(-1, 2)[tri_loops].reshape(n_tris, 3, 2)
    finally:
        if evaluated is not None:
            evaluated.to_mesh_clear()
        if temporary is not None:
            bpy.data.meshes.remove(temporary)
    slots = obj.material_slots
    names = []
    for slot in slots:
        mat = slot.material
        names.append("" if mat is None else str(mat.get(MATERIAL_NAME_PROP, mat.name)))
    if len(slots):
        tri_mat = np.clip(tri_mat, 0, len(slots) - 1)  # Blender draws out-of-range indices with the last slot
    return MeshTile(
        vertices=co.reshape(-1, 3).astype(np.float64), faces=tri_verts.reshape(-1, 3).astype(np.int64),
        period=period, face_material=tri_mat, uv=uv, material_names=tuple(names), name=obj.name,
    )

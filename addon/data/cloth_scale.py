"""Real scale of cloth materials: the tile's size on the garment, the object's UV scale, the tiling.

A bundle's ``tile.extent`` is in the preset's units. A preset in textile
units (thread and yarn counts, ``docs/presets.md``; every shipped weave and
knit) is in metres and its bundle says so (``tile.units = "m"``, one of
:data:`UNITS`): a 3/1 denim tile of 26 ends × 18 picks per cm is
1.54 mm × 2.22 mm. A bundle that names no units is read as millimetres
(:data:`TILE_UNIT`; presets given in plain lengths, such as the thesis's
tiles of extent 1 × 1). The material's **Tile Size** starts there and can
be set to the measured fabric.

The object's UV scale is the mean length in the world of one UV unit along
U and along V (area-weighted over the mesh's triangles). With **Real
Scale** on, a material's Tiling is ``uv_scale / tile_size`` per axis: the
tile keeps its aspect on the garment, whatever the UV map's aspect.
"""

import bpy
import numpy as np

#: Metres per tile unit where the bundle does not name its units (presets in plain lengths: millimetres).
TILE_UNIT = 0.001
#: Units a bundle's ``tile.units`` may name, in metres.
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "um": 1e-6}
#: Smallest tile size and UV scale taken (metres): keeps the tiling finite.
MIN_LENGTH = 1e-9


def tile_size(b) -> tuple:
    """The real size of bundle ``b``'s tile in metres, (x, y) floats (see the module docstring)."""
    unit = UNITS.get(str(b.tile.get("units", "")).lower(), TILE_UNIT)
    x, y = b.tile["extent"]
    return float(x) * unit, float(y) * unit


def uv_scale(obj) -> tuple:
    """World length of one UV unit along U and V on ``obj``: (su, sv) floats, or None.

    The area-weighted mean over the triangles of the active UV map of the
    mesh (object scale included), from the Jacobian of world position with
    respect to UV. None for an object that is not a mesh, has no UV map or
    has only degenerate UVs.
    """
    if obj.type != 'MESH' or not obj.data.uv_layers.active:
        return None
    mesh = obj.data
    mesh.calc_loop_triangles()
    n = len(mesh.loop_triangles)
    if n == 0:
        return None
    loops = np.empty(n * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("loops", loops)
    co, uv_all, corner_vert = _mesh_arrays(mesh)
    m = np.array(obj.matrix_world, dtype=np.float64)
    p = (co @ m[:3, :3].T + m[:3, 3])[corner_vert[loops]].reshape(n, 3, 3)
    uv = uv_all[loops].reshape(n, 3, 2)
    return mean_uv_scale(p, uv)


def _mesh_arrays(mesh):
    """Positions (V,3), the active UV map's coordinates (C,2) float64 and each corner's vertex (C,) int32.

    Read through the generic attributes (``position``, the UV map's, ``.corner_vert``) in their own
    float32/int32 types — a bulk copy, about 50× faster than ``vertices``/``uv_layers`` item access on
    a 115k-triangle garment; the item API where an attribute is missing.
    """
    attrs = mesh.attributes
    uv_name = mesh.uv_layers.active.name
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    corner_vert = np.empty(len(mesh.loops), dtype=np.int32)
    try:
        attrs["position"].data.foreach_get("vector", co)
        attrs[uv_name].data.foreach_get("vector", uv)
        attrs[".corner_vert"].data.foreach_get("value", corner_vert)
    except KeyError:  # an older Blender without these attributes
        mesh.vertices.foreach_get("co", co)
        mesh.uv_layers.active.data.foreach_get("uv", uv)
        mesh.loops.foreach_get("vertex_index", corner_vert)
    return co.reshape(-1, 3).astype(np.float64), uv.reshape(-1, 2).astype(np.float64), corner_vert


def mean_uv_scale(p: np.ndarray, uv: np.ndarray):
    """Area-weighted mean of |∂P/∂u| and |∂P/∂v| over triangles.

    Parameters
    ----------
    p : (N,3,3) float64
        World positions of the triangles' corners.
    uv : (N,3,2) float64
        Their UVs.

    Returns
    -------
    (float, float) or None
        None when every triangle is degenerate in UV or in space.
    """
    e = p[:, 1:] - p[:, :1]          # (N,2,3) world edges
    d = uv[:, 1:] - uv[:, :1]        # (N,2,2) UV edges
    det = d[:, 0, 0] * d[:, 1, 1] - d[:, 0, 1] * d[:, 1, 0]
    area = 0.5 * np.linalg.norm(np.cross(e[:, 0], e[:, 1]), axis=1)
    ok = (np.abs(det) > 1e-12) & (area > 0)
    if not ok.any():
        return None
    e, d, det, area = e[ok], d[ok], det[ok], area[ok]
    # [dP/du dP/dv] = E · inverse(D), D the UV edges as columns.
    dpdu = (e[:, 0] * d[:, 1, 1, None] - e[:, 1] * d[:, 0, 1, None]) / det[:, None]
    dpdv = (e[:, 1] * d[:, 0, 0, None] - e[:, 0] * d[:, 1, 0, None]) / det[:, None]
    w = area / area.sum()
    return float(w @ np.linalg.norm(dpdu, axis=1)), float(w @ np.linalg.norm(dpdv, axis=1))


def real_tiling(scale, size) -> tuple:
    """Tile repeats per UV unit, (x, y): ``scale / size`` per axis (both (x, y) lengths in metres)."""
    return tuple(max(float(s), MIN_LENGTH) / max(float(t), MIN_LENGTH) for s, t in zip(scale, size))


def cloth_nodes(mat) -> list:
    """The group nodes of material ``mat`` that take a Tiling input (the cloth groups)."""
    tree = mat.node_tree
    if tree is None:
        return []
    return [n for n in tree.nodes if n.bl_idname == "ShaderNodeGroup" and "Tiling" in n.inputs]


def set_tiling(mat, tiling) -> None:
    """Write ``tiling`` (x, y) into the Tiling input of every cloth group node of ``mat``."""
    for node in cloth_nodes(mat):
        node.inputs["Tiling"].default_value = (float(tiling[0]), float(tiling[1]), 1.0)


def update_real_scale(settings, context=None) -> None:
    """Property update of ``Material.loomlight``: with Real Scale on, set the Tiling from size and UV scale."""
    mat = settings.id_data
    if isinstance(mat, bpy.types.Material) and settings.use_real_scale:
        set_tiling(mat, real_tiling(settings.uv_scale, settings.tile_size))

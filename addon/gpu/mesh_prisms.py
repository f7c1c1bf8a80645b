"""Prisms of a Blender mesh object: evaluated triangles, normals, UVs and thickness in world space."""

from __future__ import annotations

import numpy as np

from ...precompute import slicing
from ...precompute.core.errors import InputError

__all__ = ["object_prisms", "mesh_arrays"]


def mesh_arrays(obj, depsgraph) -> dict:
    """World-space triangles of an object's evaluated mesh as numpy arrays.

    Returns
    -------
    dict
        ``vertices`` (V, 3) float64, ``faces`` (F, 3) int64 (loop triangles), ``normals`` (V, 3) float64
        (smooth vertex normals), ``uvs`` (F, 3, 2) float64 per triangle corner or None, ``weights`` (V,)
        float64 of the active vertex group or None.
    """
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mesh.calc_loop_triangles()
        nv, nt = len(mesh.vertices), len(mesh.loop_triangles)
        if nt == 0:
            raise InputError(f"{obj.name}: the mesh has no faces to extrude")
        co = np.empty(nv * 3)
        mesh.vertices.foreach_get("co", co)
        nrm = np.empty(nv * 3)
        mesh.vertices.foreach_get("normal", nrm)
        tri = np.empty(nt * 3, dtype=np.int64)
        mesh.loop_triangles.foreach_get("vertices", tri)
        loops = np.empty(nt * 3, dtype=np.int64)
        mesh.loop_triangles.foreach_get("loops", loops)
        uvs = None
        if mesh.uv_layers.active is not None:
            uv = np.empty(len(mesh.loops) * 2)
            mesh.uv_layers.active.data.foreach_get("uv", uv)
            uvs = uv.reshape(-1, 2)[loops].reshape(nt, 3, 2)
        weights = None
        group = obj.vertex_groups.active
        if group is not None:
            weights = np.zeros(nv)
            for v in mesh.vertices:
                for g in v.groups:
                    if g.group == group.index:
                        weights[v.index] = g.weight
        m = np.array(obj.matrix_world)
        vertices = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
        normal_matrix = np.linalg.inv(m[:3, :3]).T
        normals = nrm.reshape(-1, 3) @ normal_matrix.T
        return {"vertices": vertices, "faces": tri.reshape(nt, 3), "normals": normals, "uvs": uvs,
                "weights": weights}
    finally:
        evaluated.to_mesh_clear()


def object_prisms(obj, depsgraph, thickness: float, *, tiling=(1.0, 1.0), use_vertex_group: bool = False,
                  clamp: bool = False) -> tuple:
    """The prisms of a mesh object, and how many of them fold.

    Parameters
    ----------
    obj : bpy.types.Object
        A mesh with UVs.
    depsgraph : bpy.types.Depsgraph
    thickness : float
        Shell thickness in world units (× the active vertex group's weight when ``use_vertex_group``).
    tiling : (float, float)
        Volume repetitions per UV unit.
    use_vertex_group : bool
    clamp : bool
        Shrink the thickness where prisms would fold (normals crossing within the shell).

    Returns
    -------
    prisms : precompute.slicing.Prisms
    folded : int
        Prisms that fold with the thickness used.
    """
    if obj is None or obj.type != 'MESH':
        raise InputError("the volume needs a mesh object")
    arrays = mesh_arrays(obj, depsgraph)
    if arrays["uvs"] is None:
        raise InputError(f"{obj.name}: the mesh has no UV map (the volume is laid out along the UVs)")
    t = np.full(len(arrays["vertices"]), float(thickness))
    if use_vertex_group:
        if arrays["weights"] is None:
            raise InputError(f"{obj.name}: 'Thickness from vertex group' is on but the object has no vertex group")
        t = t * np.maximum(arrays["weights"], 1e-4)
    if clamp:
        t = slicing.safe_thickness(arrays["vertices"], arrays["faces"], arrays["normals"], t)
    prisms = slicing.Prisms.from_mesh(arrays["vertices"], arrays["faces"], arrays["normals"], t,
                                      uvs=arrays["uvs"], tiling=tiling)
    return prisms, int(slicing.folded(prisms).sum())

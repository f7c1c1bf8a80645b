"""Volumes to slice: a Loomlight bundle's knit volume, an OpenVDB grid, or a NumPy array — all as RGBA voxels.

Every source gives a (Z, Y, X, 4) float32 array of linear colour and
per-voxel-step opacity (straight alpha), z from the surface (w = 0) up.

* **Bundle**: the ``volume`` product's levels — material colours (k_d of
  its materials, or the chart's palette per stitch row when it has one) and
  opacities — level 0 and the bundle's own mip levels;
* **OpenVDB**: Blender loads the file as a Volume data-block and a small
  geometry-node tree samples the grid at the voxel centres of a regular
  lattice over the grid's bounding box (Python has no direct access to VDB
  voxels); the grid's values, clamped to [0, 1], give the opacity, the
  object's colour setting the colour;
* **NumPy**: a ``.npy`` file with the array itself (no pickles).
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from ...precompute import bundle as bundle_mod
from ...precompute.core.errors import InputError
from ...precompute.slicing.mips import rgba_levels
from ...precompute.volume.shade import KnitMaterials
from . import knit_textures

__all__ = ["load_rgba", "load_levels", "load_knit", "bundle_rgba", "bundle_levels", "bundle_volume", "npy_rgba",
           "vdb_rgba", "MAX_VOXELS"]

#: Largest volume uploaded (voxels): 512³ RGBA half floats would be 1 GiB of GPU memory.
MAX_VOXELS = 64 * 1024 * 1024


def _checked(rgba: np.ndarray, what: str) -> np.ndarray:
    if rgba.ndim != 4 or rgba.shape[3] != 4 or min(rgba.shape[:3]) < 1:
        raise InputError(f"{what}: a volume must be a (Z, Y, X, 4) array, got shape {rgba.shape}")
    if int(np.prod(rgba.shape[:3])) > MAX_VOXELS:
        raise InputError(f"{what}: {np.prod(rgba.shape[:3])} voxels is more than the {MAX_VOXELS} this draws")
    if not np.isfinite(rgba).all():
        raise InputError(f"{what}: the volume holds NaN or infinite values")
    return np.clip(rgba.astype(np.float32), 0.0, None)


def npy_rgba(path) -> np.ndarray:
    """A (Z, Y, X, 4) float volume from a ``.npy`` file."""
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: not a readable .npy array ({e})") from None
    if not np.issubdtype(arr.dtype, np.floating):
        raise InputError(f"{path}: the volume must hold floats, got {arr.dtype}")
    return _checked(arr, str(path))


def bundle_volume(path) -> tuple:
    """(bundle, its knit volume) of a bundle with a ``volume`` product."""
    b = bundle_mod.open(path)
    if "volume" not in b.products:
        raise InputError(f"{path}: the bundle has no 'volume' product (bake it with `python -m precompute volume`)")
    return b, b.volume


def _level_rgba(b, volume, level) -> np.ndarray:
    """Colour and opacity (Z, Y, X, 4) of one level of a bundle's knit volume."""
    colour = KnitMaterials.from_bundle(b).fields(level.material)[..., :3]
    if volume.chart is not None:
        # Without a stitch layout on the GPU, each stitch row of one period takes its chart colour.
        z, y, x = level.shape
        rows = np.minimum((np.arange(y) * volume.stitches[1]) // y, volume.chart.indices.shape[0] - 1)
        palette = np.asarray(volume.chart.palette, dtype=np.float32)
        colour = np.broadcast_to(palette[volume.chart.indices[rows, 0]][None, :, None, :], (z, y, x, 3))
    return np.concatenate([colour, level.opacity[..., None]], axis=-1)


def bundle_levels(path) -> tuple:
    """Colour and opacity of every mip level of a bundle's ``volume`` product (its own levels, level 0 first)."""
    b, volume = bundle_volume(path)
    return tuple(_checked(_level_rgba(b, volume, level), str(path)) for level in volume.levels)


def bundle_rgba(path) -> np.ndarray:
    """Colour and opacity of a bundle's ``volume`` product (level 0)."""
    b, volume = bundle_volume(path)
    return _checked(_level_rgba(b, volume, volume.levels[0]), str(path))


def _sampler_tree(name: str, volume_obj, grid: str, attribute: str):
    tree = bpy.data.node_groups.new(name, 'GeometryNodeTree')
    tree.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    tree.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    n = tree.nodes
    group_in, group_out = n.new('NodeGroupInput'), n.new('NodeGroupOutput')
    info = n.new('GeometryNodeObjectInfo')
    info.inputs["Object"].default_value = volume_obj
    info.transform_space = 'RELATIVE'
    named = n.new('GeometryNodeGetNamedGrid')
    named.data_type = 'FLOAT'
    named.inputs["Name"].default_value = grid
    sample = n.new('GeometryNodeSampleGrid')
    sample.data_type = 'FLOAT'
    position = n.new('GeometryNodeInputPosition')
    store = n.new('GeometryNodeStoreNamedAttribute')
    store.data_type = 'FLOAT'
    store.domain = 'POINT'
    store.inputs["Name"].default_value = attribute
    link = tree.links.new
    link(info.outputs["Geometry"], named.inputs["Volume"])
    link(named.outputs["Grid"], sample.inputs["Grid"])
    link(position.outputs["Position"], sample.inputs["Position"])
    link(group_in.outputs["Geometry"], store.inputs["Geometry"])
    link(sample.outputs["Value"], store.inputs["Value"])
    link(store.outputs["Geometry"], group_out.inputs["Geometry"])
    return tree


def vdb_rgba(path, grid: str = "density", resolution: int = 64, colour=(0.8, 0.8, 0.8)) -> np.ndarray:
    """Sample an OpenVDB grid on a regular lattice over its bounding box; values → opacity.

    Parameters
    ----------
    path : str or Path
        The ``.vdb`` file.
    grid : str
        Name of a float grid in it.
    resolution : int
        Voxels along the box's longest side (the others in proportion, at least 1).
    colour : (float, float, float)
        Linear colour of the whole volume.

    Returns
    -------
    ndarray, shape (Z, Y, X, 4), float32
        z along the box's z axis (the volume's w, from the surface up).
    """
    path = Path(bpy.path.abspath(str(path)))
    if not path.is_file():
        raise InputError(f"{path}: no such OpenVDB file")
    made = []
    try:
        vol = bpy.data.volumes.new("LoomlightVDBSample")
        made.append((bpy.data.volumes, vol))
        vol.filepath = str(path)
        if not vol.grids.load():
            raise InputError(f"{path}: Blender could not read it as OpenVDB ({vol.grids.error_message or 'no grids'})")
        names = [g.name for g in vol.grids]
        if grid not in names:
            raise InputError(f"{path}: no grid {grid!r} (it has {', '.join(names) or 'none'})")
        vobj = bpy.data.objects.new("LoomlightVDBSample", vol)
        made.append((bpy.data.objects, vobj))
        bpy.context.scene.collection.objects.link(vobj)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        corners = np.array([tuple(c) for c in vobj.evaluated_get(depsgraph).bound_box])
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        extent = np.maximum(hi - lo, 1e-12)
        counts = np.maximum(1, np.round(extent / extent.max() * int(resolution))).astype(int)  # x, y, z
        axes = [lo[i] + (np.arange(counts[i]) + 0.5) * extent[i] / counts[i] for i in range(3)]
        zz, yy, xx = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        points = np.stack([xx.ravel(), yy.ravel(), zz.ravel()], axis=1)
        mesh = bpy.data.meshes.new("LoomlightVDBLattice")
        made.append((bpy.data.meshes, mesh))
        mesh.vertices.add(len(points))
        mesh.vertices.foreach_set("co", points.astype(np.float32).ravel())
        lattice = bpy.data.objects.new("LoomlightVDBLattice", mesh)
        made.append((bpy.data.objects, lattice))
        bpy.context.scene.collection.objects.link(lattice)
        tree = _sampler_tree("LoomlightVDBSampler", vobj, grid, "loomlight_density")
        made.append((bpy.data.node_groups, tree))
        mod = lattice.modifiers.new("sample", 'NODES')
        mod.node_group = tree
        depsgraph = bpy.context.evaluated_depsgraph_get()
        depsgraph.update()
        evaluated = lattice.evaluated_get(depsgraph).data
        attr = evaluated.attributes.get("loomlight_density")
        if attr is None or len(attr.data) != len(points):
            raise InputError(f"{path}: sampling grid {grid!r} gave no values")
        values = np.empty(len(points), dtype=np.float32)
        attr.data.foreach_get("value", values)
    finally:
        for collection, item in reversed(made):
            collection.remove(item)
    z, y, x = counts[2], counts[1], counts[0]
    rgba = np.empty((z, y, x, 4), dtype=np.float32)
    rgba[..., :3] = np.asarray(colour, dtype=np.float32)
    rgba[..., 3] = np.clip(values.reshape(z, y, x), 0.0, 1.0)
    return _checked(rgba, str(path))


def load_knit(settings, light) -> tuple:
    """(knit textures, voxel layers) of the bundle an object's settings name, lit by ``light``.

    Parameters
    ----------
    settings : LoomlightVolumeSettings
    light : ((3,), (3,))
        Direction toward the light and its irradiance (:func:`..gpu.viewport.key_light`).
    """
    if settings.source != 'BUNDLE':
        raise InputError("Knitwear shading needs a Loomlight bundle with a knit volume (Source: Loomlight Bundle)")
    path = bpy.path.abspath(settings.filepath) if settings.filepath else ""
    if not path:
        raise InputError("no volume file is set (Loomlight Volume → File)")
    b, volume = bundle_volume(path)
    look = knit_textures.KnitLook(irradiance=tuple(light[1]), ambient=0.0)
    return knit_textures.knit_textures(volume, KnitMaterials.from_bundle(b), look), volume.shape[0]


def load_levels(settings) -> tuple:
    """The mip levels (level 0 first) of the volume an object's settings name: a bundle's own levels, else
    built from the voxels (``precompute.slicing.mips.rgba_levels``)."""
    if settings.source == 'BUNDLE':
        path = bpy.path.abspath(settings.filepath) if settings.filepath else ""
        if not path:
            raise InputError("no volume file is set (Loomlight Volume → File)")
        return bundle_levels(path)
    return rgba_levels(load_rgba(settings))


def load_rgba(settings) -> np.ndarray:
    """The RGBA volume an object's ``loomlight_volume`` settings name."""
    path = bpy.path.abspath(settings.filepath) if settings.filepath else ""
    if not path:
        raise InputError("no volume file is set (Loomlight Volume → File)")
    if settings.source == 'NPY':
        return npy_rgba(path)
    if settings.source == 'VDB':
        return vdb_rgba(path, settings.grid, settings.vdb_resolution, tuple(settings.color))
    return bundle_rgba(path)

"""OpenVDB grids as sliced volumes: a VDB written by Blender's own bake, sampled back on a lattice.

The file is made the way a user's would be: a geometry-node Volume Cube whose
density is a known field of position, baked to disk by a Bake node (Blender
writes OpenVDB). Sampling it through ``volume_sources.vdb_rgba`` must give
that field at the lattice's voxel centres.
"""

import glob

import bpy
import numpy as np
import pytest


def _bake_vdb(directory) -> str:
    """A .vdb whose 'density' grid is (x + 1) / 2 over the cube [-1, 1]³ (32³ voxels)."""
    mesh = bpy.data.meshes.new("vdb_source")
    obj = bpy.data.objects.new("vdb_source", mesh)
    bpy.context.scene.collection.objects.link(obj)
    tree = bpy.data.node_groups.new("vdb_source", 'GeometryNodeTree')
    tree.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    tree.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    n, link = tree.nodes, tree.links.new
    out, cube, bake = n.new('NodeGroupOutput'), n.new('GeometryNodeVolumeCube'), n.new('GeometryNodeBake')
    pos, xyz, ramp = n.new('GeometryNodeInputPosition'), n.new('ShaderNodeSeparateXYZ'), n.new('ShaderNodeMapRange')
    ramp.inputs["From Min"].default_value, ramp.inputs["From Max"].default_value = -1.0, 1.0
    link(pos.outputs[0], xyz.inputs[0])
    link(xyz.outputs["X"], ramp.inputs["Value"])
    link(ramp.outputs["Result"], cube.inputs["Density"])
    bake.bake_items.new('GEOMETRY', "Geometry")
    link(cube.outputs[0], bake.inputs[0])
    link(bake.outputs[0], out.inputs[0])
    mod = obj.modifiers.new("bake", 'NODES')
    mod.node_group = tree
    item = mod.bakes[0]
    item.bake_mode, item.bake_target, item.use_custom_path, item.directory = 'STILL', 'DISK', True, str(directory)
    with bpy.context.temp_override(object=obj, active_object=obj):
        bpy.ops.object.geometry_node_bake_single(session_uid=obj.session_uid, modifier_name=mod.name,
                                                 bake_id=item.bake_id)
    files = glob.glob(str(directory / "blobs" / "*.vdb"))
    assert files, "Blender wrote no .vdb"
    return files[0]


def test_a_vdb_grid_is_sampled_at_the_lattice_centres(source_addon, tmp_path):
    from loomlight.addon.gpu import volume_sources
    path = _bake_vdb(tmp_path)
    before = (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.volumes), len(bpy.data.node_groups))
    rgba = volume_sources.vdb_rgba(path, "density", resolution=8, colour=(0.2, 0.4, 0.6))
    assert rgba.shape == (8, 8, 8, 4)
    x = -1 + (np.arange(8) + 0.5) * 2 / 8
    expected = np.broadcast_to((x + 1) / 2, (8, 8, 8))
    np.testing.assert_allclose(rgba[..., 3], expected, atol=0.04)
    np.testing.assert_allclose(rgba[..., :3], np.broadcast_to([0.2, 0.4, 0.6], (8, 8, 8, 3)), rtol=1e-6)
    # Sampling leaves no helper data-blocks behind.
    assert (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.volumes), len(bpy.data.node_groups)) == before


def test_a_missing_grid_or_file_is_one_clear_error(source_addon, tmp_path):
    from loomlight.addon.gpu import volume_sources
    from loomlight.precompute.core.errors import InputError
    path = _bake_vdb(tmp_path)
    with pytest.raises(InputError, match="no grid 'temperature'.*density"):
        volume_sources.vdb_rgba(path, "temperature")
    with pytest.raises(InputError, match="no such OpenVDB file"):
        volume_sources.vdb_rgba(tmp_path / "missing.vdb")
    (tmp_path / "junk.vdb").write_bytes(b"not a vdb")
    with pytest.raises(InputError):
        volume_sources.vdb_rgba(tmp_path / "junk.vdb")

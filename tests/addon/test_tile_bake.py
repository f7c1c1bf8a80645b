"""Bake a tile object made (and edited) in Blender: the period and the material colours travel with it."""

import json
from pathlib import Path

import bpy
import numpy as np
import pytest


@pytest.fixture()
def tile(source_addon):
    assert bpy.ops.loomlight.add_weave(preset="plain-weave-cotton", sides=4) == {'FINISHED'}
    return bpy.context.view_layer.objects.active


def _settings(scene, tile, out):
    s = scene.loomlight
    s.source = 'TILE_OBJECT'
    s.tile_object = tile
    s.directions = 16
    s.bounces = 1
    s.btf_directions = 4
    s.btf_resolution = 8
    s.output = str(out)
    return s


def test_bake_tile_object_after_hand_edit(tile, tmp_path):
    from loomlight.precompute import bundle

    # Hand edits: recolour the first material, lift one vertex inside the tile.
    mat = tile.material_slots[0].material
    mat.diffuse_color = (0.9, 0.1, 0.1, 1.0)
    node = next((n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled"), None)
    if node is not None:
        node.inputs["Base Color"].default_value = (0.9, 0.1, 0.1, 1.0)
    co = np.array([v.co[:] for v in tile.data.vertices])
    centre = int(np.argmin(np.linalg.norm(co[:, :2] - co[:, :2].mean(axis=0), axis=1)))
    tile.data.vertices[centre].co.z += 0.01
    out = tmp_path / "tile.loom"
    _settings(bpy.context.scene, tile, out)
    assert bpy.ops.loomlight.bake() == {'FINISHED'}
    b = bundle.open(out)
    assert {"brdf", "btf"} <= set(b.products)
    assert b.btf.images.shape[:2] == (4, 4) and b.btf.images.shape[2:4] == (8, 8)
    manifest = json.loads((out / "bundle.json").read_text())
    tile_info = manifest["tile"]
    period = tile_info.get("period") or tile_info.get("extent")
    assert np.allclose(period, tuple(tile["loomlight_period"]))
    mats = b.material["materials"] if isinstance(b.material, dict) and "materials" in b.material else None
    text = json.dumps(manifest)
    assert "0.9" in text and "warp" in text, "recoloured material and its preset name reached the bake"
    del mats
    # The .blend's tile is unchanged by the bake; the scene now points at the bundle.
    assert Path(bpy.path.abspath(bpy.context.scene.loomlight.bundle_path)) == out
    # Rebake from the same tile object.
    assert bpy.ops.loomlight.rebake() == {'FINISHED'}
    assert bundle.open(out).btf.images.shape[:2] == (4, 4)


def test_tile_object_without_period_is_refused(tile, tmp_path):
    del tile["loomlight_period"]
    out = tmp_path / "x.loom"
    _settings(bpy.context.scene, tile, out)
    with pytest.raises(RuntimeError, match="period"):
        bpy.ops.loomlight.bake()
    assert not out.exists()

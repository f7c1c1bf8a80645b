"""A tile added from a preset in textile units bakes to a bundle in metres; a custom tile names no units."""

import bpy
import pytest


#: The smallest bake of a tile object: only the manifest's tile matters here.
TINY = {"source": 'TILE_OBJECT', "directions": 8, "bounces": 0, "btf_directions": 2, "btf_resolution": 4}


def _bake(tile, out):
    s = bpy.context.scene.loomlight
    for key, value in {**TINY, "tile_object": tile, "output": str(out)}.items():
        setattr(s, key, value)
    assert bpy.ops.loomlight.bake() == {'FINISHED'}


@pytest.mark.parametrize("preset, units", [("gauze", "m"), ("CUSTOM", None)])
def test_the_tile_objects_units_reach_the_bundle(source_addon, tmp_path, preset, units):
    from loomlight.addon.data import cloth_scale
    from loomlight.precompute import bundle

    assert bpy.ops.loomlight.add_weave(preset=preset, sides=3) == {'FINISHED'}
    tile = bpy.context.view_layer.objects.active
    out = tmp_path / "t.loom"
    _bake(tile, out)
    b = bundle.open(out)
    assert b.tile.get("units") == units
    x, y = b.tile["extent"]
    size = cloth_scale.tile_size(b)
    if units == "m":  # gauze: 2 ends at 10/cm × 2 picks at 8/cm = 2 mm × 2.5 mm, read as metres
        assert size == pytest.approx((0.002, 0.0025)) and (x, y) == pytest.approx((0.002, 0.0025))
    else:  # unnamed units are read as millimetres
        assert size == pytest.approx((x * 0.001, y * 0.001))

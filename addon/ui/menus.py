"""Menu entries: Add > Loomlight Cloth Tile in the 3D viewport, Bake Loomlight Heightfield in the Image editor."""

import bpy

from ..ops.add_tile import OPERATORS
from ..ops.bake_heightfield import LOOMLIGHT_OT_bake_heightfield


class LOOMLIGHT_MT_add_tile(bpy.types.Menu):
    """Loomlight cloth tiles: weaves, knits and heightfields"""

    bl_idname = "LOOMLIGHT_MT_add_tile"
    bl_label = "Loomlight Cloth Tile"

    def draw(self, context):
        layout = self.layout
        layout.operator_context = 'INVOKE_REGION_WIN'
        for cls in OPERATORS:
            layout.operator(cls.bl_idname, text=cls.bl_label.replace(" Tile", ""))


def draw_add_menu(self, context):
    """Entry in the 3D viewport's Add menu."""
    self.layout.separator()
    self.layout.menu(LOOMLIGHT_MT_add_tile.bl_idname, icon='MESH_GRID')


def draw_image_menu(self, context):
    """Entry in the Image editor's Image menu."""
    layout = self.layout
    layout.separator()
    op = layout.operator(LOOMLIGHT_OT_bake_heightfield.bl_idname, text="Bake Loomlight Heightfield", icon='RENDER_STILL')
    image = getattr(context.space_data, "image", None)
    if image is not None:
        op.image = image.name


classes = (LOOMLIGHT_MT_add_tile,)

menus = (("VIEW3D_MT_add", draw_add_menu), ("IMAGE_MT_image", draw_image_menu))

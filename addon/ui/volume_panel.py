"""Object properties → Loomlight Volume: a volumetric texture drawn over the object by slicing (chapter 10)."""

import bpy

from ..gpu import viewport


class LOOMLIGHT_PT_volume(bpy.types.Panel):
    """Settings of the sliced volume of the active mesh object."""

    bl_idname = "LOOMLIGHT_PT_volume"
    bl_label = "Loomlight Volume"
    bl_space_type = 'PROPERTIES'
    bl_region_type = 'WINDOW'
    bl_context = "object"
    bl_options = {'DEFAULT_CLOSED'}

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type == 'MESH'

    def draw_header(self, context):
        self.layout.prop(context.object.loomlight_volume, "enabled", text="")

    def draw(self, context):
        obj = context.object
        s = obj.loomlight_volume
        layout = self.layout
        layout.use_property_split = True
        layout.prop(s, "source")
        layout.prop(s, "filepath")
        if s.source == 'VDB':
            layout.prop(s, "grid")
            layout.prop(s, "vdb_resolution")
            layout.prop(s, "color")
        col = layout.column(heading="Shell")
        col.prop(s, "thickness")
        col.prop(s, "use_vertex_group")
        col.prop(s, "clamp_thickness")
        col.prop(s, "tiling")
        col = layout.column(heading="Slicing")
        col.prop(s, "planes")
        col.prop(s, "algorithm")
        col.prop(s, "reject")
        col.prop(s, "mipmaps")
        col.prop(s, "shading")
        col.prop(s, "opacity_scale")
        error = viewport.errors.get(obj.name)
        if error:
            layout.label(text=error, icon='ERROR')
        row = layout.row(align=True)
        row.operator("loomlight.check_volume", icon='VIEWZOOM')
        row.operator("loomlight.render_slices", icon='RENDER_STILL')


classes = (LOOMLIGHT_PT_volume,)

"""The "Loomlight" panels: in the material properties and in the 3D view's sidebar (N panel)."""

import bpy

from . import nodes_common


def light_mode_text(mat) -> str:
    """One line saying how a material gets its lights in EEVEE and in Cycles."""
    s = mat.loomlight
    key = f"key light {s.key_light!r}" if s.key_light else "no key light (light from +Z)"
    if s.light_mode == 'PER_LIGHT':
        return f"EEVEE: every light (per-light nodes) · Cycles: {key}"
    return f"EEVEE and Cycles: {key} + world ambient"


def level_blend(mat):
    """(near, far) of a material's distance blend to the BRDF level (``addon/lod.py``), or None."""
    tree = mat.node_tree
    if tree is None:
        return None
    rng = next((n for n in tree.nodes if n.bl_idname == "ShaderNodeMapRange" and n.label == "Level of Detail"), None)
    if rng is None:
        return None
    return rng.inputs["From Min"].default_value, rng.inputs["From Max"].default_value


def draw_settings(layout, context) -> None:
    scene = context.scene
    s = scene.loomlight

    box = layout.box()
    box.label(text="Bake", icon='RENDER_STILL')
    box.prop(s, "source", expand=True)
    if s.source == 'PRESET':
        box.prop(s, "preset")
        box.prop(s, "preset_file")
    else:
        box.prop(s, "tile_object")
    box.prop(s, "use_preset_settings")
    col = box.column(align=True)
    col.enabled = not s.use_preset_settings
    col.prop(s, "resolution")
    col.prop(s, "directions")
    col.prop(s, "bounces")
    col.prop(s, "scatter_regions")
    col.prop(s, "shadow_regions")
    row = col.row(align=True)
    row.prop(s, "btf_directions")
    row.prop(s, "btf_resolution")
    box.prop(s, "output")
    box.prop(s, "overwrite")
    row = box.row(align=True)
    row.operator("loomlight.bake", icon='RENDER_STILL')
    row.operator("loomlight.rebake", icon='FILE_REFRESH')

    box = layout.box()
    box.label(text="Garment", icon='MATCLOTH')
    row = box.row(align=True)
    row.prop(s, "bundle_path", text="")
    row.operator("loomlight.load_bundle", text="", icon='FILEBROWSER')
    box.prop(s, "tiling")
    box.prop(s, "strength")
    box.prop(s, "tint")
    box.prop(s, "key_light")
    row = box.row(align=True)
    row.prop(s, "use_lod")
    sub = row.row(align=True)
    sub.enabled = s.use_lod
    sub.prop(s, "lod_near")
    sub.prop(s, "lod_far")
    row = box.row(align=True)
    row.operator("loomlight.apply_material", icon='MATERIAL').kind = 'AUTO'  # BTF cloth where the bundle has a BTF
    row.operator("loomlight.apply_material", text="BRDF Level").kind = 'BRDF'
    box.operator("loomlight.remove_material", icon='X')

    mat = context.object.active_material if context.object is not None else None
    if mat is not None and getattr(mat, "loomlight", None) is not None and mat.loomlight.kind != 'NONE':
        box = layout.box()
        box.label(text=f"{mat.name}: {mat.loomlight.bl_rna.properties['kind'].enum_items[mat.loomlight.kind].name}",
                  icon='SHADING_RENDERED')
        box.label(text=light_mode_text(mat))
        if mat.loomlight.kind == 'BTF':
            box.label(text="BTF: Strength sets the holes' transparency (1 = as baked)", icon='MOD_CLOTH')
        blend = level_blend(mat)
        if blend is not None:
            box.label(text=f"Distance blend: to the BRDF level between {blend[0]:g} and {blend[1]:g}",
                      icon='MOD_DECIM')
        if not nodes_common.has_light_nodes():
            box.label(text="This Blender has no per-light nodes: key-light mode", icon='INFO')


class LOOMLIGHT_PT_material(bpy.types.Panel):
    bl_idname = "LOOMLIGHT_PT_material"
    bl_label = "Loomlight"
    bl_space_type = 'PROPERTIES'
    bl_region_type = 'WINDOW'
    bl_context = "material"

    @classmethod
    def poll(cls, context):
        return context.object is not None

    def draw(self, context):
        draw_settings(self.layout, context)


class LOOMLIGHT_PT_sidebar(bpy.types.Panel):
    bl_idname = "LOOMLIGHT_PT_sidebar"
    bl_label = "Loomlight"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Loomlight"

    def draw(self, context):
        draw_settings(self.layout, context)


classes = (LOOMLIGHT_PT_material, LOOMLIGHT_PT_sidebar)

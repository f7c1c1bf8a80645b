"""``loomlight.fit_cloth_asset`` ("Fit to Garment"): a cloth material dropped from the asset library, fitted.

A material from the Loomlight Cloth library (appended or linked) reads its
scene inputs from the object it is on (:mod:`..nodes.asset_inputs`). This
operator sets them on the selected objects: the object's UV scale (so the
Tiling is the tile's real size on this garment) and drivers from this
scene's key light, world and camera. Run it after dropping a material, and
again after changing the UV map or the key light. A knit volume material
also gets its Knit Shells modifier, as ``loomlight.apply_material`` would.

No ``from __future__ import annotations``: operator annotations are read by Blender.
"""

import bpy

from ..nodes.asset_inputs import fit_object, portable_materials
from ..nodes.knit_volume import add_shells
from .safety import guarded


class LOOMLIGHT_OT_fit_cloth_asset(bpy.types.Operator):
    """Fit the cloth materials dropped from the Loomlight Cloth asset library to the selected objects: real
    scale from their UV maps, this scene's key light, world and camera"""

    bl_idname = "loomlight.fit_cloth_asset"
    bl_label = "Fit to Garment"
    bl_options = {'REGISTER', 'UNDO'}

    @guarded
    def execute(self, context):
        objects = [o for o in (context.selected_objects or ()) if o.type == 'MESH']
        if not objects:
            self.report({'ERROR'}, "select the garments with cloth materials from the asset library")
            return {'CANCELLED'}
        fitted = {}
        for obj in objects:
            if not portable_materials(obj):
                continue
            for mat in fit_object(obj, context.scene):
                fitted[mat.name] = mat
                if mat.loomlight.kind == 'VOLUME':
                    add_shells(obj, mat, context.scene)
        if not fitted:
            self.report({'ERROR'}, "no material from the Loomlight Cloth asset library on the selected objects "
                                   "(materials applied with Apply Cloth Material are fitted already)")
            return {'CANCELLED'}
        self.report({'INFO'}, f"fitted {', '.join(sorted(fitted))} to {len(objects)} object(s)")
        return {'FINISHED'}


classes = (LOOMLIGHT_OT_fit_cloth_asset,)

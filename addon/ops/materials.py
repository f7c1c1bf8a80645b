"""``loomlight.apply_material`` and ``loomlight.remove_material``: cloth materials on the selected objects.

The materials are built by :mod:`..nodes.materials` from the scene's loaded
bundle (``Scene.loomlight.bundle_path``): one per bundle and real scale, so
objects of another UV scale get their own (:func:`..nodes.materials.material_for`),
and a re-apply keeps the material's settings. Bundle images stay external
files unless ``pack_images`` is on.

No ``from __future__ import annotations``: operator annotations are read by Blender.
"""

import bpy

from ...precompute.core.errors import LoomlightError
from ..data import bundle_images
from ..data.bundles import open_bundle
from ..nodes.knit_shells import remove_modifier
from ..nodes.knit_volume import add_shells
from ..nodes.materials import material_for, material_kind, purge_unused
from .safety import guarded


def _targets(context):
    return [o for o in (context.selected_objects or ()) if o.type in {'MESH', 'CURVE', 'SURFACE', 'META', 'FONT'}]


class LOOMLIGHT_OT_apply_material(bpy.types.Operator):
    """Put the loaded bundle's cloth material on the selected objects"""

    bl_idname = "loomlight.apply_material"
    bl_label = "Apply Cloth Material"
    bl_options = {'REGISTER', 'UNDO'}

    kind: bpy.props.EnumProperty(
        name="Level", default='AUTO',
        items=(('AUTO', "Cloth", "SVBRDF cloth for a bundle with a fitted SVBRDF, BTF cloth for one with a BTF "
                                 "(mesh tiles), else heightfield cloth"),
               ('HEIGHTFIELD', "Heightfield Cloth", "Bump map with shadows and indirect light"),
               ('BTF', "BTF Cloth", "The tile's BTF with holes (thesis 7.4.2)"),
               ('SVBRDF', "SVBRDF Cloth", "The fitted SVBRDF: Lafortune lobes × view table, mip levels per pixel "
                                          "(thesis 8)"),
               ('BRDF', "BRDF Level", "The tile's BRDF, for distant objects"),
               ('VOLUME', "Knit Volume", "The knit volume on layered shells (adds the Knit Shells modifier)")),
    )
    pack_images: bpy.props.BoolProperty(
        name="Pack Images", default=False,
        description="Pack the bundle's images into the .blend (off: they stay external files beside the bundle)",
    )

    @guarded
    def execute(self, context):
        scene = context.scene
        objects = _targets(context)
        if not objects:
            self.report({'ERROR'}, "select the objects to put the cloth material on")
            return {'CANCELLED'}
        if not scene.loomlight.bundle_path:
            self.report({'ERROR'}, "load or bake a bundle first")
            return {'CANCELLED'}
        try:
            b = open_bundle(scene.loomlight.bundle_path)
            kind = material_kind(b, self.kind)
            applied = [(obj, *material_for(b, kind, scene, obj)) for obj in objects]
        except LoomlightError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        for obj, mat, _ in applied:
            slots = obj.material_slots
            if len(slots) == 0:
                obj.data.materials.append(mat)
            else:
                slots[obj.active_material_index].material = mat
            if mat.loomlight.kind == 'VOLUME':
                add_shells(obj, mat, scene)  # the layers the material is drawn on (thesis 9.2.2)
        if self.pack_images:
            bundle_images.pack(b)
        purge_unused()  # a material an object no longer uses
        names = sorted({mat.name for _, mat, _ in applied})
        mode = applied[0][1].loomlight.light_mode.replace('_', ' ').lower()
        self.report({'INFO'}, f"{', '.join(names)} on {len(objects)} object(s) ({mode} mode in EEVEE)")
        no_uv = [obj.name for obj, _, scale in applied if scale is None]
        if no_uv:
            self.report({'WARNING'}, f"no usable UV map on {', '.join(no_uv)}: the tiling assumes 1 m per UV unit")
        return {'FINISHED'}


class LOOMLIGHT_OT_remove_material(bpy.types.Operator):
    """Take Loomlight materials off the selected objects (and delete them when nothing else uses them)"""

    bl_idname = "loomlight.remove_material"
    bl_label = "Remove Cloth Material"
    bl_options = {'REGISTER', 'UNDO'}

    @guarded
    def execute(self, context):
        objects = _targets(context)
        if not objects:
            self.report({'ERROR'}, "select the objects to take the cloth material off")
            return {'CANCELLED'}
        removed = 0
        for obj in objects:
            for slot in obj.material_slots:  # slots linked to the object hold their own material
                if slot.link == 'OBJECT' and slot.material is not None and slot.material.loomlight.kind != 'NONE':
                    slot.material = None
                    removed += 1
            mats = obj.data.materials
            for i in reversed(range(len(mats))):
                m = mats[i]
                if m is not None and m.loomlight.kind != 'NONE':
                    mats.pop(index=i)
                    removed += 1
            removed += remove_modifier(obj)  # a knit volume's shells
        purge_unused()
        if not removed:
            self.report({'WARNING'}, "no Loomlight material on the selected objects")
            return {'CANCELLED'}
        self.report({'INFO'}, f"removed {removed} Loomlight material slot(s)")
        return {'FINISHED'}


classes = (LOOMLIGHT_OT_apply_material, LOOMLIGHT_OT_remove_material)

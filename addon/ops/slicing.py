"""``loomlight.render_slices`` and ``loomlight.check_volume``: volumetric textures by prism/plane slicing (ch. 10).

No ``from __future__ import annotations``: operator annotations are read by Blender.
"""

import bpy

from ...precompute.core.errors import LoomlightError
from ..gpu import mesh_prisms, render, shaders, slicer, viewport, volume_sources
from .safety import guarded

ALGORITHM_ITEMS = (('OBJECT', "Per Object", "Each object's own algorithm setting"),
                   ('HARDWARE', "Hardware", "Thesis 10.5"), ('HYBRID', "Hybrid", "Thesis 10.4"),
                   ('SOFTWARE', "Software", "Thesis 10.3"))


def _volume_objects(scene):
    return [o for o in scene.objects if o.type == 'MESH' and o.loomlight_volume.enabled and o.visible_get()]


class LOOMLIGHT_OT_render_slices(bpy.types.Operator):
    """Render the active camera's view: EEVEE for the scene, the objects' sliced volumes over it"""

    bl_idname = "loomlight.render_slices"
    bl_label = "Render Sliced Volumes"
    bl_options = {'REGISTER'}

    filepath: bpy.props.StringProperty(name="File", subtype='FILE_PATH', default="//slices.exr",
                                       description="Output image: .exr is written as float, others as 8-bit sRGB")
    planes: bpy.props.IntProperty(name="Planes", default=0, min=0, max=4096,
                                  description="Slicing planes (0: each object's own setting)")
    algorithm: bpy.props.EnumProperty(name="Algorithm", items=ALGORITHM_ITEMS, default='OBJECT')

    @guarded
    def execute(self, context):
        scene = context.scene
        objects = _volume_objects(scene)
        if not objects:
            self.report({'ERROR'}, "no visible object has 'Draw Volume' on (Object properties → Loomlight Volume)")
            return {'CANCELLED'}
        if scene.camera is None:
            self.report({'ERROR'}, "the scene has no active camera")
            return {'CANCELLED'}
        path = bpy.path.abspath(self.filepath)
        try:
            render.ensure_gpu()
            depsgraph = context.evaluated_depsgraph_get()
            volumes = [viewport.prepared(o, depsgraph) for o in objects]
            first = objects[0].loomlight_volume
            settings = viewport.draw_settings(first, scene)
            settings = slicer.DrawSettings(
                planes=self.planes or settings.planes,
                algorithm=first.algorithm if self.algorithm == 'OBJECT' else self.algorithm,
                reject=settings.reject, shading=settings.shading, opacity_scale=settings.opacity_scale,
                light_direction=settings.light_direction, mipmaps=settings.mipmaps)
            render.render_slices(scene, depsgraph, volumes, path, settings)
        except (LoomlightError, shaders.ShaderError) as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        self.report({'INFO'}, f"sliced {len(volumes)} volume(s) with {settings.planes} planes "
                              f"({settings.algorithm.lower()}) into {path}")
        return {'FINISHED'}


class LOOMLIGHT_OT_check_volume(bpy.types.Operator):
    """Build the active object's prisms and volume and report what was found (folding prisms, voxels)"""

    bl_idname = "loomlight.check_volume"
    bl_label = "Check Volume"
    bl_options = {'REGISTER'}

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == 'MESH'

    def execute(self, context):
        obj = context.active_object
        s = obj.loomlight_volume
        try:
            depsgraph = context.evaluated_depsgraph_get()
            prisms, folded = mesh_prisms.object_prisms(obj, depsgraph, s.thickness, tiling=tuple(s.tiling),
                                                       use_vertex_group=s.use_vertex_group,
                                                       clamp=s.clamp_thickness)
            rgba = volume_sources.load_rgba(s)
        except LoomlightError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        z, y, x, _ = rgba.shape
        hint = "" if folded == 0 or s.clamp_thickness else "; turn on 'Clamp Folding Prisms' or lower the thickness"
        self.report({'WARNING'} if folded else {'INFO'},
                    f"{obj.name}: {len(prisms)} prisms, {folded} folding{hint}; volume {x}×{y}×{z} voxels")
        return {'FINISHED'}


classes = (LOOMLIGHT_OT_render_slices, LOOMLIGHT_OT_check_volume)

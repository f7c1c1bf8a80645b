"""``loomlight.set_knit_chart``: put the panel's chart file into the active object's Knit Volume material.

The chart (a PNG, one pixel per stitch, or a TOML matrix of palette
indices) is read by the backend (``precompute.volume.read_chart``: one
line for a bad file, nothing changed) and becomes the image both chart
reads of the material sample (T_a for the loops, T_b one row up for the
legs). An empty chart field takes the bundle's own chart (or none).

No ``from __future__ import annotations``: operator annotations are read by Blender.
"""

import bpy

from ...precompute.core.errors import LoomlightError
from ..data.bundles import open_bundle
from ..data.volume_images import chart_image
from ..nodes.knit_volume import knit_settings, load_chart, set_chart
from .safety import guarded


class LOOMLIGHT_OT_set_knit_chart(bpy.types.Operator):
    """Use the Chart file (or the bundle's own chart when empty) in the active object's Knit Volume material"""

    bl_idname = "loomlight.set_knit_chart"
    bl_label = "Set Knit Chart"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        mat = context.object.active_material if context.object is not None else None
        return mat is not None and getattr(mat, "loomlight", None) is not None and mat.loomlight.kind == 'VOLUME'

    @guarded
    def execute(self, context):
        mat = context.object.active_material
        knit = knit_settings(context.scene)
        try:
            b = open_bundle(mat.loomlight.bundle_path)
            if knit is not None and knit.chart:
                load_chart(mat, b, knit.chart)
            else:
                chart = b.volume.chart
                set_chart(mat, chart_image(b, chart) if chart is not None else None)
        except LoomlightError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        self.report({'INFO'}, f"{mat.name}: chart {knit.chart if knit is not None and knit.chart else 'of the bundle'}")
        return {'FINISHED'}


classes = (LOOMLIGHT_OT_set_knit_chart,)

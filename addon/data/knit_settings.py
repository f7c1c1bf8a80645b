"""Settings of knit volumes in a scene: ``Scene.loomlight_knit`` (what Apply gives new Knit Volume objects).

Layers, thickness, vertex group and Two Pass go into the Knit Shells
modifier when ``loomlight.apply_material(kind='VOLUME')`` adds it (edit
them afterwards on the modifier, the panel shows them); the chart file and
the diffuse form go into the material. *Layers As* decides where the K
layers are: Marched (default) — one surface, the material marches K steps
(the modifier gets 1 layer); Shells — K meshes of one layer each. A thickness of 0 takes the tile's:
its world size along U × the volume's height over its width.

No ``from __future__ import annotations``: Blender reads the annotations as objects.
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from .settings import BLEND_RELATIVE

DIFFUSE_ITEMS = (
    ('banks', "Banks", "Diffuse term (sqrt(1 - <g,w>^2))^4.8 of Banks' model (eq. 9.1)"),
    ('squared', "Squared", "The thesis's approximation (1 - <g,w>^2)^2"),
)


METHOD_ITEMS = (
    ('MARCH', "Marched", "One surface in the middle of the volume; the material steps through the K layers "
                         "along the view ray in one fragment (fast: about the cost of one surface)"),
    ('SHELLS', "Shells", "K concentric meshes, one layer each, blended inside first (thesis 9.2.2; "
                         "K times the surfaces to shade)"),
)


class LoomlightKnitSettings(bpy.types.PropertyGroup):
    """Knit-volume defaults of a scene (thesis 9.2.2–9.2.3)."""

    layers: IntProperty(name="Layers", default=8, min=1, max=64,
                        description="Layers K the volume is drawn with (the thesis found 4 to 10 enough)")
    method: EnumProperty(name="Layers As", items=METHOD_ITEMS, default='MARCH',
                         description="How new Knit Volume materials draw the K layers")
    thickness: FloatProperty(name="Thickness", default=0.0, min=0.0, unit='LENGTH', precision=5,
                             description="Height of the volume on the garment (0: from the tile)")
    thickness_group: StringProperty(name="Thickness Group",
                                    description="Vertex group whose weights scale the thickness per vertex")
    two_pass: BoolProperty(name="Two Pass", default=False,
                           description="Culling variant: outside-in with front faces culled, then inside-out "
                                       "with back faces culled (garments in folds; twice the faces)")
    chart: StringProperty(name="Chart", subtype='FILE_PATH', options=BLEND_RELATIVE,
                          description="Stitch chart: a PNG with one pixel per stitch or a TOML matrix of "
                                      "palette indices (empty: the bundle's own chart)")
    diffuse: EnumProperty(name="Diffuse", items=DIFFUSE_ITEMS, default='banks',
                          description="Form of the diffuse term of new Knit Volume materials")

    @classmethod
    def register(cls):
        bpy.types.Scene.loomlight_knit = PointerProperty(type=cls)

    @classmethod
    def unregister(cls):
        if hasattr(bpy.types.Scene, "loomlight_knit"):
            del bpy.types.Scene.loomlight_knit


classes = (LoomlightKnitSettings,)

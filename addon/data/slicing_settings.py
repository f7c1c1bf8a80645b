"""``Object.loomlight_volume``: a volumetric texture drawn over the object by prism/plane slicing (chapter 10).

No ``from __future__ import annotations``: Blender reads the annotations as objects.
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, StringProperty

from ..gpu import viewport
from .settings import BLEND_RELATIVE

#: Where the volume comes from.
SOURCES = (
    ('BUNDLE', "Loomlight Bundle", "The 'volume' product of a Loomlight bundle (NAME.loom)"),
    ('VDB', "OpenVDB", "A grid of an OpenVDB file (smoke, fog, a scanned texture), sampled by Blender"),
    ('NPY', "NumPy Array", "A .npy file holding a (Z, Y, X, 4) float RGBA volume"),
)

ALGORITHMS = (
    ('HARDWARE', "Hardware", "Six vertices per prism, all decisions in the vertex shader (thesis 10.5)"),
    ('HYBRID', "Hybrid", "Edges classified on the CPU, intersected in the vertex shader (10.4)"),
    ('SOFTWARE', "Software", "Polygons cut on the CPU, drawn as they are (10.3)"),
)

SHADINGS = (
    ('VOLUME', "Volume", "The volume's colour and opacity as they are (Fig. 10.11a)"),
    ('LIT', "Lit", "Simple per-pixel lighting from the opacity gradient (Fig. 10.11c)"),
    ('KNIT', "Knitwear", "A bundle's knit volume with Banks shading, self-shadows and chart colours (chapter 9, "
                         "Fig. 10.14); lit by the scene's key light"),
)


def _viewport_update(self, context):
    # Adding or dropping the draw handler follows whether any object wants its volume drawn.
    viewport.sync(context)


class LoomlightVolumeSettings(bpy.types.PropertyGroup):
    """Slicing settings of one object."""

    enabled: BoolProperty(name="Draw Volume", default=False, update=_viewport_update,
                          description="Draw the volume over this object in the viewport")
    source: EnumProperty(name="Source", items=SOURCES, default='BUNDLE')
    filepath: StringProperty(name="File", subtype='FILE_PATH', options=BLEND_RELATIVE,
                             description="Bundle folder, .vdb or .npy file")
    grid: StringProperty(name="Grid", default="density", description="OpenVDB grid to use")
    vdb_resolution: IntProperty(name="Voxels", default=64, min=4, max=512,
                                description="Voxels along the longest side when sampling an OpenVDB grid")
    color: FloatVectorProperty(name="Colour", subtype='COLOR', size=3, default=(0.8, 0.8, 0.8), min=0, max=1,
                               description="Colour of an OpenVDB grid (its values give the opacity)")
    thickness: FloatProperty(name="Thickness", default=0.01, min=1e-6, soft_max=1.0, unit='LENGTH',
                             description="Height of the volume above the surface")
    use_vertex_group: BoolProperty(name="Thickness from Vertex Group", default=False,
                                   description="Scale the thickness by the active vertex group's weights")
    clamp_thickness: BoolProperty(name="Clamp Folding Prisms", default=True,
                                  description="Shrink the thickness where the normals would cross inside the shell")
    tiling: FloatVectorProperty(name="Tiling", size=2, default=(1.0, 1.0), min=1e-4, soft_max=1000.0,
                                description="Volume repetitions per UV unit")
    planes: IntProperty(name="Planes", default=250, min=1, max=4096, description="Slicing planes (thesis: 250-1000)")
    algorithm: EnumProperty(name="Algorithm", items=ALGORITHMS, default='HARDWARE')
    reject: BoolProperty(name="Trivial Reject", default=True,
                         description="Skip prisms whose bounding sphere misses the plane (hardware: in the shader)")
    mipmaps: BoolProperty(name="Mip Levels", default=True,
                          description="Read the volume's mip levels by the pixel's footprint (off: level 0 only, "
                                      "which aliases far away)")
    shading: EnumProperty(name="Shading", items=SHADINGS, default='VOLUME')
    opacity_scale: FloatProperty(name="Density", default=1.0, min=0.0, soft_max=10.0,
                                 description="Multiplies the volume's opacity")

    @classmethod
    def register(cls):
        bpy.types.Object.loomlight_volume = bpy.props.PointerProperty(type=cls)

    @classmethod
    def unregister(cls):
        if hasattr(bpy.types.Object, "loomlight_volume"):
            del bpy.types.Object.loomlight_volume


classes = (LoomlightVolumeSettings,)

"""Settings of the artist's workflow: ``Scene.loomlight`` (bake, garment) and ``Material.loomlight``.

No ``from __future__ import annotations``: Blender reads the annotations as objects.
"""

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty,
                       PointerProperty, StringProperty)

_BLEND_RELATIVE = {'PATH_SUPPORTS_BLEND_RELATIVE'} if bpy.app.version >= (4, 5, 0) else set()

# Enum items returned by a callback must stay referenced from Python.
_preset_items: list = []


def preset_items(self, context):
    from ..precompute import presets

    _preset_items.clear()
    for i, path in enumerate(presets.bundled()):
        _preset_items.append((path.stem, path.stem.replace("-", " ").title(), f"Bundled preset {path.name}", i))
    if not _preset_items:
        _preset_items.append(('NONE', "None", "No bundled presets", 0))
    return _preset_items


def _is_light(self, obj) -> bool:
    return obj.type == 'LIGHT'


def _is_tile(self, obj) -> bool:
    return obj.type in {'MESH', 'EMPTY'}


LIGHT_MODES = (
    ('PER_LIGHT', "Per-Light (EEVEE)", "Every light of the scene through the cloth model (Light Evaluation nodes, Blender 5.x)"),
    ('KEY_LIGHT', "Key Light", "One key light (drivers) plus world ambient: Blender without per-light nodes, and Cycles"),
)

MATERIAL_KINDS = (
    ('NONE', "None", "Not a Loomlight material"),
    ('HEIGHTFIELD', "Heightfield Cloth", "Bump map with ellipse shadows and indirect light (chapter 6)"),
    ('BRDF', "BRDF Level", "The tile's BRDF table: for distant objects (6.1, 6.5)"),
    ('BTF', "BTF Cloth", "The tile's BTF (7.4.2)"),
)


class _Attached:
    """Attaches the group as ``<owner>.loomlight`` on register and removes it on unregister
    (Blender calls these class methods right after registering / before unregistering)."""

    owner = None

    @classmethod
    def register(cls):
        cls.owner.loomlight = PointerProperty(type=cls)

    @classmethod
    def unregister(cls):
        if hasattr(cls.owner, "loomlight"):
            del cls.owner.loomlight


class LoomlightSceneSettings(_Attached, bpy.types.PropertyGroup):
    """Bake and garment settings of a scene."""

    owner = bpy.types.Scene

    source: EnumProperty(
        name="Source", description="What to bake",
        items=(('PRESET', "Preset", "A fabric preset (TOML)"),
               ('TILE_OBJECT', "Tile Object", "A tile modelled with the Loomlight tile operators")),
        default='PRESET',
    )
    preset: EnumProperty(name="Preset", description="Bundled fabric preset", items=preset_items)
    preset_file: StringProperty(
        name="Preset File", description="A preset file of your own (overrides the bundled preset when set)",
        subtype='FILE_PATH', options=_BLEND_RELATIVE,
    )
    tile_object: PointerProperty(name="Tile Object", type=bpy.types.Object, poll=_is_tile,
                                 description="A tile made by the Loomlight tile operators")
    use_preset_settings: BoolProperty(
        name="Preset Settings", default=True,
        description="Bake with the preset's own resolution, directions and bounces",
    )
    resolution: IntProperty(name="Resolution", default=128, min=4, max=4096,
                            description="Texels per side of the tile")
    directions: IntProperty(name="Directions", default=128, min=8, max=4096,
                            description="Sampled directions of the visibility textures")
    bounces: IntProperty(name="Bounces", default=2, min=0, max=16,
                         description="Indirect light bounces inside the micro geometry")
    shadow_regions: IntProperty(name="Shadow Regions", default=32, min=1, max=1024,
                                description="Shadow regions of mesh tiles (thesis 7.2)")
    scatter_regions: IntProperty(name="Scatter Regions", default=9, min=1, max=64,
                                 description="Light-direction regions of the baked indirect light")
    btf_directions: IntProperty(name="BTF Directions", default=40, min=3, max=512,
                                description="Light and view directions of the BTF")
    btf_resolution: IntProperty(name="BTF Resolution", default=64, min=4, max=512,
                                description="Texels per side of the BTF images")
    output: StringProperty(
        name="Output", description="Bundle directory to write (NAME.loom); // is the .blend file's folder",
        default="//cloth.loom", subtype='FILE_PATH', options=_BLEND_RELATIVE,
    )
    overwrite: BoolProperty(name="Overwrite", default=False, description="Replace an existing bundle")

    bundle_path: StringProperty(
        name="Bundle", description="The loaded bundle (stored relative to the .blend when possible)",
        subtype='DIR_PATH', options=_BLEND_RELATIVE,
    )
    tiling: FloatProperty(name="Tiling", default=8.0, min=0.0, soft_max=200.0,
                          description="Tile repeats across the UV map")
    strength: FloatProperty(name="Strength", default=1.0, min=0.0, soft_max=4.0,
                            description="Bump strength (1 = the baked normals)")
    tint: FloatVectorProperty(name="Tint", subtype='COLOR', size=3, default=(1.0, 1.0, 1.0), min=0.0,
                              description="Multiplies the cloth's colour")
    key_light: PointerProperty(name="Key Light", type=bpy.types.Object, poll=_is_light,
                               description="The light of the Key Light mode (Cycles; Blender without per-light nodes)")
    use_lod: BoolProperty(name="Distance Blend", default=False,
                          description="Blend to the BRDF-level material with the distance to the camera")
    lod_near: FloatProperty(name="Near", default=5.0, min=0.0, unit='LENGTH',
                            description="Closer than this: the full cloth material (heightfield or BTF)")
    lod_far: FloatProperty(name="Far", default=20.0, min=0.0, unit='LENGTH',
                           description="Farther than this: BRDF level")


class LoomlightMaterialSettings(_Attached, bpy.types.PropertyGroup):
    """What a Loomlight material was built from (set by the builders, shown in the panel)."""

    owner = bpy.types.Material

    kind: EnumProperty(name="Kind", items=MATERIAL_KINDS, default='NONE')
    bundle_path: StringProperty(name="Bundle", subtype='DIR_PATH', options=_BLEND_RELATIVE)
    light_mode: EnumProperty(name="EEVEE Lights", items=LIGHT_MODES, default='KEY_LIGHT',
                             description="How EEVEE gets the light directions (Cycles always uses the key light)")
    key_light: StringProperty(name="Key Light", description="Name of the key light the drivers read")


classes = (LoomlightSceneSettings, LoomlightMaterialSettings)

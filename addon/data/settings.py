"""Settings of the artist's workflow: ``Scene.loomlight`` (bake, garment) and ``Material.loomlight``.

No ``from __future__ import annotations``: Blender reads the annotations as objects.
"""

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty,
                       PointerProperty, StringProperty)

from ...precompute import presets
from .cloth_scale import TILE_UNIT, update_real_scale

#: Blender 4.5+ warns about "//" in path properties without this option (older ones lack it).
BLEND_RELATIVE = {'PATH_SUPPORTS_BLEND_RELATIVE'} if bpy.app.version >= (4, 5, 0) else set()

#: The bake counts the panel can set instead of the preset's: (property, label, default, min, max, description).
BAKE_COUNTS = (
    ("resolution", "Resolution", 128, 4, 4096, "Texels per side of the tile"),
    ("directions", "Directions", 128, 8, 4096, "Sampled directions of the visibility textures"),
    ("bounces", "Bounces", 2, 0, 16, "Indirect light bounces inside the micro geometry"),
    ("scatter_regions", "Scatter Regions", 9, 1, 64, "Light-direction regions of the baked indirect light"),
    ("shadow_regions", "Shadow Regions", 32, 1, 1024, "Shadow regions of mesh tiles (thesis 7.2)"),
    ("btf_directions", "BTF Directions", 40, 3, 512, "Light and view directions of the BTF"),
    ("btf_resolution", "BTF Resolution", 64, 4, 512, "Texels per side of the BTF images"),
)


def path_property(name: str, description: str = "", *, default: str = "", subtype: str = 'FILE_PATH'):
    """A file or folder path property that may be relative to the .blend (``//``)."""
    return StringProperty(name=name, description=description, default=default, subtype=subtype,
                          options=BLEND_RELATIVE)


# Enum items returned by a callback must stay referenced from Python.
_preset_items: list = []


def preset_items(self, context):
    """Items of the ``preset`` enum: the bundled presets (``('NONE', …)`` when there are none)."""
    _preset_items.clear()
    for i, path in enumerate(presets.bundled()):
        _preset_items.append((path.stem, path.stem.replace("-", " ").title(), f"Bundled preset {path.name}", i))
    if not _preset_items:
        _preset_items.append(('NONE', "None", "No bundled presets", 0))
    return _preset_items


#: The documented default preset (docs/user-guide.md) and its item number in :func:`preset_items`.
DEFAULT_PRESET = "plain-weave"
DEFAULT_PRESET_NUMBER = next((i for i, p in enumerate(presets.bundled()) if p.stem == DEFAULT_PRESET), 0)


def _is_light(self, obj) -> bool:
    return obj.type == 'LIGHT'


def is_tile_object(self, obj) -> bool:
    """Poll of the Tile Object field: a mesh, or an empty with a mesh child (the Add operators make one)."""
    # A tile's empty (the Add operators make one) bakes its mesh child; an empty without one cannot bake.
    return obj.type == 'MESH' or (obj.type == 'EMPTY' and any(c.type == 'MESH' for c in obj.children))


LIGHT_MODES = (
    ('PER_LIGHT', "Per-Light (EEVEE)", "Every light of the scene through the cloth model (Light Evaluation nodes, Blender 5.x)"),
    ('KEY_LIGHT', "Key Light", "One key light (drivers) plus world ambient: Blender without per-light nodes, and Cycles"),
)

MATERIAL_KINDS = (
    ('NONE', "None", "Not a Loomlight material"),
    ('HEIGHTFIELD', "Heightfield Cloth", "Bump map with ellipse shadows and indirect light (chapter 6)"),
    ('BRDF', "BRDF Level", "The tile's BRDF table: for distant objects (6.1, 6.5)"),
    ('BTF', "BTF Cloth", "The tile's BTF (7.4.2)"),
    ('SVBRDF', "SVBRDF Cloth", "The tile's fitted SVBRDF with its mip levels (chapter 8)"),
    ('VOLUME', "Knit Volume", "A knit volume on layered shells (chapter 9)"),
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
    preset: EnumProperty(name="Preset", description="Bundled fabric preset", items=preset_items,
                         default=DEFAULT_PRESET_NUMBER)
    preset_file: path_property("Preset File", "A preset file of your own (overrides the bundled preset when set)")
    tile_object: PointerProperty(name="Tile Object", type=bpy.types.Object, poll=is_tile_object,
                                 description="A tile made by the Loomlight tile operators")
    use_preset_settings: BoolProperty(
        name="Preset Settings", default=True,
        description="Bake with the preset's own resolution, directions and bounces",
    )
    output: path_property("Output", "Bundle directory to write (NAME.loom); // is the .blend file's folder",
                          default="//cloth.loom")
    overwrite: BoolProperty(name="Overwrite", default=False, description="Replace an existing bundle")

    bundle_path: path_property("Bundle", "The loaded bundle (stored relative to the .blend when possible)",
                               subtype='DIR_PATH')
    bundle_search_path: StringProperty(
        name="Bundle Search Path", subtype='NONE', options=BLEND_RELATIVE,
        description="Folders (separated by ;) where moved bundles are looked for by name, "
                    "after the .blend file's folder")
    key_light: PointerProperty(name="Key Light", type=bpy.types.Object, poll=_is_light,
                               description="The light of the Key Light mode (Cycles; Blender without per-light nodes)")
    use_lod: BoolProperty(name="Distance Blend", default=False,
                          description="New materials blend to the BRDF level with the distance to the camera "
                                      "(a material keeps its own range)")
    lod_near: FloatProperty(name="Near", default=5.0, min=0.0, unit='LENGTH',
                            description="Closer than this: the full cloth material (heightfield or BTF)")
    lod_far: FloatProperty(name="Far", default=20.0, min=0.0, unit='LENGTH',
                           description="Farther than this: BRDF level")


# The bake counts, one IntProperty each, in the order of BAKE_COUNTS.
LoomlightSceneSettings.__annotations__.update(
    (prop, IntProperty(name=label, default=default, min=lo, max=hi, description=doc))
    for prop, label, default, lo, hi, doc in BAKE_COUNTS
)


class LoomlightMaterialSettings(_Attached, bpy.types.PropertyGroup):
    """What a Loomlight material was built from and its real scale (set by the builders, shown in the panel).

    Tiling, Strength and Tint live on the material's group node (its inputs
    are the source of truth, kept by rebuilds); the real scale here sets the
    Tiling while ``use_real_scale`` is on (:mod:`.cloth_scale`).
    """

    owner = bpy.types.Material

    kind: EnumProperty(name="Kind", items=MATERIAL_KINDS, default='NONE')
    bundle_path: path_property("Bundle", subtype='DIR_PATH')
    light_mode: EnumProperty(name="EEVEE Lights", items=LIGHT_MODES, default='KEY_LIGHT',
                             description="How EEVEE gets the light directions (Cycles always uses the key light)")
    key_light: StringProperty(name="Key Light", description="Name of the key light the drivers read")
    use_real_scale: BoolProperty(
        name="Real Scale", default=True, update=update_real_scale,
        description="Set the Tiling from the tile's real size and the object's UV scale (keeps the tile's aspect)",
    )
    tile_size: FloatVectorProperty(
        name="Tile Size", size=2, unit='LENGTH', default=(TILE_UNIT, TILE_UNIT), min=1e-9, soft_max=0.1,
        precision=5, update=update_real_scale,
        description="Size of one tile on the garment (from the bundle's extent, read as millimetres)",
    )
    uv_scale: FloatVectorProperty(
        name="UV Scale", size=2, unit='LENGTH', default=(1.0, 1.0), min=1e-9, update=update_real_scale,
        description="World length of one UV unit along U and V on the object the material was applied to",
    )


classes = (LoomlightSceneSettings, LoomlightMaterialSettings)

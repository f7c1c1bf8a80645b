"""Add > Loomlight Cloth Tile: operators that model weave, knit and heightfield tiles as objects.

Each operator turns its properties into the backend's parameter records
(the properties are generated from the records' field metadata, see
:class:`.param_groups.ParamGroup`), builds the tile with its
:mod:`.tile_builders` builder and hands the result to
:mod:`..data.tile_objects`, which makes the objects. A ``preset`` property
lists the bundled presets of the operator's kind; choosing one fills the
parameters.

No ``from __future__ import annotations`` here: Blender reads the property
annotations of registered classes as objects, not strings.
"""

import bpy
from bpy.props import EnumProperty, StringProperty

from ...precompute import presets
from ...precompute.core.errors import InputError, LoomlightError
from ..data.tile_materials import tile_materials
from ..data.tile_objects import link_tile
from ..data.tile_presets import presets_of_kind
from .safety import guarded
from .tile_builders import BUILDERS, HeightfieldBuilder, KnitBuilder, WeaveBuilder

#: Preset enum item meaning "the parameters as they are".
CUSTOM = "CUSTOM"

_enum_items: dict = {}  # kind → enum items (kept alive: Blender does not copy dynamic item strings)


def preset_items(kind: str) -> list:
    """Items of the ``preset`` enum of ``kind``: the bundled presets (the default first), then Custom.

    Returns
    -------
    list of (identifier, name, description)
        The same list object on every call (Blender keeps pointers into it).
    """
    if kind not in _enum_items:
        found = presets_of_kind(kind)
        default = presets.DEFAULT_PRESET.stem  # offered first, so it is what the menu entry makes
        stems = sorted(found, key=lambda stem: (stem != default, stem))
        items = [(stem, stem, (found[stem].description or stem)[:200]) for stem in stems]
        items.append((CUSTOM, "Custom", "The parameters as set below"))
        _enum_items[kind] = items
    return _enum_items[kind]


def apply_preset(props, kind: str, stem: str, *, only_unset: bool = False) -> None:
    """Fill the operator's properties from the bundled preset ``stem`` of ``kind``."""
    preset = presets_of_kind(kind).get(stem)
    if preset is None:
        raise InputError(f"no bundled {kind} preset named {stem!r}")
    BUILDERS[kind].fill_from_preset(props, preset, only_unset=only_unset)
    props.preset_applied = stem


def preset_properties(kind: str) -> dict:
    """The ``preset`` enum (choosing a preset fills the parameters) and the hidden ``preset_applied``."""

    def items(self, context):
        return preset_items(kind)

    def update(self, context):
        if self.preset != CUSTOM:
            apply_preset(self, kind, self.preset)

    return {
        "preset": EnumProperty(
            name="Preset", description=f"Bundled {kind} preset; choosing one fills the parameters",
            items=items, default=0, update=update,
        ),
        "preset_applied": StringProperty(
            name="Applied Preset", description="The preset whose values the parameters hold",
            options={'HIDDEN', 'SKIP_SAVE'},
        ),
    }


class AddTileMixin:
    """Shared properties, execute and draw of the ``loomlight.add_*`` operators (``builder`` set per class)."""

    builder = None
    bl_options = {'REGISTER', 'UNDO'}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        # The operator's properties: the preset menu and the builder's parameter records.
        cls.__annotations__ = {**preset_properties(cls.builder.kind), **cls.builder.annotations()}

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.mode == 'OBJECT'

    @guarded
    def execute(self, context):
        builder = self.builder
        try:
            if self.preset != CUSTOM and self.preset != self.preset_applied:
                # Set by a script (bpy.ops …(preset=…)): no update callback ran.
                # Parameters the caller gave explicitly win over the preset's.
                apply_preset(self.properties, builder.kind, self.preset, only_unset=True)
            preset = presets_of_kind(builder.kind).get(self.preset) if self.preset != CUSTOM else None
            name = self.preset if preset is not None else builder.kind
            built = builder.build(self, name)
            params = {"kind": builder.kind, "preset": self.preset if preset is not None else None, **built["params"]}
            if preset is not None and getattr(preset, "units", None):  # a preset in textile units: metres
                params["units"] = preset.units
            link_tile(
                context, name=name, kind=builder.kind, mesh_tile=built["mesh_tile"], period=built["period"],
                params=params, materials=tile_materials(name, built["names"], preset, built["count"]),
                yarns=built.get("yarns", ()), strands=built.get("strands", ()),
            )
        except LoomlightError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        return {'FINISHED'}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(self, "preset")
        self.builder.draw(layout, self)


class LOOMLIGHT_OT_add_heightfield(AddTileMixin, bpy.types.Operator):
    """Add a heightfield cloth tile (weave, corduroy, plaid knit, test surfaces, image) as a mesh"""

    bl_idname = "loomlight.add_heightfield"
    bl_label = "Heightfield Tile"
    builder = HeightfieldBuilder


class LOOMLIGHT_OT_add_weave(AddTileMixin, bpy.types.Operator):
    """Add a woven cloth tile: yarn tubes as a mesh and the warp and weft centrelines as curves"""

    bl_idname = "loomlight.add_weave"
    bl_label = "Weave Tile"
    builder = WeaveBuilder


class LOOMLIGHT_OT_add_knit(AddTileMixin, bpy.types.Operator):
    """Add a weft-knit cloth tile: yarn tubes as a mesh and the course centrelines as curves"""

    bl_idname = "loomlight.add_knit"
    bl_label = "Knit Tile"
    builder = KnitBuilder


#: The tile operators, in the order of the Add menu.
OPERATORS = (LOOMLIGHT_OT_add_weave, LOOMLIGHT_OT_add_knit, LOOMLIGHT_OT_add_heightfield)

classes = OPERATORS

"""The "Loomlight" panels: in the material properties and in the 3D view's sidebar (N panel).

The Garment box holds what Apply reads (bundle, key light, the distance
blend of new materials); the material box edits the active object's
Loomlight material itself: its real scale (``Material.loomlight``) and the
Tiling, Strength and Tint inputs of its group node and the distance blend's
range, which rebuilds keep.
"""

import bpy

from ..data.cloth_scale import cloth_nodes
from ..data.job_presets import TILE_OBJECT_COUNTS
from ..data.settings import BAKE_COUNTS
from ..nodes.light_drivers import KEY_LIGHT_LIMITS, key_light_problem
from ..nodes.lights import has_light_nodes
from ..nodes.materials import level_node
from .asset_panel import draw_asset_library
from .knit_panel import draw_knit
from .svbrdf_panel import draw_svbrdf


def light_mode_text(mat) -> str:
    """One line saying how a material gets its lights in EEVEE and in Cycles."""
    s = mat.loomlight
    key = f"key light {s.key_light!r}" if s.key_light else "no key light (light from +Z)"
    if s.light_mode == 'PER_LIGHT':
        return f"EEVEE: every light (per-light nodes) · Cycles: {key}"
    return f"EEVEE and Cycles: {key} + world ambient"


def millimetres(length: float) -> str:
    """A length in metres as millimetres, three significant digits."""
    return f"{length * 1000.0:.3g} mm"


def scale_text(mat) -> str:
    """The tile's real size and aspect, as one line."""
    x, y = mat.loomlight.tile_size
    return f"Tile {millimetres(x)} × {millimetres(y)}, aspect {x / y:.3g}" if y > 0 else "Tile size not set"


def tiling_text(node) -> str:
    """The material's actual tiling, as one line."""
    tx, ty = tuple(node.inputs["Tiling"].default_value)[:2]
    return f"Tiling {tx:.4g} × {ty:.4g} per UV unit"


def draw_settings(layout, context) -> None:
    """The panels' contents: bake settings, garment settings, and what the active material is."""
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
    # A tile object has no preset settings: its bake always takes the counts it uses from the panel.
    shown = [prop for prop, *_ in BAKE_COUNTS if s.source == 'PRESET' or prop in TILE_OBJECT_COUNTS]
    if s.source == 'PRESET':
        box.prop(s, "use_preset_settings")
    col = box.column(align=True)
    col.enabled = s.source != 'PRESET' or not s.use_preset_settings
    for prop in shown:
        if not prop.startswith("btf_"):
            col.prop(s, prop)
    row = col.row(align=True)  # the BTF's directions and resolution side by side
    for prop in ("btf_directions", "btf_resolution"):
        row.prop(s, prop)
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
    box.prop(s, "bundle_search_path")
    box.prop(s, "key_light")
    row = box.row(align=True)
    row.prop(s, "use_lod")
    draw_props(row.row(align=True), s, ("lod_near", "lod_far"), enabled=s.use_lod)
    row = box.row(align=True)
    row.operator("loomlight.apply_material", icon='MATERIAL').kind = 'AUTO'  # BTF cloth where the bundle has a BTF
    row.operator("loomlight.apply_material", text="BRDF Level").kind = 'BRDF'
    box.operator("loomlight.remove_material", icon='X')
    draw_asset_library(layout, context)
    draw_knit(layout, context)

    mat = context.object.active_material if context.object is not None else None
    if mat is not None and getattr(mat, "loomlight", None) is not None and mat.loomlight.kind != 'NONE':
        draw_material(layout.box(), mat)
        problem = key_light_problem(mat, scene)
        if problem:
            layout.label(text=problem, icon='ERROR')
        layout.label(text=KEY_LIGHT_LIMITS, icon='INFO')


def draw_props(layout, data, names, *, enabled: bool) -> None:
    """Properties ``names`` of ``data`` in ``layout``, greyed out unless ``enabled``."""
    layout.enabled = enabled
    for name in names:
        layout.prop(data, name)


def draw_material(box, mat) -> None:
    """The active object's Loomlight material: what it is, its real scale and its settings (editable)."""
    ms = mat.loomlight
    box.label(text=f"{mat.name}: {ms.bl_rna.properties['kind'].enum_items[ms.kind].name}", icon='SHADING_RENDERED')
    box.label(text=light_mode_text(mat))
    nodes = cloth_nodes(mat)
    if nodes:
        node = nodes[0]
        box.label(text=scale_text(mat), icon='FULLSCREEN_ENTER')
        box.prop(ms, "use_real_scale")
        draw_props(box.column(align=True), ms, ("tile_size", "uv_scale"), enabled=ms.use_real_scale)
        row = box.row(align=True)
        row.enabled = not ms.use_real_scale
        for axis, text in enumerate(("Tiling U", "V")):
            row.prop(node.inputs["Tiling"], "default_value", index=axis, text=text)
        box.label(text=tiling_text(node))
    for node in nodes[:1] or [n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup"][:1]:
        for name in ("Strength", "Tint"):
            if name in node.inputs:
                box.prop(node.inputs[name], "default_value", text=name)
    if ms.kind == 'BTF':
        box.label(text="BTF: Strength sets the holes' transparency (1 = as baked)", icon='MOD_CLOTH')
    if ms.kind == 'SVBRDF':
        draw_svbrdf(box, nodes)
    rng = level_node(mat)
    if rng is not None:
        row = box.row(align=True)
        row.label(text="Distance blend to the BRDF level", icon='MOD_DECIM')
        row.prop(rng.inputs["From Min"], "default_value", text="Near")
        row.prop(rng.inputs["From Max"], "default_value", text="Far")
    if not has_light_nodes():
        box.label(text="This Blender has no per-light nodes: key-light mode", icon='INFO')


class LoomlightPanel:
    """What both panels share: the label and the contents (:func:`draw_settings`)."""

    bl_label = "Loomlight"

    def draw(self, context):
        draw_settings(self.layout, context)


class LOOMLIGHT_PT_material(LoomlightPanel, bpy.types.Panel):
    """Loomlight in the material properties (of the active object)"""

    bl_idname = "LOOMLIGHT_PT_material"
    bl_space_type = 'PROPERTIES'
    bl_region_type = 'WINDOW'
    bl_context = "material"

    @classmethod
    def poll(cls, context):
        return context.object is not None


class LOOMLIGHT_PT_sidebar(LoomlightPanel, bpy.types.Panel):
    """Loomlight in the 3D view's sidebar"""

    bl_idname = "LOOMLIGHT_PT_sidebar"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Loomlight"


classes = (LOOMLIGHT_PT_material, LOOMLIGHT_PT_sidebar)

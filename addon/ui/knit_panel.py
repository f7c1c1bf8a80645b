"""The Knit Volume section of the Loomlight panels: shell layers, thickness, chart (thesis 9.2.2–9.2.3).

The Knit box holds what Apply (Knit Volume) gives new objects
(``Scene.loomlight_knit``); where the active object has the Knit Shells
modifier its own layers, thickness, vertex group and Two Pass are shown
and edited on the modifier, and the material's chart image beside the
chart file field.
"""

from ..nodes.knit_shells import input_owner, shells_modifier
from ..nodes.knit_volume import LOOP_NODE, marched_steps

#: The modifier inputs the panel shows, in order.
SHELL_INPUTS = ("Layers", "Thickness", "Thickness Group", "Two Pass")


def draw_knit(layout, context) -> None:
    """The Knit box: defaults for Apply, and the active object's shells and chart."""
    knit = getattr(context.scene, "loomlight_knit", None)
    if knit is None:
        return
    box = layout.box()
    box.label(text="Knit Volume", icon='MOD_CLOTH')
    col = box.column(align=True)
    for prop in ("layers", "method", "thickness", "thickness_group", "two_pass", "diffuse"):
        col.prop(knit, prop)
    row = box.row(align=True)
    row.prop(knit, "chart")
    row.operator("loomlight.set_knit_chart", text="", icon='IMPORT')
    box.operator("loomlight.apply_material", text="Apply Knit Volume", icon='MATERIAL').kind = 'VOLUME'
    obj = context.object
    mod = shells_modifier(obj) if obj is not None and obj.type == 'MESH' else None
    if mod is None:
        return
    sub = box.box()
    sub.label(text=f"{obj.name}: shells", icon='MOD_SOLIDIFY')
    mat = obj.active_material
    tree = mat.node_tree if mat is not None else None
    steps = marched_steps(mat)
    for name in SHELL_INPUTS:
        data, prop = input_owner(mod, name)
        sub.prop(data, prop, text="Surfaces" if name == "Layers" and steps > 1 else name)
    if steps > 1:
        sub.label(text=f"{steps} layers marched per surface", icon='INFO')
    chart = tree.nodes.get(LOOP_NODE) if tree is not None else None
    if chart is not None:
        sub.label(text=f"Chart: {chart.image.name if chart.image else 'none (material colours)'}", icon='IMAGE_DATA')

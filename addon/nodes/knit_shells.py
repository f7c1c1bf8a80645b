"""The "Loomlight Knit Shells" geometry-nodes modifier: a garment as K concentric layers (thesis 9.2.2).

Layer ℓ of K is a copy of the garment mesh moved along its vertex normals
by ``(ℓ + 0.5) / K × thickness`` (the thickness per vertex: the Thickness
input times the weight of the vertex group named in Thickness Group, where
the mesh has one). Each copy stores three point attributes the Knit Volume
material reads (:mod:`.knit_volume`):

``loomlight_depth``
    (ℓ + 0.5) / K: which depth of the volume the layer shows.
``loomlight_spacing``
    1 / K: the layer's share of the volume's height (its opacity's path length).
``loomlight_cull``
    0, or with Two Pass +1 / −1: the material drops front / back faces.
``loomlight_thickness``
    The thickness at the vertex (scene units): how far the material's march
    through a layer shifts along the view ray (parallax).

The copies are joined inside first, so EEVEE's blended surfaces (which draw
an object's faces in their order) composite each layer over those below it
— the thesis's "inside to outside" without sorting. **Two Pass** is the
culling variant of 9.2.2 for garments in folds: first every layer from
outside to inside with front faces culled, then inside to outside with back
faces culled (twice the faces).
"""

from __future__ import annotations

import bpy

from .graph import Graph, new_socket
from .groups import BUILDER_KEY, rebuilt_group

BUILDER = "knit_shells"
GROUP_NAME = "Loomlight Knit Shells"
MODIFIER_NAME = "Loomlight Knit Shells"
#: The point attributes written per layer (read by the Knit Volume material).
DEPTH_ATTRIBUTE = "loomlight_depth"
SPACING_ATTRIBUTE = "loomlight_spacing"
CULL_ATTRIBUTE = "loomlight_cull"
THICKNESS_ATTRIBUTE = "loomlight_thickness"
#: Most layers the modifier takes.
MAX_LAYERS = 64
#: Version of the group's outputs (2: the thickness attribute); an older group of a file is rebuilt.
VERSION = 2


def build_group():
    """Build (or rebuild) the shells node group; returns it (idempotent: one group of that name)."""
    with rebuilt_group(GROUP_NAME, BUILDER, "GeometryNodeTree") as tree:
        tree.is_modifier = True
        new_socket(tree, "Geometry", 'INPUT', 'NodeSocketGeometry')
        new_socket(tree, "Layers", 'INPUT', 'NodeSocketInt', 8, 1, MAX_LAYERS, "Concentric layers K (thesis: 4 to 10)")
        new_socket(tree, "Thickness", 'INPUT', 'NodeSocketFloat', 0.002, 0.0, 1e3,
                   "Height of the volume on the garment (scene units): the outermost layer's offset")
        new_socket(tree, "Thickness Group", 'INPUT', 'NodeSocketString',
                   description="Vertex group whose weight scales the thickness per vertex (empty: none)")
        new_socket(tree, "Two Pass", 'INPUT', 'NodeSocketBool', False,
                   description="Culling variant of 9.2.2: outside-in with front faces culled, then inside-out "
                               "with back faces culled (garments in folds; twice the faces)")
        new_socket(tree, "Geometry", 'OUTPUT', 'NodeSocketGeometry')
        g = Graph(tree)
        gi = g.node("NodeGroupInput")
        go = g.node("NodeGroupOutput")
        k = gi.outputs["Layers"]
        two = gi.outputs["Two Pass"]
        rin = g.node("GeometryNodeRepeatInput")
        rout = g.node("GeometryNodeRepeatOutput")
        rin.pair_with_output(rout)
        g.feed(rin.inputs["Iterations"], g.mul(k, g.add(two, 1.0)))
        if "Iteration" in rin.outputs:
            n = rin.outputs["Iteration"]
        else:  # Blender before the Repeat zone's Iteration output: count in a repeat item of our own
            rout.repeat_items.new('INT', "Index")
            n = rin.outputs["Index"]
            tree.links.new(g.add(n, 1.0), rout.inputs["Index"])
        # Two Pass: iterations 0..K-1 are layers K-1..0 (cull front), then K..2K-1 are layers 0..K-1 (cull back).
        first = g.math('LESS_THAN', n, k)
        layer_two = g.add(g.mul(first, g.sub(g.sub(k, 1.0), n)), g.mul(g.sub(1.0, first), g.sub(n, k)))
        layer = g.math('MULTIPLY_ADD', g.sub(layer_two, n), two, n)
        cull = g.mul(two, g.math('MULTIPLY_ADD', first, 2.0, -1.0))
        depth = g.div(g.add(layer, 0.5), k)
        weight = g.node("GeometryNodeInputNamedAttribute", data_type='FLOAT')
        g.feed(weight.inputs["Name"], gi.outputs["Thickness Group"])
        switch = g.node("GeometryNodeSwitch", input_type='FLOAT')
        g.feed(switch.inputs["Switch"], weight.outputs["Exists"])
        g.feed(switch.inputs["False"], 1.0)
        g.feed(switch.inputs["True"], weight.outputs["Attribute"])
        thickness = g.mul(gi.outputs["Thickness"], switch.outputs[0])
        offset = g.scale(g.node("GeometryNodeInputNormal").outputs[0], g.mul(thickness, depth))
        moved = g.node("GeometryNodeSetPosition")
        g.feed(moved.inputs["Geometry"], gi.outputs["Geometry"])
        g.feed(moved.inputs["Offset"], offset)
        geo = moved.outputs["Geometry"]
        for name, value in ((DEPTH_ATTRIBUTE, depth), (SPACING_ATTRIBUTE, g.div(1.0, k)), (CULL_ATTRIBUTE, cull),
                            (THICKNESS_ATTRIBUTE, thickness)):
            store = g.node("GeometryNodeStoreNamedAttribute", data_type='FLOAT', domain='POINT')
            g.feed(store.inputs["Geometry"], geo)
            g.feed(store.inputs["Name"], name)
            g.feed(store.inputs["Value"], value)
            geo = store.outputs["Geometry"]
        join = g.node("GeometryNodeJoinGeometry")
        # A multi-input socket lists its newest link first: the new layer, then the layers so far on top,
        # so the joined mesh holds the earlier (inner) layers first.
        tree.links.new(geo, join.inputs[0])
        tree.links.new(rin.outputs["Geometry"], join.inputs[0])
        tree.links.new(join.outputs[0], rout.inputs["Geometry"])
        tree.links.new(rout.outputs["Geometry"], go.inputs["Geometry"])
        tree["loomlight_version"] = VERSION
    return tree


def shells_modifier(obj):
    """The object's Knit Shells modifier (a Nodes modifier running the shells group), or None."""
    for mod in obj.modifiers:
        if mod.type == 'NODES' and mod.node_group is not None and mod.node_group.get(BUILDER_KEY) == BUILDER:
            return mod
    return None


def _identifier(group, name: str) -> str:
    return next(s.identifier for s in group.interface.items_tree
                if getattr(s, "in_out", None) == 'INPUT' and s.name == name)


def input_owner(mod, name: str):
    """(data, property name) holding the modifier's input ``name``: for ``layout.prop`` and reads/writes.

    Blender 5.x keeps a Nodes modifier's inputs in ``mod.properties.inputs.<identifier>.value``;
    older ones as ID properties ``mod["<identifier>"]``.
    """
    ident = _identifier(mod.node_group, name)
    if hasattr(mod, "properties"):
        return getattr(mod.properties.inputs, ident), "value"
    return mod, f'["{ident}"]'


def modifier_input(mod, name: str):
    """The value of the modifier's input ``name`` (Layers, Thickness, Thickness Group, Two Pass)."""
    ident = _identifier(mod.node_group, name)
    return getattr(mod.properties.inputs, ident).value if hasattr(mod, "properties") else mod[ident]


def set_modifier_input(mod, name: str, value) -> None:
    """Set the modifier's input ``name``."""
    ident = _identifier(mod.node_group, name)
    if hasattr(mod, "properties"):
        getattr(mod.properties.inputs, ident).value = value
    else:
        mod[ident] = value


def ensure_modifier(obj, *, layers: int | None = None, thickness: float | None = None,
                    thickness_group: str | None = None, two_pass: bool | None = None):
    """Give ``obj`` the Knit Shells modifier (or keep its own) and set the inputs given; returns the modifier.

    Idempotent: a second call reuses the modifier (and the one group), only
    the inputs passed change. The modifier goes last in the stack.
    """
    group = bpy_group() or build_group()
    mod = shells_modifier(obj)
    if mod is None:
        mod = obj.modifiers.new(MODIFIER_NAME, 'NODES')
        mod.node_group = group
    for name, value in (("Layers", layers), ("Thickness", thickness), ("Thickness Group", thickness_group),
                        ("Two Pass", two_pass)):
        if value is not None:
            set_modifier_input(mod, name, int(value) if name == "Layers" else
                               bool(value) if name == "Two Pass" else value if name == "Thickness Group"
                               else float(value))
    obj.data.update()
    return mod


def bpy_group():
    """The shells group of this file when it was built by this module, in this version (else None)."""
    tree = bpy.data.node_groups.get(GROUP_NAME)
    ok = tree is not None and tree.get(BUILDER_KEY) == BUILDER and tree.get("loomlight_version") == VERSION
    return tree if ok else None


def remove_modifier(obj) -> bool:
    """Remove the Knit Shells modifier of ``obj``; True if there was one (the group is purged when unused)."""
    mod = shells_modifier(obj)
    if mod is None:
        return False
    obj.modifiers.remove(mod)
    return True

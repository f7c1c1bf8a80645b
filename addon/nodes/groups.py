"""The shared frame of the cloth node groups: idempotent groups, the tangent frame, the tile coordinate.

:func:`rebuilt_group` gives a node group of a name emptied for a rebuild
(one group per name, never ``.001`` duplicates) and removes a group that
fails to build, so a failure leaves no half-built tree.
:func:`cloth_group` is the opening every cloth group shares: that group with
its interface, input and output nodes, the UV map's tangent frame and the
tile coordinate.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import bpy

from .graph import Graph, layout, new_socket
from .lights import has_light_nodes, light_sockets

#: Custom property on node groups and materials that names the builder.
BUILDER_KEY = "loomlight_builder"


@contextlib.contextmanager
def rebuilt_group(name: str, builder: str, tree_type: str = "ShaderNodeTree"):
    """A node group called ``name`` (a ``tree_type``: shader, or geometry nodes), emptied, to fill in the ``with`` block.

    An existing group of that name is cleared and reused (materials using it
    keep working, no duplicates); a new one is created otherwise. If the
    block raises, a group created here is removed and a reused one is
    removed too (it would be half-built): nothing half-built stays.
    """
    tree = bpy.data.node_groups.get(name)
    if tree is not None and tree.bl_idname != tree_type:
        raise ValueError(f"a node group named {name!r} exists and is not a {tree_type}")
    if tree is None:
        tree = bpy.data.node_groups.new(name, tree_type)
    else:
        tree.nodes.clear()
        tree.interface.clear()
    try:
        yield tree
        layout(tree)  # one bulk call: placing nodes one by one costs O(n²) (graph.layout)
        tree.update_tag()  # the defaults written in bulk (graph.set_default) reach the shaders
        tree[BUILDER_KEY] = builder
    except BaseException:
        bpy.data.node_groups.remove(tree)
        raise


def tangent_frame(g: Graph):
    """The UV map's tangent frame per pixel: (geometry node, T, B, N) with T orthonormalized against N."""
    geo = g.node("ShaderNodeNewGeometry")
    tan = g.node("ShaderNodeTangent", direction_type='UV_MAP')
    tan.uv_map = ""
    N = geo.outputs["Normal"]
    t0 = tan.outputs["Tangent"]
    T = g.normalize(g.vmath('SUBTRACT', t0, g.scale(N, g.dot(N, t0))))
    B = g.vmath('CROSS_PRODUCT', N, T)
    return geo, T, B, N


def to_tangent(g: Graph, d, T, B, N):
    """Components (x, y, z) of the world vector ``d`` in the frame (T, B, N): three float sockets."""
    return g.dot(d, T), g.dot(d, B), g.dot(d, N)


def tile_coordinate(g: Graph, gi):
    """``fract(UV · Tiling)`` with z = 0, from the group inputs UV and Tiling (repeats along U and V)."""
    t = g.vmath('FRACTION', g.vmul(gi.outputs["UV"], gi.outputs["Tiling"]))
    return g.vmul(t, (1.0, 1.0, 0.0))


@dataclass(frozen=True)
class ClothGroup:
    """A cloth node group being built inside :func:`cloth_group`.

    Attributes
    ----------
    tree : bpy.types.ShaderNodeTree
        The group.
    g : Graph
        Writes into ``tree``.
    inputs, outputs : bpy.types.Node
        The Group Input and Group Output nodes.
    geometry : bpy.types.Node
        The Geometry node (Position, Incoming, Normal outputs).
    T, B, N : bpy.types.NodeSocket
        The UV map's tangent frame (:func:`tangent_frame`).
    tile : bpy.types.NodeSocket
        The tile coordinate ``fract(UV · Tiling)`` (:func:`tile_coordinate`).
    per_light : bool
        Whether the group has the Per-Light output.
    """

    tree: object
    g: Graph
    inputs: object
    outputs: object
    geometry: object
    T: object
    B: object
    N: object
    tile: object
    per_light: bool


@contextlib.contextmanager
def cloth_group(name: str, builder: str, bundle, *, per_light: bool | None, strength: tuple,
                inputs: tuple = (), output: tuple):
    """The opening every cloth group shares, as a :class:`ClothGroup` to fill in the ``with`` block.

    Parameters
    ----------
    name, builder : str
        Group name and builder tag (see :func:`rebuilt_group`: a failed build leaves nothing).
    bundle : precompute.bundle.Bundle
        Its path is stored on the group as ``loomlight_bundle``.
    per_light : bool or None
        Build the Per-Light output (None: where the nodes exist, :func:`has_light_nodes`).
    strength : (float, str)
        Maximum and description of the Strength input (minimum 0, default 1).
    inputs : tuple of (name, socket type, default, min, max, description)
        Inputs after UV, Tiling, Strength and Tint, before the light inputs.
    output : (str, str)
        Name and socket type of the output after Per-Light and Key Light.
    """
    per_light = has_light_nodes() if per_light is None else per_light
    with rebuilt_group(name, builder) as tree:
        tree["loomlight_bundle"] = str(bundle.path)
        new_socket(tree, "UV", 'INPUT', 'NodeSocketVector', description="Garment UV (the tile repeats Tiling times across it)")
        new_socket(tree, "Tiling", 'INPUT', 'NodeSocketVector', (1.0, 1.0, 1.0), 0.0, 1e6,
                   "Tile repeats along U and V of the UV map (z unused)")
        new_socket(tree, "Strength", 'INPUT', 'NodeSocketFloat', 1.0, 0.0, *strength)
        new_socket(tree, "Tint", 'INPUT', 'NodeSocketColor', (1.0, 1.0, 1.0, 1.0), description="Multiplies the result")
        for socket in inputs:
            new_socket(tree, socket[0], 'INPUT', *socket[1:])
        light_sockets(tree)
        if per_light:
            new_socket(tree, "Per-Light", 'OUTPUT', 'NodeSocketShader', description="Every light, EEVEE (Blender 5.x)")
        new_socket(tree, "Key Light", 'OUTPUT', 'NodeSocketShader',
                   description="The key light + ambient (Cycles, older Blender)")
        new_socket(tree, output[0], 'OUTPUT', output[1])
        g = Graph(tree)
        gi = g.node("NodeGroupInput")
        go = g.node("NodeGroupOutput")
        geo, T, B, N = tangent_frame(g)
        yield ClothGroup(tree, g, gi, go, geo, T, B, N, tile_coordinate(g, gi), per_light)

"""A small graph-writing helper for shader node groups.

:class:`Graph` writes arithmetic as nodes (``g.math('MULTIPLY', a, b)``);
operands are sockets or constants, every helper returns an output socket.
:func:`new_socket` adds an interface socket to a group.
"""

from __future__ import annotations

import bpy
import numpy as np


class Graph:
    """Writes nodes into ``tree``; every helper returns an output socket."""

    def __init__(self, tree):
        self.tree = tree

    # -- plumbing -----------------------------------------------------------

    def node(self, idname: str, label: str = "", **props):
        """A new node of ``idname`` (named and labelled ``label``, ``props`` set); placed by :func:`layout`."""
        n = self.tree.nodes.new(idname)
        if label:
            n.label = label
            n.name = label
        for key, value in props.items():
            if not _same(getattr(n, key), value):  # every set costs O(nodes in the tree): skip the no-ops
                setattr(n, key, value)
        return n

    def feed(self, socket, value) -> None:
        """Link ``value`` (a socket) into ``socket`` or set it as its default value."""
        if isinstance(value, bpy.types.NodeSocket):
            self.tree.links.new(value, socket)
        elif value is not None:
            if isinstance(value, (int, float)):
                if socket.type in ('VECTOR', 'RGBA'):
                    n = len(socket.default_value)
                    value = (float(value),) * n if socket.type == 'VECTOR' else (float(value),) * 3 + (1.0,)
            elif socket.type == 'RGBA' and len(value) == 3:
                value = (*value, 1.0)
            if not _same(socket.default_value, value):  # a new socket often holds it already
                set_default(socket, value)

    # -- float math ---------------------------------------------------------

    def math(self, op: str, a, b=None, c=None, clamp: bool = False):
        n = self.node("ShaderNodeMath", operation=op, use_clamp=clamp)
        for sock, val in zip(n.inputs, (a, b, c)):
            self.feed(sock, val)
        return n.outputs[0]

    def add(self, a, b):
        return self.math('ADD', a, b)

    def mul(self, a, b):
        return self.math('MULTIPLY', a, b)

    def sub(self, a, b):
        return self.math('SUBTRACT', a, b)

    def div(self, a, b):
        return self.math('DIVIDE', a, b)

    def gt(self, a, b):
        return self.math('GREATER_THAN', a, b)

    def maximum(self, a, b):
        return self.math('MAXIMUM', a, b)

    def mix(self, a, b, t):
        """a + (b − a)·t (floats)."""
        return self.math('MULTIPLY_ADD', self.sub(b, a), t, a)

    # -- vectors / colours ---------------------------------------------------

    def vmath(self, op: str, a, b=None, c=None, scale=None):
        n = self.node("ShaderNodeVectorMath", operation=op)
        for sock, val in zip(n.inputs[:3], (a, b, c)):
            self.feed(sock, val)
        if scale is not None:
            self.feed(n.inputs["Scale"], scale)
        return n.outputs['Value' if op in ('DOT_PRODUCT', 'LENGTH', 'DISTANCE') else 'Vector']

    def dot(self, a, b):
        return self.vmath('DOT_PRODUCT', a, b)

    def scale(self, v, s):
        return self.vmath('SCALE', v, scale=s)

    def vadd(self, a, b):
        return self.vmath('ADD', a, b)

    def vmul(self, a, b):
        return self.vmath('MULTIPLY', a, b)

    def normalize(self, v):
        return self.vmath('NORMALIZE', v)

    def separate(self, v):
        n = self.node("ShaderNodeSeparateXYZ")
        self.feed(n.inputs[0], v)
        return n.outputs[0], n.outputs[1], n.outputs[2]

    def combine(self, x, y, z):
        n = self.node("ShaderNodeCombineXYZ")
        for sock, val in zip(n.inputs, (x, y, z)):
            self.feed(sock, val)
        return n.outputs[0]

    def texture(self, image, vector, *, interpolation: str = 'Closest', extension: str = 'REPEAT', label: str = ""):
        n = self.node("ShaderNodeTexImage", label=label, interpolation=interpolation, extension=extension)
        n.image = image
        self.feed(n.inputs["Vector"], vector)
        return n.outputs["Color"], n.outputs["Alpha"]

    def emission(self, color, strength=1.0):
        n = self.node("ShaderNodeEmission")
        self.feed(n.inputs["Color"], color)
        self.feed(n.inputs["Strength"], strength)
        return n.outputs[0]

    def add_shader(self, a, b):
        """An Add Shader node of the shader sockets ``a`` and ``b``: its output."""
        n = self.node("ShaderNodeAddShader")
        self.tree.links.new(a, n.inputs[0])
        self.tree.links.new(b, n.inputs[1])
        return n.outputs[0]


def _same(current, value) -> bool:
    """Whether setting ``value`` on a property holding ``current`` would change nothing.

    Numbers compare as the float32 Blender stores (so a set that rounds to the held value is a
    no-op too); vectors and colours element by element; anything else (enums, flags, images) by ``==``.
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool) and isinstance(current, (int, float)):
        return bool(np.float32(value) == np.float32(current))
    if isinstance(value, (tuple, list)):
        try:
            cur = tuple(current)
        except TypeError:
            return False
        return len(cur) == len(value) and all(_same(c, v) for c, v in zip(cur, value))
    if isinstance(current, (bpy.types.ID, bpy.types.bpy_struct)) or isinstance(value, bpy.types.ID):
        return current == value
    return type(current) is type(value) and current == value


#: Socket types whose default values are float arrays (what :func:`set_default` writes in bulk).
_FLOAT_SOCKETS = frozenset(('VALUE', 'VECTOR', 'RGBA'))


def set_default(socket, value) -> None:
    """``socket.default_value = value``, through one ``foreach_set`` of its node's inputs where it can.

    A plain set makes Blender update the whole tree (O(nodes) per set, O(n²) for a group); a
    ``foreach_set`` of the node's input defaults writes the same floats without that update (the
    tree is tagged once it is built, :func:`layout`'s caller). Used where every input of the node
    holds floats (value, vector, colour sockets) and the value is read back equal; a plain set
    otherwise.
    """
    inputs = socket.node.inputs
    if socket.is_output or not all(s.type in _FLOAT_SOCKETS for s in inputs):
        socket.default_value = value
        return
    sizes = [1 if s.type == 'VALUE' else len(s.default_value) for s in inputs]
    flat = np.empty(sum(sizes), dtype=np.float32)
    inputs.foreach_get("default_value", flat)
    index = next(i for i, s in enumerate(inputs) if s == socket)
    start = sum(sizes[:index])
    flat[start:start + sizes[index]] = value
    inputs.foreach_set("default_value", flat)
    if not _same(socket.default_value, value):
        socket.default_value = value


def layout(tree, columns: int = 24) -> None:
    """Place every node of ``tree`` on a grid in creation order (``columns`` nodes per column), in one call.

    Every property set on a node costs Blender time in proportion to the nodes of its tree (the tree is
    tagged and checked per change), so a group of n nodes placed one by one costs O(n²); one
    ``foreach_set`` of all locations costs O(n). Called once a group is built
    (:func:`.groups.rebuilt_group`).
    """
    n = len(tree.nodes)
    if n:
        col, row = np.divmod(np.arange(n), columns)
        tree.nodes.foreach_set("location", np.stack([col * 220.0, -row * 170.0], axis=1).astype(np.float32).ravel())


def new_socket(tree, name: str, in_out: str, socket_type: str, default=None, min_value=None, max_value=None,
               description: str = ""):
    """Add an interface socket to a node group (Blender 4.0+ interface API)."""
    s = tree.interface.new_socket(name, in_out=in_out, socket_type=socket_type, description=description)
    if default is not None and hasattr(s, "default_value"):
        s.default_value = default
    if min_value is not None and hasattr(s, "min_value"):
        s.min_value = min_value
    if max_value is not None and hasattr(s, "max_value"):
        s.max_value = max_value
    return s

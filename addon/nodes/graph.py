"""A small graph-writing helper for shader node groups.

:class:`Graph` writes arithmetic as nodes (``g.math('MULTIPLY', a, b)``);
operands are sockets or constants, every helper returns an output socket.
:func:`new_socket` adds an interface socket to a group.
"""

from __future__ import annotations

import bpy


class Graph:
    """Writes nodes into ``tree``; every helper returns an output socket."""

    def __init__(self, tree):
        self.tree = tree
        self._count = 0

    # -- plumbing -----------------------------------------------------------

    def node(self, idname: str, label: str = "", **props):
        n = self.tree.nodes.new(idname)
        col, row = divmod(self._count, 24)
        n.location = (col * 220.0, -row * 170.0)
        self._count += 1
        if label:
            n.label = label
            n.name = label
        for key, value in props.items():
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
            socket.default_value = value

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

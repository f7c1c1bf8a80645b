"""Shared pieces of the node-group builders: a small graph-writing helper, idempotent groups.

:class:`Graph` writes arithmetic as nodes (``g.math('MULTIPLY', a, b)``);
operands are sockets or constants. :func:`rebuilt_group` gives a node group
of a name emptied for a rebuild (one group per name, never ``.001``
duplicates) and removes a group that fails to build, so a failure leaves no
half-built tree.
"""

from __future__ import annotations

import contextlib
import math

import bpy

classes = ()

#: Custom property on node groups and materials that names the builder.
BUILDER_KEY = "loomlight_builder"


def has_light_nodes() -> bool:
    """True where EEVEE's per-light shader nodes exist (Blender 5.x)."""
    return all(hasattr(bpy.types, t) for t in
               ("ShaderNodeLightEvaluation", "ShaderNodeLightInfo", "ShaderNodeLightAccumulation"))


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


#: Key inputs for local key lights (spot cone, area emission cosine), made by :func:`light_sockets` and
#: added by :func:`key_light_terms` to groups that build their own interface: (name, type, default, description).
KEY_LOCAL_SOCKETS = (
    ("Key Spot Cos", 'NodeSocketFloat', -2.0, "Spot key light: cos(spot size / 2) (-2: no cone)"),
    ("Key Spot Smooth", 'NodeSocketFloat', 0.0, "Spot key light: (1 - cos(spot size / 2)) x blend"),
    ("Key Emitter Cosine", 'NodeSocketFloat', 0.0, "1: an area key light (emits with the cosine to its axis)"),
)


def key_light_terms(g: "Graph", gi, geo):
    """Direction toward the key light and its irradiance colour on a surface facing it (no receiver cosine).

    Blender's conventions as Cycles renders them (measured, ``docs/blender-light-units.md``): a sun
    of strength S gives E = S; a point or spot light of power P gives E = P / (4π d²), inside a spot's
    cone ``smoothstep((cos θ − cos(size/2)) / ((1 − cos(size/2)) · blend))``; a small area light
    E = P · cos θ_e / (π d²) (θ_e from its axis). The materials' drivers put colour × power × the
    per-watt constant (1/(4π), 1/π, 1 for a sun) into Key Color, so the nodes apply only the
    geometry: 1/d², the cone, the emission cosine (``cloth_model.local_light`` is the CPU twin).
    """
    tree = g.tree
    for name, stype, default, desc in KEY_LOCAL_SOCKETS:
        if name not in gi.outputs:
            new_socket(tree, name, 'INPUT', stype, default, description=desc)
    is_sun = gi.outputs["Key Is Sun"]
    axis = g.normalize(gi.outputs["Key Direction"])
    to_pt = g.vmath('SUBTRACT', gi.outputs["Key Position"], geo.outputs["Position"])
    l_pt = g.normalize(to_pt)
    l_key = g.normalize(g.vadd(l_pt, g.scale(g.vmath('SUBTRACT', axis, l_pt), is_sun)))
    d2 = g.maximum(g.dot(to_pt, to_pt), 1e-8)
    # Spot lights and area lights emit along their −Z axis: cos θ_e = (−l_pt)·(−Z) = l_pt·Z.
    cos_e = g.dot(l_pt, axis)
    t = g.math('DIVIDE', g.sub(cos_e, gi.outputs["Key Spot Cos"]),
               g.maximum(gi.outputs["Key Spot Smooth"], 1e-6), clamp=True)
    cone = g.mul(g.mul(t, t), g.math('MULTIPLY_ADD', t, -2.0, 3.0))  # smoothstep
    emit = g.mix(1.0, g.maximum(cos_e, 0.0), gi.outputs["Key Emitter Cosine"])
    fall = g.mix(g.div(g.mul(cone, emit), d2), 1.0, is_sun)
    return l_key, g.scale(gi.outputs["Key Color"], fall)


def tangent_frame(g: "Graph"):
    """The UV map's tangent frame per pixel: (geometry node, T, B, N) with T orthonormalized against N."""
    geo = g.node("ShaderNodeNewGeometry")
    tan = g.node("ShaderNodeTangent", direction_type='UV_MAP')
    tan.uv_map = ""
    N = geo.outputs["Normal"]
    t0 = tan.outputs["Tangent"]
    T = g.normalize(g.vmath('SUBTRACT', t0, g.scale(N, g.dot(N, t0))))
    B = g.vmath('CROSS_PRODUCT', N, T)
    return geo, T, B, N


def to_tangent(g: "Graph", d, T, B, N):
    """Components (x, y, z) of the world vector ``d`` in the frame (T, B, N): three float sockets."""
    return g.dot(d, T), g.dot(d, B), g.dot(d, N)


def tile_coordinate(g: "Graph", gi):
    """``fract(UV · Tiling)`` with z = 0, from the group inputs UV and Tiling."""
    t = g.vmath('FRACTION', g.scale(gi.outputs["UV"], gi.outputs["Tiling"]))
    return g.vmul(t, (1.0, 1.0, 0.0))


def per_light_terms(g: "Graph", normal):
    """Inside EEVEE's per-light evaluation: (direction toward the light, irradiance colour without the cosine).

    Light Evaluation gives the direction; a second one, evaluated with the
    light's own direction as normal, gives the falloff alone (EEVEE's Factor
    softens the cosine at grazing angles, so callers compute the cosine
    themselves); Light Info colour and power (a sun of strength S has
    Power = S/π, a point light of P W Power = P/(4π²) with falloff 1/d², so
    E = π · Power · Color · falloff is S, resp. P/(4π d²), as in Cycles:
    ``docs/blender-light-units.md``); Shadow Raycast the scene's shadows.
    """
    le = g.node("ShaderNodeLightEvaluation", label="Light Evaluation")
    g.feed(le.inputs["Normal"], normal)
    le2 = g.node("ShaderNodeLightEvaluation", label="Light Falloff")
    g.feed(le2.inputs["Normal"], le.outputs["Direction"])
    info = g.node("ShaderNodeLightInfo")
    shadow = g.node("ShaderNodeShadowRaycast")
    e_col = g.scale(g.vmul(info.outputs["Color"], shadow.outputs["Color"]), g.mul(info.outputs["Power"], math.pi))
    return le.outputs["Direction"], g.scale(e_col, le2.outputs["Factor"])


def light_accumulation(g: "Graph", radiance):
    """Light Accumulation of a per-light radiance colour (no 1/π applied): its Shader output."""
    acc = g.node("ShaderNodeLightAccumulation")
    g.feed(acc.inputs["Diffuse Light"], radiance)
    g.feed(acc.inputs["Diffuse Color"], (1.0, 1.0, 1.0, 1.0))
    return acc.outputs[0]


def add_shader(g: "Graph", a, b):
    n = g.node("ShaderNodeAddShader")
    g.tree.links.new(a, n.inputs[0])
    g.tree.links.new(b, n.inputs[1])
    return n.outputs[0]


def light_sockets(tree) -> None:
    """The Ambient and Key inputs that materials drive (world colour, the key light)."""
    new_socket(tree, "Ambient", 'INPUT', 'NodeSocketColor', (0.0, 0.0, 0.0, 1.0), description="Ambient light (world)")
    new_socket(tree, "Key Direction", 'INPUT', 'NodeSocketVector', (0.0, 0.0, 1.0), description="Toward a sun key light")
    new_socket(tree, "Key Position", 'INPUT', 'NodeSocketVector', (0.0, 0.0, 10.0), description="Position of a point key light")
    new_socket(tree, "Key Is Sun", 'INPUT', 'NodeSocketFloat', 1.0, 0.0, 1.0, "1: Key Direction, 0: Key Position")
    new_socket(tree, "Key Color", 'INPUT', 'NodeSocketColor', (1.0, 1.0, 1.0, 1.0),
               description="Key light colour × strength (sun) or × power × 1/(4π) (point, spot) or 1/π (area)")
    for name, stype, default, desc in KEY_LOCAL_SOCKETS:
        new_socket(tree, name, 'INPUT', stype, default, description=desc)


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


@contextlib.contextmanager
def rebuilt_group(name: str, builder: str):
    """A shader node group called ``name``, emptied, to fill in the ``with`` block.

    An existing group of that name is cleared and reused (materials using it
    keep working, no duplicates); a new one is created otherwise. If the
    block raises, a group created here is removed and a reused one is
    removed too (it would be half-built): nothing half-built stays.
    """
    tree = bpy.data.node_groups.get(name)
    if tree is not None and tree.bl_idname != "ShaderNodeTree":
        raise ValueError(f"a node group named {name!r} exists and is not a shader node group")
    if tree is None:
        tree = bpy.data.node_groups.new(name, "ShaderNodeTree")
    else:
        tree.nodes.clear()
        tree.interface.clear()
    try:
        yield tree
        tree[BUILDER_KEY] = builder
    except BaseException:
        bpy.data.node_groups.remove(tree)
        raise


def constant_vector(v) -> tuple:
    return tuple(float(x) for x in v)


PI = math.pi

"""Light terms of the cloth node groups: EEVEE's per-light nodes and the driven key light.

Per-light evaluation (Light Evaluation / Light Info / Light Accumulation)
exists in Blender 5.x EEVEE only; elsewhere, and in Cycles, the groups shade
one key light given by driven inputs (:func:`light_sockets`,
:func:`key_light_terms`; the drivers are in :mod:`.light_drivers`).
"""

from __future__ import annotations

import math

import bpy

from .graph import Graph, new_socket


def has_light_nodes() -> bool:
    """True where EEVEE's per-light shader nodes exist (Blender 5.x)."""
    return all(hasattr(bpy.types, t) for t in
               ("ShaderNodeLightEvaluation", "ShaderNodeLightInfo", "ShaderNodeLightAccumulation"))


#: Key inputs for local key lights (spot cone, area emission cosine), made by :func:`light_sockets` and
#: added by :func:`key_light_terms` to groups that build their own interface: (name, type, default, description).
KEY_LOCAL_SOCKETS = (
    ("Key Spot Cos", 'NodeSocketFloat', -2.0, "Spot key light: cos(spot size / 2) (-2: no cone)"),
    ("Key Spot Smooth", 'NodeSocketFloat', 0.0, "Spot key light: (1 - cos(spot size / 2)) x blend"),
    ("Key Emitter Cosine", 'NodeSocketFloat', 0.0, "1: an area key light (emits with the cosine to its axis)"),
)


def key_light_terms(g: Graph, gi, geo):
    """Direction toward the key light and its irradiance colour on a surface facing it (no receiver cosine).

    Blender's conventions as Cycles renders them (measured, ``docs/blender-light-units.md``): a sun
    of strength S gives E = S; a point or spot light of power P gives E = P / (4π d²), inside a spot's
    cone ``smoothstep((cos θ − cos(size/2)) / ((1 − cos(size/2)) · blend))``; a small area light
    E = P · cos θ_e / (π d²) (θ_e from its axis). The materials' drivers put colour × power × the
    per-watt constant (1/(4π), 1/π, 1 for a sun) into Key Color, so the nodes apply only the
    geometry: 1/d², the cone, the emission cosine (``precompute.shading.local_light`` is the CPU twin).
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


def per_light_terms(g: Graph, normal):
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


def light_accumulation(g: Graph, radiance):
    """Light Accumulation of a per-light radiance colour (no 1/π applied): its Shader output."""
    acc = g.node("ShaderNodeLightAccumulation")
    g.feed(acc.inputs["Diffuse Light"], radiance)
    g.feed(acc.inputs["Diffuse Color"], (1.0, 1.0, 1.0, 1.0))
    return acc.outputs[0]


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

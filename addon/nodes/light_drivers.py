"""Drivers that feed the key light and the world's ambient light into a cloth group node.

The Key inputs follow the key light (:func:`default_key_light`: the panel's
choice, else the strongest light that renders): its world Z axis, position,
colour × strength × its irradiance per watt (:data:`KEY_IRRADIANCE_PER_WATT`,
measured in ``docs/blender-light-units.md``) × 0 while it is hidden from
renders (``hide_render``), and a spot's cone; Ambient follows the world's
Background colour × strength. Simple driver expressions run without Python,
so no auto-run is needed.

The key-light scheme gives the cloth one light's direction and colour: no
area-light shape (an area light is a small emitter at its centre) and no
cast shadows from other objects (:data:`KEY_LIGHT_LIMITS`, shown in the
panel). :func:`key_light_problem` says when a material's key light is gone
or hidden.

A sun's Key Position is put :data:`SUN_DISTANCE` along its axis: the groups
blend the point-light falloff 1/d² with the sun's 1 by Key Is Sun, and with
the sun's own position d² → 0 next to it, so float rounding of that blend
made a dark spot on the cloth where the sun object sits.
"""

import math

#: What the key-light scheme (Cycles, Blender without per-light nodes) does not render, for the panel.
KEY_LIGHT_LIMITS = "Cycles gets one key light + world ambient: no area-light shape, no cast shadows"

#: Distance (scene units) along a sun's axis of the Key Position its driver gives (see the module notes).
SUN_DISTANCE = 1.0e6


def renders(obj) -> bool:
    """True when ``obj`` shows in renders: neither it nor a collection holding it is hidden from renders."""
    return not obj.hide_render and not any(c.hide_render for c in obj.users_collection)


def light_strength(obj) -> float:
    """How much light ``obj`` (a light object) gives a surface facing it at unit distance (colour's max × power)."""
    k = KEY_IRRADIANCE_PER_WATT.get(obj.data.type, KEY_IRRADIANCE_PER_WATT['POINT'])
    return float(obj.data.energy) * k * max(obj.data.color)


def default_key_light(scene):
    """The scene's key light: the panel's choice while it renders, else the strongest rendered light.

    None when no light of the scene renders.
    """
    key = scene.loomlight.key_light if hasattr(scene, "loomlight") else None
    if key is not None and key.type == 'LIGHT' and key.name in scene.objects and renders(key):
        return key
    lights = [o for o in scene.objects if o.type == 'LIGHT' and renders(o)]
    return max(lights, key=light_strength, default=None)


def key_light_problem(mat, scene) -> str | None:
    """Why material ``mat``'s key light does not light it (gone, hidden from renders), or None."""
    name = mat.loomlight.key_light
    if not name:
        return None
    obj = scene.objects.get(name)
    if obj is None or obj.type != 'LIGHT':
        return f"key light {name!r} is gone: ambient light only; apply the material again to pick another"
    if not renders(obj):
        return f"key light {name!r} is hidden from renders: ambient light only"
    return None


def add_driver(socket, index, expression, variables):
    """A scripted driver on ``socket.default_value[index]`` (-1: the whole value).

    ``variables`` are ``(name, id_type, id, data_path)`` single-property variables.
    """
    fc = socket.driver_add("default_value", index)
    d = fc.driver
    d.type = 'SCRIPTED'
    d.expression = expression  # simple expressions run without Python (no auto-run needed)
    for var_name, id_type, id_, path in variables:
        var = d.variables.new()
        var.name = var_name
        var.type = 'SINGLE_PROP'
        var.targets[0].id_type = id_type
        var.targets[0].id = id_
        var.targets[0].data_path = path
    return fc


#: Irradiance per watt of a Blender light at unit distance, facing it, as Cycles renders it (measured,
#: ``docs/blender-light-units.md``; sun: its strength is the irradiance). The Key Color driver multiplies
#: colour × power by it; the node group applies 1/d², the spot cone and the area light's cosine.
KEY_IRRADIANCE_PER_WATT = {'SUN': 1.0, 'POINT': 1.0 / (4.0 * math.pi), 'SPOT': 1.0 / (4.0 * math.pi),
                           'AREA': 1.0 / math.pi}


def drive_key_light(node, light) -> None:
    """Drive the Key inputs of group node ``node`` by ``light`` (a light object; None: leave the defaults)."""
    if light is None:
        return
    kind = light.data.type
    k = KEY_IRRADIANCE_PER_WATT.get(kind, KEY_IRRADIANCE_PER_WATT['POINT'])
    # RNA paths index matrix_world as [column][row]: [2] is the Z axis, [3] the translation.
    for i in range(3):
        z = ("z", 'OBJECT', light, f"matrix_world[2][{i}]")
        p = ("p", 'OBJECT', light, f"matrix_world[3][{i}]")
        add_driver(node.inputs["Key Direction"], i, "z", [z])
        if kind == 'SUN':  # far along the axis: the falloff blend stays exact (module notes)
            add_driver(node.inputs["Key Position"], i, f"p + {SUN_DISTANCE!r} * z", [p, z])
        else:
            add_driver(node.inputs["Key Position"], i, "p", [p])
        # A light hidden from renders gives nothing (h is 0 or 1).
        add_driver(node.inputs["Key Color"], i, "c * e * (1 - h)" if kind == 'SUN' else f"c * e * {k!r} * (1 - h)",
                   [("c", 'LIGHT', light.data, f"color[{i}]"), ("e", 'LIGHT', light.data, "energy"),
                    ("h", 'OBJECT', light, "hide_render")])
    node.inputs["Key Is Sun"].default_value = 1.0 if kind == 'SUN' else 0.0
    if "Key Spot Cos" in node.inputs:
        if kind == 'SPOT':
            add_driver(node.inputs["Key Spot Cos"], -1, "cos(s / 2)", [("s", 'LIGHT', light.data, "spot_size")])
            add_driver(node.inputs["Key Spot Smooth"], -1, "(1 - cos(s / 2)) * b",
                       [("s", 'LIGHT', light.data, "spot_size"), ("b", 'LIGHT', light.data, "spot_blend")])
        else:
            node.inputs["Key Spot Cos"].default_value = -2.0
            node.inputs["Key Spot Smooth"].default_value = 0.0
        node.inputs["Key Emitter Cosine"].default_value = 1.0 if kind == 'AREA' else 0.0


def drive_ambient(node, scene) -> None:
    """Drive the Ambient input of ``node`` by the world's Background colour × strength.

    A world without a Background node gives black; a textured background its
    viewport colour (the texture's average is unknown here).
    """
    world = scene.world
    bg = None
    if world is not None and world.node_tree is not None:
        bg = next((n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground"), None)
    if bg is None:
        node.inputs["Ambient"].default_value = (0.0, 0.0, 0.0, 1.0)
        return
    if bg.inputs["Color"].is_linked:
        # A texture: its average is unknown here; use the world's viewport colour.
        node.inputs["Ambient"].default_value = (*world.color, 1.0)
        return
    path = f'node_tree.nodes["{bg.name}"].inputs'
    for i in range(3):
        add_driver(node.inputs["Ambient"], i, "c * s",
                   [("c", 'WORLD', world, f"{path}[0].default_value[{i}]"), ("s", 'WORLD', world, f"{path}[1].default_value")])

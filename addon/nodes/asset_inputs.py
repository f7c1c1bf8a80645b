"""Cloth materials that work when dropped from the asset library: scene inputs read from the object.

A material ``loomlight.apply_material`` builds is fitted to one garment and
one scene: its Tiling comes from the object's UV scale, its Key inputs are
driven by the scene's key light, its Ambient by the world, a BTF's footprint
by the scene camera (:mod:`.light_drivers`, :func:`.btf_cloth.drive_footprint`).
Those drivers point at objects of the file the material was built in; in
the asset library that is the preview scene, which a garment file does not
have — and a *linked* material cannot be re-driven at all.

:func:`make_portable` (run when the library is built) therefore replaces
every driven or scale-dependent input of the cloth group nodes by an
**object attribute** (an Attribute node of type Object): the value of a
custom property of the object the material is on, mixed with the input's
library value by ``loomlight_fitted`` (0 where the property is missing).
The per-object properties are set by :func:`fit_object` (operator
``loomlight.fit_cloth_asset``, "Fit to Garment"): the object's UV scale
(the Tiling is ``uv_scale / tile_size`` inside the material, so a linked
material keeps real scale) and drivers *on the object* from the scene's
key light, world and camera — the same drivers ``apply_material`` puts on
the node inputs, written through :class:`ObjectInputs`. An object that was
not fitted renders with the library's defaults: 1 m per UV unit, the
preview's key light direction, a dim ambient.
"""

from __future__ import annotations

import bpy

from pathlib import Path

from ..data import cloth_scale
from ..data.bundles import stored
from .btf_cloth import drive_footprint
from .light_drivers import default_key_light, drive_ambient, drive_key_light

__all__ = ["FITTED", "UV_SCALE", "SCENE_INPUTS", "PORTABLE_KEY", "property_name", "make_portable", "is_portable",
           "fit_object", "ObjectInputs", "portable_materials", "rebase_bundle_path", "library_socket"]

#: Object property that switches the object attributes on (1.0) — 0 (missing): the library's values.
FITTED = "loomlight_fitted"
#: Object property: world length of one UV unit along U and V (m), (su, sv, 1).
UV_SCALE = "loomlight_uv_scale"
#: Object property :class:`ObjectInputs` gives the footprint's UV Scale driver; removed again by :func:`fit_object`.
SCRATCH = "loomlight_scratch"
#: Group inputs that follow the scene (key light, world, camera), read from object properties.
SCENE_INPUTS = ("Key Direction", "Key Position", "Key Color", "Key Is Sun", "Key Spot Cos", "Key Spot Smooth",
                "Key Emitter Cosine", "Ambient", "Pixel Size", "Pixel Angle")
#: Material custom property marking a portable (library) material; its value is the format version.
PORTABLE_KEY = "loomlight_portable"
_LABEL = "Loomlight object input"


def property_name(input_name: str) -> str:
    """The object property an input reads: ``"Key Direction"`` → ``"loomlight_key_direction"``."""
    return "loomlight_" + input_name.lower().replace(" ", "_")


def is_portable(mat) -> bool:
    """True for a material :func:`make_portable` prepared (a library asset, appended or linked)."""
    return mat is not None and bool(mat.get(PORTABLE_KEY))


def portable_materials(obj) -> list:
    """The portable materials on ``obj``'s slots."""
    return [s.material for s in obj.material_slots if is_portable(s.material)]


def _cloth_group_nodes(mat) -> list:
    return [n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup" and n.node_tree is not None
            and "Tiling" in n.inputs]


def _remove_input_drivers(tree, node) -> None:
    """Remove the drivers on ``node``'s input defaults (their targets are the build scene's)."""
    ad = tree.animation_data
    if ad is None:
        return
    prefix = f'nodes["{node.name}"].inputs'
    for fc in [fc for fc in ad.drivers if fc.data_path.startswith(prefix)]:
        ad.drivers.remove(fc)


def _attribute(tree, name: str, location):
    attr = tree.nodes.new("ShaderNodeAttribute")
    attr.attribute_type = 'OBJECT'
    attr.attribute_name = name
    attr.label = _LABEL
    attr.location = location
    return attr


def _math(tree, vector: bool, operation: str, location):
    node = tree.nodes.new("ShaderNodeVectorMath" if vector else "ShaderNodeMath")
    node.operation = operation
    node.label = _LABEL
    node.location = location
    return node


def _mix(tree, data_type: str, fitted, keep, library_value, attribute_socket, location):
    """``attribute · fitted + library_value · (1 − fitted)``; returns its output socket.

    Written out as a multiply-add rather than a Mix node's ``a + f (b − a)``:
    with ``fitted`` 1 the input is exactly the attribute, with 0 exactly the
    library value. ``keep`` is the ``1 − fitted`` output. The library value
    is the first input of the scaling node (:func:`library_socket`).
    """
    vector = data_type != 'FLOAT'
    x, y = location
    scaled = _math(tree, vector, 'SCALE' if vector else 'MULTIPLY', (x, y))
    scaled.inputs[0].default_value = library_value[:3] if vector else library_value
    tree.links.new(keep, scaled.inputs["Scale" if vector else 1])
    total = _math(tree, vector, 'MULTIPLY_ADD', (x + 180, y))
    tree.links.new(attribute_socket, total.inputs[0])
    tree.links.new(fitted.outputs["Fac"], total.inputs[1])  # a float into a vector input: (f, f, f)
    tree.links.new(scaled.outputs[0], total.inputs[2])
    return total.outputs[0]


def library_socket(target):
    """The socket holding the library value of a portable group input ``target`` (used where not fitted)."""
    total = target.links[0].from_node
    scaled = total.inputs[2].links[0].from_node
    return scaled.inputs[0]


def make_portable(mat) -> int:
    """Feed the scene-dependent inputs of ``mat``'s cloth group nodes from object attributes; returns how many.

    Idempotent: a portable material is left as it is. The Tiling becomes
    ``mix(Tiling, loomlight_uv_scale / tile_size, fitted)``; each input of
    :data:`SCENE_INPUTS` the group has ``mix(value, loomlight_<input>, fitted)``,
    its drivers removed; a UV Scale input (the BTF footprint) ``mix(value,
    loomlight_uv_scale, fitted)``.
    """
    if is_portable(mat) or mat.node_tree is None:
        return 0
    tree = mat.node_tree
    size = tuple(mat.loomlight.tile_size)
    count = 0
    for node in _cloth_group_nodes(mat):
        _remove_input_drivers(tree, node)
        x, y = node.location.x - 700, node.location.y
        fitted = _attribute(tree, FITTED, (x - 400, y + 200))
        keep = _math(tree, False, 'SUBTRACT', (x - 200, y + 200))
        keep.inputs[0].default_value = 1.0
        tree.links.new(fitted.outputs["Fac"], keep.inputs[1])
        uv = _attribute(tree, UV_SCALE, (x - 400, y))
        per_tile = tree.nodes.new("ShaderNodeVectorMath")
        per_tile.operation = 'DIVIDE'
        per_tile.label = _LABEL
        per_tile.location = (x - 200, y)
        tree.links.new(uv.outputs["Vector"], per_tile.inputs[0])
        per_tile.inputs[1].default_value = (max(size[0], 1e-9), max(size[1], 1e-9), 1.0)
        links = [("Tiling", 'VECTOR', per_tile.outputs["Vector"])]
        if "UV Scale" in node.inputs:
            links.append(("UV Scale", 'VECTOR', uv.outputs["Vector"]))
        for i, name in enumerate(n for n in SCENE_INPUTS if n in node.inputs):
            attr = _attribute(tree, property_name(name), (x - 400, y - 200 - 160 * i))
            kind = 'FLOAT' if node.inputs[name].type == 'VALUE' else 'VECTOR'  # colours travel as vectors
            links.append((name, kind, attr.outputs["Vector" if kind == 'VECTOR' else "Fac"]))
        for j, (name, kind, sock) in enumerate(links):
            target = node.inputs[name]
            value = target.default_value if kind == 'FLOAT' else tuple(target.default_value)
            out = _mix(tree, kind, fitted, keep.outputs[0], value, sock, (x + 200, y - 120 * j))
            tree.links.new(out, target)
            count += 1
    mat[PORTABLE_KEY] = 1
    return count


class _ObjectInput:
    """One group input stand-in: its value and drivers go to an object property (:class:`ObjectInputs`)."""

    def __init__(self, obj, name: str, value, prop: str = ""):
        self.obj, self.prop = obj, prop or property_name(name)
        self.obj[self.prop] = value

    @property
    def default_value(self):
        return self.obj[self.prop]

    @default_value.setter
    def default_value(self, value):
        self.obj[self.prop] = value

    def driver_add(self, _path: str, index: int = -1):
        """A driver on the object property (``_path`` is the socket's ``"default_value"``)."""
        return self.obj.driver_add(f'["{self.prop}"]', index)


class ObjectInputs:
    """A cloth group node's scene inputs as object properties, so :mod:`.light_drivers` can drive them.

    ``node.inputs[name]`` of the drivers' code becomes an :class:`_ObjectInput`
    holding ``obj["loomlight_<name>"]``; the drivers it adds live on the
    object (``obj.animation_data``), which is local even when the material is linked.

    Parameters
    ----------
    obj : bpy.types.Object
    defaults : dict
        Input name → the value the property starts with.
    """

    def __init__(self, obj, defaults: dict):
        self.inputs = {name: _ObjectInput(obj, name, value) for name, value in defaults.items()}
        # The footprint's UV Scale comes from UV_SCALE: what drive_footprint writes here is dropped (fit_object).
        self.inputs["UV Scale"] = _ObjectInput(obj, "UV Scale", (1.0, 1.0, 1.0), prop=SCRATCH)


def _remove_object_drivers(obj) -> None:
    ad = obj.animation_data
    if ad is None:
        return
    for fc in [fc for fc in ad.drivers if fc.data_path.startswith('["loomlight_')]:
        ad.drivers.remove(fc)


def _defaults(mat) -> dict:
    """Library values of :data:`SCENE_INPUTS` stored on ``mat``'s mix nodes (A inputs), by input name."""
    out = {}
    for node in _cloth_group_nodes(mat):
        for name in SCENE_INPUTS:
            if name not in node.inputs or not node.inputs[name].is_linked:
                continue
            value = library_socket(node.inputs[name]).default_value
            value = value if isinstance(value, float) else tuple(value)
            if name in ("Key Color", "Ambient"):
                value = (*value[:3], 1.0)
            out.setdefault(name, value)
    return out


def fit_object(obj, scene) -> list:
    """Fit ``obj``'s portable materials to it and to ``scene``; returns those materials.

    Sets the object properties the materials read (:func:`make_portable`):
    ``loomlight_uv_scale`` from the object's UV map (1 m per UV unit where it
    has none), and drivers of the key-light, ambient and footprint inputs
    by the scene's key light, world and camera. Run again after changing
    the UV map or the key light. A knit volume material also gets its Knit
    Shells modifier.
    """
    mats = portable_materials(obj)
    if not mats:
        return []
    _remove_object_drivers(obj)
    scale = cloth_scale.uv_scale(obj) or (1.0, 1.0)
    obj[UV_SCALE] = (float(scale[0]), float(scale[1]), 1.0)
    defaults = {}
    for mat in mats:
        defaults.update({k: v for k, v in _defaults(mat).items() if k not in defaults})
    proxy = ObjectInputs(obj, defaults)
    key = default_key_light(scene)
    if "Key Direction" in defaults:
        drive_key_light(proxy, key)
    if "Ambient" in defaults:
        drive_ambient(proxy, scene)
    if "Pixel Angle" in defaults and scene.camera is not None:
        drive_footprint(proxy, mats[0], scene)
    _remove_uv_scale_driver(obj)
    obj[FITTED] = 1.0
    obj.update_tag()
    for mat in mats:
        if mat.library is None:  # appended: its own settings can follow this file
            rebase_bundle_path(mat)
            mat.loomlight.key_light = key.name if key is not None else ""
    return mats


def rebase_bundle_path(mat) -> bool:
    """Point an appended material's bundle path back at the library's bundle; True when it changed.

    The library stores ``//bundles/NAME.loom``, relative to the library's
    .blend; after an append it would be read relative to the garment's
    file. Blender rebases the images' paths itself, and keeps where the
    material came from (``library_weak_reference``): the bundle path is
    resolved against that file and stored again (relative to this file
    where it is saved).
    """
    path = mat.loomlight.bundle_path
    ref = getattr(mat, "library_weak_reference", None)
    if not path.startswith("//") or ref is None or not ref.filepath:
        return False
    if bpy.data.filepath and Path(bpy.path.abspath(path)).is_dir():
        return False  # already right for this file
    source = Path(bpy.path.abspath(ref.filepath)).parent / path[2:]
    if not source.is_dir():
        return False
    mat.loomlight.bundle_path = stored(source)
    return True


def _remove_uv_scale_driver(obj) -> None:
    """The footprint's UV Scale comes from :data:`UV_SCALE`: drop the :data:`SCRATCH` property and its drivers."""
    prop = SCRATCH
    ad = obj.animation_data
    if ad is not None:
        for fc in [fc for fc in ad.drivers if fc.data_path == f'["{prop}"]']:
            ad.drivers.remove(fc)
    if prop in obj.keys():
        del obj[prop]
    bpy.context.view_layer.update()

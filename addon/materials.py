"""Materials from bundles, and the operators that put them on (and take them off) objects.

A Loomlight material holds one group node (Heightfield Cloth, BTF Cloth or
BRDF Level) and two outputs: target EEVEE (the Per-Light output where Blender has the
per-light nodes, else the Key Light output) and target CYCLES (always Key
Light: Cycles renders the per-light nodes black). The Key inputs are driven
by the key light (``Scene.loomlight.key_light``, else the first sun): its
world Z axis, position, colour × strength × its irradiance per watt
(:data:`KEY_IRRADIANCE_PER_WATT`, measured in ``docs/blender-light-units.md``),
a spot's cone; Ambient is driven by the world's
Background colour × strength. With the distance blend on, a BRDF Level
group (the bundle's BRDF table drawn as a BTF of 1×1 images, azimuths
kept) is mixed in with the distance to the camera (``addon/lod.py``).

A bundle with a ``btf`` product (a mesh tile, thesis 7.4.2) gets the BTF
Cloth material (``addon/nodes_btf.py``): blended, with transparent shadows,
so its holes show what is behind. Its distance blend goes to the bundle's
BRDF table on the BTF's own grids (``addon/lod.py``), holes included.

Rebuilding a material of the same name reuses it (objects keep it).

No ``from __future__ import annotations``: operator annotations are read by Blender.
"""

import math

import bpy

from ..precompute.core.errors import BundleError, LoomlightError
from . import bundles, lod, nodes_btf, nodes_common, nodes_heightfield

MATERIAL_PREFIX = "Loomlight"


def material_name(bundle_name: str, kind: str = 'HEIGHTFIELD') -> str:
    suffix = {"HEIGHTFIELD": "", "BRDF": " (BRDF level)", "BTF": " (BTF)"}[kind]
    return f"{MATERIAL_PREFIX} {bundle_name}{suffix}"


def default_key_light(scene):
    """The scene's key light: the panel's choice, else the first sun, else any light."""
    key = scene.loomlight.key_light if hasattr(scene, "loomlight") else None
    if key is not None and key.type == 'LIGHT':
        return key
    lights = [o for o in scene.objects if o.type == 'LIGHT']
    suns = [o for o in lights if o.data.type == 'SUN']
    return (suns or lights or [None])[0]


def _settings(scene):
    s = getattr(scene, "loomlight", None)
    if s is None:
        return dict(tiling=1.0, strength=1.0, tint=(1.0, 1.0, 1.0), use_lod=False, lod_near=5.0, lod_far=20.0)
    return dict(tiling=s.tiling, strength=s.strength, tint=tuple(s.tint), use_lod=s.use_lod,
                lod_near=s.lod_near, lod_far=s.lod_far)


def check_heightfield_bundle(b, *, need_brdf: bool = False) -> None:
    """Read every map the materials need (BundleError, one line, for a bad bundle)."""
    from ..precompute.shading import cloth_model

    cloth_model.HeightfieldCloth.from_bundle(b)
    if need_brdf:
        b.brdf  # noqa: B018 - reads and checks the table


def build_heightfield_material(b, scene, *, name=None, interpolation='Linear', key_light=None,
                               tiling=None, use_lod=None):
    """Build (or rebuild) the heightfield-cloth material of bundle ``b``; returns the material.

    Everything is read and checked first: a bad bundle raises BundleError
    before any data-block changes.
    """
    opts = _settings(scene)
    if tiling is not None:
        opts["tiling"] = tiling
    if use_lod is not None:
        opts["use_lod"] = use_lod
    check_heightfield_bundle(b, need_brdf=opts["use_lod"])
    key_light = key_light if key_light is not None else default_key_light(scene)
    images = bundles.heightfield_images(b)
    group = nodes_heightfield.build(b, images, interpolation=interpolation)
    far_group = lod.build(b) if opts["use_lod"] else None
    return _material(name or material_name(b.name), 'HEIGHTFIELD', nodes_heightfield.BUILDER, b, scene,
                     key_light, lambda mat: _fill(mat, group, far_group, scene, key_light, opts))


def _material(name, kind, builder, b, scene, key_light, fill):
    """Get or create the material ``name``, ``fill(mat)`` its tree and tag it with ``kind``.

    A material created here is removed again when ``fill`` fails, so a
    failed build leaves no half-made material behind.
    """
    mat = bpy.data.materials.get(name)
    created = mat is None
    if created:
        mat = bpy.data.materials.new(name)
    try:
        fill(mat)
    except BaseException:
        if created:
            bpy.data.materials.remove(mat)
        raise
    s = mat.loomlight
    s.kind = kind
    s.bundle_path = bundles.stored(b.path)
    s.light_mode = 'PER_LIGHT' if nodes_common.has_light_nodes() else 'KEY_LIGHT'
    s.key_light = key_light.name if key_light is not None else ""
    mat[nodes_common.BUILDER_KEY] = builder
    return mat


def material_kind(b, kind='AUTO') -> str:
    """The material a bundle gets: 'AUTO' is BTF where the bundle has a btf product, else heightfield."""
    if kind != 'AUTO':
        return kind
    return 'BTF' if "btf" in b.products else 'HEIGHTFIELD'


def build_btf_material(b, scene, *, name=None, interpolation='Linear', key_light=None, tiling=None, grid=None,
                       use_lod=None):
    """Build (or rebuild) the BTF-cloth material of bundle ``b``; returns the material.

    The BTF is read and resampled first (and, with the distance blend, the
    BRDF table): a bundle without a btf product or with a broken atlas (or
    without a brdf product when ``use_lod``) raises BundleError before any
    data-block changes. ``grid`` sets the light/view grid side (default
    ``cloth_model.btf_grid_size``); the BRDF level uses the same grids.
    """
    opts = _settings(scene)
    if tiling is not None:
        opts["tiling"] = tiling
    if use_lod is not None:
        opts["use_lod"] = use_lod
    from ..precompute.shading import cloth_model

    model = cloth_model.BTFCloth.from_bundle(b, grid)  # checks everything before data-blocks change
    far_model = lod.level_model(b, (model.grid_lights, model.grid_views)) if opts["use_lod"] else None
    key_light = key_light if key_light is not None else default_key_light(scene)
    image, model = bundles.btf_image(b, model=model)
    try:
        group = nodes_btf.build(b, image, model, interpolation=interpolation)
        far_group = lod.build(b, model=far_model) if far_model is not None else None
    except BaseException:
        if image.users == 0:
            bpy.data.images.remove(image)
        raise

    def fill(mat):
        _fill(mat, group, far_group, scene, key_light, opts)
        nodes_btf.configure_material(mat)

    return _material(name or material_name(b.name, 'BTF'), 'BTF', nodes_btf.BUILDER, b, scene, key_light, fill)


def build_brdf_material(b, scene, *, name=None, key_light=None):
    """The plain BRDF-level material of bundle ``b`` (for distant objects)."""
    b.brdf  # noqa: B018 - checks the product before anything changes
    model = lod.level_model(b, lod.current_grids(b) if b.is_mesh else None)  # mesh tile: BTF grids, holes
    key_light = key_light if key_light is not None else default_key_light(scene)
    group = lod.build(b, model=model)
    opts = dict(_settings(scene), use_lod=False)

    def fill(mat):
        _fill(mat, group, None, scene, key_light, opts)
        if b.is_mesh:
            nodes_btf.configure_material(mat)

    return _material(name or material_name(b.name, 'BRDF'), 'BRDF', lod.BUILDER, b, scene, key_light, fill)


def _fill(mat, group, far_group, scene, key_light, opts) -> None:
    if mat.node_tree is None:
        # Blender < 5.0 creates materials without a node tree until asked.
        mat.use_nodes = True
    tree = mat.node_tree
    if tree.animation_data is not None:
        for fc in list(tree.animation_data.drivers):
            tree.animation_data.drivers.remove(fc)
    tree.nodes.clear()
    nodes = [_group_node(tree, group, scene, key_light, opts, (-200, 0))]
    if far_group is not None:
        nodes.append(_group_node(tree, far_group, scene, key_light, opts, (-200, -500)))
    eevee = tree.nodes.new("ShaderNodeOutputMaterial")
    eevee.name = eevee.label = "EEVEE Output"
    eevee.target = 'EEVEE'
    eevee.location = (400, 100)
    cycles = tree.nodes.new("ShaderNodeOutputMaterial")
    cycles.name = cycles.label = "Cycles Output"
    cycles.target = 'CYCLES'
    cycles.location = (400, -150)
    per_light = "Per-Light" in nodes[0].outputs

    def out(node, which):
        return node.outputs[which if which in node.outputs else "Key Light"]

    for output, which in ((eevee, "Per-Light" if per_light else "Key Light"), (cycles, "Key Light")):
        sock = out(nodes[0], which)
        if far_group is not None:
            sock = lod.distance_blend(tree, sock, out(nodes[1], which), opts["lod_near"], opts["lod_far"])
        tree.links.new(sock, output.inputs["Surface"])
    eevee.is_active_output = True


def _group_node(tree, group, scene, key_light, opts, location):
    node = tree.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    node.location = location
    node.name = node.label = group.name
    if "UV" in node.inputs:
        uv = tree.nodes.new("ShaderNodeTexCoord")
        uv.location = (location[0] - 250, location[1])
        tree.links.new(uv.outputs["UV"], node.inputs["UV"])
    for key in ("Tiling", "Strength"):
        if key in node.inputs:
            node.inputs[key].default_value = float(opts[key.lower()])
    if "Tint" in node.inputs:
        node.inputs["Tint"].default_value = (*opts["tint"], 1.0)
    _drive_key_light(node, key_light)
    _drive_ambient(node, scene)
    return node


def _driver(socket, index, expression, variables):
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


def _drive_key_light(node, light) -> None:
    if light is None:
        return
    kind = light.data.type
    k = KEY_IRRADIANCE_PER_WATT.get(kind, KEY_IRRADIANCE_PER_WATT['POINT'])
    # RNA paths index matrix_world as [column][row]: [2] is the Z axis, [3] the translation.
    for i in range(3):
        _driver(node.inputs["Key Direction"], i, "z", [("z", 'OBJECT', light, f"matrix_world[2][{i}]")])
        _driver(node.inputs["Key Position"], i, "p", [("p", 'OBJECT', light, f"matrix_world[3][{i}]")])
        _driver(node.inputs["Key Color"], i, "c * e" if kind == 'SUN' else f"c * e * {k!r}",
                [("c", 'LIGHT', light.data, f"color[{i}]"), ("e", 'LIGHT', light.data, "energy")])
    node.inputs["Key Is Sun"].default_value = 1.0 if kind == 'SUN' else 0.0
    if "Key Spot Cos" in node.inputs:
        if kind == 'SPOT':
            _driver(node.inputs["Key Spot Cos"], -1, "cos(s / 2)", [("s", 'LIGHT', light.data, "spot_size")])
            _driver(node.inputs["Key Spot Smooth"], -1, "(1 - cos(s / 2)) * b",
                    [("s", 'LIGHT', light.data, "spot_size"), ("b", 'LIGHT', light.data, "spot_blend")])
        else:
            node.inputs["Key Spot Cos"].default_value = -2.0
            node.inputs["Key Spot Smooth"].default_value = 0.0
        node.inputs["Key Emitter Cosine"].default_value = 1.0 if kind == 'AREA' else 0.0


def _drive_ambient(node, scene) -> None:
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
        _driver(node.inputs["Ambient"], i, "c * s",
                [("c", 'WORLD', world, f"{path}[0].default_value[{i}]"), ("s", 'WORLD', world, f"{path}[1].default_value")])


def loomlight_materials(bundle_path=None) -> list:
    """Loomlight materials (optionally only those of the bundle at absolute path ``bundle_path``)."""
    out = []
    for mat in bpy.data.materials:
        s = getattr(mat, "loomlight", None)
        if s is None or s.kind == 'NONE':
            continue
        if bundle_path is not None:
            try:
                if bundles.absolute(s.bundle_path) != bundle_path:
                    continue
            except LoomlightError:
                continue
        out.append(mat)
    return out


def refresh_materials(b, scene) -> int:
    """Rebuild the materials of bundle ``b`` (after a rebake); returns how many."""
    count = 0
    for mat in loomlight_materials(b.path):
        if mat.loomlight.kind == 'HEIGHTFIELD':
            build_heightfield_material(b, scene, name=mat.name)
        elif mat.loomlight.kind == 'BRDF':
            build_brdf_material(b, scene, name=mat.name)
        elif mat.loomlight.kind == 'BTF':
            build_btf_material(b, scene, name=mat.name)
        else:
            continue
        count += 1
    return count


def purge_unused() -> None:
    """Remove Loomlight materials, groups and bundle images that nothing uses any more."""
    for mat in list(bpy.data.materials):
        if mat.users == 0 and getattr(mat, "loomlight", None) is not None and mat.loomlight.kind != 'NONE':
            bpy.data.materials.remove(mat)
    for _ in range(2):  # groups inside groups
        for tree in list(bpy.data.node_groups):
            if tree.users == 0 and tree.get(nodes_common.BUILDER_KEY):
                bpy.data.node_groups.remove(tree)
    for img in list(bpy.data.images):
        if img.users == 0 and img.get(bundles.FILE_KEY):
            bpy.data.images.remove(img)


# ---------------------------------------------------------------------------
# Operators


def _targets(context):
    return [o for o in (context.selected_objects or ()) if o.type in {'MESH', 'CURVE', 'SURFACE', 'META', 'FONT'}]


class LOOMLIGHT_OT_apply_material(bpy.types.Operator):
    """Put the loaded bundle's cloth material on the selected objects"""

    bl_idname = "loomlight.apply_material"
    bl_label = "Apply Cloth Material"
    bl_options = {'REGISTER', 'UNDO'}

    kind: bpy.props.EnumProperty(
        name="Level", default='AUTO',
        items=(('AUTO', "Cloth", "BTF cloth for a bundle with a BTF (mesh tiles), else heightfield cloth"),
               ('HEIGHTFIELD', "Heightfield Cloth", "Bump map with shadows and indirect light"),
               ('BTF', "BTF Cloth", "The tile's BTF with holes (thesis 7.4.2)"),
               ('BRDF', "BRDF Level", "The tile's BRDF, for distant objects")),
    )

    def execute(self, context):
        scene = context.scene
        objects = _targets(context)
        if not objects:
            self.report({'ERROR'}, "select the objects to put the cloth material on")
            return {'CANCELLED'}
        if not scene.loomlight.bundle_path:
            self.report({'ERROR'}, "load or bake a bundle first")
            return {'CANCELLED'}
        try:
            b = bundles.open_bundle(scene.loomlight.bundle_path)
            kind = material_kind(b, self.kind)
            if kind == 'HEIGHTFIELD':
                mat = build_heightfield_material(b, scene)
            elif kind == 'BTF':
                mat = build_btf_material(b, scene)
            else:
                mat = build_brdf_material(b, scene)
        except LoomlightError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        for obj in objects:
            slots = obj.material_slots
            if len(slots) == 0:
                obj.data.materials.append(mat)
            else:
                slots[obj.active_material_index].material = mat
        self.report({'INFO'}, f"{mat.name} on {len(objects)} object(s) ({mat.loomlight.light_mode.replace('_', ' ').lower()} mode in EEVEE)")
        return {'FINISHED'}


class LOOMLIGHT_OT_remove_material(bpy.types.Operator):
    """Take Loomlight materials off the selected objects (and delete them when nothing else uses them)"""

    bl_idname = "loomlight.remove_material"
    bl_label = "Remove Cloth Material"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        removed = 0
        for obj in _targets(context):
            mats = obj.data.materials
            for i in reversed(range(len(mats))):
                m = mats[i]
                if m is not None and m.loomlight.kind != 'NONE':
                    mats.pop(index=i)
                    removed += 1
        purge_unused()
        if not removed:
            self.report({'WARNING'}, "no Loomlight material on the selected objects")
            return {'CANCELLED'}
        self.report({'INFO'}, f"removed {removed} Loomlight material slot(s)")
        return {'FINISHED'}


classes = (LOOMLIGHT_OT_apply_material, LOOMLIGHT_OT_remove_material)

"""The "Knit Volume" node group and material: a knit volume (thesis 9.2.3, 9.3.2) on the Knit Shells layers.

The K layers of the thesis's shells (9.2.2) are drawn one of two ways,
``steps`` of :func:`build` (the panel's *Layers As*):

* **Marched** (default, steps = K): the Knit Shells modifier draws one
  surface in the middle of the volume and the material steps through the K
  layers along the view ray in the one fragment — layer j at its depth and
  at the tile coordinate where the view ray crosses that depth (the
  shift ``rise · thickness · (v_x, v_y) / v_z``, the thickness per vertex
  from the ``loomlight_thickness`` attribute), composited front to back.
  On a flat patch this is exactly what K meshes show; EEVEE shades one
  Blended surface instead of K (1.2–1.4× a Principled BSDF against
  2.6–5.4×, ``docs/benchmarks.md``). Silhouettes are those of the one surface.
* **Shells** (steps = 1): K meshes, one layer each, blended inside first.

Per step of a drawn layer (:mod:`.knit_shells`: the layer's depth, share
of the height and culling come as point attributes), in the UV map's
tangent frame, the group evaluates what ``precompute.volume.shade`` does
(its module notes are the reference; the tests render both):

* the mip level from the pixel's footprint — world size of a pixel (View
  Distance × Pixel Angle, or Ortho Pixel for an orthographic camera, both
  driven by the scene camera) over the world size of a level-0 voxel
  (UV Scale / Tiling / X) — and one of the two levels around it, the
  coarser where its weight exceeds the dither threshold of its voxel column
  (:func:`.cloth_terms.dithered_level`; ``precompute.volume.shade``: the
  mix of both on average, at half the reads);
* per level, the level table gives where the level lies in the atlas
  (``addon/data/volume_images.py``); the two z-slices around the layer's
  depth are read (Closest or Linear inside the slice, periodic) and mixed
  by hand — 2 × Q reads;
* the layer's opacity ``1 − (1 − α)^(spacing · Z)``, spacing = Density ×
  the layer's share / max(|cos θ_view|, 0.05);
* Banks shading (eq. 9.1) for each light: per-light nodes in EEVEE on
  Blender 5.x (Per-Light output), the key light elsewhere (Key Light);
  the shadow fraction from the normalised ⟨ω, d_i⟩⁴ weights of the S
  shadow directions; ambient from the world colour;
* the diffuse colour from the stitch chart where Use Chart is 1: the loop
  part T_a (Loop Colour), the legs T_b (Leg Colour), mixed by the voxel's
  loop weight — the material reads the chart image twice at the stitch
  index (``floor(UV · Tiling)``) through the "Knit Chart UV" group;
* (the level reads, the per-light shading and the chart coordinates are
  nested groups, :mod:`.knit_parts`: one tree of a thousand nodes took
  Blender 20 s to build, the nested ones take about 1 s);
* Transparent where the layer is culled (Two Pass) and, in shadow rays,
  every layer but the innermost (which casts the garment's shadow with
  Shadow Casting): the volume's self-shadowing is the shadow volume's.
"""

from __future__ import annotations

import hashlib

import bpy

from ...precompute.volume.shade import (BASE_CHANNELS, DIFFUSE_MODES, MIN_VIEW_COS, KnitMaterials, ambient_factor,
                                        quantities)
from ..data.bundles import absolute
from ..data.volume_images import chart_from_file, chart_image, volume_atlas
from .cloth_terms import dithered_level, finish_outputs, level_picker, material_outputs
from .groups import BUILDER_KEY, cloth_group, to_tangent
from .knit_parts import build_chart_group, build_level_group, build_light_group, build_step_group
from .knit_shells import CULL_ATTRIBUTE, DEPTH_ATTRIBUTE, SPACING_ATTRIBUTE, THICKNESS_ATTRIBUTE, ensure_modifier
from .light_drivers import add_driver, default_key_light, drive_ambient, drive_key_light
from .material_tags import tag_material

BUILDER = "knit_volume"
LIGHT_PREFIX = "Knit Volume Light"
LEVEL_PREFIX = "Knit Volume Level"
STEP_PREFIX = "Knit Volume Step"
GROUP_PREFIX = "Knit Volume"

_INPUTS = (
    ("Loop Colour", 'NodeSocketColor', (1.0, 1.0, 1.0, 1.0), None, None, "T_a: the chart colour of the stitch's loop"),
    ("Leg Colour", 'NodeSocketColor', (1.0, 1.0, 1.0, 1.0), None, None, "T_b: the chart colour of the legs (next row)"),
    ("Use Chart", 'NodeSocketFloat', 0.0, 0.0, 1.0, "1: diffuse colours from the chart, 0: from the materials"),
    ("UV Scale", 'NodeSocketVector', (1.0, 1.0, 1.0), 0.0, 1e9, "World length of one UV unit (driven by the material)"),
    ("Pixel Angle", 'NodeSocketFloat', 0.0, 0.0, 10.0, "Perspective camera: world size of a pixel at distance 1"),
    ("Ortho Pixel", 'NodeSocketFloat', 0.0, 0.0, 1e9, "Orthographic camera: world size of a pixel"),
    ("Is Ortho", 'NodeSocketFloat', 0.0, 0.0, 1.0, "1: the camera is orthographic"),
    ("Diffuse Power", 'NodeSocketFloat', 2.4, 0.0, 10.0, "Power of (1 - <g,w>^2): 2.4 Banks, 2 the thesis's form"),
    ("Ambient Factor", 'NodeSocketFloat', 0.0, 0.0, 10.0, "4 x the sphere average of the diffuse term"),
    ("Shadow Casting", 'NodeSocketFloat', 1.0, 0.0, 1.0, "Opacity of the innermost layer in shadow rays"),
)


def group_name(label: str) -> str:
    return f"{GROUP_PREFIX} ({label})"


def build(bundle, volume, atlas_img, table_img, *, name: str, interpolation: str = 'Closest',
          per_light: bool | None = None, steps: int = 1):
    """Build (or rebuild) the Knit Volume group of ``bundle``; returns it.

    Parameters
    ----------
    bundle : precompute.bundle.Bundle
    volume : precompute.volume.Volume
        Its level count, level-0 X, shadow directions and field layout are built into the group.
    atlas_img, table_img : bpy.types.Image
        :func:`..data.volume_images.volume_atlas`.
    interpolation : {'Closest', 'Linear'}
        Reads inside a slice. The material uses 'Closest': EEVEE samples 'Linear' images with GPU
        mipmaps, which at a distance would blend neighbouring slices and levels of the atlas (and jump
        at the tile seams, where the atlas coordinate wraps); the group mixes z-slices and mip levels
        itself. 'Linear' (bilinear inside the slice through the periodic border) suits close-ups.
    steps : int
        Layers marched inside each drawn surface (its share of the height, front to back, each
        at its own parallax-shifted tile coordinate): 1 is the thesis's shells (one layer per
        mesh), K on one surface draws the K layers in one fragment (see the module notes).
    """
    steps = int(steps)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    levels = len(volume.levels)
    q = quantities(volume)
    dirs = volume.directions
    with cloth_group(name, BUILDER, bundle, per_light=per_light, inputs=_INPUTS,
                     strength=(10.0, "Density: scales the layers' opacity (1 = as baked)"),
                     output=("Alpha", 'NodeSocketFloat')) as cg:
        tree, g, gi, geo, T, B, N = cg.tree, cg.g, cg.inputs, cg.geometry, cg.T, cg.B, cg.N
        tx, ty, _ = g.separate(cg.tile)

        def attribute(attr):
            return g.node("ShaderNodeAttribute", attribute_name=attr, attribute_type='GEOMETRY').outputs["Fac"]

        depth, share, cull = attribute(DEPTH_ATTRIBUTE), attribute(SPACING_ATTRIBUTE), attribute(CULL_ATTRIBUTE)
        # Without the Knit Shells modifier (a material dropped from the asset library before Fit to
        # Garment) the attributes read 0: the mesh itself is then the one surface, in the middle.
        shelled = g.gt(share, 0.0)
        depth = g.mix(0.5, depth, shelled)
        share = g.mix(1.0, share, shelled)
        vx, vy, vz = to_tangent(g, geo.outputs["Incoming"], T, B, N)
        v_t = g.combine(vx, vy, vz)
        spacing = g.div(g.mul(gi.outputs["Strength"], share), g.maximum(g.math('ABSOLUTE', vz), MIN_VIEW_COS))

        # Mip level by footprint (level-0 voxels per pixel).
        cam = g.node("ShaderNodeCameraData")
        pixel = g.mix(g.mul(cam.outputs["View Distance"], gi.outputs["Pixel Angle"]), gi.outputs["Ortho Pixel"],
                      gi.outputs["Is Ortho"])
        su, sv, _ = g.separate(gi.outputs["UV Scale"])
        tu, tv, _ = g.separate(gi.outputs["Tiling"])
        voxel = g.div(g.div(su, g.maximum(tu, 1e-12)), float(volume.shape[2]))
        fp = g.div(pixel, g.maximum(voxel, 1e-30))
        lam = g.math('MINIMUM', g.maximum(g.math('LOGARITHM', g.maximum(fp, 1e-30), 2.0), 0.0), float(levels - 1))
        k0 = g.math('FLOOR', lam)
        # One level read: k0 + 1 where λ − k0 exceeds the dither threshold of its voxel column (x, y).
        pick = level_picker(g, g.add(k0, 1.0), levels)
        coarse = g.combine(pick([lv.shape[2] for lv in volume.levels]), pick([lv.shape[1] for lv in volume.levels]),
                           0.0)
        k = dithered_level(g, cg.tile, k0, g.sub(lam, k0), coarse)

        level_group = build_level_group(name.replace(GROUP_PREFIX, LEVEL_PREFIX, 1), atlas_img, table_img, levels, q,
                                        interpolation)
        step_group = build_step_group(name.replace(GROUP_PREFIX, STEP_PREFIX, 1), level_group, q)
        n_shadow = q - BASE_CHANNELS // 4
        n_dirs = len(dirs)
        ambient_in = g.vmul(g.scale(gi.outputs["Ambient"], g.div(gi.outputs["Ambient Factor"], float(max(n_dirs, 1)))),
                            gi.outputs["Tint"])
        # The march: ``steps`` layers inside this surface's share of the height, front to back. The view
        # ray reaches the height ``rise`` (box heights) above the surface at the tile coordinate shifted
        # by rise · thickness · (v_x, v_y) / v_z in world units (Tiling / UV Scale tiles per unit);
        # EEVEE turns N (and B = N × T) toward the viewer on back faces, hence Side.
        side = g.sub(1.0, g.mul(geo.outputs["Backfacing"], 2.0))
        cos_v = g.maximum(vz, MIN_VIEW_COS)
        thickness = g.mix(g.mul(g.div(su, g.maximum(tu, 1e-12)), float(volume.size[2] / volume.size[0])),
                          attribute(THICKNESS_ATTRIBUTE), shelled)  # no modifier: the tile's (default_thickness)
        per_height = g.div(thickness, cos_v)
        parallax = g.combine(g.mul(g.mul(vx, per_height), g.div(tu, g.maximum(su, 1e-12))),
                             g.mul(g.mul(g.mul(vy, side), per_height), g.div(tv, g.maximum(sv, 1e-12))), 0.0)
        step_spacing = g.div(spacing, float(steps))
        steps_out, clear = [], None
        for j in range(steps):
            node = g.node("ShaderNodeGroup", label=f"step {j}")
            node.node_tree = step_group
            node.inputs["Step"].default_value = 0.5 - (j + 0.5) / steps  # front (toward the viewer) first
            for socket, value in (("Level", k), ("Depth", depth), ("Share", share), ("Side", side),
                                  ("Spacing", step_spacing), ("X", tx), ("Y", ty), ("Parallax", parallax),
                                  ("Loop Colour", gi.outputs["Loop Colour"]), ("Leg Colour", gi.outputs["Leg Colour"]),
                                  ("Use Chart", gi.outputs["Use Chart"]), ("Ambient", ambient_in)):
                g.feed(node.inputs[socket], value)
            a_j = node.outputs["Alpha"]
            weight = a_j if clear is None else g.mul(clear, a_j)  # what reaches the viewer of this step
            clear = g.sub(1.0, a_j) if clear is None else g.sub(clear, weight)
            steps_out.append((node, weight))
        alpha = g.sub(1.0, clear)
        inv = g.div(1.0, g.maximum(alpha, 1e-6))  # the radiance is premultiplied by the coverage: undo it
        ambient = None
        for node, weight in steps_out:
            part = g.scale(node.outputs["Ambient"], weight)
            ambient = part if ambient is None else g.vadd(ambient, part)
        ambient = g.scale(ambient, inv)
        tint = gi.outputs["Tint"]

        light_group = build_light_group(name.replace(GROUP_PREFIX, LIGHT_PREFIX, 1), dirs, n_shadow, steps)
        suffix = (lambda j: f" {j}") if steps > 1 else (lambda j: "")

        def feed_step(node, step, weight, suffix=""):
            """Link step ``step``'s fields and ``weight`` into light-group node ``node`` (its inputs + ``suffix``)."""
            g.feed(node.inputs["Weight" + suffix], weight)
            for socket in ("Direction", "Diffuse", "Specular", "Exponent"):
                g.feed(node.inputs[socket + suffix], step.outputs[socket])
            for kk in range(n_shadow):
                g.feed(node.inputs[f"Shadow {kk}{suffix}"], step.outputs[f"Shadow {kk}"])
                g.feed(node.inputs[f"Shadow {kk} A{suffix}"], step.outputs[f"Shadow {kk} A"])

        def radiance(l, e, label="Banks"):
            """E · Σ_j weight_j Σ w_i f_i / π · (k_d D + k_s S) · tint / coverage toward a world direction ``l``."""
            node = g.node("ShaderNodeGroup", label=label)
            node.node_tree = light_group
            for socket, value in (("Light", g.combine(*to_tangent(g, l, T, B, N))), ("Irradiance", e),
                                  ("View", v_t), ("Diffuse Power", gi.outputs["Diffuse Power"]), ("Tint", tint)):
                g.feed(node.inputs[socket], value)
            for j, (step, weight) in enumerate(steps_out):
                feed_step(node, step, weight, suffix(j))
            return g.scale(node.outputs["Radiance"], inv)

        # The Key Light output (Cycles, older Blender) sums, step by step, one single-step light group and
        # the step's ambient: Cycles' SVM has a fixed value stack, and eight steps' fields waiting for one
        # group overflow it (the shader then renders black); summed so, each step's fields are used up at once.
        key_group = (build_light_group(name.replace(GROUP_PREFIX, LIGHT_PREFIX, 1) + " Step", dirs, n_shadow, 1)
                     if steps > 1 else None)

        def key_total(l, e):
            l_t = g.combine(*to_tangent(g, l, T, B, N))
            total = None
            for j, (step, weight) in enumerate(steps_out):
                node = g.node("ShaderNodeGroup", label=f"key light, step {j}")
                node.node_tree = key_group
                for socket, value in (("Light", l_t), ("Irradiance", e), ("View", v_t),
                                      ("Diffuse Power", gi.outputs["Diffuse Power"]), ("Tint", tint)):
                    g.feed(node.inputs[socket], value)
                feed_step(node, step, weight)
                part = g.vadd(node.outputs["Radiance"], g.scale(step.outputs["Ambient"], weight))
                total = part if total is None else g.vadd(total, part)
            return g.scale(total, inv)

        # Culling (Two Pass) and shadow rays: what the layer lets through.
        backfacing = geo.outputs["Backfacing"]
        keep = g.sub(g.sub(1.0, g.mul(g.maximum(cull, 0.0), g.sub(1.0, backfacing))),
                     g.mul(g.maximum(g.mul(cull, -1.0), 0.0), backfacing))
        shadow_ray = g.node("ShaderNodeLightPath").outputs["Is Shadow Ray"]
        inner = g.math('LESS_THAN', depth, share)  # the innermost layer: depth = share / 2
        cast = g.mul(g.mul(inner, gi.outputs["Shadow Casting"]), keep)
        visible = g.mix(g.mul(alpha, keep), cast, shadow_ray)

        finish_outputs(cg, radiance, ambient, visible, key_total if steps > 1 else None)
        tree["loomlight_levels"] = levels
        tree["loomlight_steps"] = steps
    return tree


def configure_material(mat) -> None:
    """EEVEE settings of the shells: blended, faces drawn in their order (inside first), no culling."""
    if hasattr(mat, "surface_render_method"):  # EEVEE Next (4.2+)
        mat.surface_render_method = 'BLENDED'
    elif hasattr(mat, "blend_method"):
        mat.blend_method = 'BLEND'
    if hasattr(mat, "use_transparency_overlap"):
        mat.use_transparency_overlap = True
    elif hasattr(mat, "show_transparent_back"):
        mat.show_transparent_back = True
    if hasattr(mat, "use_transparent_shadow"):
        mat.use_transparent_shadow = True
    elif hasattr(mat, "shadow_method"):
        mat.shadow_method = 'HASHED'
    mat.use_backface_culling = False


# ------------------------------------------------------------------ the material

#: Labels of the material's nodes (found again on a rebuild).
GROUP_NODE, CHART_NODE, LOOP_NODE, LEGS_NODE = "Knit Volume", "Knit Chart UV", "Chart T_a (loop)", "Chart T_b (legs)"


def material_name(label: str) -> str:
    """``"Knit Volume (<bundle>)"``."""
    return f"{GROUP_PREFIX} ({label})"


def bundle_label(b) -> str:
    """The bundle's name, with a hash of its path where a Knit Volume group of that name is another bundle's."""
    tree = bpy.data.node_groups.get(group_name(b.name))
    if tree is not None and tree.get(BUILDER_KEY) == BUILDER and tree.get("loomlight_bundle") != str(b.path):
        return f"{b.name} {hashlib.sha256(str(b.path).encode()).hexdigest()[:6]}"
    return b.name


def marched_steps(mat) -> int:
    """Layers the Knit Volume material ``mat`` marches per drawn surface (1: none, or not such a material)."""
    tree = getattr(mat, "node_tree", None) if mat is not None else None
    node = tree.nodes.get(GROUP_NODE) if tree is not None else None
    group = getattr(node, "node_tree", None)
    return int(group.get("loomlight_steps", 1)) if group is not None and group.get(BUILDER_KEY) == BUILDER else 1


def march_steps(scene) -> int:
    """Layers a new material marches per drawn surface: the panel's Layers where it draws one surface, else 1."""
    knit = knit_settings(scene)
    if knit is None:
        return 1
    return int(knit.layers) if getattr(knit, "method", 'MARCH') == 'MARCH' else 1


def knit_settings(scene):
    """The scene's Knit settings (``Scene.loomlight_knit``), or None when the add-on's settings are not registered."""
    return getattr(scene, "loomlight_knit", None)


def chart_for(b, scene, materials: KnitMaterials, chart=None):
    """The chart a new material gets: ``chart``, else the panel's chart file, else the bundle's own (or None)."""
    if chart is not None:
        return chart
    knit = knit_settings(scene)
    if knit is not None and knit.chart:
        return chart_from_file(absolute(knit.chart), materials)
    return b.volume.chart


def build_volume_material(b, scene, *, name=None, key_light=None, tiling=None, use_lod=None, uv_scale=None,
                          fresh=False, chart=None, interpolation='Closest', steps=None):
    """Build (or rebuild) the Knit Volume material of bundle ``b`` (with a ``volume`` product); returns it.

    Everything is read first (BundleError / InputError, one line, before any data-block changes). A
    rebuild keeps the material's Tiling, Density, Tint and its chart image (unless ``chart`` is given).
    ``interpolation`` is that of :func:`build` (default 'Closest', see there). ``steps`` is that of
    :func:`build` (None: a rebuild keeps the material's, a new material takes the panel's, :func:`march_steps`).
    ``use_lod`` is accepted for the common builder signature; the volume has its own mip levels.
    The other parameters are those of ``nodes.materials.build_heightfield_material``.
    """
    volume = b.volume
    materials = KnitMaterials.from_bundle(b)
    label = bundle_label(b)
    name = name or material_name(label)
    mat = None if fresh else bpy.data.materials.get(name)
    mat = mat if mat is not None and mat.loomlight.kind == 'VOLUME' else None
    old = _old_settings(mat)
    new_chart = chart_for(b, scene, materials, chart) if chart is not None or old is None else None
    key_light = key_light if key_light is not None else default_key_light(scene)
    atlas_img, table_img = volume_atlas(b, volume, materials)
    if steps is None:  # a rebuild keeps the material's; a new material takes the panel's
        steps = old["steps"] if old is not None and old.get("steps") else march_steps(scene)
    group = build(b, volume, atlas_img, table_img, name=group_name(label), interpolation=interpolation,
                  steps=steps)
    group["loomlight_height_ratio"] = float(volume.size[2] / volume.size[0])
    group["loomlight_stitches"] = [int(n) for n in volume.stitches]
    chart_group = build_chart_group()
    chart_img = chart_image(b, new_chart) if new_chart is not None else (old or {}).get("chart")
    created = mat is None
    if created:
        mat = bpy.data.materials.new(name)
    try:
        _fill(mat, group, chart_group, chart_img, scene, key_light, old)
        configure_material(mat)
    except BaseException:
        if created:
            bpy.data.materials.remove(mat)
        raise
    _tag(mat, b, key_light, tiling, uv_scale, created)
    return mat


def _old_settings(mat):
    """What a rebuild keeps: the group node's Tiling, Strength, Tint and the chart image, or None."""
    if mat is None or mat.node_tree is None:
        return None
    nodes = mat.node_tree.nodes
    node = nodes.get(GROUP_NODE)
    if node is None or node.bl_idname != "ShaderNodeGroup":
        return None
    chart = nodes.get(LOOP_NODE)
    return {"steps": int(node.node_tree.get("loomlight_steps", 1)) if node.node_tree is not None else 1,
            "inputs": {k: tuple(node.inputs[k].default_value) if k != "Strength" else node.inputs[k].default_value
                       for k in ("Tiling", "Strength", "Tint") if k in node.inputs},
            "chart": chart.image if chart is not None else None}


def _fill(mat, group, chart_group, chart_img, scene, key_light, old) -> None:
    if mat.node_tree is None:
        mat.use_nodes = True  # Blender < 5.0 creates materials without a node tree until asked
    tree = mat.node_tree
    if tree.animation_data is not None:
        for fc in list(tree.animation_data.drivers):
            tree.animation_data.drivers.remove(fc)
    tree.nodes.clear()
    node = tree.nodes.new("ShaderNodeGroup")  # first: the material's cloth node (Tiling, Strength, Tint)
    node.node_tree = group
    node.name = node.label = GROUP_NODE
    node.location = (0, 0)
    uv = tree.nodes.new("ShaderNodeTexCoord")
    uv.location = (-700, 0)
    tree.links.new(uv.outputs["UV"], node.inputs["UV"])
    chart = tree.nodes.new("ShaderNodeGroup")
    chart.node_tree = chart_group
    chart.name = chart.label = CHART_NODE
    chart.location = (-500, -300)
    tree.links.new(uv.outputs["UV"], chart.inputs["UV"])
    chart.inputs["Stitches"].default_value = (*(float(n) for n in group.get("loomlight_stitches", (1, 1))), 1.0)
    for key, value in ((old or {}).get("inputs") or {}).items():
        node.inputs[key].default_value = value
        if key == "Tiling":
            chart.inputs["Tiling"].default_value = value
    for label, out, socket, y in ((LOOP_NODE, "Loop", "Loop Colour", -200), (LEGS_NODE, "Legs", "Leg Colour", -450)):
        tex = tree.nodes.new("ShaderNodeTexImage")
        tex.name = tex.label = label
        tex.interpolation = 'Closest'
        tex.extension = 'REPEAT'
        tex.image = chart_img
        tex.location = (-250, y)
        tree.links.new(chart.outputs[out], tex.inputs["Vector"])
        tree.links.new(tex.outputs["Color"], node.inputs[socket])
    set_chart(mat, chart_img)
    knit = knit_settings(scene)
    mode = knit.diffuse if knit is not None else "banks"
    node.inputs["Diffuse Power"].default_value = DIFFUSE_MODES[mode]
    node.inputs["Ambient Factor"].default_value = 4.0 * ambient_factor(mode)
    drive_key_light(node, key_light)
    drive_ambient(node, scene)
    drive_camera(node, scene)
    for i in range(2):
        add_driver(node.inputs["UV Scale"], i, "s", [("s", 'MATERIAL', mat, f"loomlight.uv_scale[{i}]")])
    eevee, cycles = material_outputs(tree)
    per_light = "Per-Light" in node.outputs
    tree.links.new(node.outputs["Per-Light" if per_light else "Key Light"], eevee.inputs["Surface"])
    tree.links.new(node.outputs["Key Light"], cycles.inputs["Surface"])
    eevee.is_active_output = True


def set_chart(mat, image) -> None:
    """Put ``image`` (one pixel per stitch; None: no chart) into the material's two chart reads."""
    nodes = mat.node_tree.nodes
    for label in (LOOP_NODE, LEGS_NODE):
        nodes[label].image = image
    size = tuple(image.size) if image is not None else (1, 1)
    nodes[CHART_NODE].inputs["Chart Size"].default_value = (float(size[0]), float(size[1]), 1.0)
    nodes[GROUP_NODE].inputs["Use Chart"].default_value = 1.0 if image is not None else 0.0


def load_chart(mat, b, path) -> None:
    """Read a chart file (InputError, one line, for a bad one) and put it into material ``mat``."""
    chart = chart_from_file(absolute(path), KnitMaterials.from_bundle(b))
    set_chart(mat, chart_image(b, chart, key=str(path)))


def drive_camera(node, scene) -> None:
    """Drive Pixel Angle, Ortho Pixel and Is Ortho by the scene camera (none: level 0 everywhere)."""
    cam = scene.camera
    if cam is None or cam.type != 'CAMERA':
        return
    res = [("x", 'SCENE', scene, "render.resolution_x"), ("y", 'SCENE', scene, "render.resolution_y"),
           ("p", 'SCENE', scene, "render.resolution_percentage")]
    add_driver(node.inputs["Pixel Angle"], -1, "2 * tan(a / 2) / (max(x, y) * p / 100)",
               [("a", 'CAMERA', cam.data, "angle"), *res])
    add_driver(node.inputs["Ortho Pixel"], -1, "s / (max(x, y) * p / 100)",
               [("s", 'CAMERA', cam.data, "ortho_scale"), *res])
    add_driver(node.inputs["Is Ortho"], -1, "t == 1", [("t", 'CAMERA', cam.data, "type")])


def _tag(mat, b, key_light, tiling, uv_scale, created) -> None:
    tag_material(mat, 'VOLUME', b, key_light, BUILDER, created=created, tiling=tiling, uv_scale=uv_scale,
                 set_tiling=True)


def default_thickness(mat) -> float:
    """The shells' thickness the tile gives: its world size along U × the volume's height / width."""
    node = mat.node_tree.nodes[GROUP_NODE]
    ratio = float(node.node_tree.get("loomlight_height_ratio", 0.1))
    tiling = max(float(node.inputs["Tiling"].default_value[0]), 1e-12)
    return float(mat.loomlight.uv_scale[0]) / tiling * ratio


def add_shells(obj, mat, scene):
    """Give ``obj`` the Knit Shells modifier for material ``mat`` (the panel's layers, thickness, group, passes)."""
    if obj.type != 'MESH':
        return None  # the shells are a mesh modifier
    knit = knit_settings(scene)
    layers = 1 if marched_steps(mat) > 1 else None  # a marching material draws one surface
    if knit is None:
        return ensure_modifier(obj, layers=layers, thickness=default_thickness(mat))
    thickness = knit.thickness if knit.thickness > 0 else default_thickness(mat)
    return ensure_modifier(obj, layers=layers or knit.layers, thickness=thickness,
                           thickness_group=knit.thickness_group, two_pass=knit.two_pass)


"""The "BTF Cloth" node group: a bundle's BTF (thesis 7.4.2) applied to a garment.

Blender's shader nodes cannot find the stored directions around a light or
view direction in a Fibonacci set, so the BTF is read from regular grids
(``precompute.shading.BTFCloth``, whose docstring is the reference; the
tests compare both): a G_l×G_l grid of light directions and a G_v×G_v grid
of view directions over the disk ``p = (d_x, d_y) / sqrt(1 + d_z)``
(equal-area, smooth at the zenith), resampled and box-filtered to
pre-filtered levels at bake time (the bundle's ``btf_grid`` product,
``precompute.shading.btf_atlas``): one half-float atlas, column = light
node (plus one column per view node holding the ambient response and the
coverage), row = view node, each cell holding every level with a
one-texel periodic gutter.

Per pixel, in the tangent frame of the UV map (Tangent node, orthonormalized
against the normal): the local light and view directions give grid
coordinates; a bilinear blend over the 4 light nodes around l × a bilinear
blend over the 4 view nodes around v reads 16 images at the tile coordinate
``fract(UV · Tiling)`` — continuous in both directions, so a slowly rotating
light or camera shows no popping. Each read is *Closest* on one of the two
pre-filtered levels of the pixel's footprint, the coarser one where its
weight exceeds the dither threshold of its texel (``Mipmap``,
``precompute.shading.dithered_levels``: the level blend on average, at half
its taps): no hardware mip level from the jumps of ``fract`` and of the
cells (what made streaks, seams and sparkle with *Linear*;
``docs/method.md``, "Sampling the BTF atlas" and "What the cloth materials
cost"). The reads live in a shared sub-group (:func:`taps_group`: one light
column, 4 view taps), the level coordinates in another
(:func:`levels_group`), so the group stays small and quick to build. The
coverage makes holes: the result is mixed with a Transparent BSDF, drawn
Dithered (:func:`configure_material`).

Outputs
-------
Per-Light (Blender 5.x only)
    Every light of the scene (Light Evaluation direction and falloff, Light
    Info colour and power, Shadow Raycast) through the BTF, into Light
    Accumulation; plus ``Ambient × A`` (the BTF's response to a uniform sky).
Key Light
    The same for the light given by the Key inputs, as an emission (Cycles,
    Blender without per-light nodes).
Alpha
    The coverage after the hole strength.
"""

from __future__ import annotations

import bpy

from ...precompute.shading import BTF_MIN_ALPHA
from .graph import Graph, new_socket
from .light_drivers import add_driver
from .cloth_terms import dithered_level, finish_outputs, footprint_levels, grid_taps_xy, level_picker
from .groups import cloth_group, rebuilt_group, to_tangent

BUILDER = "btf_cloth"
#: EEVEE render method of BTF cloth materials (see :func:`configure_material`).
RENDER_METHOD = 'DITHERED'
GROUP_PREFIX = "BTF Cloth"


def group_name(bundle_name: str) -> str:
    return f"{GROUP_PREFIX} ({bundle_name})"


#: Sampling of the atlas: level 0's texel (tests, 1×1 BRDF levels) or one of two footprint levels, dithered.
INTERPOLATIONS = ('Closest', 'Mipmap')
#: Older name of 'Mipmap' (the filtered sampling), still accepted.
LEGACY_INTERPOLATIONS = {'Linear': 'Mipmap'}

#: Inputs of the footprint (Mipmap only): name, socket type, default, min, max, description.
FOOTPRINT_INPUTS = (
    ("UV Scale", 'NodeSocketVector', (1.0, 1.0, 1.0), 0.0, 1e9,
     "World length of one UV unit along U and V (driven by the material's UV scale)"),
    ("Pixel Size", 'NodeSocketFloat', 0.0, 0.0, 1e9,
     "World length of a pixel at any distance: orthographic camera (driven by the scene camera)"),
    ("Pixel Angle", 'NodeSocketFloat', 0.0, 0.0, 1e9,
     "World length of a pixel per unit distance: perspective camera (driven by the scene camera)"),
    ("Filter Bias", 'NodeSocketFloat', 0.0, -8.0, 8.0,
     "Added to the footprint level: below 0 sharper (may alias), above 0 smoother"),
)


def build(bundle, image, model, *, name: str | None = None, interpolation: str = 'Mipmap',
          per_light: bool | None = None, builder: str = BUILDER):
    """Build (or rebuild) the group for ``bundle``, with its two shared sub-groups (:func:`taps_group`).

    Parameters
    ----------
    bundle : precompute.bundle.Bundle
        Must have the ``btf`` product.
    image : bpy.types.Image
        The prepared atlas, ``model.atlas()`` (:func:`addon.data.bundle_images.btf_image`).
    model : precompute.shading.BTFCloth or precompute.shading.AtlasLayout
        The grid model, or only its layout (grid sizes, resolution, levels).
    name : str, optional
        Group name (default :func:`group_name`).
    interpolation : {'Mipmap', 'Closest'}
        'Mipmap': the texel containing the tile coordinate on one of the two
        pre-filtered levels of the pixel's footprint (the inputs of
        :data:`FOOTPRINT_INPUTS`), dithered by their weights
        (``precompute.shading.dithered_levels``); 'Closest': level 0's texel
        (no footprint inputs). 'Linear' is the old name of 'Mipmap'.
    per_light : bool, optional
        Build the Per-Light output (default: where the nodes exist).
    builder : str
        Builder tag of the group (``addon/nodes/brdf_level.py`` builds a mesh bundle's
        BRDF level with this function, from ``BTFCloth.from_brdf``).

    Returns
    -------
    bpy.types.ShaderNodeTree
    """
    interpolation = LEGACY_INTERPOLATIONS.get(interpolation, interpolation)
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
    layout = getattr(model, "layout", model)
    height, width = layout.shape
    if image.has_data and tuple(image.size) != (width, height):  # (an image not loaded yet: its file was checked)
        raise ValueError(f"BTF atlas {image.name!r} is {tuple(image.size)}, expected {(width, height)}")
    mip = interpolation == 'Mipmap' and layout.levels > 1
    name = name or group_name(bundle.name)
    made = []
    try:
        taps = taps_group(f"{name} · taps", image, builder)
        made.append(taps)
        levels = levels_group(f"{name} · levels", layout, builder) if mip else None
        made.append(levels)
        return _build_main(bundle, name, layout, mip, taps, levels, per_light, builder)
    except BaseException:
        for tree in made:
            if tree is not None and tree.users == 0 and bpy.data.node_groups.get(tree.name) == tree:
                bpy.data.node_groups.remove(tree)
        raise


def _build_main(bundle, name, layout, mip, taps, levels, per_light, builder):
    gl, gv = layout.grid_lights, layout.grid_views
    height, width = layout.shape
    cw, ch = layout.cell
    with cloth_group(name, builder, bundle, per_light=per_light,
                     strength=(1.0, "Hole strength: 1 = the baked coverage, 0 = holes closed (opaque cloth)"),
                     inputs=FOOTPRINT_INPUTS if mip else (), output=("Alpha", 'NodeSocketFloat')) as cg:
        tree, g, gi, go, geo, T, B, N, t = cg.tree, cg.g, cg.inputs, cg.outputs, cg.geometry, cg.T, cg.B, cg.N, cg.tile
        tree["loomlight_btf_grid"] = [gl, gv]
        tree["loomlight_btf_levels"] = layout.levels if mip else 1
        vx, vy, vz = to_tangent(g, geo.outputs["Incoming"], T, B, N)
        # The atlas coordinate of the texel containing t inside cell (0, 0) on the level read.
        if mip:
            k0, w = footprint_levels(g, gi, vz, layout.resolution, layout.levels)
            lv = g.node("ShaderNodeGroup", label="Footprint level", node_tree=levels)
            g.feed(lv.inputs["Tile"], t)
            g.feed(lv.inputs["Level"], k0)
            g.feed(lv.inputs["Weight"], w)
            base = lv.outputs["Base"]
        else:
            base = _level_base(g, t, 0.0, 0.0, float(layout.resolution), width, height)

        view_taps = [(g.mul(idx, ch / height), w) for idx, w in _grid_taps(g, vx, vy, vz, gv)]

        def column(col_offset, label):
            """Σ over the 4 view taps of the cell reads in atlas column ``col_offset``: (colour, alpha)."""
            n = g.node("ShaderNodeGroup", label=label, node_tree=taps)
            g.feed(n.inputs["Column"], col_offset)
            for c, (row, w) in enumerate(view_taps):
                g.feed(n.inputs[f"Row {c}"], row)
                g.feed(n.inputs[f"Weight {c}"], w)
            g.feed(n.inputs["Base"], base)
            return n.outputs["Color"], n.outputs["Alpha"]

        # Coverage and ambient response: the extra column.
        amb, alpha = column(float(gl * gl * cw) / width, "ambient")
        st = gi.outputs["Strength"]
        alpha_s = g.math('MULTIPLY_ADD', g.sub(alpha, 1.0), st, 1.0, clamp=True)  # 1 − s(1 − α)
        tint = gi.outputs["Tint"]
        # Premultiplied colours over max(α, ε): the Mix with Transparent multiplies by α_s again.
        unpremult = g.vmath('SCALE', tint, scale=g.div(1.0, g.maximum(alpha, BTF_MIN_ALPHA)))
        ambient = g.vmul(g.vmul(gi.outputs["Ambient"], amb), unpremult)

        def btf_radiance(l, e):
            """E · max(l_z, 0) · F(l, v) · tint / max(α, ε) for a world direction ``l``."""
            lx, ly, lz = to_tangent(g, l, T, B, N)
            cos = g.maximum(lz, 0.0)
            f = None
            for a, (lidx, lw) in enumerate(_grid_taps(g, lx, ly, cos, gl, z_clamped=True)):
                col, _ = column(g.mul(lidx, cw / width), f"l{a}")
                term = g.scale(col, lw)
                f = term if f is None else g.vadd(f, term)
            return g.vmul(g.scale(g.vmul(f, e), cos), unpremult)

        finish_outputs(cg, btf_radiance, ambient, alpha_s)
    return tree


def taps_group(name: str, image, builder: str = BUILDER):
    """The shared sub-group of one light column: Σ_c Weight c · read(Column, Row c) over 4 view taps.

    Inputs Column (atlas x offset of the cell column), Row 0–3 and Weight 0–3
    (the view taps' atlas y offsets and weights), Base (the texel coordinate
    inside cell (0, 0) of the level read); outputs Color and Alpha. Every
    read is *Closest*: no hardware mip level, no filtering across cells.
    """
    with rebuilt_group(name, f"{builder}_taps") as tree:
        for sock in ("Column", *(f"Row {c}" for c in range(4)), *(f"Weight {c}" for c in range(4))):
            new_socket(tree, sock, 'INPUT', 'NodeSocketFloat')
        new_socket(tree, "Base", 'INPUT', 'NodeSocketVector')
        new_socket(tree, "Color", 'OUTPUT', 'NodeSocketColor')
        new_socket(tree, "Alpha", 'OUTPUT', 'NodeSocketFloat')
        g = Graph(tree)
        gi, go = g.node("NodeGroupInput"), g.node("NodeGroupOutput")
        col_sum = alpha_sum = None
        for c in range(4):
            offset = g.combine(gi.outputs["Column"], gi.outputs[f"Row {c}"], 0.0)
            col, alpha = g.texture(image, g.vadd(gi.outputs["Base"], offset), interpolation='Closest',
                                   extension='EXTEND', label=f"v{c}")
            w = gi.outputs[f"Weight {c}"]
            term = g.scale(col, w)
            col_sum = term if col_sum is None else g.vadd(col_sum, term)
            alpha_sum = g.mul(alpha, w) if alpha_sum is None else g.math('MULTIPLY_ADD', alpha, w, alpha_sum)
        tree.links.new(col_sum, go.inputs["Color"])
        tree.links.new(alpha_sum, go.inputs["Alpha"])
    return tree


def levels_group(name: str, layout, builder: str = BUILDER):
    """The shared sub-group that picks the footprint's level and gives the texel coordinate on it.

    Inputs Tile (the tile coordinate t), Level (k0 of
    :func:`.cloth_terms.footprint_levels`) and Weight (its w); output Base,
    ``(t · R_k + origin_k + 1) / (W, H)`` of the level k
    (:func:`.cloth_terms.dithered_level`). Each level's origin and size are
    picked from the layout by comparisons with k.
    """
    height, width = layout.shape
    with rebuilt_group(name, f"{builder}_levels") as tree:
        new_socket(tree, "Tile", 'INPUT', 'NodeSocketVector')
        new_socket(tree, "Level", 'INPUT', 'NodeSocketFloat')
        new_socket(tree, "Weight", 'INPUT', 'NodeSocketFloat')
        new_socket(tree, "Base", 'OUTPUT', 'NodeSocketVector')
        g = Graph(tree)
        gi, go = g.node("NodeGroupInput"), g.node("NodeGroupOutput")
        k0, tile = gi.outputs["Level"], gi.outputs["Tile"]

        coarse = level_picker(g, g.add(k0, 1.0), layout.levels)(layout.sizes)
        pick = level_picker(g, dithered_level(g, tile, k0, gi.outputs["Weight"], coarse), layout.levels)
        ox, oy = pick([x for x, _ in layout.origins]), pick([y for _, y in layout.origins])
        tree.links.new(_level_base(g, tile, ox, oy, pick(layout.sizes), width, height), go.inputs["Base"])
    return tree


def _level_base(g: Graph, t, ox, oy, size, width: int, height: int):
    """Atlas coordinate of the texel containing tile coordinate ``t`` on a level at (ox, oy) of R_k = ``size``.

    ``(t · R_k + origin + 1) / (W, H)`` inside cell (0, 0): the one-texel border is skipped, a cell's
    offset is added per tap. Sockets or constants for ox, oy, size.
    """
    inside = g.vadd(g.scale(t, size), g.combine(g.add(ox, 1.0), g.add(oy, 1.0), 0.0))
    return g.vmul(inside, (1.0 / width, 1.0 / height, 0.0))


def _grid_taps(g: Graph, x, y, z, size: int, *, z_clamped: bool = False):
    """Bilinear taps of a tangent-frame direction on the size×size grid: [(node index j·G + i, weight)] × 4.

    The taps of :func:`.cloth_terms.grid_taps_xy` (``precompute.shading.grid_taps``), as node indices.
    """
    return [(g.math('MULTIPLY_ADD', j, float(size), i), w)
            for i, j, w in grid_taps_xy(g, x, y, z, size, z_clamped=z_clamped)]


def configure_material(mat, scene=None) -> None:
    """Blend and shadow settings EEVEE needs for the holes, and the footprint drivers of the BTF group nodes.

    Holes are drawn with :data:`RENDER_METHOD` (see ``docs/method.md``,
    "Sampling the BTF atlas": EEVEE's Blended mode darkens lit, shadowed
    surfaces behind and in front of it); shadows pass through the holes
    (transparent shadows). The group nodes' UV Scale follows the material's
    UV scale, Pixel Size and Pixel Angle the scene camera (:func:`drive_footprint`).
    """
    if hasattr(mat, "surface_render_method"):  # EEVEE Next (4.2+)
        mat.surface_render_method = RENDER_METHOD
    elif hasattr(mat, "blend_method"):
        mat.blend_method = 'HASHED' if RENDER_METHOD == 'DITHERED' else 'BLEND'
    if hasattr(mat, "use_transparent_shadow"):
        mat.use_transparent_shadow = True
    elif hasattr(mat, "shadow_method"):
        mat.shadow_method = 'HASHED'
    if hasattr(mat, "use_backface_culling"):
        mat.use_backface_culling = False
    if mat.node_tree is None:
        return
    scene = scene if scene is not None else bpy.context.scene
    for node in mat.node_tree.nodes:
        if node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None and "Pixel Angle" in node.inputs:
            drive_footprint(node, mat, scene)


def drive_footprint(node, mat, scene) -> None:
    """Drive a Mipmap BTF group node's footprint inputs (:data:`FOOTPRINT_INPUTS`).

    UV Scale = ``mat.loomlight.uv_scale``; with the scene camera's render
    resolution ``n = max(x, y) · percentage / 100`` (the sensor fits the
    larger side): Pixel Angle = sensor width / (focal length · n) for a
    perspective camera, Pixel Size = ortho scale / n for an orthographic
    one (0 otherwise). Simple driver expressions: no auto-run needed. A
    scene without a camera leaves Pixel Size 0 and Pixel Angle 1e-3
    (about a 50 mm lens at 720 pixels).
    """
    uv = node.inputs["UV Scale"]
    if hasattr(mat, "loomlight"):
        for i in range(2):
            add_driver(uv, i, "u", [("u", 'MATERIAL', mat, f"loomlight.uv_scale[{i}]")])
    if scene.camera is None or scene.camera.type != 'CAMERA':
        node.inputs["Pixel Size"].default_value = 0.0
        node.inputs["Pixel Angle"].default_value = 1e-3
        return
    n = "(max(x, y) * p / 100)"
    res = [("x", 'SCENE', scene, "render.resolution_x"), ("y", 'SCENE', scene, "render.resolution_y"),
           ("p", 'SCENE', scene, "render.resolution_percentage"), ("t", 'SCENE', scene, "camera.data.type")]
    add_driver(node.inputs["Pixel Size"], -1, f"o / {n} if t == 1 else 0.0",
               [*res, ("o", 'SCENE', scene, "camera.data.ortho_scale")])
    add_driver(node.inputs["Pixel Angle"], -1, f"s / (f * {n}) if t == 0 else 0.0",
               [*res, ("s", 'SCENE', scene, "camera.data.sensor_width"), ("f", 'SCENE', scene, "camera.data.lens")])

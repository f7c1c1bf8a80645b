"""Levels of detail (thesis 6.1, 6.5): the BRDF-level group and the distance blend.

The BRDF level shades a distant garment with the tile's simulated BRDF —
the same light transport (shadowing, masking, scattering) as the near
level, averaged over the tile — so switching levels keeps the illumination
consistent.

Heightfield bundles
    The bundle's BRDF table (``brdf.exr``) is averaged over azimuths into an
    isotropic S×S table ``F(cos θ_l, cos θ_v)``
    (``precompute.cloth_model.brdf_lod_table``), kept as a packed float
    image and looked up bilinearly; ``cloth_model.shade_brdf_level`` is the
    CPU twin.
Mesh bundles (BTF cloth)
    The BRDF table is the tile average of the BTF (6.1), holes included
    (coverage = 1 − transparency), so it is built as a BTF of 1×1-pixel
    images (``cloth_model.BTFCloth.from_brdf``) on the *same* light and view
    grids as the BTF material and drawn by the BTF Cloth node builder
    (``addon/nodes_btf.py``) under the BRDF Level name: the same 16 taps in
    the tangent frame (azimuth-dependent, unlike the isotropic table), the
    same ambient quadrature and hole compositing, so the far level is the
    near level's tile average up to the difference between the two baked
    products. ``BTFCloth.shade`` of that model is the CPU twin.

The distance blend mixes the two levels with
``smoothstep(near, far, distance to the camera)`` (Camera Data → View
Distance), see :func:`distance_blend`.
"""

from __future__ import annotations

import math

import bpy
from . import bundles, nodes_common
from .nodes_common import Graph, new_socket

classes = ()

BUILDER = "brdf_level"
GROUP_PREFIX = "BRDF Level"


def group_name(bundle_name: str) -> str:
    return f"{GROUP_PREFIX} ({bundle_name})"


def lod_image(b):
    """The packed float image of the isotropic BRDF table (reused, refilled after a rebake)."""
    from ..precompute import cloth_model

    img = bundles.derived_image(b, "brdf.exr#lod", cloth_model.brdf_lod_table(b.brdf), name=f"{b.name}/brdf_lod")
    img["loomlight_mean_albedo"] = [float(x) for x in b.material["albedo"].reshape(-1, 3).mean(axis=0)]
    return img


def mesh_grids(b, grid=None) -> tuple:
    """(G_l, G_v) of the BTF material of mesh bundle ``b`` (the defaults of ``BTFCloth.from_btf``).

    Read from the manifest (no BTF images are loaded); a mesh bundle without
    a BTF gets the grids of its BRDF table's direction counts.
    """
    from ..precompute.cloth_model import btf_grid_size

    if grid is not None:
        return int(grid), int(grid)
    p = b.products.get("btf")
    if p is not None:
        r = int(p.get("resolution") or p["layout"]["tile_size"][0])
        return btf_grid_size(len(p["lights"]), r), btf_grid_size(len(p["views"]), r)
    t = b.brdf
    return btf_grid_size(len(t.lights), 1), btf_grid_size(len(t.views), 1)


def current_grids(b):
    """The grids of the existing BRDF-level group of mesh bundle ``b`` (those of its BTF material), else None."""
    tree = bpy.data.node_groups.get(group_name(b.name))
    grid = tree.get("loomlight_btf_grid") if tree is not None and tree.get(nodes_common.BUILDER_KEY) == BUILDER else None
    return (int(grid[0]), int(grid[1])) if grid is not None and len(grid) == 2 else None


def mesh_level_model(b, grids=None):
    """The BRDF level of mesh bundle ``b`` as ``cloth_model.BTFCloth`` (BundleError without a brdf product)."""
    from ..precompute import cloth_model

    gl, gv = grids if grids is not None else mesh_grids(b)
    sphere = bool(b.products["brdf"].get("sphere", False)) if "brdf" in b.products else False
    return cloth_model.BTFCloth.from_brdf(b.brdf, int(gl), int(gv), sphere=sphere)


def _build_mesh_level(b, name, per_light, grids, model=None):
    from . import nodes_btf

    model = model if model is not None else mesh_level_model(b, grids)
    key = f"{b.products['brdf']['files']['values']}#grid{model.grid_lights}x{model.grid_views}"
    img = bundles.derived_image(b, key, model.atlas(), name=f"{b.name}/brdf_grid{model.grid_lights}")
    try:
        # 1×1-pixel images: Closest reads the one texel wherever the tile coordinate falls.
        return nodes_btf.build(b, img, model, name=name or group_name(b.name), interpolation='Closest',
                               per_light=per_light, builder=BUILDER)
    except BaseException:
        if img.users == 0:
            bpy.data.images.remove(img)
        raise


def build(b, *, name: str | None = None, per_light: bool | None = None, grids=None, model=None):
    """Build (or rebuild) the BRDF-level group of bundle ``b`` (needs its ``brdf`` product).

    A mesh bundle gets the grid form of its BRDF (see the module docstring)
    on ``grids`` = (G_l, G_v), by default those of its BTF material
    (:func:`mesh_grids`); ``model`` is a ready :func:`mesh_level_model`.
    """
    if per_light is None:
        per_light = nodes_common.has_light_nodes()
    if b.is_mesh:
        return _build_mesh_level(b, name, per_light, grids, model)
    img = lod_image(b)
    albedo = tuple(img["loomlight_mean_albedo"])
    name = name or group_name(b.name)
    with nodes_common.rebuilt_group(name, BUILDER) as tree:
        tree["loomlight_bundle"] = str(b.path)
        new_socket(tree, "Tint", 'INPUT', 'NodeSocketColor', (1.0, 1.0, 1.0, 1.0))
        new_socket(tree, "Ambient", 'INPUT', 'NodeSocketColor', (0.0, 0.0, 0.0, 1.0))
        new_socket(tree, "Key Direction", 'INPUT', 'NodeSocketVector', (0.0, 0.0, 1.0))
        new_socket(tree, "Key Position", 'INPUT', 'NodeSocketVector', (0.0, 0.0, 10.0))
        new_socket(tree, "Key Is Sun", 'INPUT', 'NodeSocketFloat', 1.0, 0.0, 1.0)
        new_socket(tree, "Key Color", 'INPUT', 'NodeSocketColor', (1.0, 1.0, 1.0, 1.0))
        if per_light:
            new_socket(tree, "Per-Light", 'OUTPUT', 'NodeSocketShader')
        new_socket(tree, "Key Light", 'OUTPUT', 'NodeSocketShader')
        g = Graph(tree)
        gi, go = g.node("NodeGroupInput"), g.node("NodeGroupOutput")
        geo = g.node("ShaderNodeNewGeometry")
        N, v = geo.outputs["Normal"], geo.outputs["Incoming"]
        cos_v = g.maximum(g.dot(N, v), 0.0)
        ambient = g.vmul(g.vmul(gi.outputs["Ambient"], albedo), gi.outputs["Tint"])

        def radiance(l, e):
            cos_l = g.maximum(g.dot(N, l), 0.0)
            f, _ = g.texture(img, g.combine(cos_v, cos_l, 0.0), interpolation='Linear', extension='EXTEND',
                             label="BRDF table")
            return g.vmul(g.scale(g.vmul(f, e), cos_l), gi.outputs["Tint"])

        if per_light:
            le = g.node("ShaderNodeLightEvaluation", label="Light Evaluation")
            le2 = g.node("ShaderNodeLightEvaluation", label="Light Falloff")
            g.feed(le2.inputs["Normal"], le.outputs["Direction"])
            info, shadow = g.node("ShaderNodeLightInfo"), g.node("ShaderNodeShadowRaycast")
            e = g.scale(g.vmul(info.outputs["Color"], shadow.outputs["Color"]),
                        g.mul(g.mul(info.outputs["Power"], math.pi), le2.outputs["Factor"]))
            acc = g.node("ShaderNodeLightAccumulation")
            g.feed(acc.inputs["Diffuse Light"], radiance(le.outputs["Direction"], e))
            g.feed(acc.inputs["Diffuse Color"], (1.0, 1.0, 1.0, 1.0))
            add = g.node("ShaderNodeAddShader")
            tree.links.new(acc.outputs[0], add.inputs[0])
            tree.links.new(g.emission(ambient), add.inputs[1])
            tree.links.new(add.outputs[0], go.inputs["Per-Light"])
        l_key, e_key = nodes_common.key_light_terms(g, gi, geo)
        tree.links.new(g.emission(g.vadd(radiance(l_key, e_key), ambient)), go.inputs["Key Light"])
    return tree


def distance_blend(tree, near_output, far_output, near: float, far: float):
    """A Mix Shader in material ``tree``: ``near_output`` up to ``near``, ``far_output`` beyond ``far``."""
    cam = tree.nodes.new("ShaderNodeCameraData")
    rng = tree.nodes.new("ShaderNodeMapRange")
    rng.interpolation_type = 'SMOOTHSTEP'
    rng.label = "Level of Detail"
    tree.links.new(cam.outputs["View Distance"], rng.inputs["Value"])
    rng.inputs["From Min"].default_value = float(near)
    rng.inputs["From Max"].default_value = float(max(far, near + 1e-3))
    mix = tree.nodes.new("ShaderNodeMixShader")
    tree.links.new(rng.outputs["Result"], mix.inputs[0])
    tree.links.new(near_output, mix.inputs[1])
    tree.links.new(far_output, mix.inputs[2])
    return mix.outputs[0]

"""Levels of detail (thesis 6.1, 6.5): the BRDF-level group and the distance blend.

The BRDF level shades a distant garment with the tile's simulated BRDF —
the same light transport (shadowing, masking, scattering) as the near
level, averaged over the tile — so switching levels keeps the illumination
consistent. For both kinds of bundle the BRDF table (``brdf.exr``) is built
as a BTF of 1×1-pixel images (``BTFCloth.from_brdf``) and drawn
by the BTF Cloth node builder (:mod:`.btf_cloth`) under the BRDF Level
name: 16 taps on regular light × view grids in the tangent frame (the
azimuths are kept), the same ambient quadrature and hole compositing, in
both light modes. ``BTFCloth.shade`` of :func:`level_model` is the CPU twin.

Mesh bundles (BTF cloth)
    The BRDF table is the tile average of the BTF (6.1), holes included
    (coverage = 1 − transparency); it is resampled like the BTF on the
    *same* light and view grids as the BTF material, so the far level is the
    near level's tile average up to the difference between the two baked
    products.
Heightfield bundles
    The near level is no BTF, so the grid nodes are fitted (``exact=True``)
    so the taps give back the table exactly at its stored directions and
    blend smoothly between; transparency is 0 (opaque). Grids
    ``2·btf_grid_size − 1`` of the table's direction counts.

The distance blend mixes the two levels with
``smoothstep(near, far, distance to the camera)`` (Camera Data → View
Distance), see :func:`distance_blend`.
"""

from __future__ import annotations

import bpy

from ...precompute.shading import BTFCloth, btf_grid_size
from ..data.bundle_images import derived_image
from . import btf_cloth
from .groups import BUILDER_KEY
from .lights import has_light_nodes

BUILDER = "brdf_level"
GROUP_PREFIX = "BRDF Level"


def group_name(bundle_name: str) -> str:
    return f"{GROUP_PREFIX} ({bundle_name})"


def mesh_grids(b, grid=None) -> tuple:
    """(G_l, G_v) of the BTF material of mesh bundle ``b`` (the defaults of ``BTFCloth.from_btf``).

    Read from the manifest (no BTF images are loaded); a mesh bundle without
    a BTF gets the grids of its BRDF table's direction counts.
    """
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
    grid = tree.get("loomlight_btf_grid") if tree is not None and tree.get(BUILDER_KEY) == BUILDER else None
    return (int(grid[0]), int(grid[1])) if grid is not None and len(grid) == 2 else None


def level_model(b, grids=None):
    """The BRDF level of bundle ``b`` as ``precompute.shading.BTFCloth`` (BundleError without a brdf product).

    Mesh bundle: resampled on ``grids`` (default :func:`mesh_grids`);
    heightfield bundle: fitted exactly (default grids of ``from_brdf``).
    """
    table = b.brdf
    if not b.is_mesh:
        gl, gv = grids if grids is not None else (None, None)
        return BTFCloth.from_brdf(table, gl, gv, exact=True)
    gl, gv = grids if grids is not None else mesh_grids(b)
    sphere = bool(b.products["brdf"].get("sphere", False))
    return BTFCloth.from_brdf(table, int(gl), int(gv), sphere=sphere)


def _build_level(b, name, per_light, grids, model=None):
    model = model if model is not None else level_model(b, grids)
    fit = "" if b.is_mesh else "exact"
    key = f"{b.products['brdf']['files']['values']}#grid{fit}{model.grid_lights}x{model.grid_views}"
    img = derived_image(b, key, model.atlas(), name=f"{b.name}/brdf_grid{model.grid_lights}")
    try:
        # 1×1-pixel images: Closest reads the one texel wherever the tile coordinate falls.
        return btf_cloth.build(b, img, model, name=name or group_name(b.name), interpolation='Closest',
                               per_light=per_light, builder=BUILDER)
    except BaseException:
        if img.users == 0:
            bpy.data.images.remove(img)
        raise


def build(b, *, name: str | None = None, per_light: bool | None = None, grids=None, model=None):
    """Build (or rebuild) the BRDF-level group of bundle ``b`` (needs its ``brdf`` product).

    The grid form of its BRDF (see the module docstring) on ``grids`` =
    (G_l, G_v): for a mesh bundle by default those of its BTF material
    (:func:`mesh_grids`); ``model`` is a ready :func:`level_model`.
    """
    if per_light is None:
        per_light = has_light_nodes()
    return _build_level(b, name, per_light, grids, model)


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

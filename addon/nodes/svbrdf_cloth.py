"""The "SVBRDF Cloth" node group: a bundle's fitted SVBRDF (thesis chapter 8) drawn on a garment (8.5).

The group evaluates the model of ``precompute/shading/svbrdf_cloth.py``
per pixel (that module's docstring is the reference; the GPU test compares
both). Everything is read with *Closest* from one float atlas
(``precompute.shading.SVBRDFAtlas``): pages of every parameter (ρ, the
entry's tangent, binormal and normal, C_x, C_y, C_z, N per lobe) and of the
view table T(v) and the ambient response at the G×G view-grid nodes, each
page holding every fitted level as a mip chain.

Per pixel:

1. the level λ from the footprint of one tile point (the BTF cloth's
   formula and inputs: UV Scale, Pixel Size, Pixel Angle, Filter Bias,
   driven by ``btf_cloth.drive_footprint``), clamped to the fitted levels;
   of the two nearest levels k₀ and k₀ + 1 one is read and shaded, k₀ + 1
   where λ − k₀ exceeds the dither threshold of its entry
   (:func:`.cloth_terms.dithered_level`) — the blend on average at half the
   reads; no automatic mipmaps, no averaged parameters;
2. the view in the garment's tangent frame (the UV map's) gives the 4
   bilinear taps of the view grid: T(v), alpha and the ambient response of
   each level, continuous in v (per pixel, no slice popping);
3. per light: light and view into the tangent frame, then by the entry's
   frame into the point's frame; the Lafortune lobes
   ``max(0, C_x l′_x v′_x + C_y l′_y v′_y + C_z l′_z v′_z)^N`` per channel,
   ``F = T(v) · max(l′_z, 0) · (ρ + Σ lobes)``, 0 for a light or view
   below the tangent plane; the radiance ``E · F``;
4. alpha through a Transparent BSDF mix (hole strength 1 = as fitted).

The outputs are those of every cloth group with holes
(:func:`.cloth_terms.finish_outputs`): *Per-Light* (Blender 5.x EEVEE: every
light through the model into Light Accumulation, plus ``Ambient × A``),
*Key Light* (the driven key light as an emission: Cycles, older Blender) and
*Alpha* (the coverage after the hole strength).
"""

from __future__ import annotations

import bpy

from ...precompute.shading import BTF_MIN_ALPHA
from ..data.bundle_images import stamp
from ..data.svbrdf_images import svbrdf_image
from .btf_cloth import FOOTPRINT_INPUTS
from .cloth_terms import dithered_level, finish_outputs, footprint_levels, grid_taps_xy
from .graph import Graph
from .groups import cloth_group, to_tangent
from .lights import has_light_nodes

BUILDER = "svbrdf_cloth"
GROUP_PREFIX = "SVBRDF Cloth"
#: Bumped when the group's nodes change, so groups built by an older version are rebuilt.
BUILD_VERSION = 2
#: Custom property of the group: :func:`build_key` of what it was built from.
BUILD_KEY = "loomlight_svbrdf_key"


def group_name(bundle_name: str) -> str:
    return f"{GROUP_PREFIX} ({bundle_name})"


def build_for_bundle(b, label: str, grid=None):
    """Read and prepare bundle ``b``'s SVBRDF, load its atlas and (re)build the group ``group_name(label)``.

    The product is read and checked first (BundleError, one line, before any
    data-block changes); an atlas image made here is removed again if the
    group cannot be built. A group already built from this bake, atlas and
    layout by this version of the builder (:func:`build_key`) is kept as it
    is (a re-apply then costs the bundle's reading only). ``grid`` sets the view-grid side (default
    ``precompute.shading.svbrdf_cloth.view_grid``'s). Returns the group.
    """
    image, layout = svbrdf_image(b, grid)
    name = group_name(label)
    tree = bpy.data.node_groups.get(name)
    if tree is not None and tree.get(BUILD_KEY) == build_key(b, image, layout):
        return tree  # built from this bake, image and layout already: nothing to change
    try:
        return build(b, image, layout, name=name)
    except BaseException:
        if image.users == 0:
            bpy.data.images.remove(image)
        raise


def build_key(b, image, layout) -> str:
    """What a group is built from: the bake (bundle stamp), atlas image, layout, light mode, builder version."""
    return f"{BUILD_VERSION}|{stamp(b.path)}|{image.name}|{layout}|{has_light_nodes()}"


def build(bundle, image, layout, *, name: str | None = None, per_light: bool | None = None):
    """Build (or rebuild) the group for ``bundle``.

    Parameters
    ----------
    bundle : precompute.bundle.Bundle
        Must have the ``svbrdf`` product.
    image : bpy.types.Image
        The atlas, ``SVBRDFCloth.atlas()`` (:func:`addon.data.svbrdf_images.svbrdf_image`).
    layout : precompute.shading.SVBRDFAtlas or precompute.shading.SVBRDFCloth
        The atlas layout (or a prepared SVBRDF, its ``layout``): resolution, levels, lobes, view grid.
    name : str, optional
        Group name (default :func:`group_name`).
    per_light : bool, optional
        Build the Per-Light output (default: where the nodes exist).

    Returns
    -------
    bpy.types.ShaderNodeTree
    """
    lay = getattr(layout, "layout", layout)
    width, height = lay.size
    if tuple(image.size) != (width, height):
        raise ValueError(f"SVBRDF atlas {image.name!r} is {tuple(image.size)}, expected {(width, height)}")
    n_levels = lay.n_levels
    with cloth_group(name or group_name(bundle.name), BUILDER, bundle, per_light=per_light,
                     strength=(1.0, "Hole strength: 1 = the fitted coverage, 0 = holes closed (opaque cloth)"),
                     inputs=FOOTPRINT_INPUTS if n_levels > 1 else (), output=("Alpha", 'NodeSocketFloat')) as cg:
        tree, g, gi, geo, T, B, N, t = cg.tree, cg.g, cg.inputs, cg.geometry, cg.T, cg.B, cg.N, cg.tile
        tree["loomlight_svbrdf"] = [lay.resolution, lay.grid_views, n_levels, lay.n_lobes]
        vx, vy, vz = to_tangent(g, geo.outputs["Incoming"], T, B, N)
        if n_levels > 1:  # one level of the footprint's pair, dithered by its weight
            k0, w = footprint_levels(g, gi, vz, lay.resolution, n_levels)
            coarse = g.mul(g.math('POWER', 2.0, g.math('MULTIPLY_ADD', k0, -1.0, -1.0)), float(lay.resolution))
            k = dithered_level(g, t, k0, w, coarse)
        else:
            k = 0.0
        page = (lay.resolution / width, 2.0 * lay.resolution / height)
        base = _level_base(g, t, k, lay.resolution, width, height)

        def read(offset, label):
            return g.texture(image, g.vadd(base, offset), interpolation='Closest', extension='EXTEND', label=label)

        v_t = g.combine(vx, vy, vz)
        # The 4 view taps: T at page (i, j), the ambient response at (i, G + j).
        tab = alpha = amb = None
        pages = {}  # grid index socket → its page offset (two taps share each column and each row)

        def page_offset(index, size):
            key = (index.as_pointer(), size)
            if key not in pages:
                pages[key] = g.mul(index, size)
            return pages[key]

        for c, (ix, iy, tw) in enumerate(grid_taps_xy(g, vx, vy, vz, lay.grid_views)):
            off = g.combine(page_offset(ix, page[0]), page_offset(iy, page[1]), 0.0)
            col, a = read(off, f"T v{c}")
            acol, _ = read(g.vadd(off, (0.0, lay.grid_views * page[1], 0.0)), f"ambient v{c}")
            tab = g.scale(col, tw) if tab is None else g.vadd(tab, g.scale(col, tw))
            amb = g.scale(acol, tw) if amb is None else g.vadd(amb, g.scale(acol, tw))
            alpha = g.mul(a, tw) if alpha is None else g.math('MULTIPLY_ADD', a, tw, alpha)
        params = {}
        for pname in lay.pages:
            col_row = lay.page_of(pname)
            params[pname], _ = read((col_row[0] * page[0], col_row[1] * page[1], 0.0), pname)
        frame = (params["tangent"], params["binormal"], params["normal"])
        level = {"params": params, "frame": frame, "table": g.vmath('MAXIMUM', tab, (0.0, 0.0, 0.0)),
                 "view": tuple(g.dot(axis, v_t) for axis in frame)}
        alpha = g.math('MAXIMUM', alpha, 0.0, clamp=True)
        above_v = g.gt(vz, 0.0)
        st = gi.outputs["Strength"]
        alpha_s = g.math('MULTIPLY_ADD', g.sub(alpha, 1.0), st, 1.0, clamp=True)  # 1 − s(1 − α)
        # Premultiplied colours over max(α, ε): the Mix with Transparent multiplies by α_s again.
        unpremult = g.vmath('SCALE', gi.outputs["Tint"], scale=g.div(above_v, g.maximum(alpha, BTF_MIN_ALPHA)))
        ambient = g.vmul(g.vmul(gi.outputs["Ambient"], g.vmath('MAXIMUM', amb, (0.0, 0.0, 0.0))), unpremult)

        def radiance(l, e):
            """E · F(l, v) · tint / max(α, ε) for a world direction ``l`` (0 below the tangent plane)."""
            lx, ly, lz = to_tangent(g, l, T, B, N)
            f = _lafortune(g, level, g.combine(lx, ly, lz), lay.n_lobes)
            return g.vmul(g.scale(g.vmul(f, e), g.gt(lz, 0.0)), unpremult)

        finish_outputs(cg, radiance, ambient, alpha_s)
        tree[BUILD_KEY] = build_key(bundle, image, lay) if per_light is None else ""
    return tree


def _level_base(g: Graph, t, k, resolution: int, width: int, height: int):
    """Atlas coordinate of the entry of level ``k`` holding ``t``, inside page (0, 0) (``SVBRDFAtlas.texel``).

    R_k = R · 2^−k; x = (⌊t_x R_k⌋ + ½) / W, y = (⌊t_y R_k⌋ + ½ + 2R − 2R_k) / H.
    """
    rk = float(resolution >> int(k)) if isinstance(k, (int, float)) else g.mul(g.math('POWER', 2.0, g.mul(k, -1.0)),
                                                                               float(resolution))
    tx, ty, _ = g.separate(t)
    x = g.math('MULTIPLY_ADD', g.math('FLOOR', g.mul(tx, rk)), 1.0 / width, 0.5 / width)
    y0 = g.math('MULTIPLY_ADD', rk, -2.0, 2.0 * resolution + 0.5)
    y = g.div(g.add(g.math('FLOOR', g.mul(ty, rk)), y0), float(height))
    return g.combine(x, y, 0.0)


def _lafortune(g: Graph, lv: dict, l_t, n_lobes: int):
    """``T(v) · max(l′_z, 0) · (ρ + Σ max(0, C·(l′⊙v′))^N)`` of one level (a colour socket)."""
    (lpx, lpy, lpz) = (g.dot(axis, l_t) for axis in lv["frame"])
    vpx, vpy, vpz = lv["view"]
    ax, ay, az = g.mul(lpx, vpx), g.mul(lpy, vpy), g.mul(lpz, vpz)
    p = lv["params"]
    total = p["rho"]
    for i in range(n_lobes):
        base = g.vadd(g.vadd(g.scale(p[f"lobe{i}.C_x"], ax), g.scale(p[f"lobe{i}.C_y"], ay)),
                      g.scale(p[f"lobe{i}.C_z"], az))
        lobe = g.vmath('POWER', g.vmath('MAXIMUM', base, (0.0, 0.0, 0.0)), p[f"lobe{i}.N"])
        total = g.vadd(total, lobe)
    return g.scale(g.vmul(lv["table"], total), g.maximum(lpz, 0.0))

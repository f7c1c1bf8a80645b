"""The "BTF Cloth" node group: a bundle's BTF (thesis 7.4.2) applied to a garment.

Blender's shader nodes cannot find the stored directions around a light or
view direction in a Fibonacci set, so the BTF is re-packed at build time
(``precompute.shading.BTFCloth``, whose docstring is the reference; the
GPU test compares both): resampled onto a regular G_l×G_l grid of light
directions and a G_v×G_v grid of view directions over the disk
``p = (d_x, d_y) / sqrt(1 + d_z)`` (equal-area, smooth at the zenith), every
image padded by a one-texel periodic border, in one float atlas: column =
light node (plus one column per view node holding the ambient response and
the coverage), row = view node.

Per pixel, in the tangent frame of the UV map (Tangent node, orthonormalized
against the normal): the local light and view directions give grid
coordinates; a bilinear blend over the 4 light nodes around l × a bilinear
blend over the 4 view nodes around v reads 16 images at the tile coordinate
``fract(UV · Tiling)`` — continuous in both directions, so a slowly rotating
light or camera shows no popping. The coverage (4 reads) makes holes: the
result is mixed with a Transparent BSDF.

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

from ...precompute.shading import BTF_MIN_ALPHA
from .graph import Graph
from .groups import cloth_group, to_tangent
from .lights import key_light_terms, light_accumulation, per_light_terms

BUILDER = "btf_cloth"
GROUP_PREFIX = "BTF Cloth"


def group_name(bundle_name: str) -> str:
    return f"{GROUP_PREFIX} ({bundle_name})"


def build(bundle, image, model, *, name: str | None = None, interpolation: str = 'Linear',
          per_light: bool | None = None, builder: str = BUILDER):
    """Build (or rebuild) the group for ``bundle``.

    Parameters
    ----------
    bundle : precompute.bundle.Bundle
        Must have the ``btf`` product.
    image : bpy.types.Image
        The re-packed atlas, ``model.atlas()`` (:func:`addon.data.bundle_images.btf_image`).
    model : precompute.shading.BTFCloth
        The resampled BTF (grid sizes and resolution are read from it).
    name : str, optional
        Group name (default :func:`group_name`).
    interpolation : {'Linear', 'Closest'}
        Sampling inside each image (Linear wraps periodically through the border).
    per_light : bool, optional
        Build the Per-Light output (default: where the nodes exist).
    builder : str
        Builder tag of the group (``addon/nodes/brdf_level.py`` builds a mesh bundle's
        BRDF level with this function, from ``BTFCloth.from_brdf``).

    Returns
    -------
    bpy.types.ShaderNodeTree
    """
    gl, gv, r = int(model.grid_lights), int(model.grid_views), int(model.resolution)
    p = r + 2
    width, height = (gl * gl + 1) * p, gv * gv * p
    if tuple(image.size) != (width, height):
        raise ValueError(f"BTF atlas {image.name!r} is {tuple(image.size)}, expected {(width, height)}")
    with cloth_group(name or group_name(bundle.name), builder, bundle, per_light=per_light,
                     strength=(1.0, "Hole strength: 1 = the baked coverage, 0 = holes closed (opaque cloth)"),
                     output=("Alpha", 'NodeSocketFloat')) as cg:
        tree, g, gi, go, geo, T, B, N, t = cg.tree, cg.g, cg.inputs, cg.outputs, cg.geometry, cg.T, cg.B, cg.N, cg.tile
        tree["loomlight_btf_grid"] = [gl, gv]
        tx, ty, _ = g.separate(t)
        # Offset inside a tile: one border texel + t·R, in atlas units.
        tx = g.math('MULTIPLY_ADD', tx, r / width, 1.0 / width)
        ty = g.math('MULTIPLY_ADD', ty, r / height, 1.0 / height)

        def read(col_offset, row_offset, label):
            uv = g.combine(g.add(tx, col_offset), g.add(ty, row_offset), 0.0)
            return g.texture(image, uv, interpolation=interpolation, extension='EXTEND', label=label)

        vx, vy, vz = to_tangent(g, geo.outputs["Incoming"], T, B, N)
        view_taps = [(g.mul(idx, p / height), w) for idx, w in _grid_taps(g, vx, vy, vz, gv)]

        # Coverage and ambient response: the extra column, 4 view reads.
        amb_col = float(gl * gl * p) / width
        amb = alpha = None
        for k, (row, w) in enumerate(view_taps):
            col, a = read(amb_col, row, f"ambient v{k}")
            amb = g.scale(col, w) if amb is None else g.vadd(amb, g.scale(col, w))
            alpha = g.mul(a, w) if alpha is None else g.math('MULTIPLY_ADD', a, w, alpha)
        st = gi.outputs["Strength"]
        alpha_s = g.math('MULTIPLY_ADD', g.sub(alpha, 1.0), st, 1.0, clamp=True)  # 1 − s(1 − α)
        tint = gi.outputs["Tint"]
        # Premultiplied colours over max(α, ε): the Mix with Transparent multiplies by α_s again.
        unpremult = g.vmath('SCALE', tint, scale=g.div(1.0, g.maximum(alpha, BTF_MIN_ALPHA)))
        ambient = g.vmul(g.vmul(gi.outputs["Ambient"], amb), unpremult)

        def btf_radiance(l, e, label):
            """E · max(l_z, 0) · F(l, v) · tint / max(α, ε) for a world direction ``l``."""
            lx, ly, lz = to_tangent(g, l, T, B, N)
            f = None
            for a, (lidx, lw) in enumerate(_grid_taps(g, lx, ly, lz, gl)):
                col_off = g.math('MULTIPLY_ADD', lidx, p / width, 0.0)
                inner = None
                for c, (row, vw) in enumerate(view_taps):
                    col, _ = read(col_off, row, f"{label} l{a} v{c}")
                    term = g.scale(col, vw)
                    inner = term if inner is None else g.vadd(inner, term)
                term = g.scale(inner, lw)
                f = term if f is None else g.vadd(f, term)
            cos = g.maximum(lz, 0.0)
            return g.vmul(g.scale(g.vmul(f, e), cos), unpremult)

        def with_holes(shader):
            transparent = g.node("ShaderNodeBsdfTransparent")
            mix = g.node("ShaderNodeMixShader")
            g.feed(mix.inputs["Fac"], alpha_s)
            tree.links.new(transparent.outputs[0], mix.inputs[1])
            tree.links.new(shader, mix.inputs[2])
            return mix.outputs[0]

        if cg.per_light:
            l, e_l = per_light_terms(g, N)
            acc = light_accumulation(g, btf_radiance(l, e_l, "per-light"))
            tree.links.new(with_holes(g.add_shader(acc, g.emission(ambient))), go.inputs["Per-Light"])

        l_key, e_key = key_light_terms(g, gi, geo)
        key = g.emission(g.vadd(btf_radiance(l_key, e_key, "key"), ambient))
        tree.links.new(with_holes(key), go.inputs["Key Light"])
        tree.links.new(alpha_s, go.inputs["Alpha"])
    return tree


def _grid_taps(g: Graph, x, y, z, size: int):
    """Bilinear taps of a tangent-frame direction on the size×size grid: [(node index, weight)] × 4.

    Same as ``precompute.shading.grid_taps``: p = (x, y)/sqrt(1 + max(z, 0)),
    c = (p + 1)/2·(G − 1), i0 = clamp(floor(c), 0, G − 2), f = c − i0.
    """
    s = g.div(1.0, g.math('SQRT', g.add(g.maximum(z, 0.0), 1.0)))
    half = 0.5 * (size - 1)
    out = []
    for comp in (x, y):
        c = g.math('MULTIPLY_ADD', g.mul(comp, s), half, half)
        i0 = g.math('MINIMUM', g.maximum(g.math('FLOOR', c), 0.0), float(size - 2))
        out.append((i0, g.sub(c, i0)))
    (ix, fx), (iy, fy) = out
    base = g.math('MULTIPLY_ADD', iy, float(size), ix)
    gx, gy = g.sub(1.0, fx), g.sub(1.0, fy)
    return [(base, g.mul(gx, gy)), (g.add(base, 1.0), g.mul(fx, gy)),
            (g.add(base, float(size)), g.mul(gx, fy)), (g.add(base, float(size + 1)), g.mul(fx, fy))]


def configure_material(mat) -> None:
    """Blend and shadow settings EEVEE needs for the holes (exact blending, light through the holes)."""
    if hasattr(mat, "surface_render_method"):  # EEVEE Next (4.2+)
        mat.surface_render_method = 'BLENDED'
    elif hasattr(mat, "blend_method"):
        mat.blend_method = 'BLEND'
    if hasattr(mat, "use_transparent_shadow"):
        mat.use_transparent_shadow = True
    elif hasattr(mat, "shadow_method"):
        mat.shadow_method = 'HASHED'
    if hasattr(mat, "use_backface_culling"):
        mat.use_backface_culling = False

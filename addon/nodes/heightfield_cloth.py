"""The "Heightfield Cloth" node group: chapter 6 bundle data as a bump map with shadows and indirect light.

The group evaluates the model of ``precompute/shading/heightfield_cloth.py`` per pixel
(that module's docstring is the reference; the GPU test compares both):
bump normal from ``normals.exr`` in the UV map's tangent frame, the tile's
micro BRDF (``material.exr``, ``material_lobe.exr``), the ellipse shadow
test of eqs. 6.1–6.3 (``ellipse_*.exr``) with the light projected into the
tangent plane, times the horizon factor (0 for a light at or below the
tangent plane, rising over ``precompute.shading.HORIZON_WIDTH`` in l_z), and
indirect light interpolated between the scatter regions
(``scatter_regions.exr``) with normalized cosine-power weights, per unit
macro irradiance and scaled by ``max(l_z, 0)`` (0 below the horizon).

Outputs
-------
Per-Light (Blender 5.x only)
    Every light of the scene through the model: Light Evaluation gives the
    direction and the falloff, Light Info colour and power (a sun of
    strength S has Power = S/π), Shadow Raycast the scene's shadows; the
    per-light radiance goes into Light Accumulation (EEVEE only).
Key Light
    The same model for one light given by the Key inputs (direction or
    position, colour × power × irradiance per watt, spot cone, area
    cosine: ``key_light_terms``), as an emission: the fallback
    for Blender without the per-light nodes and for Cycles.
Both add ``Ambient × albedo`` (ambient light from the world).
"""

from __future__ import annotations

import math

from ...precompute.shading import HORIZON_WIDTH
from .graph import Graph
from .groups import cloth_group, to_tangent
from .lights import key_light_terms, light_accumulation, per_light_terms

BUILDER = "heightfield_cloth"
GROUP_PREFIX = "Heightfield Cloth"
DEFAULT_SOFTNESS = 0.05


def group_name(bundle_name: str) -> str:
    return f"{GROUP_PREFIX} ({bundle_name})"


def build(bundle, images: dict, *, name: str | None = None, interpolation: str = 'Linear',
          ellipse_interpolation: str = 'Closest', per_light: bool | None = None):
    """Build (or rebuild) the group for ``bundle``.

    Parameters
    ----------
    bundle : precompute.bundle.Bundle
        Must have the ``normals``, ``material`` and ``shadow_ellipses`` products;
        ``scatter_regions`` adds indirect light.
    images : dict
        Bundle file name → ``bpy.types.Image`` (from :func:`addon.data.bundle_images.heightfield_images`).
    name : str, optional
        Group name (default :func:`group_name`).
    interpolation : {'Linear', 'Closest'}
        Sampling of the normal, material and scatter maps.
    ellipse_interpolation : {'Closest', 'Linear'}
        Sampling of the ellipse maps (Closest: each texel's own ellipse).
    per_light : bool, optional
        Build the Per-Light output (default: where the nodes exist).

    Returns
    -------
    bpy.types.ShaderNodeTree
    """
    prods = bundle.products
    with cloth_group(name or group_name(bundle.name), BUILDER, bundle, per_light=per_light,
                     strength=(10.0, "Bump strength (1 = the baked normals)"),
                     inputs=(("Shadow Softness", 'NodeSocketFloat', DEFAULT_SOFTNESS, 1e-4, 10.0,
                              "Width of the soft edge of the ellipse shadow test"),),
                     output=("Albedo", 'NodeSocketColor')) as cg:
        tree, g, gi, go, geo, T, B, N, t = cg.tree, cg.g, cg.inputs, cg.outputs, cg.geometry, cg.T, cg.B, cg.N, cg.tile

        def tex(fname, interp=interpolation):
            return g.texture(images[fname], t, interpolation=interp, label=fname)

        nrm, _ = tex(prods["normals"]["file"])
        mat, ks = tex(prods["material"]["file"])
        lobe_map, _ = tex(prods["material"]["lobe_file"])
        e0, _ = tex(prods["shadow_ellipses"]["files"][0], ellipse_interpolation)
        e1, _ = tex(prods["shadow_ellipses"]["files"][1], ellipse_interpolation)

        nx, ny, nz = g.separate(nrm)
        st = gi.outputs["Strength"]
        nt = g.normalize(g.combine(g.mul(nx, st), g.mul(ny, st), nz))
        a, b, c = g.separate(nt)
        n = g.vadd(g.vadd(g.scale(T, a), g.scale(B, b)), g.scale(N, c))
        v = geo.outputs["Incoming"]
        ndv = g.dot(n, v)
        vmask = g.gt(ndv, 0.0)
        albedo = mat
        exponent, blinn, _ = g.separate(lobe_map)
        tint = gi.outputs["Tint"]
        softness = gi.outputs["Shadow Softness"]
        # f without the lobe: albedo/π · [n·v > 0]
        lambert = g.scale(albedo, g.div(vmask, math.pi))
        norm = g.mix(g.div(g.add(exponent, 2.0), 2 * math.pi), g.div(g.add(exponent, 8.0), 8 * math.pi), blinn)
        scatter = _scatter_setup(g, bundle, images, t, interpolation)
        e_data = (T, B, N, n, v, ndv, vmask, lambert, ks, exponent, blinn, norm, e0, e1, softness, scatter)

        ambient = g.scale(g.vmul(gi.outputs["Ambient"], albedo), 1.0)
        ambient = g.vmul(ambient, tint)

        if cg.per_light:
            l, e_l = per_light_terms(g, n)
            rad = _radiance(g, e_data, l, g.scale(e_l, g.maximum(g.dot(n, l), 0.0)), e_l)
            acc = light_accumulation(g, g.vmul(rad, tint))
            tree.links.new(g.add_shader(acc, g.emission(ambient)), go.inputs["Per-Light"])

        # Key light: a sun (its axis) or a point light (its position), by Key Is Sun.
        l_key, e_key = key_light_terms(g, gi, geo)
        rad = _radiance(g, e_data, l_key, g.scale(e_key, g.maximum(g.dot(n, l_key), 0.0)), e_key)
        tree.links.new(g.emission(g.vadd(g.vmul(rad, tint), ambient)), go.inputs["Key Light"])
        tree.links.new(albedo, go.inputs["Albedo"])
    return tree


def _scatter_setup(g: Graph, bundle, images, t, interpolation):
    """Atlas coordinates of every scatter region (or None without the product)."""
    entry = bundle.products.get("scatter_regions")
    if entry is None:
        return None
    centres = entry["centres"]
    k = len(centres)
    rows, cols = bundle.tile["resolution"]
    ncol = int(math.ceil(math.sqrt(k)))
    nrow = int(math.ceil(k / ncol))
    lo = (0.5 / cols, 0.5 / rows, 0.0)
    hi = (1 - 0.5 / cols, 1 - 0.5 / rows, 0.0)
    tc = g.vmath('MINIMUM', g.vmath('MAXIMUM', t, lo), hi)
    taps = []
    for i in range(k):
        r, q = divmod(i, ncol)
        uv = g.vmath('MULTIPLY_ADD', tc, (1.0 / ncol, 1.0 / nrow, 0.0), (q / ncol, r / nrow, 0.0))
        col, _ = g.texture(images[entry["file"]], uv, interpolation=interpolation,
                           extension='EXTEND', label=f"scatter {i}")
        taps.append((tuple(float(x) for x in centres[i]), col))
    return float(entry["exponent"]), taps


def _horizon(g: Graph, lz):
    """``precompute.shading.horizon``: t(2 − t) with t = clamp(l_z / HORIZON_WIDTH, 0, 1)."""
    t = g.math('MULTIPLY', lz, 1.0 / HORIZON_WIDTH, clamp=True)
    return g.mul(t, g.sub(2.0, t))


def _radiance(g: Graph, e_data, l, e_cos, e):
    """E·cos·f·σ + E·I for one light direction ``l`` (world): a colour socket."""
    (T, B, N, n, v, ndv, vmask, lambert, ks, exponent, blinn, norm, e0, e1, softness, scatter) = e_data
    ndl = g.dot(n, l)
    ldv = g.dot(l, v)
    c_ph = g.sub(g.mul(g.mul(ndl, ndv), 2.0), ldv)
    c_bl = g.div(g.add(ndl, ndv), g.math('SQRT', g.maximum(g.add(g.mul(ldv, 2.0), 2.0), 1e-12)))
    cc = g.mix(c_ph, c_bl, blinn)
    lobe = g.mul(g.mul(norm, g.math('POWER', g.maximum(cc, 0.0), exponent)), vmask)
    f = g.vadd(lambert, g.mul(ks, lobe))
    # Ellipse test (eqs. 6.1-6.3) in the tangent plane.
    lx, ly, lz = to_tangent(g, l, T, B, N)
    cx, cy, r1 = g.separate(e0)
    ax, ay, r2 = g.separate(e1)
    dx, dy = g.sub(lx, cx), g.sub(ly, cy)
    px = g.add(g.mul(ax, dx), g.mul(ay, dy))
    py = g.sub(g.mul(ax, dy), g.mul(ay, dx))
    q = g.sub(g.sub(1.0, g.div(g.mul(px, px), g.maximum(g.mul(r1, r1), 1e-12))),
              g.div(g.mul(py, py), g.maximum(g.mul(r2, r2), 1e-12)))
    sigma = g.mul(g.math('MULTIPLY_ADD', q, g.div(1.0, softness), 0.5, clamp=True), _horizon(g, lz))
    out = g.scale(g.vmul(f, e_cos), sigma)
    if scatter is not None:
        exponent_r, taps = scatter
        lt = g.combine(lx, ly, lz)
        acc = wsum = None
        for centre, col in taps:
            w = g.math('POWER', g.maximum(g.dot(lt, centre), 0.0), exponent_r)
            # Map per unit macro irradiance: I_k / c_k,z (scatter_regions.map_weights).
            term = g.scale(col, g.mul(w, 1.0 / max(centre[2], 1e-6)))
            acc = term if acc is None else g.vadd(acc, term)
            wsum = w if wsum is None else g.add(wsum, w)
        # × max(l_z, 0): the light's irradiance on the macro surface (0 at and below the horizon).
        ind = g.scale(acc, g.div(g.maximum(lz, 0.0), g.maximum(wsum, 1e-12)))
        out = g.vadd(out, g.vmul(ind, e))
    return out

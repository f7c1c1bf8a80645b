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

Sampling (issue 16): *Linear* is level 0 only — four *Closest* taps at
``UV · Tiling`` blended bilinearly (:func:`level0_taps`, the twin's
``"linear"``); the ellipse maps and the scatter atlas are *Closest*. No
hardware mip level: on a draped garment those left white speckles (the
coarsest level on every tile border, where ``fract`` jumps; elsewhere
footprint-averaged albedo under each texel's own shadow ellipse).

Cost (issue 16, ``docs/method.md`` "What the cloth materials cost"): every
map is sampled once for both outputs, and what does not depend on the
light — the view terms of the lobe, the ellipse axes divided by their radii,
the scatter taps over c_z — is built once; :func:`_radiance` builds only
what one light needs (EEVEE's per-light evaluation runs it per light), in
vector form, and no node repeats another's computation
(``tests/addon/test_shading_cost.py``).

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
        Sampling of the normal, material and lobe maps ('Linear': bilinear on level 0 from four
        Closest taps, :func:`level0_taps`); the scatter atlas is always Closest.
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

        # The maps repeat (REPEAT wraps), so they are read at UV · Tiling itself, not at fract(UV · Tiling),
        # and 'Linear' is a bilinear blend of four Closest taps on level 0 (no hardware mip level: issue 16).
        repeat = unwrapped_tile(t)
        taps = level0_taps(g, repeat, bundle.tile["resolution"]) if interpolation == 'Linear' else None

        def tex(fname, interp=interpolation, alpha=False):
            if interp == 'Linear' and taps is not None:
                return bilinear(g, images[fname], taps, label=fname, alpha=alpha)
            return g.texture(images[fname], repeat, interpolation=interp, label=fname)

        nrm, _ = tex(prods["normals"]["file"])
        mat, ks = tex(prods["material"]["file"], alpha=True)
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
        # f without the lobe: albedo/π · [n·v > 0]
        lambert = g.scale(albedo, g.div(vmask, math.pi))
        norm = g.mix(g.div(g.add(exponent, 2.0), 2 * math.pi), g.div(g.add(exponent, 8.0), 8 * math.pi), blinn)
        # Everything of the lobe that does not depend on the light, once (not per light).
        view_terms = (n, g.scale(v, -1.0), ndv, g.mul(ndv, 2.0), g.mul(g.mul(ks, norm), vmask), exponent, blinn,
                      lambert)
        # The scatter atlas is read with Closest: with Linear, the jump of its cell coordinate at every tile border
        # picked a coarse mip level over the whole atlas there (issue 16); indirect light varies slowly.
        scatter = _scatter_setup(g, bundle, images, t, 'Closest')
        ellipses = _ellipse_setup(g, e0, e1, gi.outputs["Shadow Softness"])
        e_data = (T, B, N, view_terms, ellipses, scatter)

        ambient = g.vmul(g.vmul(gi.outputs["Ambient"], albedo), tint)

        if cg.per_light:
            l, e_l = per_light_terms(g, n)
            rad = _radiance(g, e_data, l, e_l)
            acc = light_accumulation(g, g.vmul(rad, tint))
            tree.links.new(g.add_shader(acc, g.emission(ambient)), go.inputs["Per-Light"])

        # Key light: a sun (its axis) or a point light (its position), by Key Is Sun.
        l_key, e_key = key_light_terms(g, gi, geo)
        rad = _radiance(g, e_data, l_key, e_key)
        tree.links.new(g.emission(g.vadd(g.vmul(rad, tint), ambient)), go.inputs["Key Light"])
        tree.links.new(albedo, go.inputs["Albedo"])
    return tree


def unwrapped_tile(t):
    """UV · Tiling, the continuous coordinate behind the tile coordinate ``t`` of ``groups.tile_coordinate``.

    ``t`` is ``fract(UV · Tiling) · (1, 1, 0)``; the product before ``fract`` is reused (no node repeats
    another's computation). A texture read at it with REPEAT gives the same texel as at ``t``, but its
    screen-space derivatives have no jump at the tile borders, so the hardware's mip level is the
    footprint's there too; at ``fract(·)`` the jump of one tile width across a pixel selected the coarsest
    level on every border pixel: the averaged, flat, unshadowed texel that showed as white speckles on the
    draped garment.
    """
    fract = t.node.inputs[0].links[0].from_node
    assert fract.bl_idname == "ShaderNodeVectorMath" and fract.operation == 'FRACTION', fract.bl_idname
    return fract.inputs[0].links[0].from_socket


def level0_taps(g: Graph, coord, resolution):
    """The four texel centres around ``coord`` on a map of ``resolution`` (rows, cols): [(vector, weight)] × 4.

    ``precompute.shading.sampling.sample(..., "linear")``: c = coord · (W, H) − ½, i₀ = ⌊c⌋, f = c − i₀;
    tap (i₀ + δ + ½)/(W, H) for δ ∈ {0, 1}², weights the bilinear ones. Read with *Closest* (a texel centre
    lies inside its texel; REPEAT wraps) the blend is Linear on level 0 without hardware mip levels: the
    mip level a pixel's derivatives pick averaged the albedo, normals and lobes over a footprint while the
    shadow ellipses stayed each texel's own, which left cream texels on blue yarns (the sparkle of issue 16)
    and less contrast than Cycles (which samples level 0). Antialiasing comes from the render samples, as
    in Cycles.
    """
    rows, cols = (int(x) for x in resolution)
    size = (float(cols), float(rows), 0.0)
    c = g.vmath('MULTIPLY_ADD', coord, size, (-0.5, -0.5, 0.0))
    i0 = g.vmath('FLOOR', c)
    fx, fy, _ = g.separate(g.vmath('SUBTRACT', c, i0))
    base = g.vmath('MULTIPLY_ADD', i0, (1.0 / cols, 1.0 / rows, 0.0), (0.5 / cols, 0.5 / rows, 0.0))
    gx, gy = g.sub(1.0, fx), g.sub(1.0, fy)
    return [(base, g.mul(gx, gy)), (g.vadd(base, (1.0 / cols, 0.0, 0.0)), g.mul(fx, gy)),
            (g.vadd(base, (0.0, 1.0 / rows, 0.0)), g.mul(gx, fy)),
            (g.vadd(base, (1.0 / cols, 1.0 / rows, 0.0)), g.mul(fx, fy))]


def bilinear(g: Graph, image, taps, *, label: str = "", alpha: bool = False):
    """Σ_k w_k · image(tap_k) read with Closest at :func:`level0_taps`: (colour, alpha or None) sockets."""
    col = acc = None
    for k, (uv, w) in enumerate(taps):
        c, a = g.texture(image, uv, interpolation='Closest', label=f"{label} {k}")
        col = g.scale(c, w) if col is None else g.vmath('MULTIPLY_ADD', c, w, col)
        if alpha:
            acc = g.mul(a, w) if acc is None else g.math('MULTIPLY_ADD', a, w, acc)
    return col, acc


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
        centre = tuple(float(x) for x in centres[i])
        # Map per unit macro irradiance: I_k / c_k,z (scatter_regions.map_weights), once, not per light.
        taps.append((centre, g.scale(col, 1.0 / max(centre[2], 1e-6))))
    return float(entry["exponent"]), taps


def _ellipse_setup(g: Graph, e0, e1, softness):
    """The light-independent half of the ellipse test (eqs. 6.1–6.3), built once per group.

    With e0 = (c_x, c_y, r_1), e1 = (a_x, a_y, r_2): the ellipse's axes divided
    by their radii, A1 = (a_x, a_y, 0)/r_1 and A2 = (−a_y, a_x, 0)/r_2, so a
    light only needs d = l_t − e0 and ``s = (d·A1)² + (d·A2)²`` (the z of d
    meets A's zero); and the clamp's slope and offset, σ = clamp((1 − s)/w + ½)
    = clamp(s·(−1/w) + (1/w + ½)). Returns (e0, A1, A2, −1/w, 1/w + ½).
    """
    ax, ay, r2 = g.separate(e1)
    _, _, r1 = g.separate(e0)

    def inv_radius(r):  # 1/sqrt(max(r², 1e-12)), as the CPU twin's max(r², 1e-12)
        return g.math('INVERSE_SQRT', g.maximum(g.mul(r, r), 1e-12))

    a1 = g.scale(g.combine(ax, ay, 0.0), inv_radius(r1))
    a2 = g.scale(g.combine(g.mul(ay, -1.0), ax, 0.0), inv_radius(r2))
    inv_w = g.div(1.0, softness)
    return e0, a1, a2, g.mul(inv_w, -1.0), g.add(inv_w, 0.5)


def _horizon(g: Graph, lz):
    """``precompute.shading.horizon``: t(2 − t) with t = clamp(l_z / HORIZON_WIDTH, 0, 1)."""
    t = g.math('MULTIPLY', lz, 1.0 / HORIZON_WIDTH, clamp=True)
    return g.mul(t, g.sub(2.0, t))


def _radiance(g: Graph, e_data, l, e):
    """E·cos·f·σ + E·I for one light direction ``l`` (world) and irradiance ``e`` (no cosine): a colour socket.

    Only what depends on ``l`` is built here (EEVEE's per-light evaluation
    runs it once per light); the view terms, the ellipse set-up and the
    scatter taps come in ``e_data``, built once per group.
    """
    T, B, N, view_terms, ellipses, scatter = e_data
    n, neg_v, ndv, two_ndv, ks_norm, exponent, blinn, lambert = view_terms
    ndl = g.dot(n, l)
    neg_ldv = g.dot(l, neg_v)
    c_ph = g.math('MULTIPLY_ADD', ndl, two_ndv, neg_ldv)  # 2(n·l)(n·v) − l·v
    c_bl = g.div(g.add(ndl, ndv), g.math('SQRT', g.maximum(g.math('MULTIPLY_ADD', neg_ldv, -2.0, 2.0), 1e-12)))
    cc = g.math('MULTIPLY_ADD', g.sub(c_bl, c_ph), blinn, c_ph)
    f = g.vadd(lambert, g.mul(g.math('POWER', g.maximum(cc, 0.0), exponent), ks_norm))
    # Ellipse test in the tangent plane.
    e0, a1, a2, slope, offset = ellipses
    lx, ly, lz = to_tangent(g, l, T, B, N)
    lt = g.combine(lx, ly, lz)
    d = g.vmath('SUBTRACT', lt, e0)
    uw = g.combine(g.dot(d, a1), g.dot(d, a2), 0.0)
    sigma = g.mul(g.math('MULTIPLY_ADD', g.dot(uw, uw), slope, offset, clamp=True), _horizon(g, lz))
    out = g.vmul(f, g.scale(e, g.mul(g.maximum(ndl, 0.0), sigma)))
    if scatter is not None:
        exponent_r, taps = scatter
        acc = wsum = None
        for centre, col in taps:
            w = g.math('POWER', g.maximum(g.dot(lt, centre), 0.0), exponent_r)
            acc = g.scale(col, w) if acc is None else g.vmath('MULTIPLY_ADD', col, w, acc)  # acc + w·I_k
            wsum = w if wsum is None else g.add(wsum, w)
        # × max(l_z, 0): the light's irradiance on the macro surface (0 at and below the horizon).
        ind = g.scale(acc, g.div(g.maximum(lz, 0.0), g.maximum(wsum, 1e-12)))
        out = g.vadd(out, g.vmul(ind, e))
    return out

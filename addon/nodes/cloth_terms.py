"""Pieces several cloth groups build alike: the footprint's level pair and the outputs with holes.

:func:`footprint_levels` is the level of detail of the SVBRDF cloth (and the
formula of the BTF cloth's pre-filtered levels, ``precompute.shading.btf_atlas``),
:func:`dithered_level` the one level of the pair both read;
:func:`grid_taps_xy` the bilinear taps of a direction on the light/view grids
(``precompute.shading.grid_taps``);
:func:`finish_outputs` wires the Per-Light, Key Light and Alpha outputs of a
:class:`~.groups.ClothGroup` whose radiance is premultiplied and mixed with a
Transparent BSDF by a coverage.
"""

from __future__ import annotations

from ...precompute.shading import DITHER_STEPS, FOOTPRINT_COS_FLOOR
from .graph import Graph
from .lights import key_light_terms, light_accumulation, per_light_terms


def footprint_levels(g: Graph, gi, view_z, resolution: int, n_levels: int):
    """The level pair of the pixel's footprint: (k₀, w) float sockets (``view_z``: v·n, a float socket).

    λ = log2((Pixel Size + Pixel Angle · distance) / max(|v·n|, floor) · max(Tiling / UV Scale) · R) + Filter Bias,
    clamped to [0, K − 1]; k₀ = min(⌊λ⌋, K − 2), w = λ − k₀ (``precompute.shading.btf_atlas.footprint_lod``
    and ``level_weights`` are the CPU twins). ``gi`` needs the inputs of ``btf_cloth.FOOTPRINT_INPUTS``
    and Tiling; K ≥ 2.
    """
    cam = g.node("ShaderNodeCameraData")
    cos = g.maximum(g.math('ABSOLUTE', view_z), FOOTPRINT_COS_FLOOR)
    world = g.div(g.math('MULTIPLY_ADD', gi.outputs["Pixel Angle"], cam.outputs["View Distance"],
                         gi.outputs["Pixel Size"]), cos)
    dx, dy, _ = g.separate(g.vmath('DIVIDE', gi.outputs["Tiling"], gi.outputs["UV Scale"]))
    entries = g.maximum(g.mul(g.mul(world, g.maximum(dx, dy)), float(resolution)), 1e-30)
    lam = g.add(g.math('LOGARITHM', entries, 2.0), gi.outputs["Filter Bias"])
    lam = g.math('MINIMUM', g.maximum(lam, 0.0), float(n_levels - 1))
    k0 = g.math('MINIMUM', g.math('FLOOR', lam), float(n_levels - 2))
    return k0, g.sub(lam, k0)


def dithered_level(g: Graph, t, k0, w, coarse_size):
    """The one level of the footprint's pair a pixel reads: k₀ + [w > h], a float socket.

    h = fract(i·a₁ + j·a₂) of the texel (i, j) = ⌊t · R_{k₀+1}⌋ of the coarser level
    (``coarse_size``: a float socket or constant, or a vector socket (X, Y, ·) for a level of
    X × Y texels), a₁, a₂ = ``DITHER_STEPS`` — ``precompute.shading.dithered_levels`` and
    ``dither_threshold``, the CPU twins.
    """
    vector = getattr(coarse_size, "type", None) == 'VECTOR'
    scaled = g.vmul(t, coarse_size) if vector else g.scale(t, coarse_size)
    ix, iy, _ = g.separate(g.vmath('FLOOR', scaled))
    h = g.math('FRACT', g.math('MULTIPLY_ADD', ix, DITHER_STEPS[0], g.mul(iy, DITHER_STEPS[1])))
    return g.add(k0, g.gt(w, h))


def level_picker(g: Graph, k, levels: int):
    """``pick(values)`` → Σ_j [k = j] · values[j] (a socket, 0.0 if all are 0): the value of level ``k``.

    The comparisons of ``k`` with 0 … levels − 1 are made once, for every ``pick``; zeros add no node.
    """
    hits = [g.math('COMPARE', k, float(j), 0.5) for j in range(levels)]

    def pick(values):
        out = None
        for hit, value in zip(hits, values):
            if value:
                out = g.mul(hit, float(value)) if out is None else g.math('MULTIPLY_ADD', hit, float(value), out)
        return 0.0 if out is None else out
    return pick


def grid_taps_xy(g: Graph, x, y, z, size: int, *, z_clamped: bool = False):
    """Bilinear taps of a tangent-frame direction on the G×G grid: [(column i, row j, weight)] × 4 sockets.

    ``precompute.shading.grid_taps``: p = (x, y)/sqrt(1 + max(z, 0)), c = (p + 1)/2·(G − 1),
    i0 = clamp(⌊c⌋, 0, G − 2), f = c − i0; order (i0, j0), (i0+1, j0), (i0, j0+1), (i0+1, j0+1).
    ``z_clamped``: ``z`` is max(z, 0) already (a socket the caller needs too).
    """
    s = g.div(1.0, g.math('SQRT', g.add(z if z_clamped else g.maximum(z, 0.0), 1.0)))
    half = 0.5 * (size - 1)
    out = []
    for comp in (x, y):
        c = g.math('MULTIPLY_ADD', g.mul(comp, s), half, half)
        i0 = g.math('MINIMUM', g.maximum(g.math('FLOOR', c), 0.0), float(size - 2))
        out.append((i0, g.sub(c, i0)))
    (ix, fx), (iy, fy) = out
    ix1, iy1 = g.add(ix, 1.0), g.add(iy, 1.0)
    gx, gy = g.sub(1.0, fx), g.sub(1.0, fy)
    return [(ix, iy, g.mul(gx, gy)), (ix1, iy, g.mul(fx, gy)), (ix, iy1, g.mul(gx, fy)), (ix1, iy1, g.mul(fx, fy))]


def finish_outputs(cg, radiance, ambient, alpha, key_total=None) -> None:
    """Wire the outputs of cloth group ``cg`` (a :class:`~.groups.ClothGroup`).

    Parameters
    ----------
    cg : ClothGroup
    radiance : callable
        ``radiance(l, e)`` → colour socket: the cloth's radiance for a world direction ``l`` toward a light of
        irradiance ``e`` (no receiver cosine), already divided by the coverage where it is premultiplied.
    ambient : colour socket
        The ambient radiance (same convention).
    alpha : float socket
        The coverage the result is mixed with a Transparent BSDF by; also the Alpha output.
    key_total : callable, optional
        ``key_total(l, e)`` → the Key Light output's whole radiance, ambient included, where it is built
        otherwise (default ``radiance(l, e) + ambient``).

    Per-Light (where ``cg`` has it): Light Accumulation of every light's radiance + the ambient emission;
    Key Light: an emission of the key light's radiance + the ambient.
    """
    g, tree, go = cg.g, cg.tree, cg.outputs

    transparent = g.node("ShaderNodeBsdfTransparent")  # one for both outputs

    def with_holes(shader):
        mix = g.node("ShaderNodeMixShader")
        g.feed(mix.inputs["Fac"], alpha)
        tree.links.new(transparent.outputs[0], mix.inputs[1])
        tree.links.new(shader, mix.inputs[2])
        return mix.outputs[0]

    if cg.per_light:
        l, e_l = per_light_terms(g, cg.N)
        acc = light_accumulation(g, radiance(l, e_l))
        tree.links.new(with_holes(g.add_shader(acc, g.emission(ambient))), go.inputs["Per-Light"])
    l_key, e_key = key_light_terms(g, cg.inputs, cg.geometry)
    key = key_total(l_key, e_key) if key_total is not None else g.vadd(radiance(l_key, e_key), ambient)
    tree.links.new(with_holes(g.emission(key)), go.inputs["Key Light"])
    tree.links.new(alpha, go.inputs["Alpha"])


def material_outputs(tree):
    """Two Material Output nodes in material node tree ``tree``: ("EEVEE Output" target EEVEE, "Cycles Output").

    The cloth materials feed the EEVEE one from the Per-Light output (where Blender has the per-light
    nodes) and the Cycles one from the Key Light output.
    """
    outs = []
    for label, target, y in (("EEVEE Output", 'EEVEE', 100), ("Cycles Output", 'CYCLES', -150)):
        node = tree.nodes.new("ShaderNodeOutputMaterial")
        node.name = node.label = label
        node.target = target
        node.location = (400, y)
        outs.append(node)
    return tuple(outs)

"""Parts of the Knit Volume group (:mod:`.knit_volume`), each built once per volume (and used once or twice).

Blender updates a node tree after every change, so building one tree of a
thousand nodes takes tens of seconds; split into these nested groups the
Knit Volume material builds in about a second.

* :func:`build_level_group` — one mip level's fields at a pixel (the level
  table, the two z-slices around the layer's depth mixed by hand, the layer's opacity);
* :func:`build_light_group` — eq. 9.1 times the shadow fraction toward one light;
* :func:`build_chart_group` — the chart coordinates of a stitch's loop (T_a) and legs (T_b).
"""

from __future__ import annotations

import math

import numpy as np

from ...precompute.volume.shade import SHADOW_POWER
from .graph import Graph, new_socket
from .groups import rebuilt_group

CHART_BUILDER = "knit_chart_uv"
LIGHT_BUILDER = "knit_volume_light"
LEVEL_BUILDER = "knit_volume_level"
CHART_GROUP = "Knit Chart UV"


def build_level_group(name: str, atlas_img, table_img, levels: int, q: int, interpolation: str):
    """One mip level's fields at a pixel: the level table, the two z-slices around Depth, mixed by hand.

    Inputs: Level (integer-valued), Depth (box heights), Spacing (the layer's path, box heights), X, Y
    (tile coordinate). Outputs: Q0…Q{q−1} (RGB) and Q0 A… (alpha) of the field groups, and Opacity
    ``1 − (1 − α)^(Spacing · Z)`` of the level. Built once per volume, used for the one (dithered) level read.
    """
    width, height = (int(n) for n in atlas_img.size)
    with rebuilt_group(name, LEVEL_BUILDER) as tree:
        for sname in ("Level", "Depth", "Spacing", "X", "Y"):
            new_socket(tree, sname, 'INPUT', 'NodeSocketFloat')
        for qi in range(q):
            new_socket(tree, f"Q{qi}", 'OUTPUT', 'NodeSocketColor')
            new_socket(tree, f"Q{qi} A", 'OUTPUT', 'NodeSocketFloat')
        new_socket(tree, "Opacity", 'OUTPUT', 'NodeSocketFloat')
        g = Graph(tree)
        gi, go = g.node("NodeGroupInput"), g.node("NodeGroupOutput")
        k, depth, spacing, tx, ty = (gi.outputs[n] for n in ("Level", "Depth", "Spacing", "X", "Y"))
        entry, zn = g.texture(table_img, g.combine(g.div(g.add(k, 0.5), float(levels)), 0.5, 0.0),
                              interpolation='Closest', extension='EXTEND', label="level table")
        off, xn, yn = g.separate(entry)  # (offset, X, Y) in RGB, Z in alpha
        zc = g.math('MINIMUM', g.maximum(g.math('MULTIPLY_ADD', depth, zn, -0.5), 0.0), g.sub(zn, 1.0))
        z0 = g.math('FLOOR', zc)
        z1 = g.math('MINIMUM', g.add(z0, 1.0), g.sub(zn, 1.0))
        fz = g.sub(zc, z0)
        px = g.math('MULTIPLY_ADD', tx, xn, 1.0)
        py = g.math('MULTIPLY_ADD', ty, yn, 1.0)
        pitch_x, pitch_y = g.add(xn, 2.0), g.add(yn, 2.0)
        cols = [g.div(g.math('MULTIPLY_ADD', z, pitch_x, px), float(width)) for z in (z0, z1)]
        for qi in range(q):
            row = g.div(g.add(g.math('MULTIPLY_ADD', pitch_y, float(qi), off), py), float(height))
            (c0, a0), (c1, a1) = (g.texture(atlas_img, g.combine(col, row, 0.0), interpolation=interpolation,
                                            extension='EXTEND', label=f"q{qi} z{i}") for i, col in enumerate(cols))
            tree.links.new(g.vadd(c0, g.scale(g.vmath('SUBTRACT', c1, c0), fz)), go.inputs[f"Q{qi}"])
            alpha = g.mix(a0, a1, fz)
            tree.links.new(alpha, go.inputs[f"Q{qi} A"])
            if qi == 0:
                opacity = g.sub(1.0, g.math('POWER', g.maximum(g.sub(1.0, alpha), 0.0), g.mul(spacing, zn)))
                tree.links.new(opacity, go.inputs["Opacity"])
    return tree


def build_light_group(name: str, directions, groups: int):
    """The per-light part of the Knit Volume group: Banks' eq. 9.1 times the shadow fraction toward one light.

    Inputs in the tangent frame: Light (unit, toward the light), Irradiance, View, Direction g (unit),
    Diffuse k_d, Specular k_s, Exponent N, Diffuse Power, Tint and the shadow fractions in groups of four
    (Shadow k: directions 4k…4k+2 as RGB, Shadow k A: direction 4k+3). Output Radiance:
    ``E · Σ w_i f_i / (π Σ w_i) · (k_d D + k_s S) · tint``, w_i = max(⟨ω, d_i⟩, 0)⁴. Built once per volume
    and used by both light modes (three weights per vector node: fewer nodes, a faster build).
    """
    dirs = np.zeros((4 * groups, 3))
    dirs[:len(directions)] = directions  # zero directions weigh nothing
    with rebuilt_group(name, LIGHT_BUILDER) as tree:
        for sname, stype in (("Light", 'NodeSocketVector'), ("Irradiance", 'NodeSocketColor'),
                             ("View", 'NodeSocketVector'), ("Direction", 'NodeSocketVector'),
                             ("Diffuse", 'NodeSocketColor'), ("Specular", 'NodeSocketFloat'),
                             ("Exponent", 'NodeSocketFloat'), ("Diffuse Power", 'NodeSocketFloat'),
                             ("Tint", 'NodeSocketColor')):
            new_socket(tree, sname, 'INPUT', stype)
        for k in range(groups):
            new_socket(tree, f"Shadow {k}", 'INPUT', 'NodeSocketColor')
            new_socket(tree, f"Shadow {k} A", 'INPUT', 'NodeSocketFloat')
        new_socket(tree, "Radiance", 'OUTPUT', 'NodeSocketColor')
        g = Graph(tree)
        gi, go = g.node("NodeGroupInput"), g.node("NodeGroupOutput")
        l_t, gdir = gi.outputs["Light"], gi.outputs["Direction"]
        lx, ly, lz = g.separate(l_t)
        c = g.dot(gdir, l_t)
        d = g.math('POWER', g.maximum(g.sub(1.0, g.mul(c, c)), 0.0), gi.outputs["Diffuse Power"])
        s = g.dot(gdir, g.normalize(g.vadd(l_t, gi.outputs["View"])))
        spec = g.math('POWER', g.maximum(g.sub(1.0, g.mul(s, s)), 0.0), g.mul(gi.outputs["Exponent"], 0.5))
        lit = wsum = None
        for k in range(groups):
            tri = dirs[4 * k:4 * k + 3]  # three directions at once: (d0·ω, d1·ω, d2·ω)
            dots = g.vmath('SCALE', tuple(tri[:, 0]), scale=lx)
            dots = g.vmath('MULTIPLY_ADD', tuple(tri[:, 1]), ly, dots)
            dots = g.vmath('MULTIPLY_ADD', tuple(tri[:, 2]), lz, dots)
            w = g.vmath('MAXIMUM', dots, (0.0, 0.0, 0.0))
            w = g.vmul(w, w)
            w = g.vmul(w, w)  # the 4th power (SHADOW_POWER)
            w3 = g.math('POWER', g.maximum(g.dot(l_t, tuple(dirs[4 * k + 3])), 0.0), float(SHADOW_POWER))
            part = g.math('MULTIPLY_ADD', w3, gi.outputs[f"Shadow {k} A"], g.dot(w, gi.outputs[f"Shadow {k}"]))
            ws = g.add(g.dot(w, (1.0, 1.0, 1.0)), w3)
            lit = part if lit is None else g.add(lit, part)
            wsum = ws if wsum is None else g.add(wsum, ws)
        shade = g.div(lit, g.mul(g.maximum(wsum, 1e-30), math.pi))
        f = g.vadd(g.scale(gi.outputs["Diffuse"], d), g.mul(gi.outputs["Specular"], spec))
        out = g.vmul(g.scale(g.vmul(f, gi.outputs["Irradiance"]), shade), gi.outputs["Tint"])
        tree.links.new(out, go.inputs["Radiance"])
    return tree


def build_chart_group():
    """The "Knit Chart UV" group: chart coordinates of a stitch's loop (T_a) and legs (T_b, one row up)."""
    with rebuilt_group(CHART_GROUP, CHART_BUILDER) as tree:
        new_socket(tree, "UV", 'INPUT', 'NodeSocketVector')
        new_socket(tree, "Tiling", 'INPUT', 'NodeSocketVector', (1.0, 1.0, 1.0), 0.0, 1e6, "Tile repeats along U, V")
        new_socket(tree, "Chart Size", 'INPUT', 'NodeSocketVector', (1.0, 1.0, 1.0), 1.0, 1e6, "Chart columns, rows")
        new_socket(tree, "Stitches", 'INPUT', 'NodeSocketVector', (1.0, 1.0, 1.0), 1.0, 1e6,
                   "Stitch columns, rows of one tile (each stitch is one chart pixel)")
        new_socket(tree, "Loop", 'OUTPUT', 'NodeSocketVector')
        new_socket(tree, "Legs", 'OUTPUT', 'NodeSocketVector')
        g = Graph(tree)
        gi, go = g.node("NodeGroupInput"), g.node("NodeGroupOutput")
        stitch = g.vmath('FLOOR', g.vmul(g.vmul(gi.outputs["UV"], gi.outputs["Tiling"]), gi.outputs["Stitches"]))
        size = gi.outputs["Chart Size"]
        loop = g.vmath('DIVIDE', g.vadd(stitch, (0.5, 0.5, 0.0)), size)
        legs = g.vmath('DIVIDE', g.vadd(stitch, (0.5, 1.5, 0.0)), size)
        tree.links.new(g.vmul(loop, (1.0, 1.0, 0.0)), go.inputs["Loop"])
        tree.links.new(g.vmul(legs, (1.0, 1.0, 0.0)), go.inputs["Legs"])
    return tree

"""Parts of the Knit Volume group (:mod:`.knit_volume`), each built once per volume (used once, twice or per step).

Blender updates a node tree after every change, so building one tree of a
thousand nodes takes tens of seconds; split into these nested groups the
Knit Volume material builds in about a second.

* :func:`build_level_group` — one mip level's fields at a pixel (the level
  table, the two z-slices around the layer's depth mixed by hand, the layer's opacity);
* :func:`build_step_group` — one step of the march through a layer: its depth and
  parallax-shifted tile coordinate, the level read, the chart colour, the step's ambient;
* :func:`build_light_group` — eq. 9.1 times the shadow fraction toward one light, summed over
  the steps (the shadow weights of the light once, :func:`build_banks_group` per step);
* :func:`build_chart_group` — the chart coordinates of a stitch's loop (T_a) and legs (T_b).
"""

from __future__ import annotations

import math

import numpy as np

from ...precompute.volume.shade import BASE_CHANNELS, SHADOW_POWER
from .graph import Graph, new_socket
from .groups import rebuilt_group

CHART_BUILDER = "knit_chart_uv"
LIGHT_BUILDER = "knit_volume_light"
LEVEL_BUILDER = "knit_volume_level"
STEP_BUILDER = "knit_volume_step"
BANKS_BUILDER = "knit_volume_banks"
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


def build_step_group(name: str, level_group, q: int):
    """One layer of the march (:mod:`.knit_volume`): the fields and opacity of the volume at one depth.

    Inputs: Level, Depth (the surface's, box heights), Share (the surface's share of the height), Step (the
    step's height above the surface as a fraction of Share), Side (+1 front face, −1 back face: EEVEE turns
    the normal toward the viewer, so the volume's depth runs against it on back faces), Spacing (the step's
    path, box heights), X, Y (tile coordinate), Parallax (tile-coordinate shift per box height of the step
    along the view ray), Loop Colour, Leg Colour, Use Chart, Ambient (A · factor · tint / S). Outputs:
    Direction g (unit), Diffuse k_d, Specular k_s, Exponent N, the shadow groups (Shadow k, Shadow k A),
    Alpha (the step's opacity, 0…1) and Ambient (the step's ambient radiance). Built once per volume.
    """
    with rebuilt_group(name, STEP_BUILDER) as tree:
        for sname, stype in (("Level", 'NodeSocketFloat'), ("Depth", 'NodeSocketFloat'),
                             ("Share", 'NodeSocketFloat'), ("Step", 'NodeSocketFloat'), ("Side", 'NodeSocketFloat'),
                             ("Spacing", 'NodeSocketFloat'), ("X", 'NodeSocketFloat'), ("Y", 'NodeSocketFloat'),
                             ("Parallax", 'NodeSocketVector'), ("Loop Colour", 'NodeSocketColor'),
                             ("Leg Colour", 'NodeSocketColor'), ("Use Chart", 'NodeSocketFloat'),
                             ("Ambient", 'NodeSocketColor')):
            new_socket(tree, sname, 'INPUT', stype)
        for sname, stype in (("Direction", 'NodeSocketVector'), ("Diffuse", 'NodeSocketColor'),
                             ("Specular", 'NodeSocketFloat'), ("Exponent", 'NodeSocketFloat')):
            new_socket(tree, sname, 'OUTPUT', stype)
        shadow_groups = q - BASE_CHANNELS // 4
        for k in range(shadow_groups):
            new_socket(tree, f"Shadow {k}", 'OUTPUT', 'NodeSocketColor')
            new_socket(tree, f"Shadow {k} A", 'OUTPUT', 'NodeSocketFloat')
        new_socket(tree, "Alpha", 'OUTPUT', 'NodeSocketFloat')
        new_socket(tree, "Ambient", 'OUTPUT', 'NodeSocketColor')
        g = Graph(tree)
        gi, go = g.node("NodeGroupInput"), g.node("NodeGroupOutput")
        rise = g.mul(gi.outputs["Step"], gi.outputs["Share"])  # box heights above the surface, toward the viewer
        depth = g.math('MULTIPLY_ADD', rise, gi.outputs["Side"], gi.outputs["Depth"])
        shifted = g.vmath('MULTIPLY_ADD', gi.outputs["Parallax"], g.combine(rise, rise, 0.0),
                          g.combine(gi.outputs["X"], gi.outputs["Y"], 0.0))
        tx, ty, _ = g.separate(g.vmath('FRACTION', shifted))
        node = g.node("ShaderNodeGroup", label="level")
        node.node_tree = level_group
        for socket, value in (("Level", gi.outputs["Level"]), ("Depth", depth), ("Spacing", gi.outputs["Spacing"]),
                              ("X", tx), ("Y", ty)):
            g.feed(node.inputs[socket], value)
        fields = [(node.outputs[f"Q{qi}"], node.outputs[f"Q{qi} A"]) for qi in range(q)]
        kd_mat, ks = fields[1]
        n_exp, loop, _ = g.separate(fields[2][0])
        chart_kd = g.vadd(g.scale(gi.outputs["Loop Colour"], loop),
                          g.scale(gi.outputs["Leg Colour"], g.sub(1.0, loop)))
        kd = g.vadd(kd_mat, g.scale(g.vmath('SUBTRACT', chart_kd, kd_mat), gi.outputs["Use Chart"]))
        total = None  # Σ of every shadow fraction: the mean shadow of the ambient term (Ambient holds the 1/S)
        for k, (c, a) in enumerate(fields[BASE_CHANNELS // 4:]):
            tree.links.new(c, go.inputs[f"Shadow {k}"])
            tree.links.new(a, go.inputs[f"Shadow {k} A"])
            s = g.add(g.dot(c, (1.0, 1.0, 1.0)), a)
            total = s if total is None else g.add(total, s)
        ambient = g.scale(g.vmul(gi.outputs["Ambient"], kd), total if total is not None else 1.0)
        for socket, value in (("Direction", g.normalize(fields[0][0])), ("Diffuse", kd), ("Specular", ks),
                              ("Exponent", n_exp), ("Alpha", g.math('MINIMUM', g.maximum(node.outputs["Opacity"], 0.0),
                                                                    1.0)),
                              ("Ambient", ambient)):
            tree.links.new(value, go.inputs[socket])
    return tree


def build_banks_group(name: str, groups: int):
    """Eq. 9.1 of one step toward one light, times its unnormalised shadow fraction Σ w_i f_i.

    Inputs in the tangent frame: Light (unit), View, Direction g (unit), Diffuse k_d, Specular k_s,
    Exponent N, Diffuse Power, the light's shadow weights in groups of four (W k: RGB, W k A) and the
    step's shadow fractions (Shadow k, Shadow k A). Output Colour ``(k_d D + k_s S) · Σ w_i f_i``.
    """
    with rebuilt_group(name, BANKS_BUILDER) as tree:
        for sname, stype in (("Light", 'NodeSocketVector'), ("View", 'NodeSocketVector'),
                             ("Direction", 'NodeSocketVector'), ("Diffuse", 'NodeSocketColor'),
                             ("Specular", 'NodeSocketFloat'), ("Exponent", 'NodeSocketFloat'),
                             ("Diffuse Power", 'NodeSocketFloat')):
            new_socket(tree, sname, 'INPUT', stype)
        for k in range(groups):
            for prefix in ("W", "Shadow"):
                new_socket(tree, f"{prefix} {k}", 'INPUT', 'NodeSocketColor')
                new_socket(tree, f"{prefix} {k} A", 'INPUT', 'NodeSocketFloat')
        new_socket(tree, "Colour", 'OUTPUT', 'NodeSocketColor')
        g = Graph(tree)
        gi, go = g.node("NodeGroupInput"), g.node("NodeGroupOutput")
        l_t, gdir = gi.outputs["Light"], gi.outputs["Direction"]
        c = g.dot(gdir, l_t)
        d = g.math('POWER', g.maximum(g.sub(1.0, g.mul(c, c)), 0.0), gi.outputs["Diffuse Power"])
        s = g.dot(gdir, g.normalize(g.vadd(l_t, gi.outputs["View"])))
        spec = g.math('POWER', g.maximum(g.sub(1.0, g.mul(s, s)), 0.0), g.mul(gi.outputs["Exponent"], 0.5))
        lit = None
        for k in range(groups):
            part = g.math('MULTIPLY_ADD', gi.outputs[f"W {k} A"], gi.outputs[f"Shadow {k} A"],
                          g.dot(gi.outputs[f"W {k}"], gi.outputs[f"Shadow {k}"]))
            lit = part if lit is None else g.add(lit, part)
        f = g.vadd(g.scale(gi.outputs["Diffuse"], d), g.mul(gi.outputs["Specular"], spec))
        tree.links.new(g.scale(f, lit if lit is not None else 1.0), go.inputs["Colour"])
    return tree


def build_light_group(name: str, directions, groups: int, steps: int = 1):
    """The per-light part of the Knit Volume group: eq. 9.1 times the shadow fraction, summed over the steps.

    Inputs in the tangent frame: Light (unit, toward the light), Irradiance, View, Diffuse Power, Tint and
    per step j (names suffixed ``" j"`` where ``steps`` > 1): Weight (the step's share of the pixel,
    front-to-back compositing), Direction g (unit), Diffuse k_d, Specular k_s, Exponent N and the shadow
    fractions in groups of four (Shadow k: directions 4k…4k+2 as RGB, Shadow k A: direction 4k+3).
    Output Radiance: ``E · tint / (π Σ w_i) · Σ_j Weight_j (k_d D + k_s S)_j Σ_i w_i f_ji``,
    w_i = max(⟨ω, d_i⟩, 0)⁴ — computed once per light, shared by the steps (:func:`build_banks_group`,
    built as ``name + " Banks"``). Used by both light modes.
    """
    dirs = np.zeros((4 * groups, 3))
    dirs[:len(directions)] = directions  # zero directions weigh nothing
    banks = build_banks_group(f"{name} Banks", groups)

    def suffix(j):
        return f" {j}" if steps > 1 else ""
    with rebuilt_group(name, LIGHT_BUILDER) as tree:
        for sname, stype in (("Light", 'NodeSocketVector'), ("Irradiance", 'NodeSocketColor'),
                             ("View", 'NodeSocketVector'), ("Diffuse Power", 'NodeSocketFloat'),
                             ("Tint", 'NodeSocketColor')):
            new_socket(tree, sname, 'INPUT', stype)
        for j in range(steps):
            for sname, stype in (("Weight", 'NodeSocketFloat'), ("Direction", 'NodeSocketVector'),
                                 ("Diffuse", 'NodeSocketColor'), ("Specular", 'NodeSocketFloat'),
                                 ("Exponent", 'NodeSocketFloat')):
                new_socket(tree, sname + suffix(j), 'INPUT', stype, 1.0 if sname == "Weight" else None)
            for k in range(groups):
                new_socket(tree, f"Shadow {k}{suffix(j)}", 'INPUT', 'NodeSocketColor')
                new_socket(tree, f"Shadow {k} A{suffix(j)}", 'INPUT', 'NodeSocketFloat')
        new_socket(tree, "Radiance", 'OUTPUT', 'NodeSocketColor')
        g = Graph(tree)
        gi, go = g.node("NodeGroupInput"), g.node("NodeGroupOutput")
        l_t = gi.outputs["Light"]
        lx, ly, lz = g.separate(l_t)
        weights, wsum = [], None
        for k in range(groups):
            tri = dirs[4 * k:4 * k + 3]  # three directions at once: (d0·ω, d1·ω, d2·ω)
            dots = g.vmath('SCALE', tuple(tri[:, 0]), scale=lx)
            dots = g.vmath('MULTIPLY_ADD', tuple(tri[:, 1]), ly, dots)
            dots = g.vmath('MULTIPLY_ADD', tuple(tri[:, 2]), lz, dots)
            w = g.vmath('MAXIMUM', dots, (0.0, 0.0, 0.0))
            w = g.vmul(w, w)
            w = g.vmul(w, w)  # the 4th power (SHADOW_POWER)
            w3 = g.math('POWER', g.maximum(g.dot(l_t, tuple(dirs[4 * k + 3])), 0.0), float(SHADOW_POWER))
            weights.append((w, w3))
            ws = g.add(g.dot(w, (1.0, 1.0, 1.0)), w3)
            wsum = ws if wsum is None else g.add(wsum, ws)
        total = None
        for j in range(steps):
            node = g.node("ShaderNodeGroup", label=f"step {j}")
            node.node_tree = banks
            for sname in ("Direction", "Diffuse", "Specular", "Exponent"):
                g.feed(node.inputs[sname], gi.outputs[sname + suffix(j)])
            for sname in ("Light", "View", "Diffuse Power"):
                g.feed(node.inputs[sname], gi.outputs[sname])
            for k, (w, w3) in enumerate(weights):
                g.feed(node.inputs[f"W {k}"], w)
                g.feed(node.inputs[f"W {k} A"], w3)
                g.feed(node.inputs[f"Shadow {k}"], gi.outputs[f"Shadow {k}{suffix(j)}"])
                g.feed(node.inputs[f"Shadow {k} A"], gi.outputs[f"Shadow {k} A{suffix(j)}"])
            part = g.scale(node.outputs["Colour"], gi.outputs["Weight" + suffix(j)])
            total = part if total is None else g.vadd(total, part)
        norm = g.div(1.0 / math.pi, g.maximum(wsum, 1e-30)) if wsum is not None else 1.0 / math.pi
        out = g.vmul(g.scale(g.vmul(total, gi.outputs["Irradiance"]), norm), gi.outputs["Tint"])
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

"""Flattened yarn sections and relaxed yarns (issue 11): areas, sweeps, periodicity, contact, energy, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.geometry.bezier import bezier_points, polyline_curve
from precompute.geometry.checks import is_watertight_modulo_period, periodicity_error, section_separation, \
    yarn_separation
from precompute.geometry.knit import KnitSpec, build_knit
from precompute.geometry.neighbours import NodeSet, near_pairs
from precompute.geometry.patterns import validate_pattern
from precompute.geometry.relax import RelaxFields, relax_yarns
from precompute.geometry.relax.driver import ContactList, energy_model
from precompute.geometry.relax.model import discretize
from precompute.geometry.sections import YarnSection, oriented_support, unit_half_axes
from precompute.geometry.textile import cover_factor, crimp, yarn_length
from precompute.geometry.tile import ClothTile
from precompute.geometry.tube import tube_mesh
from precompute.geometry.weave import WeaveSpec, build_weave, weave_curves
from precompute.geometry.yarn import YarnSpec, sweep
from precompute.presets import find, load
from precompute.tilefiles.strands import read_strands_json, strands_document, write_strands_json

L = 4.0


def polygon_area(xy):
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * abs(float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))


def straight(radius=0.3, section=None):
    n = 16
    pts = np.stack([np.arange(n) * (L / n), np.zeros(n), np.zeros(n)], axis=1)
    return dataclasses.replace(polyline_curve(pts, radius, 0, 0, shift=(L, 0, 0)), section=section)


# ---------------------------------------------------------------- sections


@pytest.mark.parametrize("shape", ["ellipse", "lenticular"])
@pytest.mark.parametrize("aspect", [1.0, 1.7, 3.5])
def test_section_keeps_the_yarn_area(shape, aspect):
    sec = YarnSection(shape, aspect)
    xy, normals = sec.boundary(np.linspace(0, 2 * np.pi, 4000, endpoint=False), 0.3)
    assert polygon_area(xy) == pytest.approx(np.pi * 0.09, rel=1e-4)
    a, b = sec.half_axes(0.3)
    assert a / b == pytest.approx(aspect, rel=1e-9)
    assert np.ptp(xy[:, 0]) == pytest.approx(2 * a, rel=1e-6) and np.ptp(xy[:, 1]) == pytest.approx(2 * b, rel=1e-6)
    # Outward unit normals, perpendicular to the outline.
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    tangent = np.roll(xy, -1, axis=0) - np.roll(xy, 1, axis=0)
    cos = np.abs(np.sum(tangent * normals, axis=1)) / np.linalg.norm(tangent, axis=1)
    assert np.median(cos) < 1e-3


def test_lens_lies_inside_the_ellipse_of_its_half_axes():
    for aspect in (1.2, 2.0, 4.0):
        lens = YarnSection("lenticular", aspect)
        a, b = lens.half_axes(1.0)
        x = np.linspace(-a, a, 501)
        assert np.all(lens.half_height_at(x, 1.0) <= b * np.sqrt(np.maximum(1 - (x / a) ** 2, 0)) + 1e-12)


@pytest.mark.parametrize("shape", ["ellipse", "lenticular"])
def test_map_disk_fills_the_section(shape):
    sec = YarnSection(shape, 2.5)
    rng = np.random.default_rng(3)
    r = np.sqrt(rng.uniform(0, 1, 20000)) * 0.3
    th = rng.uniform(0, 2 * np.pi, 20000)
    x, y = sec.map_disk(r * np.cos(th), r * np.sin(th), 0.3)
    assert np.all(np.abs(y) <= sec.half_height_at(x, 0.3) + 1e-12)
    if shape == "ellipse":  # area preserving: the points stay uniform (quarter counts equal)
        a, _ = sec.half_axes(0.3)
        assert abs(np.mean(np.abs(x) < 0.5 * a) - np.mean(np.abs(r * np.cos(th)) < 0.15)) < 0.01


def test_half_axis_derivatives_match_differences():
    e = np.array([1.05, 1.6, 3.0])
    for shape in ("ellipse", "lenticular"):
        a, b, da, db = unit_half_axes(shape, e)
        a2, b2, _, _ = unit_half_axes(shape, e + 1e-5)
        assert np.allclose((a2 - a) / 1e-5, da, rtol=1e-3) and np.allclose((b2 - b) / 1e-5, db, rtol=1e-3)
        assert np.allclose(a, [YarnSection(shape, v).half_axes(1.0)[0] for v in e])


def test_oriented_support_is_the_extent_of_the_section():
    rng = np.random.default_rng(0)
    c = rng.normal(size=(50, 3))
    d = rng.normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    a, b = np.full(50, 0.5), np.full(50, 0.2)
    h = oriented_support(a, b, d, c)[0]
    # Brute force: the section's outline in the plane normal to c, width horizontal.
    t = c / np.linalg.norm(c, axis=1, keepdims=True)
    w = np.stack([-t[:, 1], t[:, 0], np.zeros(50)], 1)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    u = np.cross(t, w)
    th = np.linspace(0, 2 * np.pi, 20000)
    pts = 0.5 * np.cos(th)[None, :, None] * w[:, None] + 0.2 * np.sin(th)[None, :, None] * u[:, None]
    brute = np.max(np.sum(pts * d[:, None], axis=2), axis=1)
    assert np.allclose(h, brute, atol=1e-6)


# ---------------------------------------------------------------- sweeps and tubes


@pytest.mark.parametrize("shape", ["ellipse", "lenticular"])
def test_flat_tube_encloses_the_round_volume(shape):
    mesh = tube_mesh(sweep(straight(0.3, YarnSection(shape, 2.0))), sides=96, period=(L, 1.0))
    assert is_watertight_modulo_period(mesh)
    v = mesh.vertices[mesh.faces]
    vol = np.sum(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])[:, 2] * v[:, :, 2].mean(1)) / 2
    assert vol == pytest.approx(np.pi * 0.09 * L, rel=2e-3)
    a, b = YarnSection(shape, 2.0).half_axes(0.3)
    assert np.ptp(mesh.vertices[:, 1]) == pytest.approx(2 * a, rel=1e-3)
    assert np.ptp(mesh.vertices[:, 2]) == pytest.approx(2 * b, rel=1e-3)


def test_fibres_follow_the_section():
    sec = YarnSection("ellipse", 3.0)
    spec = YarnSpec(plies=3, fibres_per_ply=24, ply_twist=0.5, fibre_twist=1.0)
    round_ = sweep(straight(0.3), spec)
    flat = sweep(straight(0.3, sec), spec)
    assert len(flat) == len(round_) and all(s.section is None for s in flat)
    p = np.concatenate([s.points for s in flat])
    a, b = sec.half_axes(0.3)
    # Every fibre centre lies inside the flattened section (y across, z up for a yarn along x).
    assert np.all((p[:, 1] / a) ** 2 + (p[:, 2] / b) ** 2 <= 1 + 1e-9)
    assert np.ptp(p[:, 1]) > 1.5 * np.ptp(np.concatenate([s.points for s in round_])[:, 1])
    solid = sweep(straight(0.3, sec))
    assert len(solid) == 1 and solid[0].section == sec


# ---------------------------------------------------------------- neighbours


def test_near_pairs_match_brute_force():
    spec = WeaveSpec(pattern="twill 2/1", warp_spacing=1.0, weft_spacing=0.9, warp_radius=0.22, weft_radius=0.2)
    curves, period = weave_curves(spec)
    system = discretize(curves, period, 0.1)
    p, nodes = system.points, system.nodes
    cutoff, exclude = 0.5, 0.7
    i, j, off = near_pairs(p, nodes, cutoff, exclude)
    found = {(a, b, round(o[0] / period[0]), round(o[1] / period[1])) for a, b, o in zip(i, j, off)}
    expect = set()
    for m in range(-3, 4):
        for n in range(-3, 4):
            o = np.array([m * period[0], n * period[1], 0.0])
            d = np.linalg.norm(p[None, :] + o - p[:, None], axis=2)
            for a, b in zip(*np.nonzero(d < cutoff)):
                if (m, n) < (0, 0) or ((m, n) == (0, 0) and a >= b):
                    continue
                if nodes.yarn[a] == nodes.yarn[b]:
                    sh = nodes.shift[nodes.yarn[a]]
                    q = (o[:2] @ sh[:2]) / (sh[:2] @ sh[:2])
                    if np.allclose(o[:2], round(q) * sh[:2]):
                        along = abs(nodes.arc[a] - nodes.arc[b] - round(q) * nodes.length[nodes.yarn[a]])
                        if along < exclude:
                            continue
                expect.add((a, b, m, n))
    assert found == expect and len(found) > 100


# ---------------------------------------------------------------- energy


def test_energy_gradient_matches_finite_differences():
    spec = WeaveSpec(pattern="twill 2/2", warp_radius=0.2, weft_radius=0.18, section="ellipse")
    curves, period = weave_curves(spec, (1.1, 1.2), 1.0)
    fields = RelaxFields(relax=True, section="ellipse", flattening=2.0, section_smoothing=3.0, pressing=0.5)
    system = discretize(curves, period, 0.1)
    model = dataclasses.replace(energy_model(system, fields, np.ones(len(curves))), activation=0.12, barrier=10.0)
    rng = np.random.default_rng(1)
    x = system.points + rng.normal(0, 0.003, system.points.shape)
    # One aspect per node: the yarns' start aspects and more, varying along the yarns.
    e = np.linspace(1.1, 1.3, len(curves))[system.node_yarn()] + 0.03 * rng.uniform(0, 1, system.n_nodes)
    assert model.smoothing is not None and model.compression is not None and model.pressing is not None
    contact = ContactList(model, 0.1)
    contact.update(x, e)
    ev = model.evaluate(x, e, contact.pairs)
    assert np.isfinite(ev.energy) and ev.parts["contact"] > 0
    h = 1e-6
    for k in list(np.flatnonzero(ev.force > 0)[:6]) + [0, 17]:
        for ax in range(3):
            xp, xm = x.copy(), x.copy()
            xp[k, ax] += h
            xm[k, ax] -= h
            fd = (model.evaluate(xp, e, contact.pairs).energy - model.evaluate(xm, e, contact.pairs).energy) / (2 * h)
            assert fd == pytest.approx(ev.gradient[k, ax], rel=1e-5, abs=1e-7)
    for k in list(np.flatnonzero(ev.force > 0)[:6]) + [0, 17, system.n_nodes - 1]:
        ep, em = e.copy(), e.copy()
        ep[k] += h
        em[k] -= h
        fd = (model.evaluate(x, ep, contact.pairs).energy - model.evaluate(x, em, contact.pairs).energy) / (2 * h)
        assert fd == pytest.approx(ev.gradient_aspect[k], rel=1e-5, abs=1e-7)


# ---------------------------------------------------------------- relaxed weaves and knits


WEAVE = dict(pattern="twill 2/2", warp_spacing=1.0, weft_spacing=1.0, warp_radius=0.25, weft_radius=0.25)


@pytest.fixture(scope="module")
def relaxed_weave():
    spec = WeaveSpec(**WEAVE, relax=True, section="ellipse", flattening=3.0)
    return spec, build_weave(spec)


def test_relaxed_weave_is_periodic_and_apart(relaxed_weave):
    spec, tile = relaxed_weave
    assert periodicity_error(tile) <= 1e-6 * float(tile.period.max())
    assert section_separation(tile) > 0 and yarn_separation(tile) > 0
    assert all(c.section is not None and c.section.shape == "ellipse" for c in tile.yarns)
    assert tile.params["relax"]["converged"]


def test_relaxed_weave_energy_decreases_and_lengths_hold(relaxed_weave):
    spec, _ = relaxed_weave
    curves, period = weave_curves(WeaveSpec(**WEAVE, section="ellipse"))
    res = relax_yarns(curves, period, spec)
    assert len(res.energies) > 10 and np.all(np.diff(res.energies) <= 0)
    assert res.energies[-1] < res.energies[0]
    assert np.all(np.abs(res.length_ratio - 1.0) <= spec.stretch)
    assert res.min_gap > 0
    # Flattened by the crossings, within the bound.
    assert np.all(res.aspect > 1.02) and np.all(res.aspect <= 4.0)


def test_same_inputs_same_bytes(relaxed_weave):
    spec, tile = relaxed_weave
    again = build_weave(spec)
    assert all(a.control.tobytes() == b.control.tobytes() for a, b in zip(tile.yarns, again.yarns))
    assert [c.section for c in tile.yarns] == [c.section for c in again.yarns]


def test_parametric_weave_unchanged_without_relax():
    plain = build_weave(WeaveSpec(**WEAVE))
    off = build_weave(WeaveSpec(**WEAVE, relax=False, bending=3.0))
    assert all(a.control.tobytes() == b.control.tobytes() for a, b in zip(plain.yarns, off.yarns))
    assert all(c.section is None for c in plain.yarns)
    assert "relax" not in WeaveSpec(**WEAVE).to_dict() and WeaveSpec(**WEAVE, relax=True).to_dict()["relax"]
    # The relaxation-only keys leave a parametric tile as it was, weave and knit.
    tuned = build_weave(WeaveSpec(**WEAVE, section_smoothing=0.5, pressing=3.0, flattening=50.0, weft_tension=2.0))
    assert all(a.control.tobytes() == b.control.tobytes() for a, b in zip(plain.yarns, tuned.yarns))
    knit = dict(stitch="jersey", stitches=2, yarn_radius=0.1)
    k0, k1 = build_knit(KnitSpec(**knit)), build_knit(KnitSpec(**knit, pressing=7.0, loop_length=2.0,
                                                                  section_smoothing=1.0))
    assert all(a.control.tobytes() == b.control.tobytes() for a, b in zip(k0.yarns, k1.yarns))
    assert [s.points.tobytes() for s in k0.strands] == [s.points.tobytes() for s in k1.strands]
    assert "pressing" not in KnitSpec(**knit).to_dict() and "section_smoothing" not in KnitSpec(**knit).to_dict()


def crimp_of(tile, ids):
    """Mean crimp (centreline length / period - 1) of the yarns ``ids``."""
    out = []
    for k in ids:
        c = tile.yarns[k]
        p = c.control
        t = np.linspace(0, 1, 33)[:, None, None]
        pts = ((1 - t) ** 3 * p[:, 0] + 3 * (1 - t) ** 2 * t * p[:, 1] + 3 * (1 - t) * t ** 2 * p[:, 2]
               + t ** 3 * p[:, 3])
        length = np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=2))
        out.append(length / np.linalg.norm(c.shift) - 1.0)
    return float(np.mean(out))


def test_tension_balance_moves_the_crimp():
    """A tighter warp straightens and the weft crimps around it (crimp interchange)."""
    base = dict(WEAVE, pattern="plain", relax=True)
    tight_warp = build_weave(WeaveSpec(**base, warp_tension=4.0, weft_tension=1.0))
    tight_weft = build_weave(WeaveSpec(**base, warp_tension=1.0, weft_tension=4.0))
    warps, wefts = range(2), range(2, 4)
    assert crimp_of(tight_warp, warps) < crimp_of(tight_warp, wefts)
    assert crimp_of(tight_weft, wefts) < crimp_of(tight_weft, warps)


def test_dense_flattened_weave_builds():
    """Yarns too thick for the round skeleton start from a looser (lifted) one and relax without touching."""
    dense = dict(pattern="plain", warp_spacing=1.0, weft_spacing=1.0, warp_radius=0.32, weft_radius=0.32)
    with pytest.raises(InputError, match="interpenetrate"):
        build_weave(WeaveSpec(**dense))
    tile = build_weave(WeaveSpec(**dense, relax=True, section="lenticular", flattening=3.0, relax_iterations=150))
    assert section_separation(tile) > 0 and periodicity_error(tile) <= 1e-6
    assert all(c.section.shape == "lenticular" and c.section.aspect >= 1.0 for c in tile.yarns)
    with pytest.raises(InputError, match="do not fit"):
        build_weave(WeaveSpec(**dict(dense, warp_radius=0.6), relax=True, section="ellipse"))


def test_relax_is_unit_free():
    spec = WeaveSpec(**dict(WEAVE, pattern="plain"), relax=True, section="ellipse")
    big = WeaveSpec(**{k: (v * 1000 if k.endswith(("spacing", "radius")) else v)
                       for k, v in dict(WEAVE, pattern="plain").items()}, relax=True, section="ellipse")
    a, b = build_weave(spec), build_weave(big)
    # Same shape to a thousandth of the yarn radius (round-off differs between the units).
    for ca, cb in zip(a.yarns, b.yarns):
        assert np.max(np.abs(ca.control * 1000 - cb.control)) < 1e-3 * 250
        assert ca.section.aspect == pytest.approx(cb.section.aspect, rel=1e-4)


@pytest.fixture(scope="module")
def relaxed_jersey():
    spec = KnitSpec(stitch="jersey", stitches=2, yarn_radius=0.11, relax=True, section="ellipse", flattening=3.0)
    return spec, build_knit(spec, YarnSpec(plies=2, fibres_per_ply=8, ply_twist=1.0))


def test_relaxed_jersey(relaxed_jersey):
    spec, tile = relaxed_jersey
    assert periodicity_error(tile) <= 1e-6 * float(tile.period.max())
    assert section_separation(tile) > 0
    r = tile.params["relax"]
    assert r["length_change"] <= spec.stretch
    per = tile.yarns[0].n_segments // (8 * 2)
    assert len(tile.params["segment_roles"]) == 8 * per
    # Materials follow the skeleton's legs and loops.
    assert set(np.unique(tile.yarns[0].materials)) == {spec.leg_material, spec.loop_material}
    # Strands still periodic and split at the material changes.
    assert all(s.shift is None for s in tile.strands)
    skeleton = build_knit(dataclasses.replace(spec, relax=False))
    assert tile.period.tolist() == skeleton.period.tolist()


def test_relax_refuses_open_yarns():
    c = polyline_curve(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]), 0.1, 0)
    with pytest.raises(InputError, match="periodic"):
        relax_yarns([c], (2.0, 1.0), RelaxFields(relax=True))


def test_relax_keys_are_checked():
    with pytest.raises(InputError, match="section"):
        WeaveSpec(section="square")
    with pytest.raises(InputError, match="stretch"):
        KnitSpec(stretch=0.5)
    assert KnitSpec(relax=True).to_dict()["relax"] is True and "bending" not in KnitSpec().to_dict()


def test_node_set_is_the_topology():
    curves, period = weave_curves(WeaveSpec(**WEAVE))
    system = discretize(curves, period, 0.1)
    assert isinstance(system.nodes, NodeSet)
    lengths = system.yarn_lengths(system.points)
    assert np.allclose(lengths, system.nodes.length)
    closed = ClothTile("weave", period, curves, ())
    assert periodicity_error(closed) < 1e-12


# ---------------------------------------------------------------- cover of the shipped presets


def preset_spec(name, **relax):
    p = load(find(name))
    spec = p.weave if p.weave is not None else p.knit
    return dataclasses.replace(spec, **relax)


@pytest.mark.slow
def test_relaxed_denim_covers_97_percent():
    """The shipped denim relaxed (its own relax keys, elliptical sections) covers >= 97 % seen from above.

    Measured: 0.86 parametric (round) → 0.98 relaxed; the warp crimps around the tighter weft (warp crimp
    about 3× the weft's, as in real denim) and its flattened sections close the gaps.
    """
    parametric = build_weave(preset_spec("denim-twill", relax=False, section="round"))  # the shipped one relaxes
    relaxed = build_weave(preset_spec("denim-twill", relax=True, section="ellipse"))
    r = relaxed.params["relax"]
    assert r["converged"] and section_separation(relaxed) > 0
    assert periodicity_error(relaxed) <= 1e-6 * float(relaxed.period.max())
    assert r["length_change"] <= 0.02
    assert cover_factor(parametric) < 0.9 <= 0.97 <= cover_factor(relaxed)
    c = crimp(relaxed)
    assert c["warp"] > 2 * c["weft"] > 0
    # The warps are flattened more than the wefts, and their width varies along them.
    C = 4
    warp = [y.section for y in relaxed.yarns[:C]]
    assert min(s.aspect for s in warp) > max(y.section.aspect for y in relaxed.yarns[C:]) > 1.1
    assert all(s.profile and s.widest > min(s.profile) for s in warp)


def leg_angles(tile):
    """Inclination (degrees) from the wale of every leg: a line x(y) fitted to the yarn's points within ±0.35
    course spacings of its course's centre (each contiguous run of such points is one leg)."""
    h = tile.period[1] / len(tile.yarns)
    out = []
    for c in tile.yarns:
        pts = bezier_points(c, 32)
        m = np.abs(pts[:, 1] - (c.yarn + 0.5) * h) < 0.35 * h
        run = np.cumsum(np.concatenate([[0], np.diff(m.astype(int)) == 1]))
        for k in np.unique(run[m]):
            q = pts[m & (run == k)]
            if len(q) >= 4:
                out.append(np.degrees(np.arctan(np.polyfit(q[:, 1], q[:, 0], 1)[0])))
    return np.array(out)


def test_relaxed_jersey_covers_90_percent():
    """The shipped jersey relaxed with its own keys (the machine's 3.2 mm loop, pressed flat) covers >= 90 %.

    Measured: 0.82 parametric → 0.914 relaxed; the legs flatten where they cross the loops below (aspect up
    to 2.2, mean 1.79), the fabric is about 1.5 yarn diameters thick, both courses alike.
    """
    parametric = build_knit(preset_spec("jersey-wool", relax=False, section="round"))  # the shipped one relaxes
    spec = preset_spec("jersey-wool", relax=True, section="ellipse")
    relaxed = build_knit(spec)
    r = relaxed.params["relax"]
    assert r["converged"] and section_separation(relaxed) > 0 and r["length_change"] <= spec.stretch
    assert periodicity_error(relaxed) <= 1e-6 * float(relaxed.period.max())
    assert yarn_length(relaxed.yarns[0]) == pytest.approx(3.2e-3, rel=spec.stretch)  # one stitch of 3.2 mm
    assert cover_factor(parametric) < 0.85 and cover_factor(relaxed) >= 0.90
    assert r["aspect_range"][1] > 1.5 > r["aspect_range"][0]  # flattened at the crossings, rounder between
    assert r["aspect"][0] == pytest.approx(r["aspect"][1], rel=1e-3)  # the two courses stay alike
    assert thickness(relaxed) < 0.7 * thickness(parametric)
    # The V: every leg inclined 20–30° from the wale, the two legs of a loop mirror images.
    legs = leg_angles(relaxed)
    assert len(legs) == 4 and np.all((np.abs(legs) > 20) & (np.abs(legs) < 30))
    assert np.sum(legs > 0) == np.sum(legs < 0) == 2
    again = build_knit(spec)  # same inputs, same bytes (sections included)
    assert all(a.control.tobytes() == b.control.tobytes() and a.section == b.section
               for a, b in zip(relaxed.yarns, again.yarns))


def test_relaxed_gauze_stays_open():
    """A loose gauze keeps its geometric cover 1 - (1 - 2a_w/s_w)(1 - 2a_f/s_f) within 5 %."""
    spec = preset_spec("gauze", relax=True, section="ellipse", flattening=3.0)
    tile = build_weave(spec)
    C = len(validate_columns(spec))
    aw = tile.yarns[0].section.half_axes(spec.warp_radius)[0]
    af = tile.yarns[C].section.half_axes(spec.weft_radius)[0]
    estimate = 1 - (1 - 2 * aw / spec.warp_spacing) * (1 - 2 * af / spec.weft_spacing)
    assert cover_factor(tile) == pytest.approx(estimate, rel=0.05)
    assert estimate < 0.4


def validate_columns(spec):
    return validate_pattern(spec.pattern)[0]


def test_section_separation_agrees_with_the_round_brute_force():
    """For round yarns the separating-axis check finds the brute-force clearance (centreline distance - 2r)."""
    for pattern in ("plain", "twill 2/1"):
        tile = build_weave(WeaveSpec(pattern=pattern, warp_spacing=1.0, weft_spacing=0.9, warp_radius=0.22,
                                     weft_radius=0.2))
        brute = yarn_separation(tile)
        assert section_separation(tile) == pytest.approx(brute, abs=0.01 * 0.2)
        # Flattened: the same curves with ellipses of aspect 1 are the round yarns.
        ones = ClothTile("weave", tile.period, [dataclasses.replace(c, section=YarnSection("ellipse", 1.0))
                                                for c in tile.yarns], ())
        assert section_separation(ones) == pytest.approx(brute, abs=0.01 * 0.2)


# ---------------------------------------------------------------- sections varying along the yarn


def test_profile_interpolates_along_the_knots():
    sec = YarnSection.along("ellipse", [1.0, 2.0, 3.0, 2.0])
    assert sec.aspect == pytest.approx(2.0) and sec.widest == 3.0
    assert np.allclose(sec.aspect_at([0, 0.5, 1, 2.25, 3.5, 4, 4.5, -0.5]), [1, 1.5, 2, 2.75, 1.5, 1, 1.5, 1.5])
    assert YarnSection.along("ellipse", [1.5, 1.5]) == YarnSection("ellipse", 1.5)  # constant: no profile
    with pytest.raises(InputError, match="aspect"):
        YarnSection.along("lenticular", [1.0, 0.5])


@pytest.mark.parametrize("shape", ["ellipse", "lenticular"])
def test_profiled_rings_are_the_uniform_sections(shape):
    """Ring k of a profiled section is the uniform section of the aspect at knot k (same area, same outline)."""
    prof = [1.0, 1.6, 2.7, 1.3]
    sec = YarnSection.along(shape, prof)
    th = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    xy, nxy = sec.rings(th, 0.3, 4)
    assert xy.shape == (4, 2000, 2)
    for k, e in enumerate(prof):
        ref, nref = YarnSection(shape, e).boundary(th, 0.3)
        assert np.allclose(xy[k], ref, atol=1e-12) and np.allclose(nxy[k], nref, atol=1e-9)
        assert polygon_area(xy[k]) == pytest.approx(np.pi * 0.09, rel=1e-4)
    x, y = sec.map_disk(np.full(4, 0.1), np.full(4, 0.2), 0.3, np.array(prof))
    for k, e in enumerate(prof):
        assert np.allclose([x[k], y[k]], np.array(YarnSection(shape, e).map_disk(0.1, 0.2, 0.3), float), atol=1e-12)


def test_profiled_tube_and_fibres_follow_the_width():
    """A straight yarn wide at one end and round at the other: its tube's width follows the profile and the
    fibres stay inside the local section."""
    c = straight(0.3)
    prof = 1.0 + 1.5 * (1 - np.cos(2 * np.pi * np.arange(c.n_segments) / c.n_segments)) / 2
    curve = dataclasses.replace(c, section=YarnSection.along("ellipse", prof))
    mesh = tube_mesh(sweep(curve), sides=64, period=(L, 1.0))
    assert is_watertight_modulo_period(mesh)
    v = mesh.vertices[mesh.faces]
    vol = np.sum(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])[:, 2] * v[:, :, 2].mean(1)) / 2
    assert vol == pytest.approx(np.pi * 0.09 * L, rel=5e-3)  # every ring has the round area
    widest = YarnSection("ellipse", 2.5).half_axes(0.3)[0]
    assert np.max(np.abs(mesh.vertices[:, 1])) == pytest.approx(widest, rel=2e-3)
    near0 = np.abs(mesh.vertices[:, 0]) < 0.02
    assert np.max(np.abs(mesh.vertices[near0, 1])) == pytest.approx(0.3, rel=2e-2)
    fibres = sweep(curve, YarnSpec(plies=1, fibres_per_ply=30, fibre_twist=1.0))
    p = np.concatenate([s.points for s in fibres])
    e = curve.section.aspect_at(p[:, 0] / (L / c.n_segments))
    a, b, _, _ = unit_half_axes("ellipse", e)
    assert np.all((p[:, 1] / (0.3 * a)) ** 2 + (p[:, 2] / (0.3 * b)) ** 2 <= 1 + 1e-6)


def test_separation_reads_the_profile():
    """Two parallel yarns, each wide at one knot: apart where only one is wide, touching where both are."""
    a = straight(0.3)
    K = a.n_segments
    sep = 0.8
    b = dataclasses.replace(a, control=a.control + [0, sep, 0], yarn=1)
    wide = 0.3 * np.sqrt(2.4)  # half-width at aspect 2.4 (a yarn along x widens across y)

    def profile(k):
        return [2.4 if i == k else 1.0 for i in range(K)]

    mk = lambda k, c: dataclasses.replace(c, section=YarnSection.along("ellipse", profile(k)))
    apart = ClothTile("weave", (L, 4.0), [mk(3, a), mk(9, b)], ())
    touching = ClothTile("weave", (L, 4.0), [mk(3, a), mk(3, b)], ())
    assert section_separation(apart) == pytest.approx(sep - wide - 0.3, abs=1e-6)
    assert section_separation(touching) == pytest.approx(sep - 2 * wide, abs=1e-6) and sep - 2 * wide < 0


# ---------------------------------------------------------------- a knit's loop length


def test_loop_length_is_kept_and_ignored_without_relax():
    """A relaxed knit keeps the given yarn length per stitch (within the stretch); without relax it is unused."""
    base = dict(stitch="jersey", stitches=1, rows=1, yarn_radius=0.1)
    skeleton = build_knit(KnitSpec(**base))
    own = yarn_length(skeleton.yarns[0])
    assert build_knit(KnitSpec(**base, loop_length=0.9 * own)).yarns[0].control.tobytes() == \
        skeleton.yarns[0].control.tobytes()
    spec = KnitSpec(**base, relax=True, loop_length=0.9 * own)
    tile = build_knit(spec)
    assert tile.params["relax"]["length_change"] <= spec.stretch and section_separation(tile) > 0
    assert yarn_length(tile.yarns[0]) == pytest.approx(0.9 * own, rel=spec.stretch)
    assert periodicity_error(tile) <= 1e-6 * float(tile.period.max())
    with pytest.raises(InputError, match="0.5..2"):
        build_knit(KnitSpec(**base, relax=True, loop_length=0.3 * own))
    assert "loop_length" not in KnitSpec(**base).to_dict() and KnitSpec(**base, loop_length=3.0).to_dict()["loop_length"]


def test_strands_file_keeps_the_width_profile(tmp_path):
    """A relaxed yarn's varying section survives the strands JSON file (solid strands and bare centrelines)."""
    c = straight(0.3)
    prof = 1.0 + np.arange(c.n_segments) % 3 * 0.4
    curve = dataclasses.replace(c, section=YarnSection.along("ellipse", prof))
    tile = ClothTile("weave", (L, 1.0), [curve], tuple(sweep(curve)))
    back = read_strands_json(write_strands_json(tmp_path / "t.json", tile))
    s, r = tile.strands[0], back.strands[0]
    assert r.section.profile == pytest.approx(s.section.profile) and len(r.section.profile) == len(r.points)
    bare = strands_document(ClothTile("weave", (L, 1.0), [curve], ()), samples=4)["strands"][0]
    assert len(bare["section"]["profile"]) == len(bare["points"]) == 4 * c.n_segments
    assert bare["section"]["profile"][::4] == pytest.approx(list(prof))



# ---------------------------------------------------------------- pressing


def thickness(tile):
    z = np.concatenate([c.control[:, :, 2].ravel() for c in tile.yarns])
    return float(np.ptp(z))


def test_pressing_compacts_the_jersey():
    """A light pressure towards the mid-plane makes the jersey thinner and closes part of its holes, the yarns
    keeping their length within the stretch (measured: cover 0.855 → 0.880, thickness −30 %)."""
    base = dict(relax=True, section="ellipse", flattening=100.0, loop_length=0.0, section_smoothing=10.0,
                relax_iterations=400)
    free = build_knit(preset_spec("jersey-wool", **base, pressing=0.0))
    pressed = build_knit(preset_spec("jersey-wool", **base, pressing=0.1))
    r = pressed.params["relax"]
    assert r["converged"] and r["length_change"] <= 0.02 and section_separation(pressed) > 0
    assert thickness(pressed) < 0.85 * thickness(free)
    assert cover_factor(pressed) > cover_factor(free) + 0.015
    assert pressed.params["relax"]["energy"] > 0 and "pressing" in pressed.params["knit"]


def test_relaxed_yarns_touching_between_nodes_are_refused():
    """Pressed too hard, the jersey buckles and its curves sag into each other between the nodes: one clear error."""
    with pytest.raises(InputError, match="touch between their nodes"):
        build_knit(preset_spec("jersey-wool", relax=True, section="ellipse", flattening=100.0, pressing=1.0,
                               loop_length=0.0, section_smoothing=10.0, relax_iterations=2000))


@pytest.mark.parametrize("name", ["rib-1x1", "purl", "garter", "chunky-knit", "fine-jersey"])
def test_shipped_knits_relax_with_their_keys(name):
    """Every shipped knit relaxes with its own keys (its loop length, pressed flat): apart, periodic, its yarn
    length within the stretch of the given loop, flattened legs, and more cover than its skeleton."""
    parametric = build_knit(preset_spec(name))
    spec = preset_spec(name, relax=True, section="ellipse")
    tile = build_knit(spec)
    r = tile.params["relax"]
    assert r["converged"] and r["length_change"] <= spec.stretch and section_separation(tile) > 0
    assert periodicity_error(tile) <= 1e-6 * float(tile.period.max())
    stitches = tile.yarns[0].shift[0] / spec.stitch_width
    assert yarn_length(tile.yarns[0]) == pytest.approx(stitches * spec.loop_length, rel=spec.stretch)
    assert r["aspect_range"][1] > 1.5
    assert cover_factor(tile) > cover_factor(parametric) + 0.03

"""Textile units and measures: counts → metres, Peirce's plain weave by hand, tightness, areal density,
unit-free bakes."""

from __future__ import annotations

import copy
import json
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from precompute import bake, bundle, presets
from precompute.core.errors import InputError, PresetError
from precompute.core.images import read_image
from precompute.geometry import textile
from precompute.geometry.bezier import bezier_points, polyline_curve
from precompute.geometry.knit import KnitSpec, build_knit
from precompute.geometry.sections import YarnSection
from precompute.geometry.tile import ClothTile, YarnCurve
from precompute.geometry.weave import WeaveSpec, build_weave
from precompute.geometry.yarn import YarnSpec
from tests.precompute.cli_capture import run_main

MATS = [{"name": "a", "albedo": [0.6, 0.3, 0.2], "specular": 0.1, "exponent": 20.0},
        {"name": "b", "albedo": [0.2, 0.3, 0.6], "specular": 0.05, "exponent": 10.0}]
#: Lengths derived from textile units are rounded to 6 significant digits (presets/textile.py).
DERIVED = 1e-5
TINY_BAKE = {"directions": 16, "bounces": 1, "brdf_lights": 3, "brdf_views": 3, "btf_views": 2, "btf_lights": 2,
             "btf_resolution": 8, "shadow_regions": 6}


def weave_preset(**weave) -> dict:
    w = {"pattern": "plain", "ends_per_cm": 20, "picks_per_cm": 16, **weave}
    return {"schema": 1, "name": "t", "weave": w, "yarn": {"tex": 30.0, "fibre": "cotton"}, "materials": MATS}


# ----------------------------------------------------------------- units
def test_yarn_counts_convert_to_tex():
    assert textile.tex_from(tex=20) == 20.0
    assert textile.tex_from(denier=150) == pytest.approx(150 / 9)
    # Ne 20: 20 hanks of 840 yd per pound → 453.59237 g / (20 · 768.096 m) · 1000 = 29.53 tex.
    assert textile.tex_from(ne=20) == pytest.approx(453.59237 / (20 * 840 * 0.9144) * 1000)
    assert textile.tex_from() is None
    with pytest.raises(InputError, match="give one yarn count"):
        textile.tex_from(tex=20, ne=30)


def test_yarn_diameter_from_tex_fibre_density_and_packing():
    # 70 tex = 70 g/km = 7e-5 kg/m; cotton 1520 kg/m³ at packing 0.6: area 7e-5 / 912 m², d = 2√(A/π) = 0.3126 mm.
    area = 7e-5 / (1520 * 0.6)
    assert textile.yarn_diameter(70, 1.52, 0.6) == pytest.approx(2 * math.sqrt(area / math.pi), rel=1e-12)
    assert textile.yarn_diameter(70, 1.52, 0.6) == pytest.approx(3.126e-4, rel=1e-3)
    assert textile.FIBRE_DENSITY["wool"] == 1.31 and textile.FIBRE_DENSITY["silk"] == 1.34
    assert textile.FIBRE_DENSITY["cotton"] == 1.52 and textile.FIBRE_DENSITY["polyester"] == 1.38
    with pytest.raises(InputError):
        textile.yarn_diameter(70, 1.52, 0.0)


def test_munden_counts_and_tightness_factor():
    w, c = textile.munden_counts(5.0)  # 5 mm = 0.5 cm loops
    assert (w, c) == pytest.approx((3.8 / 0.5, 5.0 / 0.5))
    assert textile.tightness_factor(25.0, 3.5) == pytest.approx(5.0 / 3.5)
    assert textile.spacing(25) == pytest.approx(0.0004)


def test_a_preset_in_textile_units_is_in_metres():
    p = presets.from_dict(weave_preset(warp_tex=40.0))
    assert p.units == "m" and p.textile is not None
    w = p.weave
    assert w.warp_spacing == pytest.approx(0.01 / 20, rel=DERIVED)
    assert w.weft_spacing == pytest.approx(0.01 / 16, rel=DERIVED)
    assert 2 * w.warp_radius == pytest.approx(textile.yarn_diameter(40.0, 1.52, 0.6), rel=DERIVED)
    assert 2 * w.weft_radius == pytest.approx(textile.yarn_diameter(30.0, 1.52, 0.6), rel=DERIVED)
    d = p.to_dict()
    assert d["weave"]["ends_per_cm"] == 20 and "warp_spacing" not in d["weave"] and d["yarn"]["tex"] == 30.0
    q = presets.from_dict(d)
    assert q == p and q.digest() == p.digest()
    # An explicit fibre density and packing change the yarn, not the spacing.
    d2 = weave_preset()
    d2["yarn"].update(fibre="wool", fibre_density=1.0, packing=0.5)
    w2 = presets.from_dict(d2).weave
    assert 2 * w2.warp_radius == pytest.approx(textile.yarn_diameter(30.0, 1.0, 0.5), rel=DERIVED)
    # Presets without textile keys keep their meaning.
    assert presets.load(presets.find("plain-weave-cotton")).units in (None, "m")


@pytest.mark.parametrize("change,message", [
    (lambda d: d["weave"].update(warp_spacing=0.001), "weave.warp_spacing: a preset in textile units derives it"),
    (lambda d: d["weave"].pop("picks_per_cm"), "weave.picks_per_cm: missing"),
    (lambda d: d["yarn"].pop("tex"), "weave.warp_tex: no warp yarn count"),
    (lambda d: d["yarn"].update(ne=30), "give one yarn count of tex, ne, denier"),
    (lambda d: d["weave"].update(warp_tex=20, warp_denier=100), "give one warp count"),
    (lambda d: d["yarn"].update(fibre="mohair"), "yarn.fibre"),
    (lambda d: d["yarn"].update(packing=1.5), "yarn.packing"),
    (lambda d: d["weave"].update(ends_per_cm=-3), "weave.ends_per_cm"),
    (lambda d: d["weave"].update(ends_per_cm=1000), "do not fit their spacing"),
])
def test_textile_key_problems(change, message):
    d = copy.deepcopy(weave_preset())
    change(d)
    with pytest.raises(PresetError) as info:
        presets.from_dict(d)
    assert any(message in p for p in info.value.problems), info.value.problems


def test_a_knit_in_textile_units():
    d = {"schema": 1, "name": "k", "knit": {"stitch": "jersey", "loop_length_mm": 5.0, "leg_material": 0,
                                            "loop_material": 0, "rows": 2},
         "yarn": {"tex": 25.0, "fibre": "wool"}, "materials": MATS[:1]}
    p = presets.from_dict(d)
    k = p.knit
    wales, courses = textile.munden_counts(5.0)
    assert k.stitch_width == pytest.approx(0.01 / wales, rel=DERIVED)
    assert k.stitch_height == pytest.approx(0.01 / courses, rel=DERIVED)
    assert 2 * k.yarn_radius == pytest.approx(textile.yarn_diameter(25.0, 1.31, 0.6), rel=DERIVED)
    assert k.loop_depth == pytest.approx(0.3 * k.stitch_width, rel=DERIVED)
    assert presets.from_dict(p.to_dict()) == p
    # The loop length measured on the geometry and the tightness factor √tex / l(mm).
    cloth = p.cloth()
    per_stitch = np.mean([np.sum(np.linalg.norm(np.diff(np.concatenate([q, q[:1] + y.shift]), axis=0), axis=1))
                          for y in cloth.yarns for q in [bezier_points(y, 400)]])
    assert textile.loop_length(cloth) == pytest.approx(per_stitch, rel=1e-5)
    r = p.textile_report(cloth, resolution=32)
    assert r.tightness == pytest.approx(math.sqrt(25.0) / (r.loop_length * 1000))
    assert r.crimp == {} and r.units == "m"
    # Relaxed with the given stitch length as its loop_length (metres), the tile keeps it (within the allowed
    # stretch): the measured tightness factor is the nominal √tex / l, the areal density Munden's tex·l·c·w.
    d_relaxed = copy.deepcopy(d)
    d_relaxed["knit"].update(relax=True, section="ellipse", loop_length=0.005)
    relaxed = presets.from_dict(d_relaxed)
    rr = relaxed.textile_report(resolution=32)
    assert rr.loop_length == pytest.approx(0.005, rel=relaxed.knit.stretch)
    assert rr.tightness == pytest.approx(math.sqrt(25.0) / 5.0, rel=relaxed.knit.stretch)
    assert rr.areal_density == pytest.approx(25.0 * rr.loop_length * courses * wales * 1e4 / 1000, rel=1e-3)
    # Areal density: mass of the courses over the tile area.
    assert r.areal_density == pytest.approx(25.0 * per_stitch * 2 / 1000 / (k.stitch_width * 2 * k.stitch_height)
                                            * 1, rel=1e-5)


# ----------------------------------------------------------------- Peirce's plain weave by hand
@pytest.mark.parametrize("crimp", [0.0, 0.5])
def test_cover_from_above_is_peirces_c1_plus_c2_minus_c1c2(crimp):
    spec = WeaveSpec(pattern="plain", warp_spacing=1.0, weft_spacing=1.4, warp_radius=0.15, weft_radius=0.2,
                     crimp=crimp)
    tile = build_weave(spec)
    c1, c2 = 2 * 0.15 / 1.0, 2 * 0.2 / 1.4
    assert textile.cover_factor(tile, resolution=160) == pytest.approx(c1 + c2 - c1 * c2, abs=0.006)


def test_oblique_cover_of_straight_warps_by_hand():
    """Straight warps (crimp 0) seen at elevation e along x: their shadows widen to d / sin e, the wefts' stay d."""
    spec = WeaveSpec(pattern="plain", warp_spacing=1.0, weft_spacing=1.0, warp_radius=0.15, weft_radius=0.1,
                     crimp=0.0)
    tile = build_weave(spec)
    for e in (60.0, 45.0):
        cw = min(1.0, 0.3 / math.sin(math.radians(e)))
        assert textile.cover_factor(tile, e, 0.0, resolution=160) == pytest.approx(1 - (1 - cw) * (1 - 0.2),
                                                                                   abs=0.006)
    assert textile.cover_factor(tile, 45.0) >= textile.cover_factor(tile, 90.0)


def peirce_yarn(D, theta, s, n=2000):
    """One period (two crossings) of a yarn in Peirce's geometry: arcs of radius D around the crossing yarns
    joined by straight lines at angle θ; returns (points along x, period p, amplitude h)."""
    p = 2 * D * math.sin(theta) + s * math.cos(theta)  # crossing to crossing
    L = 2 * D * theta + s  # yarn length crossing to crossing
    u = np.linspace(0.0, 1.0, n, endpoint=False) * 2 * L  # arc length over one period (two half-waves)

    def half(t):  # from the top of an arc (x = 0, z = 0 at the crest) over to the trough
        x, z = np.empty_like(t), np.empty_like(t)
        a = t < D * theta
        phi = t[a] / D
        x[a], z[a] = D * np.sin(phi), -D * (1 - np.cos(phi))
        b = (t >= D * theta) & (t < D * theta + s)
        q = t[b] - D * theta
        x[b] = D * math.sin(theta) + q * math.cos(theta)
        z[b] = -D * (1 - math.cos(theta)) - q * math.sin(theta)
        c = t >= D * theta + s
        phi = theta - (t[c] - D * theta - s) / D
        h = 2 * D * (1 - math.cos(theta)) + s * math.sin(theta)
        x[c], z[c] = p - D * np.sin(phi), -h + D * (1 - np.cos(phi))
        return x, z

    first = u < L
    x, z = np.empty_like(u), np.empty_like(u)
    x[first], z[first] = half(u[first])
    x2, z2 = half(u[~first] - L)
    x[~first], z[~first] = p + x2, -(2 * D * (1 - math.cos(theta)) + s * math.sin(theta)) - z2
    return np.stack([x, np.zeros_like(x), z], 1), p, L


def test_crimp_in_peirces_geometry_by_hand():
    D, theta, s = 0.3, math.radians(25.0), 0.2
    pts, p, L = peirce_yarn(D, theta, s)
    yarn = polyline_curve(pts, 0.1, 0, shift=(2 * p, 0.0, 0.0))
    tile = ClothTile("weave", (2 * p, 1.0), (yarn,), ())
    expected = (2 * D * theta + s) / (2 * D * math.sin(theta) + s * math.cos(theta)) - 1.0
    assert textile.crimp(tile)["weft"] == pytest.approx(expected, rel=2e-6)
    assert textile.yarn_family(yarn) == "weft"


def test_crimp_of_the_parametric_weave_against_a_dense_polyline():
    tile = build_weave(WeaveSpec(pattern="twill 2/2", warp_radius=0.2, weft_radius=0.15, crimp=0.3))
    for fam, along in (("warp", 1), ("weft", 0)):
        ys = [y for y in tile.yarns if textile.yarn_family(y) == fam]
        dense = [np.sum(np.linalg.norm(np.diff(np.concatenate([q, q[:1] + y.shift]), axis=0), axis=1))
                 for y in ys for q in [bezier_points(y, 2000)]]
        assert textile.crimp(tile)[fam] == pytest.approx(np.mean(dense) / tile.period[along] - 1, rel=1e-6)


def test_areal_density_of_a_plain_weave_by_hand():
    p = presets.from_dict(weave_preset(warp_tex=40.0))
    cloth = p.cloth()
    r = p.textile_report(cloth, resolution=32)
    # ends/cm · 100 → ends per metre of width; each carries (1 + crimp) metres of yarn per metre of cloth.
    gsm = (20 * 100 * 40.0 * (1 + r.crimp["warp"]) + 16 * 100 * 30.0 * (1 + r.crimp["weft"])) / 1000
    assert r.areal_density == pytest.approx(gsm, rel=1e-9)
    assert r.units == "m" and r.tightness is None
    c1, c2 = (2 * p.weave.warp_radius / p.weave.warp_spacing, 2 * p.weave.weft_radius / p.weave.weft_spacing)
    assert r.cover_top == pytest.approx(c1 + c2 - c1 * c2, abs=0.02)


def test_yarn_aspect_from_the_section_or_the_strands():
    tile = build_weave(WeaveSpec(pattern="plain", warp_radius=0.2, weft_radius=0.2), YarnSpec(plies=3, ply_twist=2))
    assert textile.yarn_aspect(tile) == pytest.approx(1.0, abs=0.05)
    solid = build_weave(WeaveSpec(pattern="plain", warp_radius=0.2, weft_radius=0.2))
    assert textile.yarn_aspect(solid) == 1.0
    y = solid.yarns[0]
    flat = YarnCurve(y.control, y.radius, y.yarn, y.materials, y.shift, section=YarnSection("ellipse", 2.5))
    assert textile.yarn_aspect(ClothTile("weave", solid.period, (flat,), ())) == 2.5


def test_cover_factor_argument_errors():
    tile = build_knit(KnitSpec(stitch="jersey", yarn_radius=0.1, rows=2, loop_material=0))
    with pytest.raises(InputError, match="elevation"):
        textile.cover_factor(tile, 0.0)
    with pytest.raises(InputError, match="resolution"):
        textile.cover_factor(tile, resolution=1)
    with pytest.raises(InputError, match="ClothTile or MeshTile"):
        textile.cover_factor("tile")


# ----------------------------------------------------------------- the CLI
def test_model_report_prints_the_figures_and_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "p.toml"
    path.write_text('schema = 1\nname = "p"\n[weave]\npattern = "plain"\nends_per_cm = 20\npicks_per_cm = 16\n'
                    'warp_tex = 40\n[yarn]\ntex = 30\n[[materials]]\nname = "a"\nalbedo = [0.5, 0.5, 0.5]\n'
                    '[[materials]]\nname = "b"\nalbedo = [0.5, 0.5, 0.5]\n')
    rc, out, err = run_main("model", path, "--report")
    assert rc == 0, err
    r = presets.load(path).textile_report()
    assert (f"cover factor of the yarn envelopes: {r.envelope_top * 100:.1f}% from above, "
            f"{r.envelope_45 * 100:.1f}% at 45°") in out
    assert f"cover factor of the plies and fibres: {r.cover_top * 100:.1f}% from above" in out
    # Plies lie inside their yarn's envelope: the envelope covers at least as much.
    assert r.envelope_top >= r.cover_top - 1e-9
    assert f"crimp: warp {r.crimp['warp'] * 100:.2f}%, weft {r.crimp['weft'] * 100:.2f}%" in out
    assert f"areal density: {r.areal_density:.1f} g/m²" in out and "metres" in out
    assert list(tmp_path.iterdir()) == [path]
    rc, _, err = run_main("model", path)
    assert rc == 2 and "--report" in err
    rc, _, err = run_main("model", "vgroove", "--report")
    assert rc == 2 and "need yarns" in err
    rc, out, _ = run_main("model", "jersey-wool", "--report")
    assert rc == 0 and "loop length: " in out and "tightness factor (√tex / loop length in mm): " in out
    assert f"given stitch length: 3.2 mm (nominal tightness factor {math.sqrt(20) / 3.2:.3f})" in out


# ----------------------------------------------------------------- unit-free bakes
SCALE = 1000.0


@pytest.fixture(scope="module")
def two_scales(tmp_path_factory):
    """The same tiny weave baked in metres (textile units) and in millimetres (the same numbers × 1000)."""
    tmp = tmp_path_factory.mktemp("scale")
    d = weave_preset()
    d["yarn"].update(plies=2, ply_twist=400.0)  # turns per metre
    d.update(mesh={"sides": 6}, bake=TINY_BAKE)
    metres = presets.from_dict(d)
    w = metres.weave
    d2 = copy.deepcopy(d)
    d2["weave"] = {"pattern": "plain", **{k: getattr(w, k) * SCALE for k in
                                         ("warp_spacing", "weft_spacing", "warp_radius", "weft_radius")}}
    d2["yarn"] = {"plies": 2, "ply_twist": 400.0 / SCALE}
    mm = presets.from_dict(d2)
    return [bundle.open(bake.bake_preset(p, tmp / f"{n}.loom")) for n, p in (("m", metres), ("mm", mm))]


def test_a_tile_scaled_by_1000_bakes_to_the_same_brdf_btf_and_maps(two_scales):
    a, b = two_scales
    assert a.tile["units"] == "m" and "units" not in b.tile
    assert np.allclose(np.asarray(a.tile["extent"]) * SCALE, b.tile["extent"], rtol=1e-12)
    assert set(a.manifest["files"]) == set(b.manifest["files"])
    length_channels = {"surface_position.exr": (SCALE, [0, 1, 2]), "surface_material.exr": (SCALE ** 2, [1]),
                       "visibility.exr": (SCALE, [1])}  # positions, sample areas, hit distances
    for f in a.manifest["files"]:
        x, y = read_image(str(a.path / f)), read_image(str(b.path / f))
        assert x.shape == y.shape, f
        x = x.reshape(-1, x.shape[-1]) if x.ndim == 3 else x.reshape(-1, 1)
        y = y.reshape(x.shape)
        factor, chans = length_channels.get(f, (1.0, []))
        for c in range(x.shape[1]):
            k = factor if c in chans else 1.0
            # Equal up to one step of the file's precision (half floats: 2⁻¹⁰ relative).
            assert np.allclose(x[:, c] * k, y[:, c], rtol=2 ** -10, atol=1e-6 * max(1.0, np.abs(y[:, c]).max())), \
                (f, c)
    ta, tb = a.manifest["statistics"]["textile"], b.manifest["statistics"]["textile"]
    assert ta["cover_top"] == tb["cover_top"] and ta["crimp"] == pytest.approx(tb["crimp"])


def test_inspect_prints_units_and_textile_figures(two_scales):
    a, b = two_scales
    rc, out, err = run_main("inspect", a.path)
    assert rc == 0, err
    t = a.manifest["statistics"]["textile"]
    assert a.tile["extent"] == pytest.approx([2 * 0.01 / 20, 2 * 0.01 / 16])  # two ends at 20/cm, two picks at 16/cm
    assert f"extent {a.tile['extent']} m," in out
    assert f"textile: cover factor of the yarn envelopes: {t['envelope_top'] * 100:.1f}% from above" in out
    assert f"textile: cover factor of the plies and fibres: {t['cover_top'] * 100:.1f}% from above" in out
    assert f"textile: areal density: {t['areal_density']:.1f} g/m²" in out
    rc, out, _ = run_main("inspect", b.path)
    assert "textile: cover factor" in out and "areal density: not known" in out
    rc, out, _ = run_main("inspect", a.path, "--json")
    doc = json.loads(out)
    assert rc == 0 and doc["textile"] == t and doc["tile"]["units"] == "m"


def test_the_units_reach_the_bake_job_and_a_tile_preset_can_name_them(tmp_path):
    job = bake.mesh_job_from_preset(presets.from_dict({**weave_preset(), "bake": TINY_BAKE}))
    assert job.units == "m" and set(job.textile) >= {"cover_top", "cover_45", "crimp", "aspect", "areal_density"}
    assert bake.mesh_job_from_preset(presets.find("plain-weave-cotton")).units == "m"  # shipped weaves: textile units
    ply = tmp_path / "t.ply"
    assert run_main("model", "plain-weave-cotton", "--out", ply)[0] == 0
    text = ('schema = 1\nname = "t"\n[tile]\nfile = "t.ply"\n{}\n' +
            '[[materials]]\nname = "a"\nalbedo = [0.5, 0.5, 0.5]\n'
            '[[materials]]\nname = "b"\nalbedo = [0.5, 0.5, 0.5]\n')
    (tmp_path / "m.toml").write_text(text.format('units = "m"'))
    (tmp_path / "x.toml").write_text(text.format(""))
    (tmp_path / "bad.toml").write_text(text.format('units = "inch"'))
    assert presets.load(tmp_path / "m.toml").units == "m" and presets.load(tmp_path / "x.toml").units is None
    assert bake.mesh_job_from_preset(tmp_path / "m.toml").units == "m"
    assert bake.mesh_job_from_preset(tmp_path / "m.toml").textile is None  # a mesh file has no yarns to measure
    with pytest.raises(PresetError, match="tile.units: must be one of 'm'"):
        presets.load(tmp_path / "bad.toml")


# ----------------------------------------------------------------- fuzz
_FUZZ = settings(max_examples=int(os.environ.get("LOOMLIGHT_FUZZ_EXAMPLES", "25")), deadline=None,
                 derandomize="LOOMLIGHT_FUZZ_EXAMPLES" not in os.environ,
                 suppress_health_check=[HealthCheck.too_slow])
_ODD = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10**9), st.booleans(),
                 st.sampled_from(["20", "", "wool", None, [], {}]), st.floats(1e-3, 200.0))
_KEYS = {"weave": ("ends_per_cm", "picks_per_cm", "warp_tex", "warp_ne", "warp_denier", "weft_tex", "weft_denier",
                   "warp_spacing", "crimp"),
         "yarn": ("tex", "ne", "denier", "fibre", "fibre_density", "packing"),
         "knit": ("wales_per_cm", "courses_per_cm", "loop_length_mm", "yarn_radius", "loop_depth")}


@_FUZZ
@given(kind=st.sampled_from(["weave", "knit"]), data=st.data())
def test_fuzzed_textile_keys_give_a_preset_or_one_preset_error(kind, data):
    d = weave_preset() if kind == "weave" else {
        "schema": 1, "name": "k", "knit": {"stitch": "jersey", "loop_length_mm": 3.2, "rows": 2, "loop_material": 0},
        "yarn": {"tex": 20.0, "fibre": "wool"}, "materials": MATS[:1]}
    for _ in range(data.draw(st.integers(1, 3))):
        table = data.draw(st.sampled_from([kind, "yarn"]))
        key = data.draw(st.sampled_from(_KEYS[table]))
        value = data.draw(_ODD)
        if value is None:
            d[table].pop(key, None)
        else:
            d[table][key] = value
    try:
        p = presets.from_dict(d)
    except PresetError as exc:
        assert exc.problems and "\n" not in str(exc)
        return
    assert presets.from_dict(p.to_dict()) == p
    spec = p.weave if kind == "weave" else p.knit
    assert all(math.isfinite(v) and v > 0 for v in
               ((spec.warp_spacing, spec.warp_radius) if kind == "weave" else (spec.stitch_width, spec.yarn_radius)))

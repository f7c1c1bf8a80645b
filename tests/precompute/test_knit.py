"""Weft-knit skeletons (precompute/geometry/knit.py): periodicity, interlocking, clearance, materials."""

import numpy as np
import pytest

from precompute.core.errors import InputError
from precompute.geometry import checks
from precompute.geometry.bezier import bezier_points
from precompute.geometry.knit import SEGMENTS_PER_STITCH, STITCHES, KnitSpec, build_knit, knit_clearance, segment_role, stitch_layout, stitch_skeleton
from precompute.geometry.tube import tube_mesh
from precompute.geometry.yarn import YarnSpec
from precompute.geometry.tile import ClothTile, YarnCurve

ROLES = [segment_role(s) for s in range(SEGMENTS_PER_STITCH)]


def _tiles():
    return {st: build_knit(KnitSpec(stitch=st)) for st in STITCHES}


@pytest.fixture(scope="module")
def tiles():
    return _tiles()


def test_every_stitch_builds(tiles):
    sizes = {"jersey": (1, 1), "purl": (1, 1), "rib1x1": (2, 1), "rib2x2": (4, 1), "garter": (1, 2)}
    for st, tile in tiles.items():
        nx, ny = sizes[st]
        assert isinstance(tile, ClothTile) and tile.kind == "knit"
        assert np.allclose(tile.period, [nx * 1.0, ny * 0.8])
        assert [c.yarn for c in tile.yarns] == list(range(ny))  # one yarn per course
        for c in tile.yarns:
            assert c.n_segments == SEGMENTS_PER_STITCH * nx
            assert np.allclose(c.shift, [nx * 1.0, 0, 0])
            assert c.radius == 0.1
        assert tile.strands and all(s.yarn in range(ny) for s in tile.strands)
        assert stitch_layout(KnitSpec(stitch=st)) == tile.params["layout"]


@pytest.mark.parametrize("stitch", STITCHES)
def test_periodic_and_c1(stitch):
    tile = build_knit(KnitSpec(stitch=stitch, stitches=0, rows=0))
    for c in tile.yarns:
        ctl = c.control
        assert np.abs(ctl[-1, 3] - (ctl[0, 0] + c.shift)).max() < 1e-12
        assert np.abs(ctl[1:, 0] - ctl[:-1, 3]).max() == 0.0  # joined
        out_h = ctl[:, 3] - ctl[:, 2]  # end handle of segment k
        in_h = np.roll(ctl[:, 1] - ctl[:, 0], -1, axis=0)  # start handle of segment k+1 (wraps the period)
        assert np.abs(out_h - in_h).max() < 1e-12  # C1 (uniform parameter steps)
        assert np.linalg.norm(out_h, axis=1).min() > 1e-3  # regular
        # the curve stays within loop_depth of the fabric plane
        z = bezier_points(c, 32, with_end=False)[:, 2]
        assert np.abs(z).max() <= 0.3 * 1.0001


def test_periodicity_with_checks_module():
    for st in STITCHES:
        assert checks.periodicity_error(build_knit(KnitSpec(stitch=st, stitches=0))) < 1e-9


def _crossings(ca, cb, off, n=48):
    """xy-projection crossings of curve ca with cb + off: (seg_a, z_a, z_b) per crossing."""
    pa = bezier_points(ca, n, with_end=False)
    pa = np.vstack([pa, pa[:1] + ca.shift])
    segs_a = np.repeat(np.arange(ca.n_segments), n)
    out = []
    for i in (-1, 0, 1):
        pb = bezier_points(cb, n, with_end=False)
        pb = np.vstack([pb, pb[:1] + cb.shift]) + off + [i * cb.shift[0], 0, 0]
        a0, a1 = pa[:-1, None, :2], pa[1:, None, :2]
        b0, b1 = pb[None, :-1, :2], pb[None, 1:, :2]
        da, db = a1 - a0, b1 - b0
        den = da[..., 0] * db[..., 1] - da[..., 1] * db[..., 0]
        w = b0 - a0
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (w[..., 0] * db[..., 1] - w[..., 1] * db[..., 0]) / den
            u = (w[..., 0] * da[..., 1] - w[..., 1] * da[..., 0]) / den
        hit = (s >= 0) & (s < 1) & (u >= 0) & (u < 1) & (np.abs(den) > 1e-15)
        for ja, jb in zip(*np.nonzero(hit)):
            za = pa[ja, 2] + s[ja, jb] * (pa[ja + 1, 2] - pa[ja, 2])
            zb = pb[jb, 2] + u[ja, jb] * (pb[jb + 1, 2] - pb[jb, 2])
            out.append((int(segs_a[ja]), float(za), float(zb)))
    return out


@pytest.mark.parametrize("stitch", STITCHES)
def test_loops_interlock_with_the_row_above(stitch):
    """At every xy crossing of row r with row r+1 the z order is the one of a loop drawn through a loop.

    Knit (back to front): row r+1's legs pass in front of row r's head and
    its sinker behind row r's legs; purl the other way round. Each stitch
    has exactly two head crossings and two leg crossings, so the crossings
    alternate over/under along row r's loop: the rows are intermeshed, not
    stacked (a stacked copy, tested last, fails this).
    """
    spec = KnitSpec(stitch=stitch, stitches=0, rows=0)
    tile = build_knit(spec)
    layout = stitch_layout(spec)
    nx, ny = len(layout[0]), len(layout)
    py = tile.period[1]
    for r in range(ny):
        ca = tile.yarns[r]
        cb = tile.yarns[(r + 1) % ny]
        off = np.array([0.0, py if r + 1 == ny else 0.0, 0.0])
        xs = _crossings(ca, cb, off)
        assert len(xs) == 4 * nx, (stitch, r, len(xs))
        per_stitch = {}
        for seg, za, zb in xs:
            wale = seg // SEGMENTS_PER_STITCH
            role = ROLES[seg % SEGMENTS_PER_STITCH]
            above_in_front = zb > za
            upper = layout[(r + 1) % ny][wale]
            expect_front = (role == "loop") == (upper == "knit")
            assert above_in_front == expect_front, (stitch, r, seg, za, zb)
            assert abs(zb - za) > 2 * 0.1 * 0.5  # well separated in z where they cross
            per_stitch.setdefault(wale, []).append(role)
        for wale, roles in per_stitch.items():
            assert sorted(roles) == ["leg", "leg", "loop", "loop"]
    # a stacked, non-interlocked copy (row r+1 lifted far in front) does not pass the z-order test
    ca = tile.yarns[0]
    lifted = YarnCurve(ca.control + [0, 0.8, 5.0], ca.radius, 9, ca.materials, ca.shift)
    xs = _crossings(ca, lifted, np.zeros(3))
    assert xs and all(zb > za for _, za, zb in xs)


def _valid_specs():
    yield from (KnitSpec(stitch=st) for st in STITCHES)
    rng = np.random.default_rng(7)
    n = 0
    while n < 10:
        kw = dict(stitch=str(rng.choice(STITCHES)), stitch_width=float(rng.uniform(0.6, 1.6)),
                  stitch_height=float(rng.uniform(0.5, 1.2)), loop_depth=float(rng.uniform(0.1, 0.5)),
                  yarn_radius=float(rng.uniform(0.03, 0.16)))
        try:
            spec = KnitSpec(**kw)
        except InputError:
            continue
        n += 1
        yield spec


def test_no_interpenetration_for_accepted_parameters():
    for spec in _valid_specs():
        tile = build_knit(spec)
        gap, where, bend = knit_clearance(tile.yarns, tile.period, samples=48)
        r = spec.yarn_radius
        assert gap >= -1e-3 * r, (spec, gap, where)
        assert bend >= r


def test_clearance_agrees_with_brute_force_and_checks():
    """knit_clearance between different yarns equals a plain all-pairs minimum."""
    tile = build_knit(KnitSpec(stitch="garter"))
    r = tile.yarns[0].radius
    pts = [np.vstack([bezier_points(c, 32, with_end=False), bezier_points(c, 32, with_end=False)[:1] + c.shift]) for c in tile.yarns]
    px, py = tile.period
    best = np.inf
    for i in (-1, 0, 1):
        for j in (-2, -1, 0, 1, 2):
            q = pts[1] + [i * px, j * py, 0]
            best = min(best, np.linalg.norm(pts[0][:, None] - q[None], axis=-1).min() - 2 * r)
    other = YarnCurve(tile.yarns[1].control, r, 1, tile.yarns[1].materials, tile.yarns[1].shift)
    gap, where, _ = knit_clearance([tile.yarns[0], other], tile.period, samples=32)
    assert gap <= best + 1e-9 and gap >= -1e-3
    for st in STITCHES:
        t2 = build_knit(KnitSpec(stitch=st, rows=2))  # two rows: the 3×3 neighbourhood covers every contact
        assert checks.yarn_separation(t2) >= -1e-3 * r


def test_thick_yarn_is_rejected_in_one_line():
    with pytest.raises(InputError) as e:
        KnitSpec(yarn_radius=0.2)
    msg = str(e.value)
    assert "yarn_radius" in msg and "too thick" in msg and "\n" not in msg
    with pytest.raises(InputError, match="garter.*2 rows"):
        KnitSpec(stitch="garter", rows=3)
    with pytest.raises(InputError, match="multiple of 2"):
        KnitSpec(stitch="rib1x1", stitches=3)
    with pytest.raises(InputError, match="did you mean 'jersey'"):
        KnitSpec(stitch="jersy")
    with pytest.raises(InputError, match="row_materials"):
        KnitSpec(row_materials=(0, -1))


def test_problems_collects_everything():
    ps = KnitSpec.problems({"stitch": "garter", "rows": 3, "yarn_radius": 0.3, "row_materials": [1, 2, 3],
                            "colour": 1}, "knit")
    text = " | ".join(ps)
    assert "knit.colour: unknown key" in text
    assert "knit.rows" in text and "knit.yarn_radius" in text
    assert any("row_materials cycles every 3" in p for p in ps)
    assert KnitSpec.problems({"stitch": "rib2x2"}) == []


def test_leg_and_loop_materials():
    tile = build_knit(KnitSpec(stitch="jersey", stitches=2, leg_material=3, loop_material=1))
    m = tile.yarns[0].materials
    expect = [3 if ROLES[s % 8] == "leg" else 1 for s in range(16)]
    assert m.tolist() == expect
    assert ROLES == ["loop", "leg", "leg", "loop", "loop", "leg", "leg", "loop"]
    assert tile.material_names[3] == "legs" and tile.material_names[1] == "loop"
    # the head (segments 3, 4) is the top of the loop, the legs cross the neck height
    c = tile.yarns[0]
    y_head = c.control[4, 0, 1]
    assert y_head == pytest.approx(c.control[:, :, 1].max(), abs=0.05)
    assert {tuple(sorted({s.material for s in tile.strands}))} == {(1, 3)}


def test_row_materials_cycle():
    spec = KnitSpec(row_materials=(5, 6, 7))
    tile = build_knit(spec)
    assert len(tile.yarns) == 3  # rows = one colour cycle
    for r, c in enumerate(tile.yarns):
        assert set(c.materials.tolist()) == {(5, 6, 7)[r]}  # legs and head of row r: row r's colour
    tile = build_knit(KnitSpec(stitch="garter", rows=4, row_materials=(2, 4)))
    assert [int(c.materials[0]) for c in tile.yarns] == [2, 4, 2, 4]
    assert [int(c.materials[3]) for c in tile.yarns] == [2, 4, 2, 4]
    for c in tile.yarns:  # strands inherit them
        assert {s.material for s in tile.strands if s.yarn == c.yarn} == {int(c.materials[0])}
    with pytest.raises(InputError, match="rows"):
        KnitSpec(rows=2, row_materials=(0, 1, 2))


def test_purl_is_jersey_mirrored_in_z():
    j = build_knit(KnitSpec(stitch="jersey", stitches=2, rows=2))
    p = build_knit(KnitSpec(stitch="purl", stitches=2, rows=2))
    for a, b in zip(j.yarns, p.yarns):
        assert np.allclose(a.control * [1, 1, -1], b.control, atol=1e-12)
    # jersey face (z > 0) shows the legs, purl face the head and sinker bumps
    c = j.yarns[0].control
    assert c[2, 0, 2] == pytest.approx(0.3) and c[4, 0, 2] == pytest.approx(-0.3) and c[0, 0, 2] == pytest.approx(-0.3)


@pytest.mark.parametrize("stitch,types", [("rib1x1", "KP"), ("rib2x2", "KKPP")])
def test_rib_alternates_wales(stitch, types):
    spec = KnitSpec(stitch=stitch)
    layout = stitch_layout(spec)
    assert "".join(t[0].upper() for t in layout[0]) == types
    c = stitch_skeleton(spec)[0][0]
    d = spec.loop_depth
    for k, t in enumerate(types):
        s = 1 if t == "K" else -1
        base = 8 * k
        assert c.control[base + 2, 0, 2] == pytest.approx(s * d)  # leg neck (t = π/2)
        assert c.control[base + 6, 0, 2] == pytest.approx(s * d)  # leg neck (t = 3π/2)
        assert c.control[base + 4, 0, 2] == pytest.approx(-s * d)  # head (t = π)
    # a knit wale is the jersey stitch, a purl wale the purl stitch, away from the wale borders
    jer = stitch_skeleton(KnitSpec(stitch="jersey"))[0][0]
    assert np.allclose(c.control[2:6], jer.control[2:6], atol=1e-12)


def test_garter_alternates_knit_and_purl_rows():
    spec = KnitSpec(stitch="garter")
    assert stitch_layout(spec) == (("knit",), ("purl",))
    a, b = stitch_skeleton(spec)[0]
    assert np.allclose(a.control[..., 2], -b.control[..., 2], atol=1e-12)
    assert np.allclose(a.control[..., 0], b.control[..., 0]) and np.allclose(a.control[..., 1] + 0.8, b.control[..., 1])


def test_fibre_sweep_of_a_2x2_jersey():
    spec = YarnSpec(plies=1, fibres_per_ply=16, fibre_twist=2.0)
    tile = build_knit(KnitSpec(stitches=2, rows=2, row_materials=(0,)), spec, name="bench")
    assert tile.name == "bench" and len(tile.strands) == 2 * 16  # one material: no splits
    assert all(s.shift is not None and np.allclose(s.shift, [2.0, 0, 0]) for s in tile.strands)
    tile2 = build_knit(KnitSpec(stitches=2, rows=2), spec)
    assert {s.material for s in tile2.strands} == {0, 1}
    mesh = tube_mesh(tile.strands[:4], sides=4, period=tile.period)
    assert mesh.n_faces > 0


def test_rejects_non_spec():
    with pytest.raises(InputError):
        stitch_skeleton({"stitch": "jersey"})

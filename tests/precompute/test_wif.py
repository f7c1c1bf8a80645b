"""WIF weaving drafts: the two shipped drafts read to the matrices and colours written by hand; broken drafts."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from precompute import presets
from precompute.core.errors import InputError, PresetError
from precompute.core.limits import MAX_DRAFT_SHAFTS, MAX_DRAFT_THREADS
from precompute.geometry.patterns import twill
from precompute.presets.drafts import WIF_SPECULAR
from precompute.tilefiles.wif import parse_wif, read_wif, srgb_to_linear
from tests.precompute.cli_capture import run_main

REPO = Path(__file__).resolve().parents[2]
DRAFTS = REPO / "presets" / "drafts"
TWILL = DRAFTS / "twill-2-2.wif"
TARTAN = DRAFTS / "tartan.wif"
FUZZ = settings(max_examples=int(os.environ.get("LOOMLIGHT_FUZZ_EXAMPLES", "60")), deadline=None,
                derandomize="LOOMLIGHT_FUZZ_EXAMPLES" not in os.environ,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

# Read off the drafts by hand: threading 1-2-3-4 (twice for the tartan), tie-up / liftplan 12, 23, 34, 41.
TWILL_MATRIX = [[1, 1, 0, 0],
                [0, 1, 1, 0],
                [0, 0, 1, 1],
                [1, 0, 0, 1]]
TARTAN_MATRIX = [[1, 1, 0, 0, 1, 1, 0, 0],
                 [0, 1, 1, 0, 0, 1, 1, 0],
                 [0, 0, 1, 1, 0, 0, 1, 1],
                 [1, 0, 0, 1, 1, 0, 0, 1]] * 2
# Sett: red ×4, green ×2, yellow, green (WIF colours 1, 2, 3 → palette indices 0, 1, 2).
TARTAN_SETT = [0, 0, 0, 0, 1, 1, 2, 1]


def test_twill_draft_reads_to_its_matrix_colours_and_spacing():
    d = read_wif(TWILL)
    assert d.pattern.tolist() == TWILL_MATRIX == twill(2, 2).tolist()
    assert d.pattern.dtype == np.int8
    assert np.allclose(d.palette, np.array([[40, 60, 120], [235, 232, 222]]) / 255.0)
    assert d.warp_colors.tolist() == [0] * 4 and d.weft_colors.tolist() == [1] * 4
    assert d.ends_per_cm == pytest.approx(1 / 0.04) and d.picks_per_cm == pytest.approx(1 / 0.05)
    assert d.used_colors() == (0, 1)


def test_tartan_draft_reads_to_its_matrix_and_sett():
    d = read_wif(TARTAN)
    assert d.pattern.tolist() == TARTAN_MATRIX
    assert np.allclose(d.palette, np.array([[800, 50, 60], [30, 350, 120], [950, 850, 100]]) / 999.0)
    assert d.warp_colors.tolist() == TARTAN_SETT and d.weft_colors.tolist() == TARTAN_SETT
    assert d.ends_per_cm is None and d.picks_per_cm is None


def test_a_preset_names_a_draft_relative_to_itself(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "t.wif").write_bytes(TARTAN.read_bytes())
    text = ('schema = 1\nname = "tartan"\n[weave]\nwif = "sub/t.wif"\nends_per_cm = 24\npicks_per_cm = 24\n'
            '[yarn]\ntex = 30\nfibre = "wool"\n')
    (tmp_path / "p.toml").write_text(text)
    p = presets.load(tmp_path / "p.toml")
    assert [list(r) for r in p.weave.pattern] == TARTAN_MATRIX
    assert p.weave.warp_materials == tuple(TARTAN_SETT) == p.weave.weft_materials
    # Materials made from the colours (linear albedo), in order of first use.
    assert p.material_names == ("colour 1", "colour 2", "colour 3")
    pal = read_wif(TARTAN).palette
    for m, rgb in zip(p.materials, pal):
        assert np.allclose(m.albedo, np.minimum(srgb_to_linear(rgb), 1 - WIF_SPECULAR))
    assert p.units == "m" and p.weave.warp_spacing == pytest.approx(0.01 / 24, rel=1e-5)
    # The round trip keeps the matrix, not the file.
    q = presets.from_dict(p.to_dict())
    assert q == p and q.digest() == p.digest()
    # The preset's own [[materials]] take the colours' places; its material lists win over the draft's.
    text2 = text.replace('[weave]\n', '[weave]\nwarp_materials = [0]\nweft_materials = [0]\n') + \
        '[[materials]]\nname = "red"\nalbedo = [0.5, 0.0, 0.0]\n'
    (tmp_path / "q.toml").write_text(text2)
    q = presets.load(tmp_path / "q.toml")
    assert q.weave.warp_materials == (0,) and q.material_names == ("red",)


def test_sinking_shed_and_a_liftplan_that_agrees_with_the_treadling():
    text = TWILL.read_text()
    sink = parse_wif(text.replace("Rising Shed=yes", "Rising Shed=no"))
    assert (sink.pattern == 1 - np.array(TWILL_MATRIX)).all()
    both = text + "\n[LIFTPLAN]\n1=1,2\n2=2,3\n3=3,4\n4=4,1\n"
    assert parse_wif(both).pattern.tolist() == TWILL_MATRIX


def test_model_reads_a_draft_on_its_own(tmp_path):
    ply, js = tmp_path / "t.ply", tmp_path / "t.json"
    rc, out, err = run_main("model", TWILL, "--out", ply, "--strands", js, "--report")
    assert rc == 0, err
    assert ply.is_file() and js.is_file()
    assert "weave tile 'twill-2-2'" in out and "period 0.0016 × 0.002" in out  # 4 ends at 25/cm × 4 picks at 20/cm
    assert "cover factor" in out and "areal density" in out


BROKEN = [
    (lambda t: t.replace("[THREADING]", "[THREADS]"), "missing section [THREADING]"),
    (lambda t: t.replace("[WEAVING]", "[WEAVE]"), "missing section [WEAVING]"),
    (lambda t: t.replace("[TIEUP]", "[TIE]").replace("[TREADLING]", "[TREAD]"), "missing section [LIFTPLAN]"),
    (lambda t: t.replace("Shafts=4", "Shafts=four"), "[WEAVING] shafts: expected a whole number"),
    (lambda t: t.replace("Shafts=4", "Shafts=3"), "[THREADING] 4: 4 is outside 1..3"),
    (lambda t: t.replace("Threads=4\nColor=1", f"Threads={MAX_DRAFT_THREADS + 1}\nColor=1"),
     f"outside 1..{MAX_DRAFT_THREADS}"),
    (lambda t: t.replace("Shafts=4", f"Shafts={MAX_DRAFT_SHAFTS + 1}"), f"outside 1..{MAX_DRAFT_SHAFTS}"),
    (lambda t: t + "\n[LIFTPLAN]\n1=1\n", "[LIFTPLAN] 1: shafts [1] disagree with [TIEUP] × [TREADLING]"),
    (lambda t: t.replace("1=40,60,120", "1=40,60"), "[COLOR TABLE] 1: expected r,g,b"),
    (lambda t: t.replace("1=40,60,120", "1=40,60,300"), "[COLOR TABLE] 1: 300 is outside 0..255"),
    (lambda t: t.replace("Spacing=0.04", "Spacing=-1"), "[WARP] spacing: must be a positive number"),
    (lambda t: t.replace("Units=centimeters", "Units=furlongs"), "unknown units"),
    (lambda t: t.replace("[WARP]", "[WARP"), "must end in ']'"),
    (lambda t: t.replace("[TIEUP]\n1=1,2", "[TIEUP]\n1 1,2"), "expected key=value"),
    (lambda t: t + "\n[WARP]\nThreads=2\n", "section [WARP] appears twice"),
]


@pytest.mark.parametrize("edit,message", BROKEN)
def test_broken_drafts_are_one_line_exit_2_and_write_nothing(tmp_path, edit, message):
    bad = tmp_path / "bad.wif"
    bad.write_text(edit(TWILL.read_text()))
    with pytest.raises(InputError) as info:
        read_wif(bad)
    assert message in str(info.value) and str(bad) in str(info.value) and "\n" not in str(info.value)
    out = tmp_path / "t.ply"
    rc, _, err = run_main("model", bad, "--out", out)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert not out.exists() and not list(tmp_path.glob(".t.ply*"))


def test_a_preset_with_a_broken_or_missing_draft_is_a_preset_problem(tmp_path):
    base = 'schema = 1\nname = "x"\n[weave]\nwif = "{}"\nends_per_cm = 20\npicks_per_cm = 20\n[yarn]\ntex = 20\n'
    (tmp_path / "p.toml").write_text(base.format("nope.wif"))
    with pytest.raises(PresetError, match=r"weave\.wif: .*nope\.wif: no such file"):
        presets.load(tmp_path / "p.toml")
    with pytest.raises(PresetError, match="leave pattern out"):
        presets.from_dict({"schema": 1, "name": "x", "weave": {"wif": str(TWILL), "pattern": "plain",
                                                               "ends_per_cm": 20, "picks_per_cm": 20},
                           "yarn": {"tex": 20}})


# ----------------------------------------------------------------- fuzz
@st.composite
def edited_drafts(draw):
    """The twill or tartan draft with a few lines deleted, duplicated or given odd values."""
    lines = draw(st.sampled_from([TWILL, TARTAN])).read_text().splitlines()
    odd = st.one_of(st.integers(-3, 10**6).map(str), st.sampled_from(["", "x", "1,", ",", "1,2,3,4,5", "1e3", "0",
                                                                      "-0", "nan", "9" * 30, "yes", "é"]),
                    st.text(max_size=5))
    for _ in range(draw(st.integers(1, 4))):
        k = draw(st.integers(0, len(lines) - 1))
        action = draw(st.integers(0, 3))
        if action == 0:
            del lines[k]
        elif action == 1:
            lines.insert(k, lines[k])
        elif "=" in lines[k]:
            key = lines[k].split("=", 1)[0]
            lines[k] = f"{key}={draw(odd)}"
        else:
            lines[k] = draw(odd)
    return "\n".join(lines) + "\n"


@FUZZ
@given(text=edited_drafts())
def test_fuzzed_drafts_read_or_give_one_input_error_line(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("wif") / "d.wif"
    path.write_text(text, encoding="utf-8")
    try:
        d = read_wif(path)
    except InputError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg.startswith(str(path))
        return
    r, c = d.pattern.shape
    assert set(np.unique(d.pattern)) <= {0, 1}
    assert d.warp_colors.shape == (c,) and d.weft_colors.shape == (r,)
    assert 0 <= d.warp_colors.min() and d.warp_colors.max() < len(d.palette)
    assert np.all((d.palette >= 0) & (d.palette <= 1))

"""Strands files record each strand's continuation (``shift`` whole periods, ``closed``) and section."""

from __future__ import annotations

import json

import numpy as np
import pytest

from precompute import presets, tilefiles
from precompute.core.errors import InputError
from precompute.geometry.sections import YarnSection
from precompute.geometry.tile import ClothTile, Strand


def ring(n=12, r=0.2, c=(0.5, 0.5)):
    t = np.arange(n) / n * 2 * np.pi
    return np.stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t), np.zeros(n)], 1)


def line_along_x(n=10, y=0.5, period=1.0):
    x = np.arange(n) / n * period
    return np.stack([x, np.full(n, y), 0.01 * np.sin(2 * np.pi * x / period)], 1)


def write(tmp_path, doc) -> object:
    p = tmp_path / "s.json"
    p.write_text(json.dumps(doc))
    return p


def test_a_knit_course_says_it_continues_one_period_along_x(tmp_path):
    p = presets.load(presets.find("jersey-wool"))
    cloth = p.cloth()
    doc = tilefiles.strands_document(cloth)
    px = float(cloth.period[0])
    for entry, s in zip(doc["strands"], cloth.strands):
        assert entry["shift"] == [px, 0.0, 0.0] == s.shift.tolist()
    back = tilefiles.read_strands_json(tilefiles.write_strands_json(tmp_path / "k.json", cloth))
    assert all(np.array_equal(a.shift, b.shift) for a, b in zip(back.strands, cloth.strands))


def test_shift_closed_open_and_section_round_trip(tmp_path):
    strands = (Strand(line_along_x(20, period=2.0), 0.05, 0, 0, (2.0, 0.0, 0.0)),  # spans two periods along x
               Strand(ring(), 0.02, 1, 1, (0.0, 0.0, 0.0)),  # a closed loop
               Strand(ring()[:5], 0.01, 1, 2),  # open
               Strand(line_along_x(), 0.05, 0, 3, (1.0, 0.0, 0.0), section=YarnSection("ellipse", 2.5)))
    tile = ClothTile("yarn", (1.0, 1.0), (), strands)
    doc = json.loads(tilefiles.write_strands_json(tmp_path / "s.json", tile).read_text())
    e = doc["strands"]
    assert e[0]["shift"] == [2.0, 0.0, 0.0] and "closed" not in e[0]
    assert e[1]["closed"] is True and "shift" not in e[1]
    assert e[2]["closed"] is False
    assert e[3]["section"] == {"shape": "ellipse", "aspect": 2.5}
    back = tilefiles.read_strands_json(tmp_path / "s.json").strands
    assert back[0].shift.tolist() == [2.0, 0.0, 0.0] and back[1].shift.tolist() == [0.0, 0.0, 0.0]
    assert back[2].shift is None and back[3].section == YarnSection("ellipse", 2.5)
    assert all(np.array_equal(a.points, b.points) for a, b in zip(back, strands))


def test_files_without_continuation_keys_read_as_open_strands(tmp_path):
    path = write(tmp_path, {"period": [1, 1], "strands": [{"points": line_along_x().tolist(), "radius": 0.1,
                                                           "material": 0, "yarn": 0}]})
    assert tilefiles.read_strands_json(path).strands[0].shift is None


BAD = [
    ({"shift": [0.5, 0, 0]}, "not a whole number of periods"),
    ({"shift": [1, 0, 0.1]}, "stay in the tile plane"),
    ({"shift": [0, 0, 0]}, '"closed": true'),
    ({"shift": [1, 0, 0], "closed": True}, "cannot also be closed"),
    ({"shift": [1, 0]}, "three numbers"),
    ({"shift": [1, "0", 0]}, "three numbers"),
    ({"closed": "yes"}, "true or false"),
    ({"shift": [3, 0, 0]}, "does not continue"),  # the points span one period, not three
    ({"closed": True, "points": line_along_x().tolist()}, "closed strand does not continue"),
    ({"section": {"shape": "ellipse"}}, "section must be"),
    ({"section": {"shape": "square", "aspect": 2}}, "shape"),
    ({"colour": 1}, "must have points, radius, material, yarn"),
]


@pytest.mark.parametrize("extra,message", BAD)
def test_bad_continuations_are_one_line(tmp_path, extra, message):
    entry = {"points": line_along_x().tolist(), "radius": 0.1, "material": 0, "yarn": 0, **extra}
    path = write(tmp_path, {"period": [1, 1], "strands": [entry]})
    with pytest.raises(InputError) as info:
        tilefiles.read_strands_json(path)
    assert message in str(info.value) and "strands[0]" in str(info.value) and "\n" not in str(info.value)


def test_a_shift_needs_a_period(tmp_path):
    entry = {"points": line_along_x().tolist(), "radius": 0.1, "material": 0, "yarn": 0, "shift": [1, 0, 0]}
    with pytest.raises(InputError, match="needs the file's period"):
        tilefiles.read_strands_json(write(tmp_path, {"period": None, "strands": [entry]}))

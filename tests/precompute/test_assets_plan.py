"""The asset library's plan: catalogs (file format, stable UUIDs), entries, material levels, scaled presets."""

from __future__ import annotations

import re
import uuid

import pytest

from precompute import presets
from precompute.core.errors import InputError, PresetError
from precompute.library import plan
from precompute.library.plan import CATALOGS, catalog_id, catalog_of, catalogs_text, material_level, plan_entries, \
    scaled_preset, scaled_settings

UUID = r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}"


def parse_catalogs(text: str) -> dict:
    """Blender's catalog file read as Blender reads it: VERSION line first, then UUID:path:simple name lines."""
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines[0] == "VERSION 1"
    out = {}
    for ln in lines[1:]:
        cid, path, simple = ln.split(":")
        assert re.fullmatch(UUID, cid), ln
        assert uuid.UUID(cid).version == 5
        out[path] = (cid, simple)
    return out


def test_the_catalog_file_defines_the_three_catalogs_with_name_derived_uuids():
    cats = parse_catalogs(catalogs_text())
    assert list(cats) == ["Woven", "Knitted", "Heightfield"]
    for name, (cid, simple) in cats.items():
        assert simple == name
        assert cid == str(uuid.uuid5(plan.CATALOG_NAMESPACE, name)) == catalog_id(name)
    assert len({cid for cid, _ in cats.values()}) == 3
    assert catalogs_text() == catalogs_text()  # the same bytes every build


def test_every_shipped_preset_goes_to_the_catalog_of_its_kind():
    expected = {"heightfield": "Heightfield", "weave": "Woven", "knit": "Knitted"}
    seen = set()
    for path in presets.bundled():
        p = presets.load(path)
        assert catalog_of(p) == expected[p.kind], path.name
        seen.add(catalog_of(p))
    assert seen == set(CATALOGS)


@pytest.mark.parametrize("products,level", [
    (["height", "normals", "brdf"], "HEIGHTFIELD"),
    (["btf", "brdf", "normals"], "BTF"),
    (["btf", "svbrdf", "brdf"], "SVBRDF"),
    (["btf", "svbrdf", "volume"], "VOLUME"),
    (["volume"], "VOLUME"),
])
def test_the_material_level_is_the_best_the_bundle_has(products, level):
    assert material_level(products) == level
    assert material_level({p: {} for p in products}) == level  # a bundle's products mapping


def test_scaled_presets_load_with_smaller_counts_and_the_same_cloth(tmp_path):
    for path in presets.bundled():
        original = presets.load(path)
        text = scaled_preset(original, 0.25)
        (tmp_path / "p.toml").write_text(text, encoding="utf-8")
        scaled = presets.load(tmp_path / "p.toml")
        assert scaled.name == original.name and scaled.kind == original.kind
        assert scaled.materials == original.materials
        a, b = original.bake, scaled.bake
        assert b.directions == max(16, round(a.directions * 0.25))
        assert b.brdf_lights <= a.brdf_lights and b.brdf_views <= a.brdf_views
        if original.kind != "heightfield":
            assert b.btf_resolution == max(8, round(a.btf_resolution * 0.25))
            assert b.btf_views == max(4, round(a.btf_views * 0.25))
            assert getattr(scaled, original.kind) == getattr(original, original.kind) or original.kind == "knit"
        else:
            assert scaled.heightfield.generator == original.heightfield.generator
            r0, r1 = original.heightfield.resolution, scaled.heightfield.resolution
            if r0 is not None:
                assert tuple(r1) == tuple(max(16, round(r * 0.25)) for r in r0)
        assert b.seed == a.seed and b.lights == a.lights


def test_a_scale_of_one_keeps_the_counts():
    p = presets.load(presets.find("plain-weave"))
    assert scaled_settings(p, 1.0) == p.to_dict()


def test_entries_keep_the_order_and_write_scaled_copies(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    entries = plan_entries(["denim-twill", "plain-weave", "garter"], work, 0.5)
    assert [e.name for e in entries] == ["denim-twill", "plain-weave", "garter"]
    assert [e.catalog for e in entries] == ["Woven", "Heightfield", "Knitted"]
    assert all(e.preset.parent == work and e.preset.is_file() for e in entries)
    assert entries[0].source == presets.find("denim-twill").absolute()
    assert entries[0].bundle == "bundles/denim-twill.loom"
    assert entries[0].description == presets.load(entries[0].source).description
    unscaled = plan_entries(["plain-weave"])
    assert unscaled[0].preset == unscaled[0].source  # the preset itself, nothing written
    assert sorted(p.name for p in work.iterdir()) == ["denim-twill.toml", "garter.toml", "plain-weave.toml"]


def test_plan_errors_are_one_line(tmp_path):
    with pytest.raises(InputError, match=r"--scale must be in \(0, 1\]"):
        plan_entries(["plain-weave"], tmp_path, 1.5)
    with pytest.raises(InputError, match="no presets"):
        plan_entries([], tmp_path)
    with pytest.raises(PresetError, match="no such preset"):
        plan_entries(["no-such-cloth"], tmp_path)
    (tmp_path / "copy.toml").write_text(presets.find("plain-weave").read_text(), encoding="utf-8")
    with pytest.raises(InputError, match="both named 'plain-weave'"):
        plan_entries(["plain-weave", tmp_path / "copy.toml"], tmp_path)

"""The shading suite's report (``precompute.bench.shading``): ratios to the Principled BSDF of the same run.

The worker itself runs in ``tests/addon/test_shading_cost.py`` (slow); here its result format.
"""

import io

import pytest

from precompute.bench.shading import add_ratios, print_shading


def material(name, kind, warm, first, warm_cpu, first_cpu, apply_s=None):
    return {"name": name, "kind": kind, "bundle": "", "apply_s": apply_s, "reapply_s": apply_s, "first_s": first,
            "warm_s": warm, "first_cpu_s": first_cpu, "warm_cpu_s": warm_cpu, "nodes": 2, "image_nodes": 0,
            "light_nodes": 0, "mean": 0.3, "image": ""}


def test_ratios_are_to_the_principled_of_the_same_run_in_wall_and_cpu_seconds():
    runs = [{"lights": 1, "blender": "5.3.0", "warmup_s": 1.0, "skipped": [],
             "materials": [material("P", "PRINCIPLED", 4.0, 8.0, 10.0, 20.0),
                           material("BTF", "BTF", 6.0, 12.0, 15.0, 50.0, apply_s=1.5)]},
            {"lights": 4, "blender": "5.3.0", "warmup_s": 1.0, "skipped": [],
             "materials": [material("P", "PRINCIPLED", 2.0, 2.0, 5.0, 5.0),
                           material("BTF", "BTF", 6.0, 12.0, 15.0, 50.0, apply_s=1.5)]}]
    add_ratios(runs)
    one, four = runs[0]["materials"][1], runs[1]["materials"][1]
    assert (one["warm_ratio"], one["first_ratio"], one["warm_cpu_ratio"], one["first_cpu_ratio"]) == (1.5, 1.5, 1.5, 2.5)
    assert four["warm_ratio"] == pytest.approx(3.0) and four["warm_cpu_ratio"] == pytest.approx(3.0)
    assert runs[0]["materials"][0]["warm_cpu_ratio"] == 1.0
    out = io.StringIO()
    res = {"settings": {"size": 32, "samples": 1, "resolution": 8, "repeat": 1, "bundles": []}, "runs": runs,
           "targets": {"warm render <= 2x Principled": False}}
    print_shading(res, out)
    text = out.getvalue()
    assert "cpu" in text.splitlines()[3]
    btf_line = next(line for line in text.splitlines() if line.strip().startswith("BTF"))
    assert btf_line.split()[-4:] == ["6.00", "1.50", "15.00", "1.50"]

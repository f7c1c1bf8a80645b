"""Adaptive surface sampling of mesh tiles (issue 12, "Accuracy of what is fitted").

The grazing BRDF of a fixed knit tile against the path-traced reference
(:mod:`precompute.measure.brdf_reference`), the turn-based refinement, the
record of the sampling in the bundle and the CLI, and the atlas of the
shipped knit.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from precompute import bake as pipeline
from precompute import presets
from precompute.bake.memory import mesh_samples
from precompute.core.errors import InputError
from precompute.directions import table_directions
from precompute.geometry.checks import boundary_edges
from precompute.geometry.tile import MeshTile
from precompute.bench.sampling import FIXED_KNIT_MATERIALS, fixed_knit
from precompute.measure import meshgonio
from precompute.measure.brdf_reference import reference_brdf
from precompute.surfaces import atlas_surface, periodic_twins, prepare_mesh, refine, sample_surface
from precompute.surfaces.vertex_table import edge_turns
from precompute.tilefiles.ply import write_ply

from tests.precompute.cli_capture import run_main

LAMBERT = FIXED_KNIT_MATERIALS[:1]


def grazing_errors(mesh, ref, rule):
    """(relative error (L,V) of the total BRDF, entries) of a 2-bounce, 128-direction bake by ``rule``."""
    s, rec = sample_surface(mesh, "vertices", rule=rule)
    g = meshgonio.MeshGonio(mesh, LAMBERT * 4, surface=s, bounces=2, directions=128)
    b = meshgonio.mesh_brdf(mesh, None, ref.lights, ref.views, res=32, gonio=g)
    return b.values[..., 0] / ref.values[..., 0] - 1, rec


def test_auto_sampling_brings_the_grazing_brdf_within_2_percent_of_the_path_tracer():
    # The BRDF table's own grazing directions (70–88° from the normal, 6 × 6 pairs), the same 32² ray grid.
    d = table_directions(16, False)
    grazing = d[d[:, 2] < 0.35]
    mesh = fixed_knit()
    ref = reference_brdf(mesh, LAMBERT * 4, grazing, grazing, res=32, samples=48, bounces=2, seed=0)
    sigma = ref.stderr.sum(axis=0)[..., 0] / ref.values[..., 0]
    tolerance = 0.02 + 3 * sigma
    assert sigma.mean() < 0.01
    auto, rec = grazing_errors(mesh, ref, "auto")
    assert rec.rule == "auto" and rec.samples > 3 * rec.mesh_vertices
    assert np.all(np.abs(auto) <= tolerance), (auto * 100).round(1)
    assert np.abs(auto).mean() < 0.01
    # The mesh's own vertices do not get there: the test can fail.
    plain, rec = grazing_errors(mesh, ref, "mesh")
    assert rec.rule == "mesh" and rec.samples == rec.mesh_vertices <= mesh.n_vertices
    assert np.any(np.abs(plain) > tolerance)
    assert np.abs(plain).mean() > 1.5 * np.abs(auto).mean()


def test_reference_direct_light_is_the_gonioreflectometers():
    # Order 0 of the reference is computed like the gonioreflectometer's direct term (shadow ray, smooth cosine).
    mesh = fixed_knit(sides=6, plies=1)
    l = np.array([[0.5, 0.3, 0.81], [0.9, 0.0, 0.44]])
    v = np.array([[0.0, 0.4, 0.92], [-0.8, 0.2, 0.57]])
    ref = reference_brdf(mesh, LAMBERT * 4, l, v, res=24, samples=4, bounces=1, seed=0)
    s, _ = sample_surface(mesh, "vertices", rule="mesh")
    g = meshgonio.MeshGonio(mesh, LAMBERT * 4, surface=s, bounces=1, directions=32)
    b = meshgonio.mesh_brdf(mesh, None, l, v, res=24, gonio=g)
    # The same rays and shading; the gonioreflectometer also removes the smooth normals' flux gain per light.
    scale = np.array([g.flux_scale(x) for x in l])
    assert scale.min() < 0.99  # so the comparison sees it
    np.testing.assert_allclose(b.direct / scale[:, None, None], ref.orders[0], rtol=1e-4)


def test_turn_refinement_splits_only_curved_edges():
    mesh = fixed_knit(sides=8, plies=1)
    before = edge_turns(mesh.normals, mesh.faces)
    r = refine(mesh, max_angle=np.radians(30.0))
    after = edge_turns(r.normals, r.faces)
    assert before.max() > np.radians(40) and after.max() <= np.radians(30.0) + 1e-9
    # No cracks: the refined tile is still one closed periodic repeat (every edge has its twin or two faces).
    twins = periodic_twins(r, 1e-5)
    assert len(boundary_edges(twins[r.faces])) == 0
    prepare_mesh(r)
    # Area is kept (midpoint splits of planar triangles).
    area = lambda m: np.linalg.norm(np.cross(m.vertices[m.faces[:, 1]] - m.vertices[m.faces[:, 0]],
                                            m.vertices[m.faces[:, 2]] - m.vertices[m.faces[:, 0]]), axis=1).sum()
    assert area(r) == pytest.approx(area(mesh), rel=1e-9)
    # A flat sheet has no turn: nothing to split however long its edges.
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    sheet = prepare_mesh(MeshTile(v, np.array([[0, 1, 2], [0, 2, 3]]), None))[0]
    assert refine(sheet, max_angle=np.radians(5.0)).n_faces == 2


def test_auto_rule_stops_at_the_cap_and_says_so():
    mesh = fixed_knit(sides=8, plies=1)
    s, rec = sample_surface(mesh, "vertices", rule="auto", max_turn_deg=2.0, max_samples=3000)
    assert rec.samples <= 3000 and rec.note and "cap" in rec.note
    assert rec.max_turn_after_deg > 2.0
    with pytest.raises(InputError):
        sample_surface(mesh, "vertices", rule="dense")
    with pytest.raises(InputError):
        sample_surface(mesh, "vertices", max_turn_deg=0.0)
    # A given max_edge replaces the rule.
    _, rec = sample_surface(mesh, "vertices", max_edge=0.05)
    assert rec.rule == "max_edge" and rec.max_turn_deg is None and "longer than 0.05" in rec.describe()


def test_the_sampling_used_is_in_the_manifest_the_summary_line_and_inspect(tmp_path):
    ply = write_ply(tmp_path / "knit.ply", fixed_knit(sides=6, plies=1))
    out = tmp_path / "k.loom"
    rc, stdout, stderr = run_main("brdf", "--mesh", ply, "--out", out, "--lights", 4, "--views", 4, "--rays", 8,
                                  "--directions", 32, "--quiet")
    assert rc == 0, stderr
    rec = json.loads((out / "bundle.json").read_text())["provenance"]["surface_sampling"]
    assert rec["rule"] == "auto" and rec["discretization"] == "vertices" and rec["max_turn_deg"] == 30.0
    assert rec["samples"] > rec["mesh_vertices"]
    line = f"vertex table of {rec['samples']:,} entries (auto: edges turning > 30°"
    assert line in stdout
    rc, stdout, _ = run_main("inspect", out)
    assert rc == 0 and line in stdout
    # --sampling mesh keeps the vertices.
    rc, stdout, stderr = run_main("brdf", "--mesh", ply, "--out", tmp_path / "m.loom", "--lights", 4, "--views", 4,
                                  "--rays", 8, "--directions", 32, "--quiet", "--sampling", "mesh")
    assert rc == 0, stderr
    rec = json.loads((tmp_path / "m.loom" / "bundle.json").read_text())["provenance"]["surface_sampling"]
    # (periodic twins on opposite borders share one entry)
    assert rec["rule"] == "mesh" and rec["samples"] == rec["mesh_vertices"] and rec["note"] is None


def test_atlas_bake_of_the_shipped_knit_packs(tmp_path):
    # jersey-wool is in metres: xatlas used to weld the whole tile into nothing ("could not pack").
    p = presets.load(presets.find("jersey-wool"))
    ply = write_ply(tmp_path / "jersey.ply", p.mesh())
    out = tmp_path / "j.loom"
    rc, stdout, stderr = run_main("brdf", "--mesh", ply, "--out", out, "--discretization", "atlas",
                                  "--resolution", 16, "--lights", 4, "--views", 4, "--rays", 8, "--directions", 32,
                                  "--quiet")
    assert rc == 0, stderr
    m = json.loads((out / "bundle.json").read_text())
    rec = m["provenance"]["surface_sampling"]
    # 16² cannot hold a sample per vertex (and the thin charts cover few texel centres): the atlas grew,
    # and the note says why.
    assert rec["discretization"] == "atlas" and rec["requested_resolution"] == 16
    assert rec["resolution"] > 16 and rec["samples"] >= rec["mesh_vertices"] > 256
    assert "grown from 16×16" in rec["note"] and "grown from 16×16" in stdout
    assert m["tile"]["resolution"] == [rec["resolution"]] * 2
    values = np.asarray(m["products"]["brdf"]["lights"])
    assert values.shape == (4, 3)
    # --sampling mesh keeps the asked atlas: it packs too, with what it holds.
    rc, _, stderr = run_main("brdf", "--mesh", ply, "--out", tmp_path / "m.loom", "--discretization", "atlas",
                             "--resolution", 32, "--lights", 4, "--views", 4, "--rays", 8, "--directions", 32,
                             "--quiet", "--sampling", "mesh")
    assert rc == 0, stderr


def test_memory_estimate_counts_the_refined_table_and_jobs_check_the_rule(tmp_path):
    mesh = fixed_knit(sides=6, plies=1)
    s = presets.BakeSettings().replace(directions=16, bounces=1, brdf_lights=2, brdf_views=2)
    job = pipeline.MeshBakeJob(name="m", mesh=mesh, materials=LAMBERT * 4, settings=s, rays=4, surface_products=False)
    expected = sample_surface(mesh, "vertices", rule="auto")[1].samples
    assert mesh_samples(job) == expected > mesh.n_vertices
    assert mesh_samples(replace(job, sampling="mesh")) == mesh.n_vertices
    out = pipeline.run_mesh_job(job, tmp_path / "m.loom")
    m = json.loads((out / "bundle.json").read_text())
    assert m["statistics"]["surface_samples"] == expected
    with pytest.raises(InputError, match="surface sampling"):
        replace(job, sampling="dense")


def test_xatlas_charts_do_not_depend_on_the_units():
    # A tile in metres (a 1 mm stitch) packs like the same tile in millimetres: same texels, scaled positions.
    mm = fixed_knit(sides=6, plies=1)
    m = MeshTile(vertices=mm.vertices * 1e-3, faces=mm.faces, period=tuple(np.asarray(mm.period) * 1e-3),
                 normals=mm.normals, name="metres")
    a, b = atlas_surface(mm, 64, uv="xatlas"), atlas_surface(m, 64, uv="xatlas")
    assert b.valid.sum() > 100
    assert np.array_equal(a.valid, b.valid)
    np.testing.assert_allclose(b.positions[b.valid], a.positions[a.valid] * 1e-3, rtol=1e-5, atol=1e-9)

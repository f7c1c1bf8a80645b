"""Mesh bundles: surface, visibility and shadow-fraction products, materials, inspect, contact sheet."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from precompute import bundle, directions, bake as pipeline, presets
from precompute.measure import meshgonio
from precompute.visibility import mesh as meshvis
from precompute.visibility.shadows.fractions import ShadowFractions
from precompute.geometry.tile import MeshTile
from tests.precompute.tiles import sheet

REPO = Path(__file__).resolve().parents[2]

MATS = [((0.7, 0.5, 0.3), 0.1, 15.0, "phong"), ((0.2, 0.3, 0.9), 0.0, 40.0, "blinn-phong")]


def two_material_sheet(n=6):
    m = sheet(n)
    return MeshTile(vertices=m.vertices, faces=m.faces, period=(1.0, 1.0), face_material=np.arange(m.n_faces) % 2,
                    material_names=("warp", "weft"), name="two")


def bake(tmp_path, discretization, products=("brdf",), bounces=1, name="b", **kw):
    s = presets.BakeSettings().replace(directions=32, bounces=bounces, brdf_lights=3, brdf_views=3, btf_views=2,
                                       btf_lights=2, btf_resolution=8, shadow_regions=10)
    job = pipeline.MeshBakeJob(name=name, mesh=two_material_sheet(), materials=MATS, settings=s,
                               products=products, discretization=discretization, resolution=16, rays=8, **kw)
    return pipeline.run_mesh_job(job, tmp_path / f"{name}.loom")


def reference(discretization):
    """The same surface, visibility and shadow fractions computed directly (independent of the bundle)."""
    from precompute.surfaces import prepare_mesh

    mesh, _ = prepare_mesh(two_material_sheet())
    surf = meshgonio.build_surface(mesh, discretization, resolution=16, sampling="auto")  # the bake's default
    vis = meshvis.surface_visibility(surf, directions.make(32))
    return surf, vis, ShadowFractions.fit(vis, 10)


@pytest.mark.parametrize("discretization", ["vertices", "atlas"])
def test_surface_visibility_and_shadow_fractions_round_trip(tmp_path, discretization):
    b = bundle.open(bake(tmp_path, discretization))
    b.verify()
    surf, vis, fr = reference(discretization)
    s = b.surface
    assert s.kind == discretization and s.shape == tuple(surf.shape)
    assert np.array_equal(s.valid, surf.valid)
    assert np.allclose(s.positions, surf.positions, atol=1e-6)
    assert np.allclose(s.normals[surf.valid], surf.normals[surf.valid], atol=2e-3)
    assert np.array_equal(s.material[surf.valid], surf.material[surf.valid])
    assert set(np.unique(s.material[surf.valid])) == {0, 1}
    assert np.allclose(s.area, surf.area, rtol=1e-6)
    v = b.visibility
    assert v.kind == discretization and v.hit.shape == (32, surf.n_samples)
    assert np.array_equal(v.hit, vis.face >= 0)
    assert np.array_equal(v.traced, vis.traced)
    assert np.array_equal(v.escaped, vis.escaped)
    assert np.allclose(v.distance, vis.distance)
    di, si = np.nonzero(vis.face >= 0)
    face, bary = vis.face[di, si].astype(np.int64), vis.barycentric[di, si].astype(np.float64)
    if discretization == "vertices":
        assert v.hit_uv is None
        assert np.array_equal(v.hit_entry[di, si], surf.nearest(face, bary))
        assert np.all(v.hit_entry[~v.hit] == -1)
    else:
        assert v.hit_entry is None
        assert np.allclose(v.hit_uv[di, si], surf.atlas_uv(face, bary), atol=1e-6)
        assert np.all(np.isnan(v.hit_uv[~v.hit]))
    f = b.shadow_fractions
    assert isinstance(f, ShadowFractions) and f.n_regions == 10 and f.shape == tuple(surf.shape)
    assert np.allclose(f.centres, fr.centres) and f.exponent == fr.exponent
    lights = directions.hemisphere(7).vectors
    # Half floats: fractions to about 3 significant digits.
    assert np.allclose(f.evaluate(lights), fr.evaluate(lights), atol=2e-3)
    # The stored fractions are those of the stored visibility.
    assert np.allclose(ShadowFractions.fit(v, fr.centres).fractions, fr.fractions, atol=1e-6)
    assert len(b.products["shadow_fractions"]["files"]) == 3  # ceil(10 / 4)


def test_vertex_table_images_hold_entries_in_rows(tmp_path):
    b = bundle.open(bake(tmp_path, "vertices"))
    p = b.products["surface"]
    t = p["shape"][0]
    w = bundle.table_width(t)
    assert b.manifest["files"]["surface_position.exr"]["shape"][:2] == [-(-t // w), w]
    assert b.manifest["files"]["visibility.exr"]["shape"][:2] == [32, t]
    img = b.read_file("visibility.exr")
    hit = img[..., 2] == 1
    ent = img[..., 0][hit]
    assert np.all(ent == np.rint(ent)) and ent.max() < t  # exact integer entries
    back = bundle.from_table_image(bundle.to_table_image(np.arange(3000.0)), 3000)
    assert np.array_equal(back[:, 0], np.arange(3000.0))


def test_zero_bounces_still_store_the_products_and_cli_products_are_optional(tmp_path):
    b = bundle.open(bake(tmp_path, "vertices", bounces=0, name="z"))
    assert {"surface", "visibility", "shadow_fractions"} <= set(b.products)
    b2 = bundle.open(bake(tmp_path, "vertices", name="n", surface_products=False))
    assert not {"surface", "visibility", "shadow_fractions"} & set(b2.products)


def test_mesh_material_per_id(tmp_path):
    b = bundle.open(bake(tmp_path, "vertices"))
    m = b.material
    assert m["names"] == ["warp", "weft"]
    assert np.allclose(m["albedo"], [[0.7, 0.5, 0.3], [0.2, 0.3, 0.9]])
    assert np.allclose(m["specular"], [0.1, 0.0]) and np.allclose(m["exponent"], [15.0, 40.0])
    assert m["blinn"].tolist() == [False, True] and m["lobe"] == ["phong", "blinn-phong"]


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "precompute", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=120)


@pytest.mark.slow
@pytest.mark.parametrize("products", [("brdf",), ("brdf", "btf")])
def test_inspect_and_contact_sheet_of_mesh_bundles(tmp_path, products):
    from precompute.bundle import contact_sheet
    from precompute.core.images import read_image

    path = bake(tmp_path, "vertices", products=products, name="cs")
    r = run_cli("inspect", path)
    assert r.returncode == 0, r.stderr
    assert "surface: vertex table" in r.stdout and "shadow_fractions" in r.stdout
    assert "materials: warp" in r.stdout
    s = json.loads(run_cli("inspect", path, "--json").stdout)
    assert s["products"]["shadow_fractions"]["regions"] == 10 and "centres" not in s["products"]["shadow_fractions"]
    titles = [t for t, _ in contact_sheet.panels(bundle.open(path))]
    assert any(t.startswith("BRDF") for t in titles)
    assert any(t.startswith("blocked") for t in titles) and any(t.startswith("shadow") for t in titles)
    assert any(t.startswith("BTF") for t in titles) == ("btf" in products)
    png = tmp_path / "cs.png"
    r = run_cli("contact-sheet", path, "--out", png)
    assert r.returncode == 0, r.stderr
    img = read_image(str(png))
    assert img.shape[0] > 100 and img.shape[1] > 100 and img.std() > 0.01

"""Applying a material loads what the bake prepared (issue 16); old bundles derive it once; settings survive.

* A bundle with ``svbrdf_grid`` / ``volume_atlas`` (written at bake time,
  ``precompute/bake/prepared.py``): *Apply Cloth Material* uses the bundle's
  own file — no ``NAME.loom.cache`` folder is made, nothing is computed.
* The same bundle without the product (an old bundle): the atlas is derived
  once into the cache folder; its pixels are exactly the stored product's
  (the independent reference: the product of the other bundle), and a second
  apply in a fresh file loads the cache instead of computing it again.
* A re-apply keeps the material's Filter Bias (it used to reset to 0).
* The garment's UV scale read through the generic attributes equals the one
  from the per-item API.
"""

import json
import shutil

import bpy
import numpy as np
import pytest

from tests.precompute import _svbrdf
from tests.precompute import knit_volumes as kv


def _commit(w, name, products):
    return w.commit({"name": name, "kind": "mesh", "products": products,
                     "tile": {"resolution": [0, 0], "extent": [1.0, 1.0], "periodic": True, "discretization": None,
                              "vertices": 0, "faces": 0, "z_range": [0.0, 1.0]}})


@pytest.fixture(scope="module")
def bundles(source_addon, tmp_path_factory):
    """{"svbrdf", "volume"}: bundles with the prepared products, and "old-…" copies without them."""
    from precompute import bundle, directions, fitting
    from precompute.bake.prepared import svbrdf_products, volume_atlas_product

    folder = tmp_path_factory.mktemp("prepared")
    sv = _svbrdf.synthetic(fitting, directions, resolution=8, n_lobes=1, n_views=16, n_lights=24, seed=5)
    with bundle.BundleWriter(folder / "sv.loom") as w:
        out = {"svbrdf": _commit(w, "sv", svbrdf_products(w, sv))}
    vol = kv.stitch_like(shape=(4, 16, 8))
    with bundle.BundleWriter(folder / "vol.loom") as w:
        products = {"volume": w.product("volume", vol),
                    "mesh_materials": w.product("mesh_materials", list(kv.MATERIALS),
                                                names=[m["name"] for m in kv.MATERIALS])}
        products.update(volume_atlas_product(w, vol, products["mesh_materials"]))
        out["volume"] = _commit(w, "vol", products)
    for kind, product in (("svbrdf", "svbrdf_grid"), ("volume", "volume_atlas")):
        old = folder / f"old-{kind}.loom"
        shutil.copytree(out[kind], old)
        m = json.loads((old / "bundle.json").read_text())
        entry = m["products"].pop(product)
        for f in (entry[k] for k in ("file", "table") if k in entry):
            (old / f).unlink()
            m["files"].pop(f)
        m["name"] = f"old-{kind}"
        (old / "bundle.json").write_text(json.dumps(m))
        out[f"old-{kind}"] = old
    return out


def apply(path, kind):
    """A fresh plane with the bundle's ``kind`` material applied; the plane."""
    bpy.ops.mesh.primitive_plane_add(size=2)
    plane = bpy.context.object
    bpy.context.scene.loomlight.bundle_path = str(path)
    assert bpy.ops.loomlight.apply_material(kind=kind) == {'FINISHED'}
    return plane


def images_of(mat):
    """Every image a material's node tree reads, groups included: name → Image."""
    out, stack = {}, [mat.node_tree]
    while stack:
        tree = stack.pop()
        for node in tree.nodes:
            if node.bl_idname == "ShaderNodeTexImage" and node.image is not None:
                out[node.image.name] = node.image
            elif node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None:
                stack.append(node.node_tree)
    return out


def pixels(img):
    w, h = img.size
    px = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(px)
    return px.reshape(h, w, 4)


def cache(path):
    return path.parent / f"{path.name}.cache"


@pytest.mark.parametrize("kind, files", [("SVBRDF", ("svbrdf_grid.exr",)),
                                         ("VOLUME", ("volume_atlas.exr", "volume_atlas_levels.exr"))])
def test_a_bundle_with_the_prepared_product_is_only_loaded(bundles, kind, files):
    path = bundles[kind.lower()]
    plane = apply(path, kind)
    used = {bpy.path.abspath(img.filepath) for img in images_of(plane.active_material).values()}
    for f in files:
        assert str(path / f) in used, (f, used)
    assert not cache(path).exists(), "nothing derived for a bundle that stores what the group samples"


@pytest.mark.parametrize("kind, product", [("SVBRDF", "svbrdf_grid"), ("VOLUME", "volume_atlas")])
def test_an_old_bundle_derives_the_same_pixels_once(bundles, kind, product):
    from loomlight.precompute import bundle

    old, new = bundles[f"old-{kind.lower()}"], bundles[kind.lower()]
    shutil.rmtree(cache(old), ignore_errors=True)
    plane = apply(old, kind)
    written = sorted(cache(old).glob("*.exr"))
    assert written, "the derived atlas is cached beside the bundle"
    stored = bundle.open(new).product(product)
    reference = stored.atlas if kind == 'SVBRDF' else stored.image
    derived = [img for img in images_of(plane.active_material).values()
               if tuple(img.size) == reference.shape[1::-1] and bpy.path.abspath(img.filepath).startswith(
                   str(cache(old)))]
    assert len(derived) == 1
    np.testing.assert_array_equal(pixels(derived[0]), reference)
    stamps = [p.stat().st_mtime_ns for p in written]
    bpy.ops.wm.read_homefile(use_empty=True)
    apply(old, kind)
    assert [p.stat().st_mtime_ns for p in sorted(cache(old).glob("*.exr"))] == stamps, "loaded, not rewritten"


def test_a_re_apply_keeps_the_filter_bias(bundles):
    plane = apply(bundles["svbrdf"], 'SVBRDF')
    mat = plane.active_material
    node = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup" and "Filter Bias" in n.inputs)
    node.inputs["Filter Bias"].default_value = 1.25
    node.inputs["Strength"].default_value = 0.5
    assert bpy.ops.loomlight.apply_material(kind='SVBRDF') == {'FINISHED'}
    assert plane.active_material == mat
    node = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup" and "Filter Bias" in n.inputs)
    assert node.inputs["Filter Bias"].default_value == pytest.approx(1.25)
    assert node.inputs["Strength"].default_value == pytest.approx(0.5)


def test_the_uv_scale_from_attributes_is_the_item_api_s(source_addon):
    from loomlight.addon.data import cloth_scale

    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=0.7)
    obj = bpy.context.object
    obj.scale = (1.0, 2.0, 0.5)
    bpy.context.view_layer.update()
    mesh = obj.data
    mesh.calc_loop_triangles()
    n = len(mesh.loop_triangles)
    loops, verts = np.empty(n * 3, np.int32), np.empty(n * 3, np.int32)
    mesh.loop_triangles.foreach_get("loops", loops)
    mesh.loop_triangles.foreach_get("vertices", verts)
    co = np.array([v.co[:] for v in mesh.vertices], np.float64)
    uv = np.array([d.uv[:] for d in mesh.uv_layers.active.data], np.float64)
    m = np.array(obj.matrix_world, np.float64)
    p = (co @ m[:3, :3].T + m[:3, 3])[verts].reshape(n, 3, 3)
    want = cloth_scale.mean_uv_scale(p, uv[loops].reshape(n, 3, 2))
    assert cloth_scale.uv_scale(obj) == pytest.approx(want, rel=1e-12)


def test_bulk_defaults_write_exactly_the_socket_asked_for(source_addon):
    """``graph.set_default`` (one foreach_set per node) against plain sets on a twin node."""
    from loomlight.addon.nodes import graph

    tree = bpy.data.node_groups.new("bulk", "ShaderNodeTree")
    try:
        cases = [("ShaderNodeVectorMath", 3, 0.25), ("ShaderNodeVectorMath", 1, (0.5, -1.0, 2.0)),
                 ("ShaderNodeMath", 2, -3.5), ("ShaderNodeMix", "B", (0.1, 0.2, 0.3, 1.0)),
                 ("ShaderNodeTexImage", 0, (0.3, 0.6, 0.9)),  # a Vector input only
                 ("ShaderNodeEmission", 1, 7.0),  # Color, Strength and a Weight: all floats
                 ("ShaderNodeMixShader", 0, 0.3)]  # shader inputs beside Fac: the plain set
        for idname, which, value in cases:
            bulk, plain = tree.nodes.new(idname), tree.nodes.new(idname)
            if idname == "ShaderNodeMix":
                bulk.data_type = plain.data_type = 'RGBA'
            index = which if not isinstance(which, str) else \
                next(i for i, s in enumerate(bulk.inputs) if s.name == which and s.enabled)
            sock_b, sock_p = bulk.inputs[index], plain.inputs[index]
            graph.set_default(sock_b, value)
            sock_p.default_value = value
            for a, b in zip(bulk.inputs, plain.inputs):
                if hasattr(a, "default_value"):
                    got, want = a.default_value, b.default_value
                    got, want = (tuple(got), tuple(want)) if hasattr(got, "__len__") else (got, want)
                    assert got == want, (idname, a.identifier)
    finally:
        bpy.data.node_groups.remove(tree)


def test_layout_places_every_node_of_a_built_group_apart(bundles):
    plane = apply(bundles["svbrdf"], 'SVBRDF')
    group = next(n.node_tree for n in plane.active_material.node_tree.nodes if n.bl_idname == "ShaderNodeGroup")
    places = {tuple(round(c, 3) for c in n.location) for n in group.nodes}
    assert len(places) == len(group.nodes) > 100

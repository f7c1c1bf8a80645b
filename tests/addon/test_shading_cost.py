"""What the cloth materials cost, checked structurally (issue 16) — no timings here (``make bench``: shading).

* The heightfield group repeats no computation: no two nodes compute the
  same thing from the same inputs (a structural hash of every node).
* One light costs only what depends on it: each map is sampled once (no
  texture tap per light or per output), one set of per-light nodes, and the
  nodes downstream of the light direction stay within a budget per scatter
  region — the key-light path is the same code.
* Apply loads and does not recompute: a second apply, in a new file, reads
  the derived images from the cache beside the bundle (writing is made to
  fail and nothing breaks); a cache file of another size is made again.
* BTF and SVBRDF cloth read one pre-filtered level per pixel (the footprint's
  pair dithered, ``precompute.shading.dithered_levels``): the BTF's shared taps
  group has 4 Closest taps and is used once for the ambient column and 4 times
  per light output (20 taps per pixel and light path), the SVBRDF's 8 + 4 + 4L
  taps are none of them per light, and neither group repeats a computation;
  the knit volume reads its level group once (one level, not two mixed).
* The draped-garment scene of the benchmark: isometric UVs, frames, lights.
* The ``shading_bench`` worker end to end at a tiny size (slow).
"""

import hashlib
import json
from collections import Counter

import bpy
import numpy as np
import pytest

from tests.addon import _cloth

#: Nodes one light may add to the heightfield group: the lobe, the ellipse test and the direct term, and per
#: scatter region its weight and weighted tap (``addon/nodes/heightfield_cloth.py``, ``_radiance``).
PER_LIGHT_BASE = 42
PER_LIGHT_PER_REGION = 5
_PROPS = ("operation", "interpolation", "extension", "use_clamp", "direction_type", "data_type")
_LIGHT_NODES = ("ShaderNodeLightEvaluation", "ShaderNodeLightInfo", "ShaderNodeShadowRaycast",
                "ShaderNodeLightAccumulation")


@pytest.fixture(scope="module")
def tiny_bundle(source_addon, tmp_path_factory):
    return _cloth.bake_tiny(tmp_path_factory.mktemp("cost"))


@pytest.fixture(scope="module")
def btf_bundle(source_addon, tmp_path_factory):
    return _cloth.bake_tiny_btf(tmp_path_factory.mktemp("cost_btf"))


@pytest.fixture(scope="module")
def svbrdf_bundle(source_addon, tmp_path_factory):
    from loomlight.precompute import bundle, directions, fitting
    from tests.precompute import _svbrdf

    sv = _svbrdf.synthetic(fitting, directions, resolution=8, n_lobes=2, n_views=16, n_lights=24, seed=3)
    return _svbrdf.write_bundle(bundle, sv, tmp_path_factory.mktemp("cost_svbrdf") / "synthetic.loom")


def _bundle(path):
    from loomlight.precompute import bundle

    return bundle.open(path)


def _heightfield_group(path):
    from loomlight.addon.nodes import heightfield_cloth, materials

    b = _bundle(path)
    materials.build_heightfield_material(b, bpy.context.scene, use_lod=False)
    return b, bpy.data.node_groups[heightfield_cloth.group_name(b.name)]


def structural_keys(tree) -> dict:
    """Node name → a key (hex digest) equal for two nodes exactly when they compute the same thing from the same inputs."""
    memo = {}

    def key(node):
        if node.name not in memo:
            parts = [node.bl_idname, *(str(getattr(node, p)) for p in _PROPS if hasattr(node, p))]
            if getattr(node, "image", None) is not None:
                parts.append(node.image.name)
            if node.bl_idname in _LIGHT_NODES or node.bl_idname.startswith("NodeGroup"):
                parts.append(node.name)  # sources: each is its own
            for s in node.inputs:
                if not s.enabled:
                    continue
                if s.is_linked:
                    link = s.links[0]
                    parts.append(("link", s.identifier, key(link.from_node), link.from_socket.identifier))
                elif hasattr(s, "default_value"):
                    v = s.default_value
                    v = tuple(round(float(x), 7) for x in v) if hasattr(v, "__len__") else v
                    parts.append(("value", s.identifier, v))
            # A digest, not the text: inputs' keys nested as text would grow exponentially with the depth.
            memo[node.name] = hashlib.sha256(repr(parts).encode()).hexdigest()
        return memo[node.name]

    for node in tree.nodes:
        key(node)
    return memo


def downstream(tree, sources) -> set:
    """Names of the nodes fed, directly or not, by the nodes named in ``sources`` (sources excluded)."""
    out_links = {}
    for link in tree.links:
        out_links.setdefault(link.from_node.name, []).append(link.to_node.name)
    seen, todo = set(), list(sources)
    while todo:
        for nxt in out_links.get(todo.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def test_structural_keys_find_a_repeated_node(tiny_bundle):
    """The check below can fail: a copy of a node with the same inputs is found."""
    _, tree = _heightfield_group(tiny_bundle)
    dot = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeVectorMath" and n.operation == 'DOT_PRODUCT')
    twin = tree.nodes.new("ShaderNodeVectorMath")
    twin.operation = 'DOT_PRODUCT'
    for i in (0, 1):
        src = dot.inputs[i]
        if src.is_linked:
            tree.links.new(src.links[0].from_socket, twin.inputs[i])
        else:
            twin.inputs[i].default_value = src.default_value
    keys = structural_keys(tree)
    assert keys[twin.name] == keys[dot.name]


def test_heightfield_group_repeats_no_computation(tiny_bundle):
    _, tree = _heightfield_group(tiny_bundle)
    keys = structural_keys(tree)
    counts = Counter(keys.values())
    repeated = sorted(name for name, k in keys.items() if counts[k] > 1)
    assert not repeated, f"nodes computing the same thing: {repeated}"


def test_each_map_is_sampled_once_and_one_set_of_light_nodes(tiny_bundle):
    b, tree = _heightfield_group(tiny_bundle)
    kinds = Counter(n.bl_idname for n in tree.nodes)
    assert (kinds["ShaderNodeLightEvaluation"], kinds["ShaderNodeLightInfo"], kinds["ShaderNodeShadowRaycast"],
            kinds["ShaderNodeLightAccumulation"]) == (2, 1, 1, 1)
    regions = len(b.products["scatter_regions"]["centres"])
    assert regions > 1, "the tiny preset has scatter regions (the per-region budget is checked)"
    taps = [n for n in tree.nodes if n.bl_idname == "ShaderNodeTexImage"]
    # normals, material, lobe (four Closest taps each: level-0 bilinear, issue 16), two ellipse maps, one tap
    # per scatter region: none per light or per output.
    assert len(taps) == 3 * 4 + 2 + regions
    assert len({(n.image.name, n.inputs["Vector"].links[0].from_node.name) for n in taps}) == len(taps)


def test_one_light_costs_only_what_depends_on_it(tiny_bundle):
    b, tree = _heightfield_group(tiny_bundle)
    regions = len(b.products["scatter_regions"]["centres"])
    light = [n.name for n in tree.nodes if n.bl_idname in _LIGHT_NODES[:3]]
    per_light = downstream(tree, light)
    assert not any(tree.nodes[n].bl_idname == "ShaderNodeTexImage" for n in per_light)
    # The falloff's and the irradiance's own nodes (per_light_terms) and the accumulation + ambient shader.
    own = 6
    budget = PER_LIGHT_BASE + PER_LIGHT_PER_REGION * regions + own
    assert len(per_light) <= budget, f"one light adds {len(per_light)} nodes, budget {budget}"
    # The key-light path runs the same radiance code: it adds about as many nodes.
    gi = next(n for n in tree.nodes if n.bl_idname == "NodeGroupInput")
    key_sources = {link.to_node.name for link in tree.links
                   if link.from_node == gi and link.from_socket.name.startswith("Key ")}
    key = downstream(tree, key_sources) | key_sources
    assert abs(len(key) - len(per_light)) <= 30
    # (+ 150: the level-0 bilinear taps of three maps, issue 16, are part of the light-independent nodes)
    assert len(tree.nodes) < len(per_light) + len(key) + 150, "the light-independent part is shared"


def test_second_apply_in_a_new_file_loads_the_cache_and_writes_nothing(tiny_bundle, tmp_path, monkeypatch):
    import shutil

    from loomlight.addon.data import bundle_images
    from loomlight.addon.nodes import materials

    path = tmp_path / "copy.loom"
    shutil.copytree(tiny_bundle, path)
    b = _bundle(path)
    materials.build_heightfield_material(b, bpy.context.scene, use_lod=False)
    materials.build_brdf_material(b, bpy.context.scene)
    cached = sorted(bundle_images.cache_dir(b).glob("*.exr"))
    assert len(cached) == 2, "the lobe map and the BRDF level's grid"
    stamps = {p: p.stat().st_mtime_ns for p in cached}
    bpy.ops.wm.read_homefile(use_empty=True)

    def no_write(*args, **kwargs):
        raise AssertionError("a cached derived image was written again")

    monkeypatch.setattr(bundle_images.images, "write_image", no_write)
    mat = materials.build_heightfield_material(b, bpy.context.scene, use_lod=False)
    materials.build_brdf_material(b, bpy.context.scene)
    assert {p: p.stat().st_mtime_ns for p in cached} == stamps
    lobe = next(i for i in bundle_images.bundle_images() if i["loomlight_file"].endswith("material_lobe.exr#derived"))
    assert tuple(lobe.size) == tuple(b.tile["resolution"])[::-1] and lobe.has_data
    assert mat.loomlight.kind == 'HEIGHTFIELD'


def test_a_cache_file_of_another_size_or_damaged_is_made_again(tiny_bundle, tmp_path):
    import shutil

    from loomlight.addon.data import bundle_images
    from loomlight.precompute.core import images

    path = tmp_path / "copy.loom"
    shutil.copytree(tiny_bundle, path)
    b = _bundle(path)
    key = "test-derived"
    target = bundle_images.derived_file(b, key)
    target.parent.mkdir()
    images.write_image(str(target), np.zeros((3, 5, 3), np.float32), dtype="float", channels="RGB")
    calls = []

    def make():
        calls.append(1)
        return np.full((4, 6, 3), 0.25, np.float32)

    img = bundle_images.derived_image(b, key, make, name="t", shape=(4, 6))
    assert calls == [1] and tuple(img.size) == (6, 4)
    bpy.data.images.remove(img)
    assert bundle_images.derived_image(b, key, make, name="t", shape=(4, 6)) is not None and calls == [1]
    bpy.data.images.remove(bpy.data.images["t"])
    target.write_bytes(b"not an image")
    bundle_images.derived_image(b, key, make, name="t", shape=(4, 6))
    assert calls == [1, 1]
    older = bundle_images.derived_file(b, key, "0" * 16)
    shutil.copy(target, older)
    (path / "bundle.json").write_text((path / "bundle.json").read_text() + " ", encoding="utf-8")  # a "rebake"
    bundle_images.derived_image(_bundle(path), key, make, name="t2", shape=(4, 6))
    assert not older.exists() and not target.exists(), "a new bake's file replaces the key's older ones"


# -- BTF and SVBRDF cloth: one level per pixel, no per-light taps ------------------------------------------------


def _light_and_key_paths(tree):
    """(nodes downstream of the light nodes, nodes downstream of the Key inputs) of a cloth group."""
    light = [n.name for n in tree.nodes if n.bl_idname in _LIGHT_NODES[:3]]
    gi = next(n for n in tree.nodes if n.bl_idname == "NodeGroupInput")
    key = {link.to_node.name for link in tree.links if link.from_node == gi and link.from_socket.name.startswith("Key ")}
    return downstream(tree, light), downstream(tree, key) | key


def test_btf_group_reads_one_level_per_pixel_through_one_shared_taps_group(btf_bundle):
    from loomlight.addon.data import bundle_images
    from loomlight.addon.nodes import btf_cloth

    b = _bundle(btf_bundle)
    image, layout = bundle_images.btf_image(b, 4)
    assert layout.levels > 2, "the tiny BTF has several pre-filtered levels (the dither is built)"
    tree = btf_cloth.build(b, image, layout)
    taps = bpy.data.node_groups[f"{tree.name} · taps"]
    reads = [n for n in taps.nodes if n.bl_idname == "ShaderNodeTexImage"]
    assert len(reads) == 4 and {n.interpolation for n in reads} == {'Closest'}
    # Each read has its own address: 4 view taps of one level, not 2 levels × 2 (the blend of before issue 16).
    assert len(set(structural_keys(taps)[n.name] for n in reads)) == 4
    assert not any(n.bl_idname == "ShaderNodeTexImage" for n in tree.nodes)
    uses = {n.name for n in tree.nodes if n.bl_idname == "ShaderNodeGroup" and n.node_tree == taps}
    per_light, key = _light_and_key_paths(tree)
    assert len(uses & per_light) == 4 and len(uses & key) == 4, "4 light taps per light path"
    assert len(uses - per_light - key) == 1, "the ambient column and coverage: once, shared by both outputs"
    # The level group is evaluated once per pixel, outside the per-light part.
    levels = [n.name for n in tree.nodes if n.bl_idname == "ShaderNodeGroup"
              and n.node_tree == bpy.data.node_groups[f"{tree.name} · levels"]]
    assert len(levels) == 1 and not set(levels) & (per_light | key)
    for t in (tree, taps, bpy.data.node_groups[f"{tree.name} · levels"]):
        keys = structural_keys(t)
        counts = Counter(keys.values())
        assert not [n for n, k in keys.items() if counts[k] > 1], f"{t.name}: nodes computing the same thing"


def test_svbrdf_group_reads_one_level_and_no_tap_per_light(svbrdf_bundle):
    from loomlight.addon.data import svbrdf_images
    from loomlight.addon.nodes import svbrdf_cloth

    b = _bundle(svbrdf_bundle)
    image, layout = svbrdf_images.svbrdf_image(b, 4)
    assert layout.n_levels > 1
    tree = svbrdf_cloth.build(b, image, layout)
    reads = [n for n in tree.nodes if n.bl_idname == "ShaderNodeTexImage"]
    # 4 view taps of T and of the ambient response, ρ, 3 frame axes, 4 per lobe: one level's worth.
    assert len(reads) == 8 + 4 + 4 * layout.n_lobes
    per_light, key = _light_and_key_paths(tree)
    assert not any(tree.nodes[n].bl_idname == "ShaderNodeTexImage" for n in per_light | key)
    # One light: the frames, the lobes and the direct term of one level (about 15 + 12 per lobe nodes).
    assert len(per_light) <= 30 + 14 * layout.n_lobes, f"one light adds {len(per_light)} nodes"
    # The key-light path is the same code, plus the key light's own direction and irradiance nodes.
    assert abs(len(per_light) - len(key)) <= 25
    keys = structural_keys(tree)
    counts = Counter(keys.values())
    assert not [n for n, k in keys.items() if counts[k] > 1], "nodes computing the same thing"


@pytest.mark.parametrize("steps", [1, 8])
def test_knit_volume_reads_one_level_per_layer_pixel(source_addon, tmp_path, steps):
    from loomlight.addon.nodes import knit_volume
    from tests.precompute import knit_volumes as kv

    b = _bundle(kv.write_bundle(kv.stitch_like(shape=(4, 16, 16)), tmp_path / "knit.loom"))
    assert len(b.volume.levels) > 2
    mat = knit_volume.build_volume_material(b, bpy.context.scene, steps=steps)
    tree = mat.node_tree.nodes[knit_volume.GROUP_NODE].node_tree

    def uses(t, prefix):
        return [n for n in t.nodes if n.bl_idname == "ShaderNodeGroup" and n.node_tree is not None
                and n.node_tree.name.startswith(prefix)]
    step_uses = uses(tree, knit_volume.STEP_PREFIX)
    assert len(step_uses) == steps and len({n.node_tree for n in step_uses}) == 1, "one shared group per step"
    level_uses = uses(step_uses[0].node_tree, knit_volume.LEVEL_PREFIX)
    assert len(level_uses) == 1, "one (dithered) level read per step, not the two levels mixed"
    level = level_uses[0].node_tree
    q = len([s for s in level.interface.items_tree if s.in_out == 'OUTPUT' and s.name.endswith(" A")])
    reads = [n for n in level.nodes if n.bl_idname == "ShaderNodeTexImage"]
    assert len(reads) == 1 + 2 * q, "the level table and two z-slices per field group"
    assert not any(n.bl_idname == "ShaderNodeTexImage" for t in (tree, step_uses[0].node_tree) for n in t.nodes)
    per_light, key = _light_and_key_paths(tree)
    assert not {n.name for n in step_uses} & (per_light | key), "the fields are read once, before the per-light part"
    light = Counter(n.node_tree.name for n in tree.nodes if n.bl_idname == "ShaderNodeGroup"
                    and n.node_tree is not None and n.node_tree.name.startswith(knit_volume.LIGHT_PREFIX))
    # Per-Light: one group holding every step (the light's shadow weights once); Key Light: one group per
    # step, summed (Cycles' SVM stack holds one step's fields at a time, not eight).
    assert sorted(light.values()) == ([2] if steps == 1 else [1, steps])


# -- the benchmark scene and worker ---------------------------------------------------------------------------------


def test_draped_panel_has_isometric_uvs_frames_and_lights(source_addon):
    from loomlight.addon.data import cloth_scale
    from loomlight.workers import garment_scene

    verts, quads, uv = garment_scene.panel_geometry(24)
    n = 25
    p = verts.reshape(n, n, 3)
    row_arc = np.concatenate([np.zeros((n, 1)), np.cumsum(np.linalg.norm(np.diff(p, axis=1), axis=-1), axis=1)], 1)
    # Chord lengths of a fine curve re-spaced by arc length: within 1 % of the UV's length along the row.
    assert np.allclose(row_arc, uv.reshape(n, n, 2)[..., 0] * garment_scene.UV_UNIT, rtol=0.01, atol=1e-3)
    assert np.isfinite(verts).all() and quads.shape == (24 * 24, 4)
    objs = garment_scene.build_draped_panel(resolution=24, lights=4, size_px=32, samples=1)
    assert [o.data.type for o in objs["lights"]] == ['SUN', 'AREA', 'POINT', 'SPOT']
    su, sv = cloth_scale.uv_scale(objs["garment"])
    assert su == pytest.approx(garment_scene.UV_UNIT, rel=0.03) and sv == pytest.approx(garment_scene.UV_UNIT, rel=0.03)
    _, normal, tangent, sign = garment_scene.frames(objs["garment"])
    assert np.abs(np.einsum("ij,ij->i", normal, tangent)).max() < 1e-3
    assert (np.abs(sign) == 1).all()
    # The panel faces the camera (−y) but where it wraps back over the rod, and its normals turn across the folds.
    assert (normal[:, 1] < 0).mean() > 0.9 and np.ptp(normal[:, 0]) > 0.5
    with pytest.raises(ValueError):
        garment_scene.build_draped_panel(lights=3)


@pytest.mark.slow
def test_shading_bench_worker_measures_every_applicable_kind(tiny_bundle, tmp_path):
    from loomlight.workers import shading_bench

    job = {"bundles": [str(tiny_bundle)], "lights": 1, "resolution": 8, "size_px": 32, "samples": 1, "repeat": 1,
           "kinds": None}
    (tmp_path / "job.json").write_text(json.dumps(job), encoding="utf-8")
    assert shading_bench.run(tmp_path) == 0
    res = json.loads((tmp_path / "result.json").read_text(encoding="utf-8"))
    by_kind = {m["kind"]: m for m in res["materials"]}
    assert {"PRINCIPLED", "HEIGHTFIELD", "BRDF"} <= set(by_kind)
    assert "BTF" in {s["kind"] for s in res["skipped"]}, "a heightfield bundle has no BTF: listed, not measured"
    hf = by_kind["HEIGHTFIELD"]
    assert hf["apply_s"] > 0 and hf["first_s"] > 0 and hf["warm_s"] > 0 and hf["mean"] > 0.01
    assert 0 < hf["warm_cpu_s"] and 0 < hf["first_cpu_s"], "the renders' CPU seconds"
    assert hf["image_nodes"] >= 5 and hf["light_nodes"] == 2 and hf["nodes"] > by_kind["PRINCIPLED"]["nodes"]

"""Cloth on a draped garment: no seams, streaks or sparkle (issue 16), EEVEE against its CPU twin and Cycles.

The draped panel of ``workers/garment_scene.py`` (folds: normals and UV
tangents turn across the image; a sun and an area light, both with
shadows) wears the BTF material of the tiny plain-weave BTF, hole strength
0 (opaque: what is compared is the BTF lookup, not the compositing), Tiling
6 so a tile spans about 8 pixels and the footprint level λ runs between
about 0.5 and 2 (the level blend is exercised everywhere).

The CPU twin (``BTFCloth.shade_lights`` with ``interpolation="mipmap"``) is
evaluated per pixel with the garment's own quantities, rendered by EEVEE
from the same scene at the same pixel centres (1 sample, no pixel filter):
AOVs of the UV, normal, tangent, position and incoming direction, and per
light (the other one hidden) the light direction and the irradiance with
its shadow from the same per-light nodes the group uses
(``addon/nodes/lights.per_light_terms``). The footprint level comes from
``precompute.shading.footprint_lod`` with the camera's pixel angle.

Checks: per-pixel difference to the twin (mean, share above 3/255); the
pixels on tile borders no worse than the others (a seam or streak there
would show); the left and right halves' brightness ratio as the twin's
(the reported bug: a bright left and a dark right half); the key-light mode
against its twin (the key light is the area light: no shadows in that
mode); Cycles (Key Light output) against EEVEE's key-light render with
region means; and, so the test is known to catch the old artefact, the
same group read on level 0 with its texture nodes switched to Linear
(hardware mip levels from the ``fract`` and cell jumps: the sampling
before issue 16) fails the same comparison.

The heightfield cloth (tiny weave, Tiling 6: a 16-texel tile over about 8
pixels) on the same panel: per pixel against
``HeightfieldCloth.shade`` with the garment's per-pixel light and view
directions and irradiance, region means, the tile-border pixels, and
"sparkle" (the share of pixels brighter than their 3 × 3 median by more than
0.08, no more than the twin's); the maps read at ``fract(UV · Tiling)`` (the
wiring before issue 16, white speckles on the borders) fail them.

The knit volume (a synthetic volume, 8 layers marched on one surface 0.05 m
above the panel) on the same panel: per pixel against
``precompute.volume.shade`` composited front to back with each pixel's view
shift, per-light and key light, the tile-border pixels, Cycles against
EEVEE's key light; the same group with the shift cut off fails it.

``LOOMLIGHT_DOC_IMAGES=1`` also writes the difference image to
``docs/images/garment-btf-eevee-vs-twin.png``.
"""

import math
import os

import bpy
import numpy as np
import pytest

from tests.addon import _cloth

SIZE = 64
TILING = 6.0
#: Lights of the draped scene: 2 (sun + area); ``LOOMLIGHT_GARMENT_LIGHTS=4`` adds a point and a spot light.
LIGHTS = int(os.environ.get("LOOMLIGHT_GARMENT_LIGHTS", "2"))
AMBIENT = 0.05  # the scene's world: white × 0.05
DOC_IMAGE = _cloth.REPO / "docs/images/garment-btf-eevee-vs-twin.png"

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def btf_bundle(source_addon, tmp_path_factory):
    return _cloth.bake_tiny_btf(tmp_path_factory.mktemp("garment_btf"))


# -- scene and passes ----------------------------------------------------------------------------------------


def garment_scene():
    from loomlight.workers import garment_scene as gs

    parts = gs.build_draped_panel(resolution=48, lights=LIGHTS, size_px=SIZE, samples=1)
    scene = bpy.context.scene
    scene.render.filter_size = 0.0  # every pixel is its centre sample, as the twin
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):  # Blender 5.x: multilayer EXR is a media type
        settings.media_type = 'MULTI_LAYER_IMAGE'
    settings.file_format = 'OPEN_EXR_MULTILAYER'
    scene.render.image_settings.color_depth = '32'
    return parts


def render_layers(path) -> dict:
    """Render to a multilayer EXR; pass name → (H, W, C) float array, row 0 at the bottom."""
    import OpenImageIO as oiio

    scene = bpy.context.scene
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    out = {}
    first = oiio.ImageBuf(str(path))
    for i in range(first.nsubimages):
        buf = oiio.ImageBuf(str(path), i, 0)
        name = buf.spec().channelnames[0].split(".")[-2]
        out[name] = buf.get_pixels(oiio.FLOAT)[::-1]
    return out


AOVS = ("uv", "nrm", "tan", "pos", "inc")


def probe_material(what: str):
    """AOVs of the garment's frame; the surface renders per light the direction (``"direction"``) or irradiance."""
    from loomlight.addon.nodes.graph import Graph
    from loomlight.addon.nodes.lights import light_accumulation, per_light_terms

    mat = bpy.data.materials.new(f"probe {what}")
    tree = mat.node_tree
    tree.nodes.clear()
    g = Graph(tree)
    geo = g.node("ShaderNodeNewGeometry")
    tan = g.node("ShaderNodeTangent", direction_type='UV_MAP')
    uv = g.node("ShaderNodeUVMap")
    sockets = dict(uv=uv.outputs[0], nrm=geo.outputs["Normal"], tan=tan.outputs["Tangent"],
                   pos=geo.outputs["Position"], inc=geo.outputs["Incoming"])
    layer = bpy.context.view_layer
    for name in AOVS:
        if name not in layer.aovs:
            aov = layer.aovs.add()
            aov.name, aov.type = name, 'COLOR'
        node = g.node("ShaderNodeOutputAOV", aov_name=name)
        g.feed(node.inputs["Color"], sockets[name])
    l, e = per_light_terms(g, geo.outputs["Normal"])
    value = e if what == "irradiance" else g.vadd(g.scale(l, 0.5), (0.5, 0.5, 0.5))
    out = g.node("ShaderNodeOutputMaterial")
    tree.links.new(light_accumulation(g, value), out.inputs["Surface"])
    return mat


def only(lights, keep):
    for ob in lights:
        ob.hide_render = ob is not keep


def garment_passes(parts, folder) -> dict:
    """The garment's per-pixel quantities, rendered: frame AOVs and per light (direction, irradiance)."""
    garment, lights = parts["garment"], parts["lights"]
    out = {}
    for what in ("direction", "irradiance"):
        garment.data.materials.clear()
        garment.data.materials.append(probe_material(what))
        for ob in lights:
            only(lights, ob)
            layers = render_layers(folder / f"probe-{what}-{ob.name}.exr")
            rgb = layers["Combined"][..., :3].astype(np.float64)
            out[(ob.name, what)] = 2.0 * rgb - 1.0 if what == "direction" else rgb
            out.update({k: layers[k].astype(np.float64) for k in AOVS})
    for ob in lights:
        ob.hide_render = False
    garment.data.materials.clear()
    return out


def tangent_frame(p):
    n = p["nrm"][..., :3] / np.linalg.norm(p["nrm"][..., :3], axis=-1, keepdims=True).clip(1e-12)
    t0 = p["tan"][..., :3]
    t = t0 - n * np.sum(n * t0, axis=-1, keepdims=True)
    t /= np.linalg.norm(t, axis=-1, keepdims=True).clip(1e-12)
    return t, np.cross(n, t), n


def to_tangent(d, frame):
    t, b, n = frame
    return np.stack([np.sum(d * t, -1), np.sum(d * b, -1), np.sum(d * n, -1)], -1)


def interior(p):
    """Garment pixels whose four neighbours are garment too (no silhouette pixels)."""
    m = p["uv"][..., 3] > 0.5
    inner = m.copy()
    inner[1:] &= m[:-1]
    inner[:-1] &= m[1:]
    inner[:, 1:] &= m[:, :-1]
    inner[:, :-1] &= m[:, 1:]
    return inner


def footprint(p, model, camera):
    from loomlight.precompute.shading import footprint_lod

    scene = bpy.context.scene
    cam = camera.data
    angle = cam.sensor_width / (cam.lens * max(scene.render.resolution_x, scene.render.resolution_y))
    dist = np.linalg.norm(p["pos"][..., :3] - np.array(camera.matrix_world.translation), axis=-1)
    inc = p["inc"][..., :3] / np.linalg.norm(p["inc"][..., :3], axis=-1, keepdims=True).clip(1e-12)
    n = tangent_frame(p)[2]
    return footprint_lod(model.resolution, dist, np.sum(inc * n, -1), TILING / 1.2, pixel_angle=angle)


def twin(p, model, lights, camera, *, key_light=None, interpolation="mipmap"):
    """The CPU twin at every pixel: per-light (the probes' lights) or the key light (no shadows)."""
    from loomlight.precompute.shading import local_light

    frame = tangent_frame(p)
    inc = p["inc"][..., :3]
    if key_light is None:
        terms = [(to_tangent(p[(ob.name, "direction")], frame), p[(ob.name, "irradiance")]) for ob in lights]
    else:
        m = key_light.matrix_world
        l, e = local_light(key_light.data.type, key_light.data.energy, key_light.data.color,
                           np.array(m.translation), np.array(m.col[2][:3]), p["pos"][..., :3])
        terms = [(to_tangent(l, frame), e)]
    uv = p["uv"][..., :2]
    ok = p["uv"][..., 3] > 0.5
    safe = lambda d: np.where(ok[..., None], d, (0.0, 0.0, 1.0))  # noqa: E731 - background pixels
    terms = [(safe(l), e) for l, e in terms]
    lin = model.shade_lights(uv, terms, safe(to_tangent(inc, frame)), tiling=TILING, strength=0.0,
                             ambient=(AMBIENT,) * 3, interpolation=interpolation,
                             lod=np.where(ok, footprint(p, model, camera), 0.0))
    return lin


def srgb(x):
    from loomlight.precompute.shading import to_srgb

    return to_srgb(x)


def border_pixels(p, tiling=TILING):
    """Pixels whose tile coordinate is within about half a pixel of a tile border (where a seam would be)."""
    t = np.mod(p["uv"][..., :2] * tiling, 1.0)
    return (np.minimum(t, 1.0 - t) < 0.06).any(axis=-1)


def report(label, render, ref, mask, border):
    diff = np.abs(srgb(render) - srgb(ref)).max(axis=-1)
    stats = dict(mean=diff[mask].mean() * 255, above3=(diff[mask] > 3 / 255).mean(),
                 border=diff[mask & border].mean() * 255, inner=diff[mask & ~border].mean() * 255)
    half = mask.shape[1] // 2
    lum = lambda x: srgb(x).mean(axis=-1)  # noqa: E731
    left, right = mask.copy(), mask.copy()
    left[:, half:] = False
    right[:, :half] = False
    stats["halves_render"] = lum(render)[left].mean() / lum(render)[right].mean()
    stats["halves_twin"] = lum(ref)[left].mean() / lum(ref)[right].mean()
    print(f"{label}: mean |EEVEE − twin| {stats['mean']:.2f}/255, {100 * stats['above3']:.1f}% above 3/255, "
          f"tile borders {stats['border']:.2f}/255 vs inside {stats['inner']:.2f}/255, left/right "
          f"{stats['halves_render']:.3f} (twin {stats['halves_twin']:.3f}), {int(mask.sum())} pixels")
    return diff, stats


def write_difference_image(path, render, ref, diff, mask):
    """EEVEE | twin | 10 × |difference| side by side (sRGB, 4× nearest), for docs/images."""
    from loomlight.precompute.core.images import write_image

    d = np.where(mask, np.clip(diff * 10.0, 0, 1), 0.0)[..., None].repeat(3, -1)
    row = np.concatenate([srgb(render), srgb(np.where(mask[..., None], ref, render)), d], axis=1)
    write_image(str(path), np.kron(row, np.ones((4, 4, 1))), dtype="uint8", channels=list("RGB"))


# -- the tests -----------------------------------------------------------------------------------------------


def btf_garment_material(btf_bundle, parts):
    from loomlight.addon.nodes import btf_cloth, materials
    from loomlight.precompute import bundle

    b = bundle.open(btf_bundle)
    mat = materials.build_btf_material(b, bpy.context.scene, tiling=TILING, uv_scale=(1.2, 1.2))
    parts["garment"].data.materials.append(mat)
    node = mat.node_tree.nodes[btf_cloth.group_name(b.name)]
    node.inputs["Strength"].default_value = 0.0
    return mat, node


def test_draped_garment_matches_the_twin_without_seams_and_cycles(btf_bundle, tmp_path):
    from loomlight.addon.data.bundle_images import btf_model
    from loomlight.precompute import bundle

    parts = garment_scene()
    scene = bpy.context.scene
    camera, lights = parts["camera"], parts["lights"]
    p = garment_passes(parts, tmp_path)
    model = btf_model(bundle.open(btf_bundle))
    mask, border = interior(p), border_pixels(p)
    assert mask.sum() > 0.3 * SIZE * SIZE and (mask & border).sum() > 100
    lod = footprint(p, model, camera)[mask]
    print(f"footprint level over the garment: {lod.min():.2f} … {lod.max():.2f}")
    assert lod.min() < 1.0 < lod.max(), "the levels blend across the garment"
    mat, node = btf_garment_material(btf_bundle, parts)
    # The drivers give the node what the twin assumes.
    bpy.context.view_layer.update()
    cam = camera.data
    assert node.inputs["Pixel Angle"].default_value == pytest.approx(cam.sensor_width / (cam.lens * SIZE), rel=1e-5)
    assert node.inputs["Pixel Size"].default_value == 0.0
    assert tuple(node.inputs["UV Scale"].default_value)[:2] == pytest.approx((1.2, 1.2))

    # Per-light mode: both lights with their shadows.
    render = render_layers(tmp_path / "btf-per-light.exr")["Combined"][..., :3]
    ref = twin(p, model, lights, camera)
    assert srgb(ref)[mask].mean() > 0.15, "the garment should be lit"
    diff, s = report(f"garment, per-light, {LIGHTS} lights", render, ref, mask, border)
    write_difference_image(tmp_path / "garment-diff.png", render, ref, diff, mask)
    if os.environ.get("LOOMLIGHT_DOC_IMAGES"):
        write_difference_image(DOC_IMAGE, render, ref, diff, mask)
    assert s["mean"] < 1.0 and s["above3"] < 0.03
    assert s["border"] < 1.5 * s["inner"] + 0.5, "tile borders no worse than the rest: no seams or streaks"
    assert s["halves_render"] == pytest.approx(s["halves_twin"], rel=0.03), "no bright/dark halves"

    # Key-light mode: the strongest light (the area light), no shadows in that mode.
    key = mat.loomlight.key_light
    assert key == "garment area"
    tree = mat.node_tree
    tree.links.new(node.outputs["Key Light"], tree.nodes["EEVEE Output"].inputs["Surface"])
    key_render = render_layers(tmp_path / "btf-key.exr")["Combined"][..., :3]
    key_ref = twin(p, model, lights, camera, key_light=scene.objects[key])
    _, k = report("garment, key light", key_render, key_ref, mask, border)
    assert k["mean"] < 1.0 and k["above3"] < 0.03
    assert k["border"] < 1.5 * k["inner"] + 0.5
    assert k["halves_render"] == pytest.approx(k["halves_twin"], rel=0.03)

    # Cycles renders the Key Light output: region means as EEVEE's key-light render (noise and AA aside).
    scene.render.engine = 'CYCLES'
    scene.cycles.device = 'CPU'
    scene.cycles.samples = 16
    scene.cycles.use_denoising = False
    scene.render.filter_size = 1.5
    cycles = render_layers(tmp_path / "btf-cycles.exr")["Combined"][..., :3]
    bc, be = region_means(cycles, mask), region_means(key_render, mask)
    block_diff = np.nanmax(np.abs(bc - be)) * 255
    print(f"Cycles vs EEVEE key light: largest 8×8 block mean difference {block_diff:.2f}/255")
    assert block_diff < 6.0

    # The old artefact is caught: level 0 (Filter Bias −100) read with hardware Linear — mip levels from the
    # fract and cell jumps, bilinear taps across cells: the sampling before issue 16 — against its own twin
    # (bilinear on level 0) fails the checks the new sampling passes (measured: 7–33/255 mean, two thirds of
    # the pixels above 3/255; how far off depends on the mip chain llvmpipe made).
    scene.render.engine = 'BLENDER_EEVEE'
    scene.render.filter_size = 0.0
    tree.links.new(node.outputs["Per-Light"], tree.nodes["EEVEE Output"].inputs["Surface"])
    node.inputs["Filter Bias"].default_value = -100.0
    for n in node.node_tree.nodes:
        if n.bl_idname == "ShaderNodeTexImage":
            n.interpolation = 'Linear'
    old = render_layers(tmp_path / "btf-linear.exr")["Combined"][..., :3]
    _, o = report("garment, hardware Linear on level 0 (the old sampling)", old,
                  twin(p, model, lights, camera, interpolation="linear"), mask, border)
    assert o["mean"] > 10.0 * s["mean"] and o["above3"] > 0.3, "the comparison sees the old artefact"


# -- the heightfield cloth on the same panel ----------------------------------------------------------------


#: Tiling of the heightfield cloth: a 16-texel tile spans about 8 pixels (minified: hardware mip levels would
#: show; the group reads level 0 as the twin does).
HF_TILING = TILING


@pytest.fixture(scope="module")
def heightfield_bundle(source_addon, tmp_path_factory):
    return _cloth.bake_tiny(tmp_path_factory.mktemp("garment_heightfield"))


def heightfield_twin(p, model, lights, *, key_light=None):
    """The heightfield twin (``HeightfieldCloth.shade``, bilinear) at every pixel: per light with its shadow
    (the probes' lights), or the key light (no shadows)."""
    from loomlight.precompute.shading import local_light

    frame = tangent_frame(p)
    ok = p["uv"][..., 3] > 0.5
    safe = lambda d: np.where(ok[..., None], d, (0.0, 0.0, 1.0))  # noqa: E731 - background pixels
    view = safe(to_tangent(p["inc"][..., :3], frame))
    if key_light is None:
        terms = [(p[(ob.name, "direction")], p[(ob.name, "irradiance")]) for ob in lights]
    else:
        m = key_light.matrix_world
        terms = [local_light(key_light.data.type, key_light.data.energy, key_light.data.color,
                             np.array(m.translation), np.array(m.col[2][:3]), p["pos"][..., :3])]
    total = model.shade(p["uv"][..., :2], view, view, (0.0,) * 3, tiling=HF_TILING, ambient=(AMBIENT,) * 3,
                        interpolation="linear")  # the ambient term alone
    for l, e in terms:
        total = total + model.shade(p["uv"][..., :2], safe(to_tangent(l, frame)), view, e, tiling=HF_TILING,
                                    interpolation="linear")
    return total


def sparkle(image, mask, step=0.08):
    """Share of ``mask`` pixels brighter (sRGB luminance) than their 3 × 3 neighbourhood median by > ``step``."""
    lum = srgb(image).mean(axis=-1)
    pad = np.pad(lum, 1, mode="edge")
    h, w = lum.shape
    med = np.median(np.stack([pad[i:i + h, j:j + w] for i in range(3) for j in range(3)]), axis=0)
    return float(((lum - med) > step)[mask].mean())


def region_means(image, mask, cell=8):
    """(SIZE/cell)² sRGB means of the cells with more than half their pixels in ``mask`` (NaN elsewhere)."""
    x = srgb(image).mean(axis=-1)
    return np.array([[x[i:i + cell, j:j + cell][mask[i:i + cell, j:j + cell]].mean()
                      if mask[i:i + cell, j:j + cell].sum() > cell * cell // 2 else np.nan
                      for j in range(0, SIZE, cell)] for i in range(0, SIZE, cell)])


def heightfield_checks(label, render, ref, mask, border):
    _, s = report(label, render, ref, mask, border)
    s["sparkle"], s["sparkle_twin"] = sparkle(render, mask), sparkle(ref, mask)
    s["regions"] = float(np.nanmax(np.abs(region_means(render, mask) - region_means(ref, mask)))) * 255
    print(f"{label}: sparkle {100 * s['sparkle']:.2f}% (twin {100 * s['sparkle_twin']:.2f}%), largest 8×8 region "
          f"difference {s['regions']:.2f}/255")
    return s


def test_draped_heightfield_cloth_has_no_sparkle_and_matches_the_twin(heightfield_bundle, tmp_path):
    """The heightfield cloth (per-light, both lights with shadows) on the draped panel against its twin.

    The white speckles of the EEVEE render (issue 16) came from hardware mip levels: on the tile borders, where
    ``fract(UV · Tiling)`` jumps, the coarsest; elsewhere a footprint average of the albedo, normals and lobes
    under each texel's own (Closest) shadow ellipse. The group now reads level 0 bilinearly from Closest taps at
    UV · Tiling (and the scatter atlas with Closest). The same group wired the old way (hardware Linear at
    the ``fract`` coordinate) must fail the checks the fix passes."""
    from loomlight.addon.nodes import heightfield_cloth, materials
    from loomlight.precompute import bundle
    from loomlight.precompute.shading import HeightfieldCloth

    parts = garment_scene()
    lights = parts["lights"]
    p = garment_passes(parts, tmp_path)
    b = bundle.open(heightfield_bundle)
    model = HeightfieldCloth.from_bundle(b)
    mask, border = interior(p), border_pixels(p, HF_TILING)
    assert (mask & border).sum() > 100
    mat = materials.build_heightfield_material(b, bpy.context.scene, tiling=HF_TILING, use_lod=False,
                                               uv_scale=(1.2, 1.2))
    parts["garment"].data.materials.append(mat)
    group = bpy.data.node_groups[heightfield_cloth.group_name(b.name)]
    maps = [n for n in group.nodes if n.bl_idname == "ShaderNodeTexImage" and not n.label.startswith("scatter")]
    assert len(maps) == 3 * 4 + 2, "normals, material, lobe: four Closest taps each; two ellipse maps"
    render = render_layers(tmp_path / "hf-per-light.exr")["Combined"][..., :3]
    ref = heightfield_twin(p, model, lights)
    assert srgb(ref)[mask].mean() > 0.15, "the garment should be lit"
    s = heightfield_checks(f"heightfield garment, per-light, {LIGHTS} lights", render, ref, mask, border)
    # Measured (llvmpipe, Tiling 6): mean 2.6/255, 16 % above 3/255, 8×8 regions ≤ 3.5/255, sparkle as the
    # twin's (11.8 % vs 11.5 %: at 1 sample the twin aliases as much), tile borders 5.6/255 vs 2.0/255 inside.
    assert s["mean"] < 4.0 and s["above3"] < 0.25 and s["regions"] < 6.0
    assert s["sparkle"] <= s["sparkle_twin"] + 0.01, "no pixels far brighter than their neighbours"
    assert s["border"] < 3.5 * s["inner"] + 0.5, "tile borders: no speckles"
    assert s["halves_render"] == pytest.approx(s["halves_twin"], rel=0.03)

    # Key-light mode (the area light, no shadows): the same checks against its twin.
    node = next(n for n in mat.node_tree.nodes if getattr(n, "node_tree", None) == group)
    out = mat.node_tree.nodes["EEVEE Output"]
    mat.node_tree.links.new(node.outputs["Key Light"], out.inputs["Surface"])
    key = render_layers(tmp_path / "hf-key.exr")["Combined"][..., :3]
    key_ref = heightfield_twin(p, model, lights, key_light=bpy.context.scene.objects[mat.loomlight.key_light])
    k = heightfield_checks("heightfield garment, key light", key, key_ref, mask, border)
    assert k["halves_render"] == pytest.approx(k["halves_twin"], rel=0.03)
    assert k["mean"] < 4.0 and k["above3"] < 0.25 and k["regions"] < 6.0
    assert k["sparkle"] <= k["sparkle_twin"] + 0.01 and k["border"] < 3.5 * k["inner"] + 0.5
    mat.node_tree.links.new(node.outputs["Per-Light"], out.inputs["Surface"])

    # The old wiring: the maps read at fract(UV · Tiling).
    fract = next(n for n in group.nodes if n.bl_idname == "ShaderNodeVectorMath" and n.operation == 'FRACTION')
    tile = fract.outputs[0].links[0].to_node.outputs[0]
    for n in maps:  # each bilinear's four taps read the same Linear value (weights sum to 1)
        group.links.new(tile, n.inputs["Vector"])
        if not n.label.startswith("ellipse"):
            n.interpolation = 'Linear'
    old = render_layers(tmp_path / "hf-old.exr")["Combined"][..., :3]
    o = heightfield_checks("heightfield garment, maps at fract(UV · Tiling) (before issue 16)", old, ref, mask, border)
    # Measured: mean 16.8/255, 71 % above 3/255, tile borders 29.5/255 (14.0/255 inside).
    assert o["mean"] > 4.0 * s["mean"] and o["above3"] > 0.5, "the checks see the old sampling"
    assert o["border"] > 3.0 * s["border"], "the checks see the old speckles on the tile borders"


# -- the knit volume on the same panel ----------------------------------------------------------------------


#: Knit volume on the panel: Tiling 3 (a 16-voxel tile over about 20 pixels: level 0 everywhere, so the level
#: dither plays no part), 8 layers marched on one surface 0.05 m thick (the layers shift by up to about two
#: voxels across the folds), Density 3 (nearly opaque: what the holes show behind is not compared).
KV_TILING, KV_LAYERS, KV_THICKNESS, KV_DENSITY = 3.0, 8, 0.05, 3.0


@pytest.fixture(scope="module")
def knit_bundle(source_addon, tmp_path_factory):
    from tests.precompute import knit_volumes as kv

    return kv.write_bundle(kv.stitch_like(shape=(4, 16, 16)), tmp_path_factory.mktemp("garment_knit") / "knit.loom")


def knit_twin(p, b, lights, camera, *, key_light=None):
    """The marched knit volume at every pixel (``precompute.volume.shade`` per layer, front to back)."""
    from loomlight.precompute.shading import local_light
    from loomlight.precompute.volume.shade import MIN_VIEW_COS, KnitMaterials, level_fields, shade

    vol, mats = b.volume, KnitMaterials.from_bundle(b)
    fields = level_fields(vol, mats)
    frame = tangent_frame(p)
    ok = p["uv"][..., 3] > 0.5
    safe = lambda d: np.where(ok[..., None], d, (0.0, 0.0, 1.0))  # noqa: E731 - background pixels
    view = safe(to_tangent(p["inc"][..., :3] / np.linalg.norm(p["inc"][..., :3], axis=-1, keepdims=True).clip(1e-12),
                           frame)).reshape(-1, 3)
    if key_light is None:
        terms = [(p[(ob.name, "direction")], p[(ob.name, "irradiance")]) for ob in lights]
    else:
        m = key_light.matrix_world
        terms = [local_light(key_light.data.type, key_light.data.energy, key_light.data.color,
                             np.array(m.translation), np.array(m.col[2][:3]), p["pos"][..., :3])]
    terms = [(safe(to_tangent(l, frame)).reshape(-1, 3), np.broadcast_to(e, p["uv"].shape[:2] + (3,)).reshape(-1, 3))
             for l, e in terms]
    cam = camera.data
    angle = cam.sensor_width / (cam.lens * SIZE)
    dist = np.linalg.norm(p["pos"][..., :3] - np.array(camera.matrix_world.translation), axis=-1).reshape(-1)
    voxel = 1.2 / KV_TILING / vol.shape[2]
    uv = p["uv"][..., :2].reshape(-1, 2)
    cos_v = np.maximum(view[:, 2], MIN_VIEW_COS)
    spacing = KV_DENSITY / (KV_LAYERS * np.maximum(np.abs(view[:, 2]), MIN_VIEW_COS))
    colour, clear = np.zeros((len(uv), 3)), np.ones(len(uv))
    for j in range(KV_LAYERS):  # front (toward the viewer) first
        rise = 0.5 - (j + 0.5) / KV_LAYERS
        at = uv + rise * KV_THICKNESS * view[:, :2] / cos_v[:, None] / 1.2
        xy = vol.bounds[0, :2] + at * KV_TILING * vol.size[:2]
        pts = np.column_stack([xy, np.full(len(uv), vol.bounds[0, 2] + (0.5 + rise) * vol.size[2])])
        common = dict(materials=mats, fields=fields, spacing=spacing, footprint=dist * angle / voxel,
                      interpolation="closest")
        amb = shade(vol, pts, terms[0][0], view, irradiance=0.0, ambient=AMBIENT, **common)
        step = amb.radiance + sum(shade(vol, pts, l, view, irradiance=e, **common).radiance for l, e in terms)
        colour += (clear * amb.opacity)[:, None] * step
        clear *= 1.0 - amb.opacity
    return (colour + clear[:, None] * AMBIENT).reshape(p["uv"].shape[:2] + (3,)), dist * angle / voxel


def test_draped_knit_volume_marches_its_layers_without_seams(knit_bundle, tmp_path):
    """The marched knit volume (per-light and key light) on the draped panel against its twin per pixel.

    The layers are read at tile coordinates shifted along each pixel's view ray and wrapped (``fract``) in
    every layer: a seam at the tile borders, or layers read without their shift, would show here."""
    from loomlight.addon.nodes import knit_shells, knit_volume
    from loomlight.precompute import bundle

    parts = garment_scene()
    garment, lights, camera = parts["garment"], parts["lights"], parts["camera"]
    knit_shells.ensure_modifier(garment, layers=1, thickness=KV_THICKNESS)  # the probes see the drawn surface
    p = garment_passes(parts, tmp_path)
    b = bundle.open(knit_bundle)
    mask, border = interior(p), border_pixels(p, KV_TILING)
    mat = knit_volume.build_volume_material(b, bpy.context.scene, tiling=KV_TILING, uv_scale=(1.2, 1.2),
                                            steps=KV_LAYERS)
    garment.data.materials.append(mat)
    node = mat.node_tree.nodes[knit_volume.GROUP_NODE]
    node.inputs["Strength"].default_value = KV_DENSITY
    node.inputs["Shadow Casting"].default_value = 0.0  # the garment's shadow on itself is not the twin's
    bpy.context.view_layer.update()
    render = render_layers(tmp_path / "knit-per-light.exr")["Combined"][..., :3]
    ref, fp = knit_twin(p, b, lights, camera)
    assert fp.reshape(mask.shape)[mask].max() < 1.0, "level 0 everywhere"
    assert srgb(ref)[mask].mean() > 0.1 and srgb(ref)[mask].std() > 0.03, "lit, with the knit's structure"
    _, s = report(f"knit volume garment, per-light, {LIGHTS} lights", render, ref, mask, border)
    # Measured: mean 0.13/255 (per-light), 0.19/255 (key light); 0.5–0.7 % of the pixels above 3/255, most
    # on tile borders, where a Closest read at a texel edge can fall either way (the AOV's UV against the GPU's).
    assert s["mean"] < 1.5 and s["above3"] < 0.05
    assert s["border"] < 1.5 * s["inner"] + 1.0, "tile borders no worse than the rest: no seams"
    assert s["halves_render"] == pytest.approx(s["halves_twin"], rel=0.03)

    tree = mat.node_tree
    tree.links.new(node.outputs["Key Light"], tree.nodes["EEVEE Output"].inputs["Surface"])
    key = render_layers(tmp_path / "knit-key.exr")["Combined"][..., :3]
    key_ref, _ = knit_twin(p, b, lights, camera, key_light=bpy.context.scene.objects[mat.loomlight.key_light])
    _, k = report("knit volume garment, key light", key, key_ref, mask, border)
    assert k["mean"] < 1.5 and k["above3"] < 0.05 and k["border"] < 1.5 * k["inner"] + 1.0
    scene = bpy.context.scene  # Cycles renders the Key Light output: region means as EEVEE's key light
    scene.render.engine, scene.cycles.device, scene.cycles.samples = 'CYCLES', 'CPU', 16
    scene.cycles.use_denoising = False
    scene.render.filter_size = 1.5
    cycles = render_layers(tmp_path / "knit-cycles.exr")["Combined"][..., :3]
    block = float(np.nanmax(np.abs(region_means(cycles, mask) - region_means(key, mask)))) * 255
    print(f"knit volume garment: Cycles vs EEVEE key light, largest 8×8 block mean difference {block:.2f}/255")
    assert block < 6.0
    scene.render.engine, scene.render.filter_size = 'BLENDER_EEVEE', 0.0

    # Reading each layer where the ray crosses it matters: the same group with the shift cut off (the steps'
    # Parallax unlinked) is measurably off the twin.
    group = node.node_tree
    for n in group.nodes:
        if n.bl_idname == "ShaderNodeGroup" and n.node_tree is not None and \
                n.node_tree.name.startswith(knit_volume.STEP_PREFIX):
            for link in list(n.inputs["Parallax"].links):
                group.links.remove(link)
    tree.links.new(node.outputs["Per-Light"], tree.nodes["EEVEE Output"].inputs["Surface"])
    unshifted = render_layers(tmp_path / "knit-unshifted.exr")["Combined"][..., :3]
    _, o = report("knit volume garment, layers without their shift", unshifted, ref, mask, border)
    assert o["mean"] > 2.0 * s["mean"] + 0.5

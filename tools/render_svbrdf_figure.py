"""The picture of docs/garment-guide.md §9 (thesis Fig. 8.7): a receding plane of SVBRDF cloth, level 0 only on
the left, the fitted levels chosen per pixel on the right.

Run with the development venv:
``.venv/bin/python tools/render_svbrdf_figure.py FIT.loom docs/images/svbrdf-mipmap.png`` (FIT.loom: a bundle
with an ``svbrdf`` product, e.g. ``python -m precompute svbrdf COTTON.loom --out FIT.loom``). EEVEE, one sample
per pixel (so only the material's own filtering is compared; the material Blended so the holes need no
more), the Standard view transform.
"""

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from workers.extension import load_extension  # noqa: E402

import bpy  # noqa: E402

WIDTH, HEIGHT = 240, 120


def scene(bundle_path):
    """A 6 × 40 plane (Tiling 24 × 160) seen at a grazing angle, a sun, a grey-blue world; the material's group."""
    load_extension()
    from loomlight.addon.nodes import materials, svbrdf_cloth
    from loomlight.precompute import bundle

    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    sc.render.engine = 'BLENDER_EEVEE'
    sc.render.resolution_x, sc.render.resolution_y = WIDTH, HEIGHT
    sc.render.resolution_percentage = 100
    sc.eevee.taa_render_samples = 1
    sc.view_settings.view_transform = 'Standard'
    world = bpy.data.worlds.new("world")
    world.node_tree.nodes["Background"].inputs[0].default_value = (0.05, 0.07, 0.1, 1.0)
    sc.world = world
    bpy.ops.mesh.primitive_plane_add(size=1.0)
    plane = bpy.context.object
    plane.scale = (6.0, 40.0, 1.0)
    plane.location = (0.0, 19.0, 0.0)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    sc.collection.objects.link(cam)
    cam.location = (0.0, -1.5, 0.9)
    cam.rotation_euler = (math.radians(78.0), 0.0, 0.0)
    cam.data.lens = 35.0
    sc.camera = cam
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", 'SUN'))
    sc.collection.objects.link(sun)
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(50.0), 0.0, math.radians(150.0))
    bpy.context.view_layer.update()
    b = bundle.open(bundle_path)
    mat = materials.build_svbrdf_material(b, sc, tiling=(24.0, 160.0), uv_scale=(6.0, 40.0))
    mat.surface_render_method = 'BLENDED'  # holes composited exactly in one sample (Dithered needs many)
    plane.data.materials.append(mat)
    return mat.node_tree.nodes[svbrdf_cloth.group_name(b.name)]


def render(path):
    import OpenImageIO as oiio

    bpy.context.scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    return oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)[:, :, :3]


def main(bundle_path, out):
    import OpenImageIO as oiio

    group = scene(bundle_path)
    tmp = Path(tempfile.mkdtemp())
    halves = []
    for bias in (-8.0, 0.0):
        group.inputs["Filter Bias"].default_value = bias
        t0 = time.perf_counter()
        halves.append(render(tmp / f"bias{bias}.png"))
        print(f"Filter Bias {bias}: {time.perf_counter() - t0:.1f} s")
    image = np.concatenate([halves[0][:, : WIDTH // 2], halves[1][:, WIDTH // 2:]], axis=1)
    image[:, WIDTH // 2 - 1: WIDTH // 2 + 1] = 1.0  # a white seam between the halves
    spec = oiio.ImageSpec(WIDTH, HEIGHT, 3, oiio.UINT8)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(0, WIDTH, 0, HEIGHT), np.ascontiguousarray(image, dtype=np.float32))
    buf.write(str(out))
    print(f"wrote {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))

"""Render a cushion with a baked Loomlight bundle's heightfield-cloth material → a PNG.

Run with the venv's Python (PyPI ``bpy``, background mode, EEVEE, software GL)::

    .venv/bin/python tools/render_preview.py out/plain-weave.loom out/preview.png

Options: ``--size`` (pixels, default 256), ``--samples`` (EEVEE samples,
default 8), ``--tiling`` (tile repeats across the UVs, default 24). The
add-on is registered from this source tree (as the package ``loomlight``)
and its material builder is used exactly as the ``loomlight.apply_material``
operator uses it. A 256² render takes about 10-20 s here.
"""

import argparse
import importlib.util
import math
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _import_addon():
    # Keep Blender's user folders out of the way (no config is read or written).
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="loomlight-preview-"))
    import bpy  # noqa: F401  (after BLENDER_USER_RESOURCES)

    spec = importlib.util.spec_from_file_location("loomlight", REPO / "__init__.py",
                                                  submodule_search_locations=[str(REPO)])
    module = importlib.util.module_from_spec(spec)
    sys.modules["loomlight"] = module
    spec.loader.exec_module(module)
    module.register()
    return module


def cushion(bpy):
    """A cube squashed into a cushion, subdivided and smooth, with a UV map (each face 0..1)."""
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    obj = bpy.context.object
    obj.name = "Cushion"
    obj.scale = (1.0, 1.0, 0.45)
    bpy.ops.object.transform_apply(scale=True)
    mod = obj.modifiers.new("Subdivision", 'SUBSURF')
    mod.levels = mod.render_levels = 3
    bpy.ops.object.shade_smooth()
    obj.rotation_euler = (0.0, 0.0, math.radians(25.0))
    return obj


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle")
    ap.add_argument("out")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--tiling", type=float, default=24.0)
    args = ap.parse_args(argv)

    _import_addon()
    import bpy
    from loomlight.addon.nodes import materials
    from loomlight.precompute import bundle
    from loomlight.precompute.core.errors import LoomlightError
    from loomlight.workers import cycles_scene

    t0 = time.perf_counter()
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = 'BLENDER_EEVEE'
    scene.render.resolution_x = scene.render.resolution_y = args.size
    scene.render.resolution_percentage = 100
    scene.eevee.taa_render_samples = args.samples
    cycles_scene.standard_view(scene)
    scene.render.image_settings.file_format = 'PNG'
    cycles_scene.world(scene, "Studio", color=(0.05, 0.055, 0.065), strength=1.0)

    obj = cushion(bpy)
    bpy.ops.mesh.primitive_plane_add(size=12.0, location=(0.0, 0.0, -0.4))
    floor = bpy.context.object
    floor_mat = bpy.data.materials.new("Floor")
    floor_mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.35, 0.33, 0.3, 1.0)
    floor.data.materials.append(floor_mat)

    sun = cycles_scene.sun(scene, "Key", energy=3.5, angle=math.radians(3.0))
    sun.rotation_euler = (math.radians(50.0), 0.0, math.radians(35.0))
    fill = cycles_scene.sun(scene, "Fill", energy=0.8, angle=math.radians(0.526))  # Blender's default angle
    fill.data.color = (0.7, 0.8, 1.0)
    fill.rotation_euler = (math.radians(65.0), 0.0, math.radians(-140.0))

    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (2.35, -2.35, 1.75)
    cam.rotation_euler = (math.radians(60.0), 0.0, math.radians(45.0))
    cam.data.lens = 45.0
    scene.camera = cam

    scene.loomlight.key_light = sun
    scene.loomlight.tiling = args.tiling
    try:
        mat = materials.build_heightfield_material(bundle.open(args.bundle), scene)
    except LoomlightError as ex:
        print(f"error: {ex}", file=sys.stderr)
        return 2
    obj.data.materials.append(mat)
    scene.render.filepath = str(Path(args.out).absolute())
    Path(args.out).absolute().parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.render.render(write_still=True)
    print(f"wrote {args.out} ({args.size}x{args.size}, {mat.loomlight.light_mode.lower()} mode) "
          f"in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

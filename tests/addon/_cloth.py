"""Helpers of the cloth-material tests: a tiny preset, a scene with a plane, a camera and a sun."""

import math
import subprocess
import sys
import time
from pathlib import Path

import bpy
import numpy as np

REPO = Path(__file__).resolve().parents[2]

TINY_PRESET = """\
schema = 1
name = "tiny-weave"

[heightfield]
generator = "weave"
resolution = [16, 16]
extent = [1.0, 1.0]
periodic = true

[heightfield.weave]
pattern = [[1, 0], [0, 1]]
yarn_width = 0.8
yarn_height = 0.25
crimp = 0.5

[[materials]]
name = "warp"
albedo = [0.80, 0.74, 0.62]
specular = 0.05
exponent = 20.0
lobe = "phong"

[[materials]]
name = "weft"
albedo = [0.10, 0.16, 0.42]
specular = 0.05
exponent = 20.0
lobe = "blinn-phong"

[bake]
directions = 48
bounces = 2
brdf_lights = 8
brdf_views = 8
"""


def write_tiny_preset(folder: Path) -> Path:
    p = Path(folder) / "tiny-weave.toml"
    p.write_text(TINY_PRESET, encoding="utf-8")
    return p


def bake_tiny(folder: Path) -> Path:
    """Bake the tiny preset with the backend (no Blender) → bundle path."""
    from loomlight.precompute import bake as pipeline

    return pipeline.bake_preset(write_tiny_preset(folder), Path(folder) / "tiny-weave.loom")


def bake_tiny_btf(folder: Path) -> Path:
    """A tiny BTF bundle (8 × 8 directions, 16² images) of the plain-weave-cotton mesh tile → bundle path."""
    mesh, out = Path(folder) / "tile.ply", Path(folder) / "tiny-btf.loom"
    run = dict(cwd=REPO, check=True, capture_output=True, text=True, timeout=300)
    subprocess.run([sys.executable, "-m", "precompute", "model", str(REPO / "presets/plain-weave-cotton.toml"),
                    "--out", str(mesh)], **run)
    subprocess.run([sys.executable, "-m", "precompute", "btf", "--mesh", str(mesh), "--views", "8", "--lights", "8",
                    "--res", "16", "--bounces", "1", "--directions", "32", "--albedo", "0.8", "0.7", "0.5",
                    "--ks", "0.05", "--out", str(out), "--quiet"], **run)
    return out


def plane_scene(size: int = 32, sun_rotation=(55.0, 0.0, 40.0), strength: float = 2.5, engine='BLENDER_EEVEE'):
    """A 2×2 plane (UVs 0..1) filling an orthographic camera looking down, a sun, a black world.

    Cycles renders with one sample on the CPU.
    """
    scene = bpy.context.scene
    scene.render.engine = engine
    if engine == 'CYCLES':
        scene.cycles.samples = 1
        scene.cycles.device = 'CPU'
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.dither_intensity = 0.0
    scene.render.image_settings.file_format = 'PNG'
    scene.view_settings.view_transform = 'Standard'
    scene.view_settings.look = 'None'
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.eevee.taa_render_samples = 1
    world = bpy.data.worlds.new("black")
    world.node_tree.nodes["Background"].inputs[0].default_value = (0.0, 0.0, 0.0, 1.0)
    scene.world = world
    bpy.ops.mesh.primitive_plane_add(size=2)
    plane = bpy.context.object
    sun = camera_and_sun(2.0, strength, sun_rotation)
    sun.data.angle = 0.0
    bpy.context.view_layer.update()
    return plane, sun


def camera_and_sun(ortho_scale: float, strength: float, sun_rotation):
    """The scene's camera, orthographic, 5 above the origin looking down; and a sun, which is returned.

    ``sun_rotation`` is the sun's Euler rotation in degrees.
    """
    scene = bpy.context.scene
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = ortho_scale
    cam.location = (0.0, 0.0, 5.0)
    scene.camera = cam
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", 'SUN'))
    scene.collection.objects.link(sun)
    sun.data.energy = strength
    sun.rotation_euler = tuple(math.radians(a) for a in sun_rotation)
    return sun


def render_png(path: Path):
    """Render the scene to ``path`` and return the pixels, (H,W,3) float, row 0 at the bottom."""
    import OpenImageIO as oiio

    scene = bpy.context.scene
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    buf = oiio.ImageBuf(str(path))
    return buf.get_pixels(oiio.FLOAT)[::-1, :, :3]


def render_against(path: Path, ref, label: str):
    """Render the scene to ``path`` and print how far it is from ``ref``, the CPU model's sRGB image.

    Returns
    -------
    (render, diff)
        The render (H,W,3) float, row 0 at the bottom, and ``|render - ref|``.
    """
    t0 = time.perf_counter()
    gpu = render_png(path)
    seconds = time.perf_counter() - t0
    diff = np.abs(gpu - ref)
    print(f"{label}: max |GPU - CPU| = {diff.max() * 255:.2f}/255, mean {diff.mean() * 255:.3f}/255, "
          f"render {seconds:.1f} s")
    return gpu, diff

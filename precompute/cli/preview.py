"""A quick Cycles picture of a tile: a 3 × 3 patch seen from 45°.

This is the only backend module that uses Blender, and only inside
:func:`render`: ``bpy`` is imported there, so ``precompute`` still imports
and runs without it (``python -m precompute preview`` reports a one-line
error where ``bpy`` is missing). The scene is built in a new, separate
``bpy.data`` scene and removed again afterwards, so calling it inside a
running Blender leaves the open file as it was.

The picture is a look at the geometry and the preset colours, not a bake:
materials are Principled BSDFs with the preset albedo as base colour, a
roughness from the Phong exponent and a specular level from ``specular``;
one sun and a uniform sky light it; Cycles on the CPU, few samples, no
denoising, view transform Standard.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..core.errors import InputError
from ..geometry.tile import MeshTile

__all__ = ["render", "principled_values", "TILES"]

#: The patch is TILES × TILES copies of the tile.
TILES = 3
_PREFIX = "loomlight-preview"


def _bpy():
    try:
        import bpy
    except ImportError as exc:
        raise InputError(f"preview needs Blender's Python module bpy (pip install bpy, or run inside "
                         f"Blender): {exc}") from None
    return bpy


def principled_values(material) -> dict:
    """Principled BSDF inputs approximating a preset material (albedo, ks, Phong exponent n).

    Returns
    -------
    dict
        ``base_color`` (linear RGB), ``roughness`` = ``sqrt(2 / (n + 2))``
        clamped to [0.05, 1] (Beckmann's match of a Phong lobe), and
        ``specular_level`` = ``min(1, 4 ks)`` (0.5 is Blender's default 4 %
        reflectance at normal incidence).
    """
    n = float(material.exponent)
    return {
        "base_color": tuple(float(c) for c in material.albedo),
        "roughness": float(min(1.0, max(0.05, math.sqrt(2.0 / (n + 2.0))))),
        "specular_level": float(min(1.0, 4.0 * float(material.specular))),
    }


def render(mesh: MeshTile, materials: Sequence, out, *, size: int = 256, samples: int = 16,
           seed: int = 0, threads: Optional[int] = None) -> Path:
    """Render a 3 × 3 patch of ``mesh`` with Cycles and write a PNG.

    Parameters
    ----------
    mesh : MeshTile
        One tile; its copies are shifted by the period (a non-periodic mesh
        is shown once).
    materials : sequence of MaterialSpec
        Material id k of the faces is ``materials[k]`` (ids beyond the list
        are grey).
    out : str or os.PathLike
        The PNG to write (atomically: a temporary sibling renamed at the end).
    size : int
        Width and height in pixels, 16..2048.
    samples : int
        Cycles samples per pixel, 1..4096.
    seed : int
        Cycles sampling seed.
    threads : int, optional
        Render threads (default: Blender's automatic choice).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    InputError
        ``bpy`` is missing, bad sizes, or the PNG cannot be written.
    """
    from ..tilefiles import Staging

    if not (isinstance(size, int) and 16 <= size <= 2048):
        raise InputError(f"--size must be an integer in 16..2048, got {size!r}")
    if not (isinstance(samples, int) and 1 <= samples <= 4096):
        raise InputError(f"--samples must be an integer in 1..4096, got {samples!r}")
    if mesh.n_faces == 0:
        raise InputError(f"mesh {mesh.name!r} has no faces to preview")
    out = Path(out).absolute()
    if not out.parent.is_dir():  # Blender would create the folder
        raise InputError(f"cannot write {out}: no such folder {out.parent}")
    bpy = _bpy()
    created: list = []
    scene = bpy.data.scenes.new(_PREFIX)
    try:
        _build_scene(bpy, scene, mesh, materials, created)
        _settings(scene, size, samples, seed, threads)
        with Staging() as stage:
            tmp = stage.temp(out)
            bpy.ops.render.render(write_still=False, scene=scene.name)
            result = bpy.data.images.get("Render Result")
            if result is None:
                raise InputError("Cycles produced no render result")
            result.save_render(str(tmp), scene=scene)
            if not tmp.is_file():
                raise InputError(f"cannot write {out}")
    finally:
        _cleanup(bpy, scene, created)
    return out


def _build_scene(bpy, scene, mesh: MeshTile, materials, created: list) -> None:
    data = bpy.data.meshes.new(_PREFIX)
    created.append(data)
    data.from_pydata(mesh.vertices.tolist(), [], mesh.faces.tolist())
    n_ids = mesh.material_count
    for k in range(max(n_ids, 1)):
        mat = bpy.data.materials.new(f"{_PREFIX}-{k}")
        created.append(mat)
        _principled(mat, materials[k] if k < len(materials) else None)
        data.materials.append(mat)
    data.polygons.foreach_set("material_index", mesh.face_material.astype(np.int32))
    data.shade_smooth()
    data.update()

    px, py = (float(mesh.period[0]), float(mesh.period[1])) if mesh.period is not None else (None, None)
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    if px is None:
        px, py = float(hi[0] - lo[0]) or 1.0, float(hi[1] - lo[1]) or 1.0
        offsets = [(0, 0)]
        centre = (lo + hi) / 2
    else:
        offsets = [(i, j) for j in range(-1, TILES - 1) for i in range(-1, TILES - 1)]
        centre = np.array([lo[0] + (hi[0] - lo[0]) / 2, lo[1] + (hi[1] - lo[1]) / 2, (lo[2] + hi[2]) / 2])
        # one period around the middle tile's centre
        centre[0], centre[1] = px / 2, py / 2
    for i, j in offsets:
        obj = bpy.data.objects.new(f"{_PREFIX}-{i}-{j}", data)
        created.append(obj)
        obj.location = (i * px, j * py, 0.0)
        scene.collection.objects.link(obj)

    # Camera: orthographic, 45° down, looking along +y; the square frame shows
    # cloth only (the patch's edges stay outside).
    cam_data = bpy.data.cameras.new(_PREFIX)
    created.append(cam_data)
    cam_data.type = "ORTHO"
    tilt = math.radians(45.0)
    reach = (3.0 if mesh.period is not None else 1.05)
    cam_data.ortho_scale = float(min(0.8 * reach * px, 0.8 * reach * py * math.cos(tilt))
                                 if mesh.period is not None else 1.2 * max(px, py))
    height = float(hi[2] - lo[2])
    dist = 4.0 * max(px, py, height, 1e-3)
    cam_data.clip_start = dist * 1e-3
    cam_data.clip_end = dist * 10.0
    cam = bpy.data.objects.new(_PREFIX + "-camera", cam_data)
    created.append(cam)
    cz = float(centre[2])
    cam.location = (float(centre[0]), float(centre[1]) - dist * math.sin(tilt), cz + dist * math.cos(tilt))
    cam.rotation_euler = (tilt, 0.0, 0.0)
    scene.collection.objects.link(cam)
    scene.camera = cam

    sun_data = bpy.data.lights.new(_PREFIX + "-sun", "SUN")
    created.append(sun_data)
    sun_data.energy = 2.0
    sun_data.angle = math.radians(3.0)
    sun = bpy.data.objects.new(_PREFIX + "-sun", sun_data)
    created.append(sun)
    sun.rotation_euler = (math.radians(40.0), math.radians(0.0), math.radians(-35.0))
    scene.collection.objects.link(sun)

    world = bpy.data.worlds.new(_PREFIX)
    created.append(world)
    if world.node_tree is None:  # Blender < 5 (5.x always has the tree; use_nodes is deprecated there)
        world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    if bg is None:
        bg = world.node_tree.nodes.new("ShaderNodeBackground")
        out = world.node_tree.nodes.new("ShaderNodeOutputWorld")
        world.node_tree.links.new(bg.outputs[0], out.inputs[0])
    bg.inputs["Color"].default_value = (0.55, 0.65, 0.85, 1.0)
    bg.inputs["Strength"].default_value = 0.35
    scene.world = world


def _principled(mat, spec) -> None:
    if mat.node_tree is None:  # Blender < 5
        mat.use_nodes = True
    nodes = mat.node_tree.nodes
    bsdf = nodes.get("Principled BSDF")
    if bsdf is None:
        nodes.clear()
        bsdf = nodes.new("ShaderNodeBsdfPrincipled")
        out = nodes.new("ShaderNodeOutputMaterial")
        mat.node_tree.links.new(bsdf.outputs[0], out.inputs[0])
    if spec is None:
        values = {"base_color": (0.5, 0.5, 0.5), "roughness": 0.5, "specular_level": 0.2}
    else:
        values = principled_values(spec)
    bsdf.inputs["Base Color"].default_value = (*values["base_color"], 1.0)
    bsdf.inputs["Roughness"].default_value = values["roughness"]
    bsdf.inputs["Specular IOR Level"].default_value = values["specular_level"]
    mat.diffuse_color = (*values["base_color"], 1.0)


def _settings(scene, size: int, samples: int, seed: int, threads: Optional[int]) -> None:
    r = scene.render
    r.engine = "CYCLES"
    r.resolution_x = r.resolution_y = size
    r.resolution_percentage = 100
    r.film_transparent = False
    if threads:
        r.threads_mode = "FIXED"
        r.threads = int(threads)
    r.image_settings.file_format = "PNG"
    r.image_settings.color_mode = "RGB"
    r.image_settings.color_depth = "8"
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    c = scene.cycles
    c.device = "CPU"
    c.samples = samples
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.seed = int(seed)
    c.max_bounces = 4
    c.diffuse_bounces = 2
    c.glossy_bounces = 2
    c.transmission_bounces = 0
    c.transparent_max_bounces = 0
    c.volume_bounces = 0
    c.caustics_reflective = False
    c.caustics_refractive = False
    if hasattr(c, "use_auto_tile"):
        c.use_auto_tile = False


def _cleanup(bpy, scene, created: list) -> None:
    """Remove the preview scene and every datablock made for it."""
    collections = {
        "Object": bpy.data.objects, "Mesh": bpy.data.meshes, "Material": bpy.data.materials,
        "Camera": bpy.data.cameras, "SunLight": bpy.data.lights, "World": bpy.data.worlds,
    }
    if scene.name in bpy.data.scenes:
        bpy.data.scenes.remove(scene)
    for block in reversed(created):
        try:
            kind = type(block).__name__
            coll = collections.get(kind, bpy.data.lights if "Light" in kind else None)
            if coll is not None and block.name in coll:
                coll.remove(block)
        except ReferenceError:
            pass

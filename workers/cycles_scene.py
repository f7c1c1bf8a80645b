"""The Cycles scene pieces every worker shares.

One place for what the preview and the benchmark renders both build: a mesh
of one tile with its materials, copies of it shifted by the period, an
orthographic camera, a sun, a plain world, and the render settings (CPU, a
fixed sample count, no adaptive sampling, no denoising, no caustics, view
transform Standard so pixel values are the linear result). Each worker
starts from an empty file in its own process, so nothing is cleaned up.
"""

from __future__ import annotations

from typing import Iterable, Optional, Sequence

import bpy
import numpy as np

__all__ = ["surface_material", "tile_mesh", "link_copies", "ortho_camera", "sun", "world",
           "cycles_settings", "standard_view"]


def surface_material(name: str, shader: str, inputs: dict, viewport_color=None):
    """A material whose surface is one BSDF node.

    Parameters
    ----------
    name : str
        Material name.
    shader : str
        BSDF node type, e.g. ``"ShaderNodeBsdfPrincipled"``, ``"ShaderNodeBsdfDiffuse"``.
    inputs : dict
        Input socket name → default value (RGBA tuples for colours).
    viewport_color : tuple of 3 float, optional
        Solid-view colour of the material.

    Returns
    -------
    bpy.types.Material
    """
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:  # Blender < 5 (5.x always has the tree; use_nodes is deprecated there)
        mat.use_nodes = True
    tree = mat.node_tree
    tree.nodes.clear()
    bsdf = tree.nodes.new(shader)
    for key, value in inputs.items():
        bsdf.inputs[key].default_value = value
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
    if viewport_color is not None:
        mat.diffuse_color = (*viewport_color, 1.0)
    return mat


def tile_mesh(name: str, vertices: np.ndarray, faces: np.ndarray, face_material: np.ndarray,
              materials: Sequence, normals: Optional[np.ndarray] = None):
    """A smooth-shaded mesh datablock of one tile.

    Parameters
    ----------
    name : str
        Mesh name.
    vertices : (V, 3) float64 array
    faces : (F, 3) int array
        Triangles as vertex indices.
    face_material : (F,) int array
        Index into ``materials`` per face.
    materials : sequence of bpy.types.Material
        Material slots, in order.
    normals : (V, 3) float array, optional
        Custom vertex normals (default: Blender's smooth normals).

    Returns
    -------
    bpy.types.Mesh
    """
    me = bpy.data.meshes.new(name)
    me.from_pydata(np.asarray(vertices, float).tolist(), [], np.asarray(faces).tolist())
    for mat in materials:
        me.materials.append(mat)
    me.polygons.foreach_set("material_index", np.asarray(face_material, np.int32))
    me.shade_smooth()
    if normals is not None:
        me.normals_split_custom_set_from_vertices([tuple(map(float, n)) for n in normals])
    me.update()
    return me


def link_copies(scene, mesh, offsets: Iterable[tuple[float, float]], *, exact_shadows: bool = False) -> list:
    """Objects of ``mesh`` at the given (x, y) offsets, linked into ``scene``.

    Parameters
    ----------
    scene : bpy.types.Scene
    mesh : bpy.types.Mesh
    offsets : iterable of (float, float)
        Locations in scene units (multiples of the period for tile copies).
    exact_shadows : bool
        Zero the shadow terminator offsets, so shadow rays leave the true
        surface as the backend's do.

    Returns
    -------
    list of bpy.types.Object
    """
    objects = []
    for dx, dy in offsets:
        ob = bpy.data.objects.new(f"{mesh.name}-{len(objects)}", mesh)
        ob.location = (float(dx), float(dy), 0.0)
        if exact_shadows:
            for attr in ("shadow_terminator_geometry_offset", "shadow_terminator_normal_offset",
                         "shadow_terminator_shading_offset"):
                if hasattr(ob, attr):
                    setattr(ob, attr, 0.0)
        scene.collection.objects.link(ob)
        objects.append(ob)
    return objects


def ortho_camera(scene, name: str = "camera"):
    """An orthographic camera, linked and made the scene's camera: (object, camera data)."""
    data = bpy.data.cameras.new(name)
    data.type = "ORTHO"
    cam = bpy.data.objects.new(name, data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    return cam, data


def sun(scene, name: str = "sun", *, energy: float = 1.0, angle: float = 0.0):
    """A sun lamp (``energy`` W/m², angular diameter ``angle`` radians), linked into ``scene``."""
    data = bpy.data.lights.new(name, "SUN")
    data.energy = float(energy)
    data.angle = float(angle)
    ob = bpy.data.objects.new(name, data)
    scene.collection.objects.link(ob)
    return ob


def world(scene, name: str, color=(0.0, 0.0, 0.0), strength: float = 0.0):
    """A uniform world of ``color`` (linear RGB) × ``strength``, set as the scene's world."""
    w = bpy.data.worlds.new(name)
    if w.node_tree is None:  # Blender < 5
        w.use_nodes = True
    tree = w.node_tree
    bg = tree.nodes.get("Background")
    if bg is None:
        bg = tree.nodes.new("ShaderNodeBackground")
        tree.links.new(bg.outputs[0], tree.nodes.new("ShaderNodeOutputWorld").inputs[0])
    bg.inputs["Color"].default_value = (*color, 1.0)
    bg.inputs["Strength"].default_value = float(strength)
    scene.world = w
    return w


def cycles_settings(scene, *, size: tuple[int, int], samples: int, seed: int, bounces: int,
                    diffuse_bounces: int, glossy_bounces: int, film_transparent: bool,
                    file_format: str, color_depth: str, color_mode: str) -> None:
    """Cycles on the CPU with a fixed sample count, no adaptive sampling, denoising or caustics.

    Parameters
    ----------
    scene : bpy.types.Scene
    size : (int, int)
        Width and height in pixels (at 100 %).
    samples : int
        Samples per pixel.
    seed : int
        Sampling seed.
    bounces, diffuse_bounces, glossy_bounces : int
        Light path limits (transmission, transparency and volume bounces are 0).
    film_transparent : bool
        Alpha = coverage instead of the world behind the cloth.
    file_format, color_depth, color_mode : str
        Output image settings (``"PNG"``/``"OPEN_EXR"``, ``"8"``/``"32"``, ``"RGB"``/``"RGBA"``).
    """
    r = scene.render
    r.engine = "CYCLES"
    r.resolution_x, r.resolution_y = int(size[0]), int(size[1])
    r.resolution_percentage = 100
    r.film_transparent = bool(film_transparent)
    r.image_settings.file_format = file_format
    r.image_settings.color_depth = color_depth
    r.image_settings.color_mode = color_mode
    standard_view(scene)
    c = scene.cycles
    c.device = "CPU"
    c.samples = int(samples)
    c.seed = int(seed)
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.max_bounces = int(bounces)
    c.diffuse_bounces = int(diffuse_bounces)
    c.glossy_bounces = int(glossy_bounces)
    c.transmission_bounces = 0
    c.transparent_max_bounces = 0
    c.volume_bounces = 0
    c.caustics_reflective = False
    c.caustics_refractive = False


def standard_view(scene) -> None:
    """View transform Standard, no look, exposure 0, gamma 1: pixels are the plain (sRGB-encoded) result."""
    v = scene.view_settings
    v.view_transform = "Standard"
    v.look = "None"
    v.exposure = 0.0
    v.gamma = 1.0

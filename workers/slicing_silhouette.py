"""The knitwear silhouette scene in Blender: a sleeve drawn by the shells of chapter 9 and the planes of chapter 10.

Used in-process by ``tests/addon/test_slicing_silhouette.py`` and by
``tools/slicing_silhouette_figure.py`` (the pictures of docs/slicing.md).
Both methods draw the same knit volume bundle on the same sleeve mesh
(``precompute.slicing.silhouette.sleeve_mesh``) under the same
orthographic camera:

* **shells** — the add-on's own Knit Shells modifier and Knit Volume
  material, as a user gets them (the panel's default layer count, the
  material's view-angle compensation and mip levels), rendered by EEVEE on
  a transparent film: the alpha is the shells' coverage;
* **slicer** — the hardware algorithm of ``addon/gpu`` with the bundle's
  levels (the sliced volume's colour and opacity), drawn offscreen in float;
* **reference** — the CPU march of level 0 through the exact cylindrical
  shell (``precompute.slicing.reference.march_levels``).
"""

from __future__ import annotations

import importlib
import tempfile
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix, Vector

from .extension import PACKAGE, load_extension

__all__ = ["View", "sleeve_object", "setup_scene", "shells_render", "slicer_render", "reference_render"]


@dataclass(frozen=True)
class View:
    """An orthographic square view: image centre, direction, image up, half width (world), pixels."""

    centre: tuple = (0.0, 0.5, 0.0)
    forward: tuple = (0.0, 0.0, -1.0)
    up: tuple = (0.0, 1.0, 0.0)
    half: float = 0.375
    size: int = 96


def _module(name: str):
    load_extension(register=False)
    return importlib.import_module(f"{PACKAGE}.{name}")


def sleeve_object(sleeve, name: str = "Sleeve"):
    """A mesh object of ``sleeve_mesh(sleeve)`` (the same triangles and UVs the slicer's prisms use)."""
    arrays = _module("precompute.slicing.silhouette").sleeve_mesh(sleeve)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(arrays["vertices"].tolist(), [], arrays["faces"].tolist())
    uv = mesh.uv_layers.new(name="UVMap")
    uv.data.foreach_set("uv", arrays["uvs"].reshape(-1).astype(np.float32))
    mesh.shade_smooth()
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def setup_scene(view: View, sun_rotation=(50.0, 0.0, 30.0)):
    """EEVEE at ``view.size``² with one sample and no pixel filter, a transparent film, a black world, a sun
    and an orthographic camera on ``view``. Returns the camera."""
    scene = bpy.context.scene
    scene.render.engine = 'BLENDER_EEVEE'
    scene.render.resolution_x = scene.render.resolution_y = int(view.size)
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.render.filter_size = 0.0
    scene.eevee.taa_render_samples = 1
    world = bpy.data.worlds.new("black")
    world.node_tree.nodes["Background"].inputs[0].default_value = (0.0, 0.0, 0.0, 1.0)
    scene.world = world
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", 'SUN'))
    sun.data.energy = 3.0
    sun.rotation_euler = tuple(np.radians(sun_rotation))
    scene.collection.objects.link(sun)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    cam.data.type, cam.data.ortho_scale = 'ORTHO', 2.0 * view.half
    cam.data.clip_start, cam.data.clip_end = 0.01, 20.0
    f = Vector(view.forward).normalized()
    up = (Vector(view.up) - Vector(view.up).dot(f) * f).normalized()
    right = f.cross(up)
    rot = Matrix((right, up, -f)).transposed()
    cam.matrix_world = Matrix.Translation(Vector(view.centre) - 5.0 * f) @ rot.to_4x4()
    scene.camera = cam
    bpy.context.view_layer.update()
    return cam


def shells_render(bundle_path, obj, sleeve, layers: int | None = None, marched: bool = False) -> tuple:
    """EEVEE render of the sleeve with the Knit Shells modifier and the Knit Volume material.

    Parameters
    ----------
    layers : int, optional
        Layers K; default the panel's default (what a user gets).
    marched : bool
        False: K shell meshes, one layer each (thesis 9.2.2); True: one surface marching the K
        layers (the panel's default *Layers As*).

    Returns
    -------
    rgba : ndarray, shape (H, W, 4), float32
        Premultiplied, bottom row first.
    layers : int
        The layer count drawn.
    """
    knit_shells = _module("addon.nodes.knit_shells")
    knit_volume = _module("addon.nodes.knit_volume")
    bundle = _module("precompute.bundle")
    scene = bpy.context.scene
    b = bundle.open(bundle_path)
    if layers is None:
        knit = knit_volume.knit_settings(scene)
        layers = int(knit.layers) if knit is not None else int(knit_shells.build_group().interface.items_tree[
            "Layers"].default_value)
    mat = knit_volume.build_volume_material(b, scene, tiling=tuple(sleeve.tiling),
                                            uv_scale=(sleeve.length, 2 * np.pi * sleeve.radius),
                                            steps=layers if marched else 1)
    obj.data.materials.clear()
    obj.data.materials.append(mat)
    knit_shells.ensure_modifier(obj, layers=1 if marched else layers, thickness=sleeve.thickness)
    bpy.context.view_layer.update()
    with tempfile.TemporaryDirectory(prefix="loomlight-silhouette-") as tmp:
        rgba, _depth = _module("addon.gpu.render").render_eevee(scene, Path(tmp))
    return rgba.astype(np.float32), layers


def slicer_render(bundle_path, sleeve, view: View, planes: int = 250, algorithm: str = 'HARDWARE') -> np.ndarray:
    """The sleeve's volume (the bundle's levels: colour, opacity) sliced by the GPU; (H, W, 4), bottom row first."""
    slicing = _module("precompute.slicing")
    render = _module("addon.gpu.render")
    slicer = _module("addon.gpu.slicer")
    sources = _module("addon.gpu.volume_sources")
    arrays = slicing.silhouette.sleeve_mesh(sleeve)
    prisms = slicing.Prisms.from_mesh(arrays["vertices"], arrays["faces"], arrays["normals"], sleeve.thickness,
                                      uvs=arrays["uvs"], tiling=tuple(sleeve.tiling))
    volume = slicer.SlicedVolume(prisms, sources.bundle_levels(bundle_path))
    scene = bpy.context.scene
    depsgraph = bpy.context.evaluated_depsgraph_get()
    view_m, projection, forward, size = render.camera_matrices(scene, depsgraph)
    return render.slices_image([volume], projection @ view_m, forward, size,
                               slicer.DrawSettings(planes=planes, algorithm=algorithm))


def reference_render(bundle_path, sleeve, view: View, steps: int = 700) -> np.ndarray:
    """CPU march of the bundle's level 0 through the exact shell; (H, W, 4) premultiplied, bottom row first."""
    silhouette = _module("precompute.slicing.silhouette")
    reference = _module("precompute.slicing.reference")
    sources = _module("addon.gpu.volume_sources")
    level0 = sources.bundle_levels(bundle_path)[0].astype(np.float64)
    depth = sleeve.radius + sleeve.thickness
    origins, direction = silhouette.ortho_rays(view.centre, view.forward, view.up, view.half, view.size,
                                               back=depth + 1.0)
    out = reference.march_levels((level0,), silhouette.cylinder_mapping(sleeve), origins, direction,
                                 1.0, 1.0 + 2 * depth, steps, sleeve.thickness, 0.0)
    return out.reshape(view.size, view.size, 4)

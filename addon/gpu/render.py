"""Rendering the active camera's view of sliced volumes over an EEVEE render of the rest of the scene.

1. EEVEE renders the scene (garments included) into a temporary multilayer
   EXR with its depth pass;
2. the volumes are sliced offscreen (float framebuffer) with the camera's
   view and projection, each fragment tested against the scene depth
   (converted to window depth with the same projection), so garments hide
   the volume and the volume hides what is behind it;
3. the premultiplied slices go *over* the EEVEE image, and the result is
   written atomically: float EXR, or 8-bit PNG through the sRGB curve.

Works in background mode: the ``gpu`` module is initialised when needed.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import bpy
import gpu
import numpy as np
from mathutils import Matrix

from ...precompute.core.errors import InputError
from . import slicer, textures

__all__ = ["ensure_gpu", "render_eevee", "window_depth", "render_slices", "camera_matrices", "write_image"]


def ensure_gpu() -> None:
    """Initialise the gpu module in background mode (a no-op where a context exists)."""
    try:
        gpu.types.GPUOffScreen(4, 4).free()
    except SystemError:
        gpu.init()


def camera_matrices(scene, depsgraph) -> tuple:
    """View matrix, projection matrix and view direction (world) of the scene camera at render size."""
    cam = scene.camera
    if cam is None:
        raise InputError("the scene has no active camera")
    r = scene.render
    w, h = int(r.resolution_x * r.resolution_percentage / 100), int(r.resolution_y * r.resolution_percentage / 100)
    projection = cam.calc_matrix_camera(depsgraph, x=w, y=h, scale_x=r.pixel_aspect_x, scale_y=r.pixel_aspect_y)
    view = cam.matrix_world.inverted()
    forward = -(cam.matrix_world.to_3x3() @ Matrix.Identity(3).col[2])
    return view, projection, tuple(forward.normalized()), (w, h)


def window_depth(linear: np.ndarray, projection: Matrix) -> np.ndarray:
    """Window-space depth in [0, 1] of view-axis distances ``linear`` (H, W), as the rasterizer writes it."""
    p = np.array(projection)
    z_view = -np.minimum(linear.astype(np.float64), 1e30)
    clip_z = p[2, 2] * z_view + p[2, 3]
    clip_w = p[3, 2] * z_view + p[3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = np.where(np.abs(clip_w) > 1e-30, clip_z / clip_w, 1.0)
    return np.clip(0.5 * ndc + 0.5, 0.0, 1.0).astype(np.float32)


def _read_exr_layers(path: Path) -> dict:
    import OpenImageIO as oiio  # Blender ships it; imported here so that the add-on loads without rendering
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(f"could not read the EEVEE render {path}: {oiio.geterror()}")
    layers, i = {}, 0
    try:
        while inp.seek_subimage(i, 0):
            spec = inp.spec()
            pixels = inp.read_image(i, 0, 0, spec.nchannels, format="float")
            for c, name in enumerate(spec.channelnames):
                layers[name] = np.asarray(pixels)[..., c][::-1]  # bottom row first, as the GPU reads
            i += 1
    finally:
        inp.close()
    return layers


def render_eevee(scene, workdir: Path) -> tuple:
    """Render the scene with EEVEE; returns (rgba (H, W, 4) linear premultiplied, depth (H, W) view distance).

    The render settings touched (output path and format, depth pass, film) are restored afterwards.
    """
    r, layer = scene.render, scene.view_layers[0]
    saved = (r.filepath, r.image_settings.media_type, r.image_settings.file_format, r.image_settings.color_depth,
             layer.use_pass_z, r.film_transparent)
    try:
        r.filepath = str(workdir / "eevee.exr")
        r.image_settings.media_type = 'MULTI_LAYER_IMAGE'
        r.image_settings.file_format = 'OPEN_EXR_MULTILAYER'
        r.image_settings.color_depth = '32'
        layer.use_pass_z = True
        bpy.ops.render.render(write_still=True, scene=scene.name)
    finally:
        (r.filepath, r.image_settings.media_type, r.image_settings.file_format, r.image_settings.color_depth,
         layer.use_pass_z, r.film_transparent) = saved
    layers = _read_exr_layers(workdir / "eevee.exr")
    name = layer.name
    try:
        rgba = np.stack([layers[f"{name}.Combined.{c}"] for c in "RGBA"], axis=-1)
        depth = layers[f"{name}.Depth.Z"]
    except KeyError as e:
        raise InputError(f"the EEVEE render has no {e.args[0]} layer") from None
    return rgba, depth


def slices_image(volumes, view_projection, view_direction, size, settings, depth=None) -> np.ndarray:
    """Draw sliced volumes offscreen; premultiplied RGBA (H, W, 4) float32, bottom row first."""
    ensure_gpu()
    w, h = size
    offscreen = gpu.types.GPUOffScreen(w, h, format='RGBA32F')
    depth_tex = textures.depth_texture(depth) if depth is not None else None
    try:
        with offscreen.bind():
            fb = gpu.state.active_framebuffer_get()
            fb.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
            for volume in volumes:
                volume.draw(view_projection, view_direction, settings, scene_depth=depth_tex)
            pixels = np.array(fb.read_color(0, 0, w, h, 4, 0, 'FLOAT').to_list(), dtype=np.float32)
    finally:
        offscreen.free()
    return pixels.reshape(h, w, 4)


def write_image(path: Path, rgba: np.ndarray) -> None:
    """Write RGBA (H, W, 4), bottom row first: EXR as float, other formats 8-bit sRGB. Atomic."""
    import OpenImageIO as oiio
    top_first = np.ascontiguousarray(rgba[::-1], dtype=np.float32)
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    if path.suffix.lower() == ".exr":
        spec = oiio.ImageSpec(top_first.shape[1], top_first.shape[0], 4, "float")
        data = top_first
    else:
        a = np.clip(top_first[..., 3:4], 0, 1)
        straight = np.where(a > 1e-6, top_first[..., :3] / np.maximum(a, 1e-6), 0.0)
        srgb = np.where(straight <= 0.0031308, 12.92 * straight, 1.055 * np.power(np.clip(straight, 0, None), 1 / 2.4)
                        - 0.055)
        data = np.round(np.clip(np.concatenate([srgb, a], axis=-1), 0, 1) * 255).astype(np.uint8)
        spec = oiio.ImageSpec(top_first.shape[1], top_first.shape[0], 4, "uint8")
    out = oiio.ImageOutput.create(str(tmp))
    if out is None or not out.open(str(tmp), spec):
        raise InputError(f"cannot write {path}: {oiio.geterror()}")
    try:
        if not out.write_image(data):
            raise InputError(f"cannot write {path}: {out.geterror()}")
    finally:
        out.close()
    try:
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def render_slices(scene, depsgraph, volumes, filepath, settings: slicer.DrawSettings) -> np.ndarray:
    """Render the camera view: EEVEE for the scene, the sliced ``volumes`` over it; returns and writes RGBA.

    Parameters
    ----------
    scene : bpy.types.Scene
    depsgraph : bpy.types.Depsgraph
    volumes : list of slicer.SlicedVolume
        World-space sliced volumes to draw.
    filepath : str or Path
        Output image (``.exr`` float, else 8-bit); written atomically.
    settings : slicer.DrawSettings

    Returns
    -------
    ndarray, shape (H, W, 4), float32
        The composited premultiplied image, bottom row first.
    """
    path = Path(filepath)
    if not path.parent.is_dir():
        raise InputError(f"the output folder {path.parent} does not exist")
    view, projection, forward, size = camera_matrices(scene, depsgraph)
    workdir = Path(tempfile.mkdtemp(prefix="loomlight-slices-"))
    try:
        beauty, depth = render_eevee(scene, workdir)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    if beauty.shape[:2] != (size[1], size[0]):
        raise InputError(f"the EEVEE render is {beauty.shape[1]}×{beauty.shape[0]}, expected {size[0]}×{size[1]}")
    front = slices_image(volumes, projection @ view, forward, size, settings, window_depth(depth, projection))
    image = front + (1.0 - front[..., 3:4]) * beauty
    write_image(path, image)
    return image

"""``python -m workers slicing_bench JOB_DIR``: frames per second of the GPU slicing algorithms (Table 10.1).

Job parameters: ``planes`` (list of int), ``size`` (render size, px),
``repeat`` (frames timed per figure; the best is kept), ``scenes`` (names
of ``precompute.slicing.scenes.SCENES``). For each scene and plane count the hybrid and the
hardware algorithm (with and without the trivial reject in the shader, and
with the reject but reading level 0 only instead of the mip levels) draw a semi-transparent 64×64×16 volume into a float offscreen of
``size``²; a one-pixel read-back ends each frame, so the time includes the
GPU's work. Result: ``rows`` of (scene, triangles, planes, algorithm,
reject, mipmaps, seconds per frame, fps).
"""

from __future__ import annotations

import importlib
import time

import bpy  # noqa: F401  (the worker runs inside Blender's Python)
import gpu
import numpy as np
from mathutils import Matrix, Vector

from .extension import PACKAGE, load_extension
from .jobfiles import EXIT_OK, read_job, write_result

__all__ = ["run"]


def _volume() -> np.ndarray:
    z, y, x = 16, 64, 64
    zz, yy, xx = np.meshgrid((np.arange(z) + .5) / z, (np.arange(y) + .5) / y, (np.arange(x) + .5) / x, indexing="ij")
    alpha = 0.3 * np.clip(np.sin(2 * np.pi * 3 * xx) * np.sin(2 * np.pi * 3 * yy) + 0.3 - zz, 0, 1)
    return np.stack([0.3 + 0.5 * xx, 0.4 + 0.4 * yy, 0.7 - 0.4 * zz, alpha], -1).astype(np.float32)


def _view(verts: np.ndarray):
    centre = Vector(verts.mean(axis=0))
    fwd = Vector((-0.4, -0.3, -0.85)).normalized()
    right = fwd.cross(Vector((0, 0, 1))).normalized()
    up = right.cross(fwd)
    eye = centre - fwd * 5
    view = Matrix(((*right, -right.dot(eye)), (*up, -up.dot(eye)), (*(-fwd), fwd.dot(eye)), (0, 0, 0, 1)))
    near, far, f = 1.0, 10.0, 2.6
    proj = Matrix(((f, 0, 0, 0), (0, f, 0, 0), (0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)),
                   (0, 0, -1, 0)))
    return proj @ view, np.array(fwd)


def _frame(volume, vp, fwd, settings, offscreen, size) -> float:
    t0 = time.perf_counter()
    with offscreen.bind():
        fb = gpu.state.active_framebuffer_get()
        fb.clear(color=(0, 0, 0, 0))
        volume.draw(vp, fwd, settings)
        fb.read_color(size // 2, size // 2, 1, 1, 4, 0, 'FLOAT')  # waits for the GPU
    return time.perf_counter() - t0


def run(folder) -> int:
    params, _ = read_job(folder)
    load_extension(register=False)
    slicing = importlib.import_module(f"{PACKAGE}.precompute.slicing")
    slicer = importlib.import_module(f"{PACKAGE}.addon.gpu.slicer")
    render = importlib.import_module(f"{PACKAGE}.addon.gpu.render")
    render.ensure_gpu()
    size, repeat = int(params.get("size", 512)), int(params.get("repeat", 2))
    rows = []
    offscreen = gpu.types.GPUOffScreen(size, size, format='RGBA16F')
    try:
        scenes = slicing.scenes.SCENES
        for name in params.get("scenes", list(scenes)):
            verts, faces, normals, uv, thickness = scenes[name]()
            prisms = slicing.Prisms.from_mesh(verts, faces, normals, thickness, uvs=uv)
            volume = slicer.SlicedVolume(prisms, _volume())
            vp, fwd = _view(verts)
            for planes in params.get("planes", [250, 500, 1000]):
                for algorithm, reject, mipmaps in (("HYBRID", True, True), ("HARDWARE", False, True),
                                                   ("HARDWARE", True, True), ("HARDWARE", True, False)):
                    settings = slicer.DrawSettings(planes=int(planes), algorithm=algorithm, reject=reject,
                                                   mipmaps=mipmaps)
                    _frame(volume, vp, fwd, settings, offscreen, size)  # compile and upload once
                    best = min(_frame(volume, vp, fwd, settings, offscreen, size) for _ in range(repeat))
                    rows.append({"scene": name, "triangles": int(len(faces)), "planes": int(planes),
                                 "algorithm": algorithm.lower(), "reject": reject, "mipmaps": mipmaps,
                                 "seconds": best,
                                 "fps": 1.0 / best})
    finally:
        offscreen.free()
    write_result(folder, rows=rows, size=size, renderer=gpu.platform.renderer_get(),
                 backend=gpu.platform.backend_type_get())
    return EXIT_OK

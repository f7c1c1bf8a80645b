"""The ``btf-render`` worker: BTF images of a mesh tile path traced by Cycles (``bench mesh``).

Job (written by :mod:`precompute.bench.mesh_cycles`): arrays ``vertices``
(V,3) float64, ``faces`` (F,3) int64, ``normals`` (V,3) float64,
``face_material`` (F,) int32, ``period`` (2,) float64, ``albedo`` (M,3)
float64 (Lambert per material id), ``views`` and ``lights`` (P,3) float64
(unit vectors, views in the x–z or y–z plane or along the normal);
parameters ``samples`` (sample counts), ``res``, ``bounces``, ``tiles``
(copies per side). Every (pair, sample count) is rendered to
``pair{p}_s{n}.exr`` in the job folder (RGBA float, alpha = coverage).
Result: ``renders`` (pair, samples, seconds, file), ``blender``, ``threads``.

Set-up: the tile ``tiles`` × ``tiles`` times, an orthographic camera along
the view whose pixel grid is one period of the BTF's, a sun along the light,
diffuse BSDFs with the given vertex normals, a black world, transparent
film, a pixel filter of 0.01 pixels (every sample through the pixel centre,
as the backend's rays with ``jitter=False``).
"""

from __future__ import annotations

import time
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix, Vector

from . import cycles_scene
from .jobfiles import EXIT_OK, read_job, write_result

__all__ = ["run"]


def run(folder) -> int:
    """Render every (pair, sample count) of the job in ``folder``; returns the exit status."""
    job, a = read_job(folder)
    verts = a["vertices"]
    px, py = (float(c) for c in a["period"])
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    mats = [cycles_scene.surface_material(f"m{k}", "ShaderNodeBsdfDiffuse",
                                          {"Color": (*map(float, alb), 1.0), "Roughness": 0.0})
            for k, alb in enumerate(a["albedo"])]
    me = cycles_scene.tile_mesh("tile", verts, a["faces"], a["face_material"], mats, normals=a["normals"])
    k = int(job["tiles"]) // 2
    cycles_scene.link_copies(scene, me, [(i * px, j * py) for i in range(-k, k + 1) for j in range(-k, k + 1)],
                             exact_shadows=True)
    z_lo, z_hi = float(verts[:, 2].min()), float(verts[:, 2].max())
    cycles_scene.world(scene, "black")
    cam, cam_data = cycles_scene.ortho_camera(scene, "cam")
    sun = cycles_scene.sun(scene, "sun", energy=1.0, angle=0.0)
    res, bounces = int(job["res"]), int(job["bounces"])
    cycles_scene.cycles_settings(
        scene, size=(res, res), samples=1, seed=1, bounces=bounces, diffuse_bounces=bounces,
        glossy_bounces=0, film_transparent=True, file_format="OPEN_EXR", color_depth="32", color_mode="RGBA")
    c = scene.cycles
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.filter_width = 0.01  # every sample through the pixel centre
    r = scene.render

    renders = []
    for p, (v, l) in enumerate(zip(a["views"], a["lights"])):
        w, h, matrix, dist = _view(np.asarray(v, float), px, py, z_lo, z_hi)
        cam.matrix_world = matrix
        cam_data.ortho_scale = max(w, h)
        cam_data.sensor_fit = "AUTO"
        cam_data.clip_start = dist * 1e-3
        cam_data.clip_end = dist * 10.0
        lo = min(w, h)
        r.pixel_aspect_x = w / lo
        r.pixel_aspect_y = h / lo
        sun.matrix_world = Matrix.Identity(4)
        sun.rotation_mode = "QUATERNION"
        sun.rotation_quaternion = Vector(tuple(map(float, l))).to_track_quat("Z", "Y")
        for n in job["samples"]:
            c.samples = int(n)
            f = str(Path(folder) / f"pair{p}_s{n}.exr")
            r.filepath = f
            t0 = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            renders.append({"pair": p, "samples": int(n), "seconds": time.perf_counter() - t0, "file": f})
    write_result(folder, status="ok", renders=renders, blender=bpy.app.version_string, threads=r.threads)
    return EXIT_OK


def _view(v: np.ndarray, px: float, py: float, z_lo: float, z_hi: float):
    """Camera of view ``v``: (frame width, frame height, world matrix, distance).

    The image axes are the ones whose projections onto the reference plane
    are +x and +y (views with azimuth 0° or 90°, or along the normal), and
    the frame is one period of that plane seen along ``v``.
    """
    if abs(v[1]) < 1e-9:
        right = np.array([v[2], 0.0, -v[0]])
    else:
        right = np.array([1.0, 0.0, 0.0])
    up = np.cross(v, right)
    right /= np.linalg.norm(right)
    up /= np.linalg.norm(up)
    w, h = px * float(right[0]), py * float(up[1])
    centre = np.array([px / 2, py / 2, 0.5 * (z_lo + z_hi)])
    dist = 4.0 * max(px, py, z_hi - z_lo)
    rot = np.stack([right, up, v], axis=1)
    eye = centre + dist * v
    matrix = Matrix(((rot[0, 0], rot[0, 1], rot[0, 2], eye[0]),
                     (rot[1, 0], rot[1, 1], rot[1, 2], eye[1]),
                     (rot[2, 0], rot[2, 1], rot[2, 2], eye[2]),
                     (0, 0, 0, 1)))
    return w, h, matrix, dist

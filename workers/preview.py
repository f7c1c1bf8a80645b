"""The ``preview`` worker: a quick Cycles picture of a tile, a 3 × 3 patch seen from 45°.

Job (written by :mod:`precompute.cli.preview`): arrays ``vertices`` (V,3)
float64, ``faces`` (F,3) int64, ``face_material`` (F,) int32, ``period`` (2,)
float64 (NaN for a mesh that does not repeat); parameters ``out`` (the PNG
to write: a temporary sibling of ``shown``, the path the user named),
``size``, ``samples``, ``seed``, ``threads`` (0: Blender's choice) and ``materials``: per material id the Principled BSDF inputs
``base_color``, ``roughness``, ``specular_level`` (ids beyond the list are
grey). Result: ``tiles`` (copies rendered) and ``blender`` (version).

The picture is a look at the geometry and the preset colours, not a bake:
one sun and a uniform sky light it; Cycles on the CPU, few samples, no
denoising, view transform Standard.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np

from . import cycles_scene
from .jobfiles import EXIT_OK, JobError, read_job, write_result

__all__ = ["run", "TILES"]

#: The patch is TILES × TILES copies of the tile.
TILES = 3
_PREFIX = "loomlight-preview"
_GREY = {"base_color": (0.5, 0.5, 0.5), "roughness": 0.5, "specular_level": 0.2}


def run(folder) -> int:
    """Render the job in ``folder`` to its PNG; returns the exit status."""
    job, arrays = read_job(folder)
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    tiles = build_scene(scene, arrays, job["materials"])
    cycles_scene.cycles_settings(
        scene, size=(job["size"], job["size"]), samples=job["samples"], seed=job["seed"],
        bounces=4, diffuse_bounces=2, glossy_bounces=2, film_transparent=False,
        file_format="PNG", color_depth="8", color_mode="RGB")
    if job.get("threads"):
        scene.render.threads_mode = "FIXED"
        scene.render.threads = int(job["threads"])
    if hasattr(scene.cycles, "use_auto_tile"):
        scene.cycles.use_auto_tile = False
    bpy.ops.render.render(write_still=False)
    result = bpy.data.images.get("Render Result")
    if result is None:
        raise JobError("Cycles produced no render result")
    # ``out`` is a temporary sibling of the PNG the user named (``shown``); the
    # backend checks that it decodes whole and renames it into place.
    shown = job.get("shown", job["out"])
    try:
        result.save_render(job["out"], scene=scene)
    except RuntimeError as exc:
        raise JobError(f"cannot write {shown}: {' '.join(str(exc).split())}") from None
    if not Path(job["out"]).is_file():
        raise JobError(f"cannot write {shown}: Blender wrote nothing")
    write_result(folder, status="ok", tiles=tiles, blender=bpy.app.version_string)
    return EXIT_OK


def build_scene(scene, arrays: dict, materials: list) -> int:
    """Mesh, tile copies, camera, sun and sky of the preview; returns the number of copies.

    Parameters
    ----------
    scene : bpy.types.Scene
    arrays : dict
        ``vertices``, ``faces``, ``face_material``, ``period`` (see the module docstring).
    materials : list of dict
        Principled BSDF inputs per material id.
    """
    verts = arrays["vertices"]
    fmat = arrays["face_material"]
    n_ids = int(fmat.max()) + 1 if len(fmat) else 1
    mats = []
    for k in range(max(n_ids, 1)):
        v = materials[k] if k < len(materials) else _GREY
        mats.append(cycles_scene.surface_material(
            f"{_PREFIX}-{k}", "ShaderNodeBsdfPrincipled",
            {"Base Color": (*v["base_color"], 1.0), "Roughness": v["roughness"],
             "Specular IOR Level": v["specular_level"]},
            viewport_color=v["base_color"]))
    me = cycles_scene.tile_mesh(_PREFIX, verts, arrays["faces"], fmat, mats)

    periodic = not np.isnan(arrays["period"]).any()
    lo, hi = verts.min(0), verts.max(0)
    if periodic:
        px, py = (float(c) for c in arrays["period"])
        offsets = [(i * px, j * py) for j in range(-1, TILES - 1) for i in range(-1, TILES - 1)]
        # one period around the middle tile's centre
        centre = np.array([px / 2, py / 2, (lo[2] + hi[2]) / 2])
    else:
        px, py = float(hi[0] - lo[0]) or 1.0, float(hi[1] - lo[1]) or 1.0
        offsets = [(0.0, 0.0)]
        centre = (lo + hi) / 2
    cycles_scene.link_copies(scene, me, offsets)

    # Camera: orthographic, 45° down, looking along +y; the square frame shows
    # cloth only (the patch's edges stay outside).
    cam, cam_data = cycles_scene.ortho_camera(scene, _PREFIX + "-camera")
    tilt = math.radians(45.0)
    cam_data.ortho_scale = float(min(0.8 * 3.0 * px, 0.8 * 3.0 * py * math.cos(tilt))
                                 if periodic else 1.2 * max(px, py))
    dist = 4.0 * max(px, py, float(hi[2] - lo[2]), 1e-3)
    cam_data.clip_start = dist * 1e-3
    cam_data.clip_end = dist * 10.0
    cz = float(centre[2])
    cam.location = (float(centre[0]), float(centre[1]) - dist * math.sin(tilt), cz + dist * math.cos(tilt))
    cam.rotation_euler = (tilt, 0.0, 0.0)

    key = cycles_scene.sun(scene, _PREFIX + "-sun", energy=2.0, angle=math.radians(3.0))
    key.rotation_euler = (math.radians(40.0), math.radians(0.0), math.radians(-35.0))
    cycles_scene.world(scene, _PREFIX, color=(0.55, 0.65, 0.85), strength=0.35)
    return len(offsets)

"""The draped-garment scene: one hanging cloth panel with folds, lit for EEVEE (shading benchmark, seam tests).

:func:`build_draped_panel` builds, into the current scene, what issue 16
measures and inspects: a panel of ``resolution`` × ``resolution`` quads,
1.0 m wide and 1.2 m long, hanging from a horizontal rod (its top 0.25 m
wraps back over a cylinder of radius 0.12 m) with vertical folds whose depth
grows toward the hem, so normals *and* UV tangents turn across the image.
Its UV map is isometric along the rows (x is re-spaced so the arc length
of every row is u · 1.0 m) and along the columns (arc length of the hang),
scaled by 1/1.2 so the panel fills U ∈ [0, 0.833], V ∈ [0, 1] with one
UV unit = 1.2 m on both axes (:func:`..addon.data.cloth_scale.uv_scale`
reads 1.2 × 1.2). Smooth shading; MikkTSpace tangents come from that UV
map (what the Tangent node of the cloth groups uses): :func:`frames`
reads them back as arrays, for CPU twins evaluated per pixel.

Lights, all with shadows: ``lights=1`` a sun from the upper left front;
``2`` adds a square area light from the right; ``4`` adds a point light
low left and a spot from above right. A perspective camera looks at the
panel from the front (−y), a dim uniform world gives ambient light. Render
settings: EEVEE, ``size_px`` square, ``samples`` TAA samples, view
transform Standard, no dither, PNG RGB 8-bit.

Everything is deterministic: same arguments → same scene. Only ``bpy``,
``mathutils`` and ``numpy`` are used (the :mod:`workers` rule), so the
add-on tests import it as ``loomlight.workers.garment_scene``.
"""

from __future__ import annotations

import math

import bpy
import numpy as np
from mathutils import Vector

from . import cycles_scene

__all__ = ["WIDTH", "LENGTH", "UV_UNIT", "LIGHT_COUNTS", "panel_geometry", "build_draped_panel",
           "eevee_settings", "frames"]

#: Panel width (m).
WIDTH = 1.0
#: Panel length along the hang, rod wrap included (m).
LENGTH = 1.2
#: Metres per UV unit on both axes.
UV_UNIT = 1.2
#: Light counts :func:`build_draped_panel` accepts.
LIGHT_COUNTS = (1, 2, 4)
_WRAP = 0.25     # length wrapped over the rod (m)
_ROD = 0.12      # rod radius (m)
_FOLDS = 3.5     # folds across the width
_DEPTH = 0.045   # fold amplitude at the hem (m)


def panel_geometry(resolution: int = 240):
    """Vertices, quads and UVs of the draped panel (no Blender involved).

    Parameters
    ----------
    resolution : int
        Quads per side (≥ 2).

    Returns
    -------
    vertices : (n*n, 3) float64 array
        Positions in metres, n = resolution + 1, row-major (row = along the hang from the hem).
    quads : (resolution², 4) int64 array
        Vertex indices, counter-clockwise seen from −y (the front).
    uv : (n*n, 2) float64 array
        UV per vertex (one UV unit = :data:`UV_UNIT` metres).
    """
    res = int(resolution)
    if res < 2:
        raise ValueError(f"resolution must be at least 2, got {resolution}")
    n = res + 1
    s = np.linspace(0.0, LENGTH, n)               # arc length from the hem up
    u = np.linspace(0.0, WIDTH, n)                # arc length along a row
    hang = LENGTH - _WRAP
    theta = np.clip(s - hang, 0.0, None) / _ROD
    z = np.minimum(s, hang) + _ROD * np.sin(theta)
    y_base = _ROD * (1.0 - np.cos(theta))         # bends back, away from the camera at −y
    depth = _DEPTH * np.clip(1.0 - s / hang, 0.0, 1.0) ** 1.3
    # A fine curve per row, then x re-spaced so the row's arc length is u (cloth does not stretch).
    fine = np.linspace(-0.1, 1.6 * WIDTH, 16 * n)
    verts = np.empty((n, n, 3))
    for r in range(n):
        phase = 0.9 * math.sin(2.0 * math.pi * s[r] / LENGTH)
        fy = depth[r] * np.sin(2.0 * math.pi * _FOLDS * fine / WIDTH + phase)
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(fine), np.diff(fy)))])
        arc -= np.interp(0.0, fine, arc)
        xr = np.interp(u, arc, fine)
        verts[r, :, 0] = xr - 0.5 * np.interp(WIDTH, arc, fine)
        verts[r, :, 1] = y_base[r] + np.interp(xr, fine, fy)
        verts[r, :, 2] = z[r]
    idx = np.arange(n * n).reshape(n, n)
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], axis=-1).reshape(-1, 4)
    uu, ss = np.meshgrid(u, s)
    uv = np.stack([uu, ss], axis=-1).reshape(-1, 2) / UV_UNIT
    return verts.reshape(-1, 3), quads.astype(np.int64), uv


def build_draped_panel(resolution: int = 240, lights: int = 2, size_px: int = 512, samples: int = 16,
                       scene=None) -> dict:
    """Build the draped-garment scene into ``scene`` (default: the current one).

    Parameters
    ----------
    resolution : int
        Quads per side of the panel.
    lights : {1, 2, 4}
        Sun; sun + area; sun + area + point + spot.
    size_px : int
        Render width and height in pixels.
    samples : int
        EEVEE render samples.
    scene : bpy.types.Scene, optional

    Returns
    -------
    dict
        ``"garment"`` (the panel object, no material), ``"camera"``,
        ``"lights"`` (list of light objects, sun first), ``"world"``.
    """
    if int(lights) not in LIGHT_COUNTS:
        raise ValueError(f"lights must be one of {LIGHT_COUNTS}, got {lights}")
    scene = bpy.context.scene if scene is None else scene
    verts, quads, uv = panel_geometry(resolution)
    me = bpy.data.meshes.new("garment")
    me.from_pydata(verts.tolist(), [], quads.tolist())
    layer = me.uv_layers.new(name="UVMap")
    loops = np.empty(len(me.loops), dtype=np.int64)
    me.loops.foreach_get("vertex_index", loops)
    layer.data.foreach_set("uv", uv[loops].astype(np.float32).ravel())
    me.shade_smooth()
    me.update()
    garment = bpy.data.objects.new("garment", me)
    scene.collection.objects.link(garment)

    cam_data = bpy.data.cameras.new("garment camera")
    cam_data.lens = 70.0
    cam_data.sensor_fit = 'AUTO'
    cam = bpy.data.objects.new("garment camera", cam_data)
    scene.collection.objects.link(cam)
    _aim(cam, (0.0, -2.9, 0.75), (0.0, 0.0, 0.58))
    scene.camera = cam

    objs = [cycles_scene.sun(scene, "garment sun", energy=1.0, angle=math.radians(1.0))]
    _aim(objs[0], (-1.0, -1.6, 2.2), (0.0, 0.0, 0.0))
    if lights >= 2:
        objs.append(_lamp(scene, "garment area", 'AREA', 20.0, (1.3, -1.3, 1.0), (0.0, 0.0, 0.55)))
        objs[-1].data.size = 0.6
    if lights >= 4:
        objs.append(_lamp(scene, "garment point", 'POINT', 10.0, (-0.9, -1.1, 0.25), (0.0, 0.0, 0.4)))
        objs.append(_lamp(scene, "garment spot", 'SPOT', 40.0, (0.6, -1.4, 2.0), (0.0, 0.0, 0.6)))
        objs[-1].data.spot_size = math.radians(50.0)
        objs[-1].data.spot_blend = 0.3
    for ob in objs:
        ob.data.use_shadow = True
    world = cycles_scene.world(scene, "garment world", (1.0, 1.0, 1.0), 0.05)
    eevee_settings(scene, size_px, samples)
    bpy.context.view_layer.update()
    return {"garment": garment, "camera": cam, "lights": objs, "world": world}


def eevee_settings(scene, size_px: int, samples: int) -> None:
    """EEVEE at ``size_px``² with ``samples`` render samples, Standard view, no dither, PNG RGB 8-bit."""
    r = scene.render
    r.engine = 'BLENDER_EEVEE'
    r.resolution_x = r.resolution_y = int(size_px)
    r.resolution_percentage = 100
    r.dither_intensity = 0.0
    r.film_transparent = False
    r.image_settings.file_format = 'PNG'
    r.image_settings.color_mode = 'RGB'
    r.image_settings.color_depth = '8'
    scene.eevee.taa_render_samples = int(samples)
    cycles_scene.standard_view(scene)


def frames(garment):
    """Per-loop frames of the garment as Blender's Tangent node sees them (MikkTSpace of the UV map).

    Parameters
    ----------
    garment : bpy.types.Object
        A mesh object with a UV map (e.g. ``build_draped_panel()["garment"]``).

    Returns
    -------
    vertex_index : (L,) int64 array
        Vertex of each loop.
    normal, tangent : (L, 3) float64 arrays
        Split normal and tangent per loop, object space.
    sign : (L,) float64 array
        Bitangent sign: B = sign · (N × T).
    """
    me = garment.data
    me.calc_tangents()
    count = len(me.loops)
    vi = np.empty(count, dtype=np.int64)
    me.loops.foreach_get("vertex_index", vi)
    out = []
    for attr in ("normal", "tangent"):
        a = np.empty(count * 3, dtype=np.float64)
        me.loops.foreach_get(attr, a)
        out.append(a.reshape(-1, 3))
    sign = np.empty(count, dtype=np.float64)
    me.loops.foreach_get("bitangent_sign", sign)
    return vi, out[0], out[1], sign


def _lamp(scene, name: str, kind: str, energy: float, location, target):
    data = bpy.data.lights.new(name, kind)
    data.energy = float(energy)
    ob = bpy.data.objects.new(name, data)
    scene.collection.objects.link(ob)
    _aim(ob, location, target)
    return ob


def _aim(ob, location, target) -> None:
    """Put ``ob`` at ``location`` with its −Z axis toward ``target`` (Y up)."""
    ob.location = Vector(location)
    ob.rotation_mode = 'QUATERNION'
    ob.rotation_quaternion = (Vector(target) - Vector(location)).to_track_quat('-Z', 'Y')

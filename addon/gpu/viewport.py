"""The 3D viewport's draw handler for sliced volumes.

One ``SpaceView3D`` handler (POST_VIEW, depth-tested against the scene, no
depth writes) draws every visible object whose ``loomlight_volume.enabled``
is on, with planes orthogonal to the current view, so the slices follow the
view as it moves.  The handler exists only while some object wants it:
:func:`sync` adds or removes it, :func:`remove` (unregister) always removes
it and drops the cached GPU data.

Prepared volumes (prisms, textures) are cached per object and rebuilt when
the object's evaluated geometry, its transform or its settings change
(a depsgraph handler drops stale entries).
"""

from __future__ import annotations

import bpy
import gpu
import numpy as np

from ...precompute.core.errors import LoomlightError
from . import mesh_prisms, shaders, slicer, volume_sources

__all__ = ["sync", "remove", "draw_objects", "prepared", "is_active", "errors", "on_load_post", "draw_settings",
           "key_light"]

_handle = None
_cache: dict = {}
#: Last error per object name, shown by the panel instead of a traceback in the draw loop.
errors: dict = {}


def _settings_key(obj) -> tuple:
    s = obj.loomlight_volume
    return (s.source, s.filepath, s.grid, s.vdb_resolution, tuple(s.color), s.thickness, s.use_vertex_group,
            s.clamp_thickness, tuple(s.tiling), s.shading == 'KNIT', tuple(map(tuple, obj.matrix_world)))


def key_light(scene) -> tuple:
    """(direction toward the light (3,), irradiance RGB (3,)) of the scene's key light.

    The key light of the cloth materials (``Scene.loomlight.key_light``) if set, else the first sun, else
    the first light; a sun gives its strength × colour, other lights their power × colour / (4π d²) at the
    world origin. Without lights: straight down from above, irradiance 1.
    """
    lights = [o for o in scene.objects if o.type == 'LIGHT']
    name = getattr(getattr(scene, "loomlight", None), "key_light", "")
    light = next((o for o in lights if o.name == name), None) or \
        next((o for o in lights if o.data.type == 'SUN'), None) or (lights[0] if lights else None)
    if light is None:
        return (0.0, 0.0, 1.0), (1.0, 1.0, 1.0)
    colour = np.asarray(light.data.color, dtype=np.float64)
    if light.data.type == 'SUN':
        direction = np.array(light.matrix_world.to_3x3().col[2][:3])
        return tuple(direction / np.linalg.norm(direction)), tuple(colour * light.data.energy)
    position = np.array(light.matrix_world.translation[:3])
    distance2 = max(float(position @ position), 1e-6)
    return tuple(position / np.sqrt(distance2)), tuple(colour * light.data.energy / (4 * np.pi * distance2))


def prepared(obj, depsgraph):
    """The object's :class:`slicer.SlicedVolume`, built on first use and cached."""
    key = _settings_key(obj)
    entry = _cache.get(obj.name)
    if entry is not None and entry[0] == key:
        return entry[1]
    s = obj.loomlight_volume
    prisms, _folded = mesh_prisms.object_prisms(obj, depsgraph, s.thickness, tiling=tuple(s.tiling),
                                                use_vertex_group=s.use_vertex_group, clamp=s.clamp_thickness)
    if s.shading == 'KNIT':
        knit, depth = volume_sources.load_knit(s, key_light(depsgraph.scene))
        volume = slicer.SlicedVolume(prisms, knit=knit, depth_voxels=depth)
    else:
        volume = slicer.SlicedVolume(prisms, volume_sources.load_levels(s))
    _cache[obj.name] = (key, volume)
    return volume


def draw_settings(s, scene=None) -> slicer.DrawSettings:
    """The drawing options of an object's settings (the light from ``scene``'s key light)."""
    direction = key_light(scene)[0] if scene is not None else (0.3, 0.3, 0.9)
    return slicer.DrawSettings(planes=s.planes, algorithm=s.algorithm, reject=s.reject,
                               shading=1 if s.shading == 'LIT' else 0, opacity_scale=s.opacity_scale,
                               light_direction=direction, mipmaps=s.mipmaps)


def draw_objects(context) -> None:
    """Draw every enabled, visible object's volume into the current viewport."""
    region = context.region_data
    if region is None:
        return
    view_projection = region.perspective_matrix
    forward = -np.array(region.view_matrix.inverted().col[2][:3])
    depsgraph = context.evaluated_depsgraph_get()
    gpu.state.depth_test_set('LESS_EQUAL')
    try:
        for obj in context.visible_objects:
            s = getattr(obj, "loomlight_volume", None)
            if s is None or not s.enabled or obj.type != 'MESH':
                continue
            try:
                prepared(obj, depsgraph).draw(view_projection, forward, draw_settings(s, context.scene))
                errors.pop(obj.name, None)
            except (LoomlightError, shaders.ShaderError) as e:
                errors[obj.name] = str(e)
    finally:
        gpu.state.depth_test_set('NONE')


def _draw() -> None:
    draw_objects(bpy.context)


def _on_depsgraph_update(scene, depsgraph) -> None:
    for update in depsgraph.updates:
        if isinstance(update.id, bpy.types.Object) and update.is_updated_geometry:
            _cache.pop(update.id.name, None)


@bpy.app.handlers.persistent
def on_load_post(*_args) -> None:
    """A file was opened: draw the volumes its objects ask for (or drop the handler)."""
    _cache.clear()
    sync()


def is_active() -> bool:
    """Whether the draw handler is installed."""
    return _handle is not None


def sync(context=None) -> None:
    """Install the handler when an object wants its volume drawn, remove it when none does."""
    global _handle
    wanted = any(getattr(o, "loomlight_volume", None) is not None and o.loomlight_volume.enabled
                 for o in bpy.data.objects)
    if wanted and _handle is None:
        _handle = bpy.types.SpaceView3D.draw_handler_add(_draw, (), 'WINDOW', 'POST_VIEW')
        bpy.app.handlers.depsgraph_update_post.append(_on_depsgraph_update)
    elif not wanted and _handle is not None:
        remove()


def remove() -> None:
    """Remove the handler and forget every cached volume and shader (unregister)."""
    global _handle
    if _handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_handle, 'WINDOW')
        _handle = None
    while _on_depsgraph_update in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(_on_depsgraph_update)
    _cache.clear()
    errors.clear()
    shaders.free()

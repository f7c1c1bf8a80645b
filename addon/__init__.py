"""Loomlight's Blender layer: everything that imports bpy.

``ops/`` operators · ``ui/`` panels and menus · ``data/`` settings, bundles
and tile objects · ``nodes/`` node-group builders and the materials using them.

Each module listed in :data:`MODULES` defines ``classes = (...)`` (registered
in order, unregistered in reverse) and may define ``menus``: pairs of a menu
class name in ``bpy.types`` and a draw function appended to it. Registration
errors are never swallowed: what was registered before the failure is undone
and the error re-raised, so a failed enable leaves nothing behind either.
"""

import bpy

from .data import asset_library, knit_settings, relocate, settings, slicing_settings
from .gpu import viewport
from .ops import add_tile, asset_fit, bake, bake_heightfield, jobs, knit, load_bundle, materials, slicing
from .ui import menus, panels, volume_panel

#: Modules in registration order: settings before what reads them, menus after their operators.
MODULES = (bake_heightfield, add_tile, settings, knit_settings, slicing_settings, load_bundle, materials, asset_fit,
           knit, bake, slicing, panels, volume_panel, menus)

# What register() did, undone by unregister() in reverse (makes both repeatable).
_registered_classes: list[type] = []
_appended_menus: list[tuple[type, object]] = []


def register() -> None:
    """Register every module's classes, then append its menu entries."""
    if _registered_classes or _appended_menus:
        unregister()  # a second register() without unregister() starts over cleanly
    try:
        for module in MODULES:
            for cls in module.classes:
                bpy.utils.register_class(cls)
                _registered_classes.append(cls)
        for module in MODULES:
            for menu_name, draw in getattr(module, "menus", ()):
                menu = getattr(bpy.types, menu_name)
                menu.append(draw)
                _appended_menus.append((menu, draw))
        # Moved bundles are found (or reported) whenever a file is opened.
        bpy.app.handlers.load_post.append(relocate.on_load_post)
        bpy.app.handlers.load_post.append(viewport.on_load_post)
        asset_library.register()  # Preferences › Asset Libraries › Loomlight Cloth, where assets/ was built
    except BaseException:
        unregister()
        raise


def unregister() -> None:
    """Cancel running jobs, remove the load handler and menu entries, unregister classes in reverse order."""
    jobs.cancel_all()
    asset_library.unregister()
    viewport.remove()
    while viewport.on_load_post in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(viewport.on_load_post)
    while relocate.on_load_post in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(relocate.on_load_post)
    while _appended_menus:
        menu, draw = _appended_menus.pop()
        menu.remove(draw)
    while _registered_classes:
        bpy.utils.unregister_class(_registered_classes.pop())

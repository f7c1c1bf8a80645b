"""Loomlight's Blender layer: everything that imports bpy.

Each module listed in :data:`MODULES` defines ``classes = (...)`` (registered
in order, unregistered in reverse) and may define ``menus``: pairs of a menu
class name in ``bpy.types`` and a draw function appended to it. Registration
errors are never swallowed: what was registered before the failure is undone
and the error re-raised, so a failed enable leaves nothing behind either.
"""

import bpy

from . import jobs, operators, tiles
from . import bake_ops, bundles, lod, materials, nodes_common, nodes_heightfield, panels, properties

#: Modules in registration order.
MODULES = (jobs, operators, tiles,
           properties, nodes_common, nodes_heightfield, lod, bundles, materials, bake_ops, panels)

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
    except BaseException:
        unregister()
        raise


def unregister() -> None:
    """Cancel running jobs, remove menu entries, unregister classes in reverse order."""
    jobs.cancel_all()
    while _appended_menus:
        menu, draw = _appended_menus.pop()
        menu.remove(draw)
    while _registered_classes:
        bpy.utils.unregister_class(_registered_classes.pop())

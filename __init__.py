"""Loomlight: cloth rendering from precomputed micro-geometry light transport.

The repository root is the extension package; inside Blender it is imported
as ``bl_ext.<repo>.loomlight``. Only :func:`register` and :func:`unregister`
live here and they import ``addon`` (the bpy layer) lazily, so importing this
package stays cheap and bpy-free. ``precompute`` is the bpy-free backend; the
command line imports it as a top-level package and never imports this file.
"""


def register() -> None:
    """Register the add-on's classes and menu entries (called by Blender on enable)."""
    from . import addon

    addon.register()


def unregister() -> None:
    """Undo :func:`register`, cancelling running jobs first (called by Blender on disable)."""
    from . import addon

    addon.unregister()

"""The extension's ``assets/`` folder as the asset library "Loomlight Cloth" (Preferences → File Paths).

``make assets`` (``python -m precompute assets``) writes the library into
``assets/`` of the extension package: ``Loomlight Cloth.blend``, its
catalogs and the bundles. On enable, :func:`register` adds an entry of the
preferences' asset libraries pointing at that folder — only when the .blend
is there: a release built without assets, or a source checkout where
``make assets`` was not run, registers nothing, and the Loomlight panel says
how to build it (:func:`status`). On disable, :func:`unregister` removes
exactly the entry it added (found again by name and folder); an entry the
user made by hand for the same folder is left alone. Both are repeatable.

The library imports by **Append**: a dropped material becomes a local copy
the artist can edit (Link works too, see ``addon/nodes/asset_inputs.py``).
"""

from __future__ import annotations

import os
from pathlib import Path

import bpy

__all__ = ["LIBRARY_NAME", "BLEND_NAME", "IMPORT_METHOD", "library_folder", "library_entry", "register",
           "unregister", "status", "BUILD_HINT"]

#: Name of the asset library (the backend's ``precompute.library.LIBRARY_NAME``; a test keeps them equal).
LIBRARY_NAME = "Loomlight Cloth"
#: The library's .blend inside the folder.
BLEND_NAME = f"{LIBRARY_NAME}.blend"
#: How the Asset Browser brings a material in by default.
IMPORT_METHOD = 'APPEND'
#: What to do where the library was not built.
BUILD_HINT = "run `make assets` in the Loomlight source folder (or install a release that has assets)"

#: The folder this session registered (None: nothing registered).
_registered: list[str] = []


def library_folder() -> Path:
    """The ``assets/`` folder of the extension package (the folder above ``addon/``)."""
    return Path(__file__).resolve().parents[2] / "assets"


def _same(a: str, b: str) -> bool:
    return os.path.normcase(os.path.normpath(bpy.path.abspath(a))) == os.path.normcase(os.path.normpath(b))


def library_entry(folder=None):
    """The preferences' asset library entry named :data:`LIBRARY_NAME` for ``folder`` (default ours), or None."""
    folder = str(library_folder() if folder is None else folder)
    libs = bpy.context.preferences.filepaths.asset_libraries
    return next((lib for lib in libs if lib.name.startswith(LIBRARY_NAME) and _same(lib.path, folder)), None)


def register() -> None:
    """Add the asset library entry for :func:`library_folder` where the library's .blend exists."""
    folder = library_folder()
    if _registered or not (folder / BLEND_NAME).is_file():
        return
    libs = bpy.context.preferences.filepaths.asset_libraries
    if any(_same(lib.path, str(folder)) and not lib.name.startswith(LIBRARY_NAME) for lib in libs):
        return  # the user listed the folder under a name of their own: theirs to keep
    lib = library_entry(folder)
    if lib is None:
        lib = libs.new(name=LIBRARY_NAME, directory=str(folder))
    lib.import_method = IMPORT_METHOD
    _registered.append(lib.name)


def unregister() -> None:
    """Remove the entry :func:`register` added (nothing when it added none)."""
    while _registered:
        name = _registered.pop()
        libs = bpy.context.preferences.filepaths.asset_libraries
        lib = next((x for x in libs if x.name == name and _same(x.path, str(library_folder()))), None)
        if lib is not None:
            libs.remove(lib)


def status() -> tuple:
    """(text, icon) for the panel: where the library is registered, or how to build it."""
    folder = library_folder()
    if not (folder / BLEND_NAME).is_file():
        return f"No cloth asset library: {BUILD_HINT}", 'INFO'
    lib = library_entry(folder)
    if lib is None:
        return f"Cloth asset library at {folder} (not registered: enable the extension again)", 'INFO'
    return f"Asset Browser › {lib.name}: drag a material onto a garment, then Fit to Garment", 'ASSET_MANAGER'

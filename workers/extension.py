"""The extension's source tree loaded as package ``loomlight`` in a worker (as Blender would load it)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

__all__ = ["PACKAGE", "load_extension"]

#: Package name the source tree is imported under (Blender uses bl_ext.<repo>.loomlight).
PACKAGE = "loomlight"


def load_extension(register: bool = True):
    """Import the folder above ``workers`` as ``loomlight`` (once) and optionally register it; returns it."""
    if PACKAGE in sys.modules:
        return sys.modules[PACKAGE]
    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location(PACKAGE, root / "__init__.py",
                                                  submodule_search_locations=[str(root)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = module
    spec.loader.exec_module(module)
    if register:
        module.register()
    return module

"""Loomlight's precompute backend: cloth micro-geometry light transport without bpy.

The package runs on Python 3.11 and 3.13 with numpy, embreex, xatlas and
OpenImageIO only. It is imported as a top-level package by the command line
(``python -m precompute``) and as ``bl_ext.<repo>.loomlight.precompute``
inside Blender, so every import inside it is relative.
"""

__version__ = "0.1.0"

from .core.errors import LoomlightError  # noqa: E402,F401

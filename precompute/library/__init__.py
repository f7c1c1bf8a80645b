"""The cloth asset library (``python -m precompute assets``, ``make assets``; docs/user-guide.md).

- :mod:`.plan`: presets → library entries, catalogs (stable UUIDs), the material level of a bundle;
- :mod:`.build`: bake the presets through the batch, then write the .blend in the Blender worker
  ``workers/asset_library.py``, atomically.
"""

from .build import PREVIEW_SIZE, LibraryResult, build_library
from .plan import BLEND_NAME, BUNDLES_DIR, CATALOG_FILE, CATALOGS, LIBRARY_NAME, Entry, catalog_id, catalog_of, \
    catalogs_text, material_level, plan_entries, scaled_preset

__all__ = ["PREVIEW_SIZE", "LibraryResult", "build_library", "BLEND_NAME", "BUNDLES_DIR", "CATALOG_FILE",
           "CATALOGS", "LIBRARY_NAME", "Entry", "catalog_id", "catalog_of", "catalogs_text", "material_level",
           "plan_entries", "scaled_preset"]

"""Bundles: a directory ``NAME.loom/`` with ``bundle.json`` and OpenEXR files.

The format is documented in ``docs/bundle-format.md``.

* :mod:`.layout` — names (``FORMAT``, ``SCHEMA``, ``MANIFEST``, ``SUFFIX``) and
  the atlas and table-image packing helpers;
* :mod:`.writer` — :func:`check_output` and :class:`BundleWriter` (atomic:
  a temporary sibling renamed into place, an existing bundle replaced only
  when asked);
* :mod:`.schema` — the documented schema of ``bundle.json`` (top level here,
  each product's ``ENTRY`` in its codec), checked by :func:`open`;
* :mod:`.reader` — :func:`open` and :class:`Bundle` (every product read is
  checked against its entry: channels, size, finite values);
* :mod:`.deep_check` — ``inspect --deep``: every pixel of every file;
* :mod:`.products` — one codec per product, looked up by product name;
* :mod:`.contact_sheet` — a PNG overview of a bundle.
"""

from __future__ import annotations

from .layout import (FORMAT, MANIFEST, SCHEMA, SUFFIX, TABLE_WIDTH, atlas_layout, from_atlas, from_table_image,
                     table_width, to_atlas, to_table_image)
from .reader import Bundle, open
from .writer import BundleWriter, check_output

__all__ = [
    "FORMAT", "MANIFEST", "SCHEMA", "SUFFIX", "TABLE_WIDTH",
    "Bundle", "BundleWriter", "atlas_layout", "check_output", "from_atlas", "from_table_image", "open",
    "table_width", "to_atlas", "to_table_image",
]

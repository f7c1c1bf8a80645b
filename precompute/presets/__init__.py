"""Fabric presets: TOML files describing a tile, its materials and bake settings.

A preset is data, never code: :func:`load` parses the TOML, :func:`from_dict`
checks it against schema version 1 and returns frozen records. Validation
collects every problem (unknown keys with a "did you mean" hint, wrong types —
a boolean is not an integer —, out-of-range values, bad pattern matrices,
missing required keys, materials the generator needs but the preset does not
define) and raises them together as one
:class:`~precompute.core.errors.PresetError`. The schema is documented in
``docs/presets.md``; bundled presets live in ``presets/`` (:func:`bundled`).

A preset names exactly one geometry table: ``[heightfield]`` (a
heightfield tile, which :func:`~precompute.bake.bake_preset` bakes),
``[weave]`` (:class:`~precompute.geometry.weave.WeaveSpec`) or ``[knit]``
(:class:`~precompute.geometry.knit.KnitSpec`); the yarn tiles take an optional
``[yarn]`` table (:class:`~precompute.geometry.yarn.YarnSpec`: plies, fibres,
twist) and ``[mesh]`` settings (:class:`MeshSettings`: tube sides or the
implicit mesher). :attr:`Preset.kind` says which; :meth:`Preset.tile` gives
the heightfield, :meth:`Preset.cloth` the yarns and strands,
:meth:`Preset.mesh` a triangle mesh of any kind.

Modules: :mod:`.records` (the tables' records), :mod:`.preset` (the
validated :class:`Preset`), :mod:`.validation` (:func:`from_dict`),
:mod:`.loading` (:func:`load`, :func:`find`, the bundled presets).
"""

from .loading import DEFAULT_PRESET, PRESETS_DIR, bundled, find, load
from .preset import KINDS, SCHEMA_VERSION, Preset, heightfield_mesh_tile
from .records import (RESOLUTION_MAX, RESOLUTION_MIN, BakeSettings, HeightfieldSpec, MaterialSpec, MeshSettings,
                      TileFileSpec)
from .validation import NAME_PATTERN, from_dict

__all__ = [
    "SCHEMA_VERSION",
    "PRESETS_DIR",
    "DEFAULT_PRESET",
    "RESOLUTION_MIN",
    "RESOLUTION_MAX",
    "NAME_PATTERN",
    "MaterialSpec",
    "BakeSettings",
    "HeightfieldSpec",
    "MeshSettings",
    "TileFileSpec",
    "KINDS",
    "Preset",
    "heightfield_mesh_tile",
    "load",
    "from_dict",
    "bundled",
    "find",
]

"""What goes into the cloth asset library: one entry per preset, its catalog, its material level.

The library is a folder (``docs/user-guide.md``, "Cloth asset library")::

    assets/
      Loomlight Cloth.blend        one ready material per preset, each marked as an asset
      blender_assets.cats.txt      the catalogs Woven / Knitted / Heightfield
      bundles/NAME.loom            the bundles the materials read (relative paths: the folder can move)

:func:`catalog_of` sorts a preset into a catalog by its kind, :func:`catalog_id`
gives each catalog a UUID derived from its name (stable across builds, so
assets keep their catalog when the library is rebuilt), :func:`catalogs_text`
writes Blender's catalog definition file and :func:`material_level` picks the
best material a bundle can make (volume > SVBRDF > BTF > heightfield).
:func:`scaled_preset` shrinks a preset's sample counts for quick test
libraries.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from pathlib import Path

from .. import presets
from ..bench.batch import toml_text
from ..core.errors import InputError

__all__ = ["LIBRARY_NAME", "BLEND_NAME", "CATALOG_FILE", "BUNDLES_DIR", "CATALOGS", "LEVELS", "Entry",
           "catalog_of", "catalog_id", "catalogs_text", "material_level", "scaled_preset", "scaled_settings",
           "plan_entries"]

#: The asset library's name (Preferences → File Paths → Asset Libraries) and the .blend's stem.
LIBRARY_NAME = "Loomlight Cloth"
#: The library's .blend file inside the library folder.
BLEND_NAME = f"{LIBRARY_NAME}.blend"
#: Blender's catalog definition file, next to the .blend.
CATALOG_FILE = "blender_assets.cats.txt"
#: Folder of the bundles inside the library folder.
BUNDLES_DIR = "bundles"
#: Catalogs, in the order the file lists them: preset kind → catalog (:func:`catalog_of`).
CATALOGS = ("Woven", "Knitted", "Heightfield")
#: Material levels from best to plainest, as ``loomlight.apply_material`` names them.
LEVELS = ("VOLUME", "SVBRDF", "BTF", "HEIGHTFIELD")
#: Namespace of the catalog UUIDs (uuid5 of the catalog's name in it).
CATALOG_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "https://loomlight/asset-catalogs")
#: Smallest counts a scaled preset keeps (:func:`scaled_settings`).
SCALE_FLOORS = {"directions": 16, "brdf_lights": 4, "brdf_views": 4, "btf_views": 4, "btf_lights": 4,
                "btf_resolution": 8, "shadow_regions": 4}


@dataclass(frozen=True)
class Entry:
    """One asset of the library: a preset, the bundle it bakes into and the catalog it goes to.

    Attributes
    ----------
    name : str
        The preset's (and bundle's) name; the material is ``"Loomlight <name>"`` plus its level's suffix.
    preset : Path
        The preset file baked (a scaled copy for a scaled library).
    source : Path
        The preset file named by the user (what the asset description cites).
    catalog : str
        One of :data:`CATALOGS`.
    description : str
        The preset's description (the asset's description in the Asset Browser).
    """

    name: str
    preset: Path
    source: Path
    catalog: str
    description: str

    @property
    def bundle(self) -> str:
        """The bundle's path relative to the library folder (``bundles/NAME.loom``)."""
        return f"{BUNDLES_DIR}/{self.name}.loom"


def catalog_of(preset) -> str:
    """The catalog of a loaded preset: knits → Knitted, heightfields → Heightfield, weaves and tiles → Woven."""
    kind = getattr(preset, "kind", "heightfield")
    return {"knit": "Knitted", "heightfield": "Heightfield"}.get(kind, "Woven")


def catalog_id(name: str) -> str:
    """The catalog's UUID (text): uuid5 of its name, the same in every build."""
    return str(uuid.uuid5(CATALOG_NAMESPACE, name))


def catalogs_text(names=CATALOGS) -> str:
    """Blender's ``blender_assets.cats.txt`` (version 1) defining the catalogs ``names`` at the top level."""
    lines = ["# This is an Asset Catalog Definition file for Blender.",
             "#",
             "# Empty lines and lines starting with `#` will be ignored.",
             "# The first non-ignored line should be the version indicator.",
             '# Other lines are of the format "UUID:catalog/path/for/assets:simple catalog name"',
             "# Written by `python -m precompute assets` (Loomlight); the UUIDs derive from the names.",
             "",
             "VERSION 1",
             ""]
    lines += [f"{catalog_id(n)}:{n}:{n}" for n in names]
    return "\n".join(lines) + "\n"


def material_level(products) -> str:
    """The best material level the bundle products ``products`` (names) make: one of :data:`LEVELS`.

    A ``volume`` product gives the knit volume, an ``svbrdf`` the fitted
    SVBRDF, a ``btf`` the BTF cloth; every bundle makes heightfield cloth.
    """
    names = set(products)
    for level, product in (("VOLUME", "volume"), ("SVBRDF", "svbrdf"), ("BTF", "btf")):
        if product in names:
            return level
    return "HEIGHTFIELD"


def scaled_settings(preset, scale: float) -> dict:
    """The ``[bake]`` counts (and heightfield resolution, knit relaxation) of ``preset`` times ``scale``.

    Parameters
    ----------
    preset : Preset
    scale : float
        In (0, 1]; counts are rounded and kept at :data:`SCALE_FLOORS` at least (never above the original).

    Returns
    -------
    dict
        The preset as :meth:`Preset.to_dict` gives it, with the counts changed.
    """
    data = preset.to_dict()
    bake = data["bake"]
    mesh = getattr(preset, "kind", "heightfield") != "heightfield"
    for key, floor in SCALE_FLOORS.items():
        if key in bake or (mesh and hasattr(preset.bake, key)):  # mesh-only counts at their defaults too
            value = int(getattr(preset.bake, key))
            bake[key] = min(value, max(floor, int(round(value * scale))))
    hf = data.get("heightfield")
    if hf is not None and hf.get("resolution") is not None:
        hf["resolution"] = [min(int(r), max(16, int(round(r * scale)))) for r in hf["resolution"]]
    knit = data.get("knit")
    if knit is not None and knit.get("relax_iterations"):
        knit["relax_iterations"] = max(50, int(round(knit["relax_iterations"] * scale)))
    return data


def _tables(prefix: str, table: dict, out: dict) -> None:
    """Flatten a nested preset table into ``out``: dotted table name → its plain values (arrays of tables kept)."""
    plain, subs = {}, []
    for key, value in table.items():
        if value is None:
            continue
        if isinstance(value, dict):
            subs.append((f"{prefix}.{key}", value))
        else:
            plain[key] = list(value) if isinstance(value, tuple) else value
    out[prefix] = plain
    for name, sub in subs:
        _tables(name, sub, out)


def scaled_preset(preset, scale: float) -> str:
    """TOML text of ``preset`` with its counts scaled (:func:`scaled_settings`); loads back to a valid preset."""
    data = scaled_settings(preset, scale)
    tables: dict = {}
    for key, value in data.items():
        if key in ("schema", "name", "description"):
            continue
        if isinstance(value, list):  # [[materials]]
            tables[key] = [{k: v for k, v in m.items() if v is not None} for m in value]
        else:
            _tables(key, value, tables)
    return toml_text(data["name"], tables)


def plan_entries(files, work_dir=None, scale: float = 1.0) -> list:
    """The library entries of preset files ``files`` (scaled copies written into ``work_dir``).

    Parameters
    ----------
    files : sequence of path-like
        Preset files or bundled preset names.
    work_dir : path-like, optional
        Where scaled presets are written (required when ``scale < 1``).
    scale : float
        In (0, 1]; 1 bakes the presets as they are.

    Returns
    -------
    list of Entry
        In the order given.

    Raises
    ------
    PresetError
        A preset that does not load (the first, with every problem it has).
    InputError
        No presets, a scale out of range, or two presets of one name (they would share a bundle).
    """
    if not 0.0 < scale <= 1.0:
        raise InputError(f"--scale must be in (0, 1], got {scale:g}")
    if not files:
        raise InputError("no presets to build the library from")
    entries, seen = [], {}
    for f in files:
        source = presets.find(f).absolute()
        loaded = presets.load(source)
        if loaded.name in seen:
            raise InputError(f"presets {seen[loaded.name]} and {source} are both named {loaded.name!r}: "
                             "one bundle each is needed; rename one")
        seen[loaded.name] = source
        baked = source
        if scale < 1.0:
            baked = Path(work_dir) / f"{loaded.name}.toml"
            baked.write_text(scaled_preset(loaded, scale), encoding="utf-8")
            presets.load(baked)  # the copy must load like the original
        entries.append(Entry(loaded.name, baked, source, catalog_of(loaded), loaded.description or ""))
    return entries

"""Checking preset data (a parsed TOML document) against schema version 1, every problem at once."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Optional

from ..core.errors import InputError, PresetError
from ..core.limits import MAX_MATERIALS, MAX_NESTING, nesting_depth
from ..core.schema import Rule, coerce, describe, did_you_mean, record_problems
from ..geometry.heightfields import GENERATORS, image_info, material_count
from ..geometry.knit import KnitSpec
from ..geometry.weave import WeaveSpec, weave_skeleton
from ..geometry.yarn import YarnSpec
from ..volume.chart import read_chart
from ..volume.settings import VolumeSettings
from .drafts import apply_wif, draft_materials
from .preset import KINDS, SCHEMA_VERSION, Preset
from .records import (EXTENT_RULE, RESOLUTION_MAX, RESOLUTION_MIN, RESOLUTION_RULE, BakeSettings, HeightfieldSpec,
                      MaterialSpec, MeshSettings, TileFileSpec)
from .textile import split

__all__ = ["NAME_PATTERN", "from_dict"]

#: What a preset's ``name`` must look like.
NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]*\Z")
_TOP_KEYS = ("schema", "name", "description", "heightfield", "weave", "knit", "tile", "yarn", "mesh", "materials",
             "bake", "volume")
_HEIGHTFIELD_KEYS = ("generator", "resolution", "extent", "periodic")


def from_dict(data, path: str = "<preset>", *, base_dir=None) -> Preset:
    """Validate preset data (a parsed TOML document).

    Parameters
    ----------
    data : Mapping
        The document.
    path : str
        Where it came from, for messages.
    base_dir : str or os.PathLike, optional
        Folder that relative image paths are resolved against; default the
        folder of ``path`` when that is a file, else the working directory.

    Returns
    -------
    Preset

    Raises
    ------
    PresetError
        Every problem found, in schema order.
    """
    if base_dir is None:
        base_dir = Path(path).parent if path != "<preset>" else Path.cwd()
    if not isinstance(data, Mapping):
        raise PresetError(path, [f"a preset must be a table, got {describe(data)}"])
    if nesting_depth(data) > MAX_NESTING:
        raise PresetError(path, [f"arrays and tables are nested deeper than the limit of {MAX_NESTING} levels"])
    problems: list = []
    for key in data:
        if key not in _TOP_KEYS:
            problems.append(f"{key}: unknown key{did_you_mean(key, _TOP_KEYS)}")

    schema = _required(data, "schema", Rule("integer"), problems)
    if schema is not None and schema != SCHEMA_VERSION:
        problems.append(f"schema: unsupported version {schema}; this Loomlight reads schema {SCHEMA_VERSION}")
    name = _required(data, "name", Rule("string"), problems)
    if name is not None and not NAME_PATTERN.match(name):
        problems.append(f"name: {name!r} must match [a-z0-9][a-z0-9_-]* (lower case letters, digits, '_' and '-')")
    description = ""
    if "description" in data:
        description, ps = coerce(Rule("string"), data["description"])
        problems += [f"description: {msg}" for _, msg in ps]

    kinds = [k for k in KINDS if k in data]
    if len(kinds) > 1:
        problems.append(f"{', '.join(kinds)}: a preset has exactly one geometry table, got "
                        f"{' and '.join(f'[{k}]' for k in kinds)}")
    kind = kinds[0] if kinds else None
    heightfield, generator, weave, knit, yarn, mesh = None, None, None, None, None, None
    used = None  # (material ids the tile uses, what uses them)
    if kind is None:
        problems.append("heightfield: missing required table [heightfield]")  # or [weave] / [knit] (docs)
    for k in kinds:
        if not isinstance(data[k], Mapping):
            problems.append(f"{k}: expected a table, got {describe(data[k])}")
            kinds = [q for q in kinds if q != k]
    if "heightfield" in kinds:
        heightfield, generator = _heightfield(data["heightfield"], problems, Path(base_dir))
        if generator is not None:
            used = (material_count(generator) - 1, f"generator {generator!r}")
    tables = {k: data[k] for k in ("yarn", "mesh") if k in data}
    textile, draft = None, None
    for k in ("weave", "knit"):
        if k not in kinds:
            continue
        table = data[k]
        if k == "weave":
            table, draft, ps = apply_wif(table, Path(base_dir))
            problems += ps
        yarn_table = tables.get("yarn") if isinstance(tables.get("yarn"), Mapping) else None
        textile, table, rest, ps = split(k, table, yarn_table)
        problems += ps
        if yarn_table is not None:
            tables["yarn"] = rest
        if k == "weave":
            weave, used = _weave(table, problems)
        else:
            knit, used = _knit(table, problems)
    tile_file = _tile_file(data["tile"], problems, Path(base_dir)) if "tile" in kinds else None
    for key, cls in (("yarn", YarnSpec), ("mesh", MeshSettings)):
        if key not in tables:
            continue
        if kind in ("heightfield", "tile") or kind is None:
            problems.append(f"{key}: a [{key}] table belongs to [weave] and [knit] presets"
                            + (f", not to [{kind}] ones" if kind is not None else ""))
        elif not isinstance(tables[key], Mapping):
            problems.append(f"{key}: expected a table, got {describe(tables[key])}")
        else:
            values, ps = record_problems(cls, tables[key], key)
            problems += ps
            if not ps:
                obj = cls(**values)
                if key == "yarn":
                    yarn = obj
                else:
                    mesh = obj
    if weave is not None and len(kinds) == 1:
        # The yarns must not interpenetrate (a strong crimp with thick yarns); building
        # the bare centrelines (not relaxed) is cheap.
        try:
            weave_skeleton(weave)
        except InputError as exc:
            problems.append(str(exc))

    if draft is not None and "materials" not in data:
        materials = _materials(draft_materials(draft), True, problems)
    else:
        materials = _materials(data.get("materials", None), "materials" in data, problems)
    if used is not None and materials is not None:
        # Checked even when the rest of the tile table is broken: the ids are known.
        top, what = used
        need = top + 1
        if len(materials) < need:
            problems.append(f"materials: {what} uses material ids 0..{need - 1}, "
                            f"so it needs {need} [[materials]] entries; {len(materials)} defined")

    if "bake" not in data:
        bake_values = {}
    elif not isinstance(data["bake"], Mapping):
        problems.append(f"bake: expected a table, got {describe(data['bake'])}")
        bake_values = None
    else:
        bake_values, ps = record_problems(BakeSettings, data["bake"], "bake")
        problems += ps

    volume = _volume(data, kind, bake_values, Path(base_dir), problems, materials)
    if (bake_values or {}).get("svbrdf") and kind == "heightfield":
        problems.append("bake.svbrdf: the SVBRDF is acquired from a mesh tile (thesis 8): it belongs to [weave], "
                        "[knit] or [tile] presets, not to [heightfield] ones")
    if problems:
        raise PresetError(path, problems)
    bake = BakeSettings(**bake_values)
    return Preset(schema, name, description, heightfield, tuple(materials), bake, weave, knit, yarn, mesh, tile_file,
                  textile, volume)


def _volume(data: Mapping, kind, bake_values, base_dir: Path, problems: list,
            materials) -> Optional[VolumeSettings]:
    """The ``[volume]`` table (knit volumes, thesis 9): a chart path resolved against the preset's folder and
    read against the palette of ``[[materials]]``."""
    wants = bool((bake_values or {}).get("volume"))
    if ("volume" in data or wants) and kind in ("heightfield", "tile"):
        what = "[volume] table" if "volume" in data else "bake.volume"
        problems.append(f"volume: a knit volume is built from yarns: the {what} belongs to [knit] (or [weave]) "
                        f"presets, not to [{kind}] ones")
        return None
    if "volume" not in data:
        return None
    if not isinstance(data["volume"], Mapping):
        problems.append(f"volume: expected a table, got {describe(data['volume'])}")
        return None
    values, ps = record_problems(VolumeSettings, data["volume"], "volume")
    problems += ps
    if ps:
        return None
    if values.get("chart"):
        if kind != "knit":
            problems.append(f"volume.chart: a stitch colour chart belongs to [knit] presets, not to [{kind}] ones")
            return None
        chart = Path(values["chart"]).expanduser()
        values["chart"] = str(chart if chart.is_absolute() else (base_dir / chart))
        if materials is not None:
            try:
                read_chart(values["chart"], palette=[m.albedo for m in materials], names=[m.name for m in materials])
            except InputError as exc:
                problems.append(f"volume.chart: {exc}")
                return None
    return VolumeSettings(**values)


_TILE_KEYS = ("file", "period", "units")


def _tile_file(table: Mapping, problems: list, base_dir: Path) -> Optional[TileFileSpec]:
    """The ``[tile]`` table (a mesh file and an optional period), or None when it has problems."""
    start = len(problems)
    for key in table:
        if key not in _TILE_KEYS:
            problems.append(f"tile.{key}: unknown key{did_you_mean(key, _TILE_KEYS)}")
    file = None
    if "file" not in table:
        problems.append("tile.file: missing required key")
    else:
        value, ps = coerce(Rule("path"), table["file"])
        problems += [f"tile.file: {msg}" for _, msg in ps]
        if not ps:
            path = Path(value)
            path = path if path.is_absolute() else (base_dir / path)
            if path.suffix.lower() not in (".ply", ".obj"):
                problems.append(f"tile.file: expected a .ply or .obj mesh, got {path.name!r}")
            elif not path.is_file():
                problems.append(f"tile.file: {path} does not exist")
            file = str(path.absolute())
    period = None
    if "period" in table:
        period, ps = coerce(EXTENT_RULE, table["period"])
        problems += [f"tile.period{sub}: {msg}" for sub, msg in ps]
    units = None
    if "units" in table:
        units, ps = coerce(Rule("choice", choices=("m",)), table["units"])
        problems += [f"tile.units: {msg}" for _, msg in ps]
    if len(problems) > start:
        return None
    return TileFileSpec(file, None if period is None else tuple(float(v) for v in period), units)


def _weave(table: Mapping, problems: list):
    """(WeaveSpec or None, (highest material id, what uses it) or None) of a ``[weave]`` table."""
    values, ps = WeaveSpec.problems(table, "weave")
    problems += ps
    ids = [i for key in ("warp_materials", "weft_materials") if key in values for i in values[key]]
    used = (max(ids), "[weave] warp_materials/weft_materials") if ids else None
    if ps:
        return None, used
    return WeaveSpec(**values), used


def _knit(table: Mapping, problems: list):
    """(KnitSpec or None, (highest material id, what uses it) or None) of a ``[knit]`` table."""
    ps = KnitSpec.problems(table, "knit")
    problems += ps
    rows = table.get("row_materials")
    if isinstance(rows, list) and rows and all(isinstance(v, int) and not isinstance(v, bool) for v in rows):
        used = (max(rows), "[knit] row_materials")
    else:
        ids = [table.get(k, KnitSpec.__dataclass_fields__[k].default) for k in ("leg_material", "loop_material")]
        ids = [v for v in ids if isinstance(v, int) and not isinstance(v, bool)]
        used = (max(ids), "[knit] leg_material/loop_material") if ids else None
    if ps:
        return None, used
    return KnitSpec(**dict(table)), used


def _required(data: Mapping, key: str, rule: Rule, problems: list):
    if key not in data:
        problems.append(f"{key}: missing required key")
        return None
    value, ps = coerce(rule, data[key])
    problems += [f"{key}{sub}: {msg}" for sub, msg in ps]
    return None if ps else value


def _heightfield(table: Mapping, problems: list, base_dir: Path):
    """(HeightfieldSpec or None when it has problems, the generator name or None)."""
    start = len(problems)
    generator = None
    if "generator" not in table:
        problems.append("heightfield.generator: missing required key")
    else:
        g = table["generator"]
        if isinstance(g, str) and g in GENERATORS:
            generator = g
        else:
            problems.append(f"heightfield.generator: must be one of {', '.join(repr(n) for n in GENERATORS)}, "
                            f"got {describe(g)}{did_you_mean(g, GENERATORS)}")

    for key in table:
        if key in _HEIGHTFIELD_KEYS or key == generator:
            continue
        if key in GENERATORS:
            if generator is not None:
                problems.append(f"heightfield.{key}: parameters for generator {key!r}, but the generator is "
                                f"{generator!r}; give only [heightfield.{generator}]")
            continue  # with an unknown generator this may well be the intended one: no second complaint
        problems.append(f"heightfield.{key}: unknown key{did_you_mean(key, _HEIGHTFIELD_KEYS + tuple(GENERATORS))}")

    resolution = None
    if "resolution" in table:
        resolution, ps = coerce(RESOLUTION_RULE, table["resolution"])
        problems += [f"heightfield.resolution{sub}: {msg}" for sub, msg in ps]
    elif generator != "image":
        problems.append("heightfield.resolution: missing required key ([H, W]: rows along y, columns along x)")
    extent = (1.0, 1.0)
    if "extent" in table:
        extent, ps = coerce(EXTENT_RULE, table["extent"])
        problems += [f"heightfield.extent{sub}: {msg}" for sub, msg in ps]
    periodic = True
    if "periodic" in table:
        periodic, ps = coerce(Rule("boolean"), table["periodic"])
        problems += [f"heightfield.periodic: {msg}" for _, msg in ps]

    params = None
    if generator is not None:
        gen = GENERATORS[generator]
        where = f"heightfield.{generator}"
        sub = table.get(generator, {})
        if not isinstance(sub, Mapping):
            problems.append(f"{where}: expected a table of {generator} parameters, got {describe(sub)}")
        else:
            values, ps = record_problems(gen.params, sub, where)
            problems += ps
            if not ps and generator == "image":
                ps = _image_problems(values, resolution, base_dir, where)
                problems += ps
            if not ps:
                params = gen.params(**values)

    if len(problems) > start or params is None:
        return None, generator
    return HeightfieldSpec(generator, params, resolution, extent, periodic), generator


def _image_problems(values: dict, resolution, base_dir: Path, where: str) -> list:
    """Resolve ``file`` against the preset's folder (in place) and check the image's header."""
    file = os.path.expanduser(values["file"])
    if not os.path.isabs(file):
        file = os.path.join(str(base_dir), file)
    file = os.path.abspath(file)
    values["file"] = file
    try:
        h, w, c = image_info(file)
    except InputError as exc:
        return [f"{where}.file: {exc}"]
    problems = []
    if values["channel"] >= c:
        problems.append(f"{where}.channel: the image has {c} channel{'s' if c != 1 else ''}, "
                        f"channel {values['channel']} does not exist")
    if resolution is not None and tuple(resolution) != (h, w):
        problems.append(f"heightfield.resolution: [{resolution[0]}, {resolution[1]}] differs from the image's "
                        f"[{h}, {w}] (H, W); omit it or match the image")
    if not (RESOLUTION_MIN <= h <= RESOLUTION_MAX and RESOLUTION_MIN <= w <= RESOLUTION_MAX):
        problems.append(f"{where}.file: the image is {h}×{w}; each side must be in "
                        f"{RESOLUTION_MIN}..{RESOLUTION_MAX}")
    return problems


def _materials(value, present: bool, problems: list) -> Optional[list]:
    if not present:
        problems.append("materials: missing required [[materials]] entries")
        return None
    if not isinstance(value, list) or not all(isinstance(m, Mapping) for m in value):
        problems.append(f"materials: expected an array of tables ([[materials]]), got {describe(value)}")
        return None
    if not value:
        problems.append("materials: at least one [[materials]] entry is required")
        return None
    if len(value) > MAX_MATERIALS:
        problems.append(f"materials: {len(value)} [[materials]] entries, more than the limit of {MAX_MATERIALS}")
        return None
    out, ok, seen = [], True, {}
    for k, table in enumerate(value):
        values, ps = record_problems(MaterialSpec, table, f"materials[{k}]")
        problems += ps
        name = values.get("name")
        if isinstance(name, str) and name in seen:
            problems.append(f"materials[{k}].name: {name!r} is already the name of materials[{seen[name]}]")
            ps = ps or ["duplicate"]
        elif isinstance(name, str):
            seen[name] = k
        if ps:
            ok = False
        else:
            out.append(MaterialSpec(**values))
    # The count matters for the coverage check even if an entry is broken.
    return out if ok else [None] * len(value)

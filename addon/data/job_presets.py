"""Job presets: the preset file a bake job runs, written from the scene's settings.

:func:`job_preset` copies a fabric preset with the panel's overrides,
:func:`tile_object_preset` writes a ``[tile]`` preset for a tile object as
it is now, :func:`heightfield_preset_toml` a heightfield preset for an image;
:func:`toml_value` and :func:`toml_document` write the TOML. Every preset
written from settings is loaded back (``presets.load``) so its problems are reported
before a bake starts.
"""

import json
import math
import re
import tomllib
from pathlib import Path

import bpy

from ...precompute import presets, tilefiles
from ...precompute.core.errors import InputError
from .tile_materials import MATERIAL_NAME_PROP, micro_brdf_of
from .tile_objects import mesh_tile_from_object

#: The panel's counts (``Scene.loomlight``) and the ``[bake]`` fields each one sets.
PANEL_BAKE_FIELDS = {
    "directions": ("directions",),
    "bounces": ("bounces",),
    "scatter_regions": ("scatter_regions",),
    "shadow_regions": ("shadow_regions",),
    "btf_directions": ("btf_views", "btf_lights"),
    "btf_resolution": ("btf_resolution",),
}

#: Panel counts a tile-object (mesh) bake uses: everything but the heightfield's resolution and scatter regions.
TILE_OBJECT_COUNTS = ("directions", "bounces", "shadow_regions", "btf_directions", "btf_resolution")

#: Folder inside a bundle baked by the add-on holding the preset it was baked from (:func:`save_source`).
SOURCE_DIR = "source"
#: The preset file inside :data:`SOURCE_DIR`.
SOURCE_PRESET = "preset.toml"


def toml_value(value) -> str:
    """A TOML literal for a bool, int, finite float, str or a list of those."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InputError(f"{value} is not a finite number")
        return repr(value)
    if isinstance(value, str):
        # JSON string escapes are valid TOML basic-string escapes.
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML literal for {type(value).__name__}")


def toml_document(data: dict) -> str:
    """TOML text of a preset-like dict (scalars, lists, tables, arrays of tables)."""
    lines: list[str] = []

    def table(prefix: str, d: dict) -> None:
        subs = []
        for k, v in d.items():
            if isinstance(v, dict):
                subs.append((k, v))
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                subs.append((k, v))
            else:
                lines.append(f"{k} = {toml_value(v)}")
        for k, v in subs:
            name = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                lines.extend(("", f"[{name}]"))
                table(name, v)
            else:
                for item in v:
                    lines.extend(("", f"[[{name}]]"))
                    table(name, item)

    table("", data)
    return "\n".join(lines) + "\n"


def heightfield_preset_toml(
    *, image_file: Path, resolution: tuple[int, int], extent: tuple[float, float], periodic: bool,
    height_scale: float, directions: int, bounces: int, name: str = "heightfield",
) -> str:
    """A job preset (schema 1) named ``name`` baking the heightfield in ``image_file``.

    ``resolution`` is (rows, columns) of the image, ``extent`` the tile's
    (x, y) size in scene units; ``image_file`` may be relative to the preset.
    """
    v = toml_value
    return "\n".join((
        "# Written by Loomlight's loomlight.bake_heightfield operator.",
        "schema = 1",
        f"name = {v(bundle_name(name))}",
        "",
        "[heightfield]",
        'generator = "image"',
        f"resolution = {v([int(resolution[0]), int(resolution[1])])}",
        f"extent = {v([float(extent[0]), float(extent[1])])}",
        f"periodic = {v(bool(periodic))}",
        "",
        "[heightfield.image]",
        f"file = {v(str(image_file))}",
        f"height_scale = {v(float(height_scale))}",
        "",
        "[[materials]]",
        'name = "default"',
        "albedo = [0.8, 0.8, 0.8]",
        "specular = 0.0",
        "exponent = 20.0",
        'lobe = "phong"',
        "",
        "[bake]",
        f"directions = {v(int(directions))}",
        f"bounces = {v(int(bounces))}",
        "",
    ))


def preset_path(settings) -> Path:
    """The preset file the scene's settings name (a file of the user's, or a bundled one)."""
    if settings.preset_file.strip():
        p = Path(bpy.path.abspath(settings.preset_file.strip())).absolute()
        if not p.is_file():
            raise InputError(f"preset file {p} not found")
        return p
    if not settings.preset or settings.preset == 'NONE':
        raise InputError("choose a preset")
    return presets.find(settings.preset)


def job_preset(settings, preset: Path, workdir: Path) -> Path:
    """The preset to bake: ``preset`` itself, or a copy in ``workdir`` with the panel's overrides."""
    presets.load(preset)  # every problem of the preset, reported before anything starts
    if settings.use_preset_settings:
        return preset
    data = tomllib.loads(preset.read_text(encoding="utf-8"))
    hf = data.get("heightfield")
    if isinstance(hf, dict):
        hf["resolution"] = [int(settings.resolution), int(settings.resolution)]
        image = hf.get("image")
        if isinstance(image, dict) and isinstance(image.get("file"), str):
            image["file"] = str((preset.parent / image["file"]).absolute())
    bake = data.setdefault("bake", {})
    bake.update(panel_bake_counts(settings, PANEL_BAKE_FIELDS))
    out = workdir / preset.name
    out.write_text(toml_document(data), encoding="utf-8")
    presets.load(out)
    return out


def panel_bake_counts(settings, names) -> dict:
    """``[bake]`` entries of the panel counts ``names`` (keys of :data:`PANEL_BAKE_FIELDS`).

    Returns
    -------
    dict of str to int
        ``[bake]`` field → value, e.g. ``btf_directions`` = 8 gives
        ``btf_views`` = ``btf_lights`` = 8.
    """
    return {field: int(getattr(settings, name)) for name in names for field in PANEL_BAKE_FIELDS[name]}


def tile_mesh_object(obj):
    """The mesh object of a tile: ``obj`` itself, or the mesh child of a tile's empty (Add operators).

    Raises
    ------
    InputError
        No object, or an empty without a periodic mesh child.
    """
    if obj is None:
        raise InputError("choose the tile object to bake")
    if obj.type == 'EMPTY':
        meshes = [c for c in obj.children if c.type == 'MESH']
        tagged = [c for c in meshes if c.get("loomlight_period") is not None]
        if not (tagged or meshes):
            raise InputError(f"tile object {obj.name!r} is an empty without a mesh child to bake")
        return (tagged or meshes)[0]
    return obj


def tile_object_preset(settings, workdir: Path, obj=None) -> Path:
    """A ``[tile]`` preset in ``workdir`` for a tile object (default: the scene's), as it is now.

    Hand edits are included. The object's mesh (an empty's mesh child,
    :func:`tile_mesh_object`) goes to ``tile.ply`` with its period
    (:func:`mesh_tile_from_object`); its material slots become
    ``[[materials]]`` (:func:`micro_brdf_of`: the current colours, the
    preset's lobes); the panel's counts of :data:`TILE_OBJECT_COUNTS` go
    to ``[bake]`` (a tile object has no preset settings of its own). A tile
    made from a preset in textile units keeps its ``[tile] units = "m"``,
    so the bundle is tiled at its real size.
    """
    picked = obj if obj is not None else settings.tile_object
    obj = tile_mesh_object(picked)
    mesh = mesh_tile_from_object(obj)
    if mesh.period is None:
        raise InputError(f"tile object {obj.name!r} is not periodic: a mesh bake needs a repeating tile")
    slots = [slot.material for slot in obj.material_slots] or [None]
    count = max(mesh.material_count, len(slots))
    materials = []
    for k in range(count):
        mat = slots[k] if k < len(slots) else None
        label = (mat.get(MATERIAL_NAME_PROP) if mat is not None else None) or \
            (mat.name if mat is not None else f"material {k}")
        materials.append(micro_brdf_of(mat, str(label)))
    tilefiles.write_ply(workdir / "tile.ply", mesh)
    tile = {"file": "tile.ply", **_tile_units(picked, obj)}
    data = {
        "schema": 1,
        "name": bundle_name(picked.name),
        "description": f"tile object {picked.name!r}",
        "tile": tile,
        "materials": materials,
        "bake": panel_bake_counts(settings, TILE_OBJECT_COUNTS),
    }
    out = workdir / "tile.toml"
    out.write_text(toml_document(data), encoding="utf-8")
    presets.load(out)  # every problem reported before anything starts
    return out


def _tile_units(*objects) -> dict:
    """``{"units": "m"}`` when a tile object was made from a preset in textile units (its ``loomlight_params``)."""
    for ob in objects:
        try:
            units = json.loads(ob.get("loomlight_params", "{}")).get("units")
        except (TypeError, ValueError, AttributeError):
            units = None
        if units == "m":
            return {"units": units}
    return {}


def bundle_name(name: str) -> str:
    """A preset name ``[a-z0-9][a-z0-9_-]*`` from an object name (the name of the bundle it bakes)."""
    slug = re.sub(r"[^a-z0-9_-]+", "-", name.lower()).strip("-_")
    return slug if slug and slug[0].isalnum() else f"tile-{slug}".strip("-") or "tile"


def portable_source(preset: Path) -> dict[str, bytes]:
    """The preset ``preset`` and the files it names, ready to be stored in a bundle (:func:`save_source`).

    The ``[tile]`` mesh and the ``[heightfield.image]`` file are copied
    beside the preset (their paths in the copy are bare file names), so the
    copy bakes the same tile wherever the bundle goes.

    Returns
    -------
    dict of str to bytes
        File name → content; :data:`SOURCE_PRESET` is the preset's TOML.
    """
    data = tomllib.loads(preset.read_text(encoding="utf-8"))
    out: dict[str, bytes] = {}
    hf = data.get("heightfield")
    for table in (data.get("tile"), hf.get("image") if isinstance(hf, dict) else None):
        if isinstance(table, dict) and isinstance(table.get("file"), str):
            src = (preset.parent / Path(table["file"]).expanduser()).absolute()
            name = src.name if src.name != SOURCE_PRESET else f"data-{src.name}"
            out[name] = src.read_bytes()
            table["file"] = name
    out[SOURCE_PRESET] = toml_document(data).encode("utf-8")
    return out


def save_source(bundle: Path, files: dict[str, bytes]) -> None:
    """Store ``files`` (:func:`portable_source`) in ``bundle/``:data:`SOURCE_DIR` (rebake reads them back)."""
    folder = Path(bundle) / SOURCE_DIR
    folder.mkdir(exist_ok=True)
    for name, content in files.items():
        (folder / name).write_bytes(content)


def stored_source(bundle: Path, workdir: Path) -> Path | None:
    """A copy in ``workdir`` of the preset stored in ``bundle`` (None when it has none).

    The copy is what a rebake bakes: the bundle itself is replaced by the bake.
    """
    folder = Path(bundle) / SOURCE_DIR
    if not (folder / SOURCE_PRESET).is_file():
        return None
    for f in folder.iterdir():
        if f.is_file():
            (workdir / f.name).write_bytes(f.read_bytes())
    return workdir / SOURCE_PRESET

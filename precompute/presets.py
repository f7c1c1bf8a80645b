"""Fabric presets: TOML files describing a tile, its materials and bake settings.

A preset is data, never code: :func:`load` parses the TOML, :func:`from_dict`
checks it against schema version 1 and returns frozen records. Validation
collects every problem (unknown keys with a "did you mean" hint, wrong types —
a boolean is not an integer —, out-of-range values, bad pattern matrices,
missing required keys, materials the generator needs but the preset does not
define) and raises them together as one
:class:`~precompute.errors.PresetError`. The schema is documented in
``docs/presets.md``; bundled presets live in ``presets/`` (:func:`bundled`).

The tile table is ``[heightfield]`` today; mesh tiles (``[weave]`` /
``[knit]``) will be further optional tables of :class:`Preset`, exactly one of
which a preset names.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tomllib
from dataclasses import dataclass, fields, replace as _dc_replace
from pathlib import Path
from collections.abc import Mapping
from typing import Optional

from .errors import InputError, PresetError
from .geometry.heightfields import GENERATORS, HeightfieldTile, image_info, material_count, tile_from_generator
from .schema import Record, Rule, coerce, describe, did_you_mean, param, record_problems

__all__ = [
    "SCHEMA_VERSION",
    "PRESETS_DIR",
    "DEFAULT_PRESET",
    "MaterialSpec",
    "BakeSettings",
    "HeightfieldSpec",
    "Preset",
    "load",
    "from_dict",
    "bundled",
    "find",
]

SCHEMA_VERSION = 1
#: The bundled presets (the repository root is the extension package).
PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"
#: The demo preset (``make demo``).
DEFAULT_PRESET = PRESETS_DIR / "plain-weave.toml"

NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]*\Z")
RESOLUTION_MIN, RESOLUTION_MAX = 4, 4096
_ENERGY_SLACK = 1e-9  # albedo + specular may exceed 1 by rounding only

_TOP_KEYS = ("schema", "name", "description", "heightfield", "materials", "bake")
_HEIGHTFIELD_KEYS = ("generator", "resolution", "extent", "periodic")
_RESOLUTION_RULE = Rule("integer2", lo=RESOLUTION_MIN, hi=RESOLUTION_MAX)
_EXTENT_RULE = Rule("number2", lo=0.0, lo_open=True)


@dataclass(frozen=True)
class MaterialSpec(Record):
    """One material of the tile (material id k = the k-th ``[[materials]]`` entry).

    Attributes
    ----------
    name : str
        Non-empty, unique within the preset.
    albedo : tuple of float
        Diffuse reflectance, linear Rec.709 RGB, each in [0, 1].
    specular : float
        Specular coefficient ks in [0, 1]; ``albedo + specular <= 1`` per channel.
    exponent : float
        Specular exponent, > 0.
    lobe : str
        ``"phong"`` or ``"blinn-phong"``.
    """

    _label = "material"
    name: str = param(kind="string", doc="material name")
    albedo: tuple = param(kind="rgb", lo=0.0, hi=1.0, doc="diffuse reflectance, linear Rec.709")
    specular: float = param(0.0, kind="number", lo=0.0, hi=1.0, doc="specular coefficient ks")
    exponent: float = param(20.0, kind="number", lo=0.0, lo_open=True, doc="specular exponent")
    lobe: str = param("phong", kind="choice", choices=("phong", "blinn-phong"), doc="specular lobe")

    @staticmethod
    def _cross_problems(v):
        problems = []
        if "name" in v and not v["name"].strip():
            problems.append(("name", "must not be empty"))
        if "albedo" in v and "specular" in v:
            worst = max(v["albedo"]) + v["specular"]
            if worst > 1.0 + _ENERGY_SLACK:
                problems.append(("specular", f"albedo + specular must be <= 1 in every channel (energy), "
                                 f"got {max(v['albedo']):.6g} + {v['specular']:.6g} = {worst:.6g}"))
        return problems


@dataclass(frozen=True)
class BakeSettings(Record):
    """How a preset is baked. Constructible on its own (the CLI builds one from flags).

    Attributes
    ----------
    directions : int
        Number of sample directions N (visibility textures S_i), >= 3.
    direction_domain : str
        ``"sphere"`` or ``"hemisphere"``.
    direction_method : str
        ``"fibonacci"`` or ``"hammersley"``.
    bounces : int
        Indirect bounces, >= 0.
    environment : tuple of float
        RGB radiance of escaped rays, >= 0.
    lights : tuple of tuple of float
        Unit light directions ``(x, y, z)``, z > 0, for the baked illumination maps
        (normalized on construction).
    view : tuple of float
        Unit view direction for the illumination maps, z > 0.
    brdf_lights, brdf_views : int
        BRDF table sizes (hemisphere direction sets), >= 1.
    curvature_step : float
        Curvature (1 / scene unit) of the five-ellipse model (thesis 6.4), > 0.
    seed : int
        Random seed, >= 0.
    """

    _label = "bake settings"
    directions: int = param(128, kind="integer", lo=3, doc="sample directions")
    direction_domain: str = param("sphere", kind="choice", choices=("sphere", "hemisphere"), doc="direction set domain")
    direction_method: str = param("fibonacci", kind="choice", choices=("fibonacci", "hammersley"),
                                  doc="direction set construction")
    bounces: int = param(2, kind="integer", lo=0, doc="indirect bounces")
    environment: tuple = param((0.0, 0.0, 0.0), kind="rgb", lo=0.0, doc="radiance of escaped rays, RGB")
    lights: tuple = param(((0.5, 0.3, 0.81),), kind="directions", doc="light directions (z > 0)")
    view: tuple = param((0.0, 0.0, 1.0), kind="direction", doc="view direction (z > 0)")
    brdf_lights: int = param(16, kind="integer", lo=1, doc="BRDF table light directions")
    brdf_views: int = param(16, kind="integer", lo=1, doc="BRDF table view directions")
    curvature_step: float = param(0.05, kind="number", lo=0.0, lo_open=True, doc="curvature of the five-ellipse model")
    seed: int = param(0, kind="integer", lo=0, doc="random seed")

    def replace(self, **overrides) -> "BakeSettings":
        """A copy with some settings changed, checked like a new one.

        Raises
        ------
        InputError
            Unknown names (with a hint) or bad values.
        """
        names = [f.name for f in fields(self)]
        unknown = [k for k in overrides if k not in names]
        if unknown:
            raise InputError("bake settings: " + "; ".join(f"{k}: unknown setting{did_you_mean(k, names)}"
                                                           for k in unknown))
        return _dc_replace(self, **overrides)


@dataclass(frozen=True)
class HeightfieldSpec:
    """The ``[heightfield]`` table: which generator, its parameters, the tile's size.

    Attributes
    ----------
    generator : str
        A key of :data:`~precompute.geometry.heightfields.GENERATORS`.
    params : record
        The generator's parameter record (e.g. ``WeaveParams``); for
        ``"image"`` its ``file`` is an absolute path.
    resolution : tuple of int or None
        ``(H, W)``: rows along y, columns along x. None only for images (the
        image's own size).
    extent : tuple of float
        ``(X, Y)`` tile size in scene units.
    periodic : bool
        Whether the tile repeats.
    """

    generator: str
    params: object
    resolution: Optional[tuple]
    extent: tuple
    periodic: bool = True

    def __post_init__(self):
        gen = GENERATORS.get(self.generator)
        problems = []
        if gen is None:
            problems.append(f"generator: unknown {self.generator!r}{did_you_mean(self.generator, GENERATORS)}")
        elif not isinstance(self.params, gen.params):
            problems.append(f"params: expected {gen.params.__name__}, got {type(self.params).__name__}")
        for key, rule in (("resolution", _RESOLUTION_RULE), ("extent", _EXTENT_RULE)):
            value = getattr(self, key)
            if key == "resolution" and value is None and self.generator == "image":
                continue
            v, ps = coerce(rule, value)
            problems += [f"{key}{sub}: {msg}" for sub, msg in ps]
            if not ps:
                object.__setattr__(self, key, v)
        if problems:
            raise InputError("heightfield: " + "; ".join(problems))
        object.__setattr__(self, "periodic", bool(self.periodic))

    def tile(self, name: Optional[str] = None) -> HeightfieldTile:
        """Build the tile (see :func:`~precompute.geometry.heightfields.tile_from_generator`)."""
        return tile_from_generator(self.generator, self.params, self.resolution, self.extent, self.periodic,
                                   tile_name=name)

    def to_dict(self) -> dict:
        """The table as plain TOML/JSON types."""
        out = {"generator": self.generator}
        if self.resolution is not None:
            out["resolution"] = list(self.resolution)
        out["extent"] = list(self.extent)
        out["periodic"] = self.periodic
        out[self.generator] = self.params.to_dict()
        return out


@dataclass(frozen=True)
class Preset:
    """A validated preset (schema version 1).

    Attributes
    ----------
    schema : int
        Schema version (1).
    name : str
        ``[a-z0-9][a-z0-9_-]*``; the default bundle name.
    description : str
        Free text (may be empty).
    heightfield : HeightfieldSpec
        The tile.
    materials : tuple of MaterialSpec
        Material id k is ``materials[k]``.
    bake : BakeSettings
        Bake settings.
    """

    schema: int
    name: str
    description: str
    heightfield: HeightfieldSpec
    materials: tuple
    bake: BakeSettings

    def __post_init__(self):
        object.__setattr__(self, "materials", tuple(self.materials))

    def tile(self) -> HeightfieldTile:
        """The heightfield tile, named after the preset.

        Raises
        ------
        InputError
            An image that cannot be read (any more) or does not fit.
        """
        return self.heightfield.tile(self.name)

    def to_dict(self) -> dict:
        """Every setting, defaults included, as TOML/JSON types; ``from_dict(p.to_dict()) == p``."""
        return {
            "schema": self.schema,
            "name": self.name,
            "description": self.description,
            "heightfield": self.heightfield.to_dict(),
            "materials": [m.to_dict() for m in self.materials],
            "bake": self.bake.to_dict(),
        }

    def digest(self) -> str:
        """SHA-256 (hex) of the canonical JSON of the validated preset, for bundle provenance.

        Equal presets give equal digests whatever their TOML spelling
        (defaults, key order, pattern names vs. matrices). An image
        heightfield enters with the SHA-256 of the file's bytes instead of its
        path, so the digest follows the data, not where it lies.
        """
        data = self.to_dict()
        if self.heightfield.generator == "image":
            table = data["heightfield"]["image"]
            table["file_sha256"] = _file_sha256(table.pop("file"))
        text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _file_sha256(path: str) -> str:
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
    except OSError as exc:
        raise InputError(f"{path}: cannot read the image: {exc.strerror}") from None
    return digest.hexdigest()


# --------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------


def load(path) -> Preset:
    """Read and validate a preset file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.toml`` preset. Relative image paths inside it are resolved
        against its folder.

    Returns
    -------
    Preset

    Raises
    ------
    PresetError
        The file cannot be read, is not UTF-8, has a TOML syntax error (with
        its line and column) or fails validation (every problem listed).
    """
    p = Path(path)
    where = str(p)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise PresetError(where, [f"cannot read the file: {exc.strerror}"]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PresetError(where, [f"not UTF-8 text (byte {exc.start})"]) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # The message ends in "(at line L, column C)" on every Python we support.
        raise PresetError(where, [f"TOML syntax error: {exc}"]) from None
    return from_dict(data, where, base_dir=p.parent)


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

    heightfield, generator = None, None
    if "heightfield" not in data:
        problems.append("heightfield: missing required table [heightfield]")
    elif not isinstance(data["heightfield"], Mapping):
        problems.append(f"heightfield: expected a table, got {describe(data['heightfield'])}")
    else:
        heightfield, generator = _heightfield(data["heightfield"], problems, Path(base_dir))

    materials = _materials(data.get("materials", None), "materials" in data, problems)
    if generator is not None and materials is not None:
        # Checked even when the rest of [heightfield] is broken: the generator is known.
        need = material_count(generator)
        if len(materials) < need:
            problems.append(f"materials: generator {generator!r} uses material ids 0..{need - 1}, "
                            f"so it needs {need} [[materials]] entries; {len(materials)} defined")

    if "bake" not in data:
        bake_values = {}
    elif not isinstance(data["bake"], Mapping):
        problems.append(f"bake: expected a table, got {describe(data['bake'])}")
        bake_values = None
    else:
        bake_values, ps = record_problems(BakeSettings, data["bake"], "bake")
        problems += ps

    if problems:
        raise PresetError(path, problems)
    bake = BakeSettings(**bake_values)
    return Preset(schema, name, description, heightfield, tuple(materials), bake)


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
        resolution, ps = coerce(_RESOLUTION_RULE, table["resolution"])
        problems += [f"heightfield.resolution{sub}: {msg}" for sub, msg in ps]
    elif generator != "image":
        problems.append("heightfield.resolution: missing required key ([H, W]: rows along y, columns along x)")
    extent = (1.0, 1.0)
    if "extent" in table:
        extent, ps = coerce(_EXTENT_RULE, table["extent"])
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


# --------------------------------------------------------------------------
# Bundled presets
# --------------------------------------------------------------------------


def bundled() -> tuple:
    """Paths of the presets shipped in ``presets/``, sorted by name."""
    return tuple(sorted(PRESETS_DIR.glob("*.toml")))


def find(name_or_path) -> Path:
    """A preset file: an existing path as given, else the bundled ``presets/NAME.toml``.

    Raises
    ------
    PresetError
        Neither exists (with a hint among the bundled names).
    """
    p = Path(name_or_path)
    if p.is_file():
        return p
    candidate = PRESETS_DIR / f"{name_or_path}.toml"
    if candidate.is_file():
        return candidate
    names = [q.stem for q in bundled()]
    hint = did_you_mean(str(name_or_path), names)
    raise PresetError(str(name_or_path), [f"no such preset file or bundled preset{hint}; bundled: {', '.join(names)}"])

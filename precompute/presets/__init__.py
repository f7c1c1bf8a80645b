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
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import os
import re
import tomllib
from dataclasses import dataclass, fields, replace as _dc_replace
from pathlib import Path
from collections.abc import Mapping
from typing import Optional

from ..core.errors import InputError, PresetError
from ..geometry.heightfields import GENERATORS, HeightfieldTile, image_info, material_count, tile_from_generator
from ..geometry.knit import KnitSpec, build_knit
from ..geometry.tile import ClothTile, MeshTile
from ..geometry.weave import WeaveSpec, build_weave
from ..geometry.yarn import YarnSpec, cloth_mesh
from ..core.schema import Record, Rule, coerce, describe, did_you_mean, param, record_problems

__all__ = [
    "SCHEMA_VERSION",
    "PRESETS_DIR",
    "DEFAULT_PRESET",
    "MaterialSpec",
    "BakeSettings",
    "HeightfieldSpec",
    "MeshSettings",
    "TileFileSpec",
    "KINDS",
    "Preset",
    "load",
    "from_dict",
    "bundled",
    "find",
]

SCHEMA_VERSION = 1
#: The bundled presets (the repository root is the extension package).
PRESETS_DIR = Path(__file__).resolve().parents[2] / "presets"
#: The demo preset (``make demo``).
DEFAULT_PRESET = PRESETS_DIR / "plain-weave.toml"

NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]*\Z")
RESOLUTION_MIN, RESOLUTION_MAX = 4, 4096
_ENERGY_SLACK = 1e-9  # albedo + specular may exceed 1 by rounding only

#: The geometry tables, one of which a preset names (its kind).
KINDS = ("heightfield", "weave", "knit", "tile")
_TOP_KEYS = ("schema", "name", "description", "heightfield", "weave", "knit", "tile", "yarn", "mesh", "materials",
             "bake")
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
    btf_views, btf_lights, btf_resolution : int
        BTF of a weave or knit (mesh) preset: view and light directions
        (hemisphere sets) and pixels per image side, >= 1. Left out of
        :meth:`to_dict` at their defaults, so heightfield presets keep
        their digests.
    shadow_regions : int
        Shadow-fraction regions K of a mesh preset's bundle (thesis 7.2),
        >= 1; left out of :meth:`to_dict` at its default like the BTF sizes.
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
    btf_views: int = param(40, kind="integer", lo=1, doc="BTF view directions (mesh presets)")
    btf_lights: int = param(40, kind="integer", lo=1, doc="BTF light directions (mesh presets)")
    btf_resolution: int = param(64, kind="integer", lo=1, doc="BTF pixels per image side (mesh presets)")
    shadow_regions: int = param(32, kind="integer", lo=1, doc="shadow-fraction regions K (mesh presets)")

    #: Settings only mesh bakes use; :meth:`to_dict` leaves them out at their defaults.
    MESH_ONLY = {"btf_views": 40, "btf_lights": 40, "btf_resolution": 64, "shadow_regions": 32}

    def to_dict(self) -> dict:
        """Field values as plain TOML/JSON types, mesh-only settings left out at their defaults."""
        out = super().to_dict()
        for k, default in self.MESH_ONLY.items():
            if out.get(k) == default:
                del out[k]
        return out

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
class MeshSettings(Record):
    """The ``[mesh]`` table of a weave or knit preset: how its yarns become triangles.

    Attributes
    ----------
    mesher : str
        ``"tubes"``: a tube around every strand
        (:func:`~precompute.geometry.yarn.cloth_mesh`); ``"implicit"``: one
        closed surface around all strands by marching cubes
        (:func:`~precompute.geometry.implicit.implicit_mesh`).
    sides : int
        Vertices per tube ring, 3..64 (``"tubes"``).
    voxel : float
        Grid spacing of the implicit mesher as a fraction of the thinnest
        yarn radius, in [0.1, 2] (``"implicit"``).
    """

    _label = "mesh"
    mesher: str = param("tubes", kind="choice", choices=("tubes", "implicit"), doc="tubes or implicit surface")
    sides: int = param(8, kind="integer", lo=3, hi=64, doc="vertices per tube ring")
    voxel: float = param(0.3, kind="number", lo=0.1, hi=2.0, doc="implicit grid spacing / thinnest yarn radius")

    def mesh(self, cloth: ClothTile) -> MeshTile:
        """The triangle mesh of ``cloth`` with these settings.

        ``"tubes"``: :func:`~precompute.geometry.yarn.cloth_mesh` with
        ``sides``; ``"implicit"``:
        :func:`~precompute.geometry.implicit.implicit_mesh` with a grid
        spacing of ``voxel`` times the thinnest yarn radius, named like the
        tile.
        """
        if self.mesher == "implicit":
            from ..geometry.implicit import implicit_mesh  # only when asked for

            radius = min(y.radius for y in cloth.yarns)
            return implicit_mesh(cloth, voxel=self.voxel * radius, name=cloth.name)
        return cloth_mesh(cloth, sides=self.sides)


@dataclass(frozen=True)
class TileFileSpec:
    """The ``[tile]`` table: a periodic mesh tile from a file (PLY or OBJ, :mod:`precompute.tilefiles`).

    Attributes
    ----------
    file : str
        Absolute path of the mesh file (relative paths in the TOML are
        resolved against the preset's folder).
    period : tuple of float or None
        ``(px, py)``; None takes the period recorded in the file.

    The faces' material ids index ``[[materials]]``.
    """

    file: str
    period: Optional[tuple] = None

    def mesh(self, name: str, material_names=()) -> MeshTile:
        """Read the mesh; its materials named after ``[[materials]]`` (the file's names otherwise).

        Raises
        ------
        InputError
            The file cannot be read, has no period, or uses more material
            ids than ``material_names`` holds.
        """
        from ..tilefiles import read_mesh

        mesh = read_mesh(self.file, period=self.period)
        if mesh.period is None:
            raise InputError(f"tile {self.file}: no period recorded in the file; give [tile] period = [px, py]")
        if material_names:
            if mesh.material_count > len(material_names) and len(mesh.face_material):
                raise InputError(f"tile {self.file}: faces use material ids 0..{int(mesh.face_material.max())}, "
                                 f"but the preset defines {len(material_names)} [[materials]]")
            mesh = _dc_replace(mesh, material_names=tuple(material_names), name=name)
        return mesh

    def to_dict(self) -> dict:
        out = {"file": self.file}
        if self.period is not None:
            out["period"] = list(self.period)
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
    heightfield : HeightfieldSpec or None
        The tile of a heightfield preset.
    materials : tuple of MaterialSpec
        Material id k is ``materials[k]``.
    bake : BakeSettings
        Bake settings.
    weave : WeaveSpec or None
        The tile of a weave preset.
    knit : KnitSpec or None
        The tile of a knit preset.
    yarn : YarnSpec or None
        Yarn structure of a weave or knit preset (defaults when the preset
        has no ``[yarn]`` table); None for heightfield presets.
    mesh_settings : MeshSettings or None
        The ``[mesh]`` table of a weave or knit preset (defaults when
        absent); None for heightfield presets.
    tile : TileFileSpec or None
        The mesh file of a ``[tile]`` preset (any periodic mesh, e.g. one
        modelled and edited in Blender).

    Exactly one of ``heightfield``, ``weave``, ``knit``, ``tile`` is set.
    """

    schema: int
    name: str
    description: str
    heightfield: Optional[HeightfieldSpec]
    materials: tuple
    bake: BakeSettings
    weave: Optional[WeaveSpec] = None
    knit: Optional[KnitSpec] = None
    yarn: Optional[YarnSpec] = None
    mesh_settings: Optional[MeshSettings] = None
    tile_file: Optional[TileFileSpec] = None

    def __post_init__(self):
        object.__setattr__(self, "materials", tuple(self.materials))
        given = [k for k in KINDS if self._table(k) is not None]
        if len(given) != 1:
            raise InputError(f"preset {self.name!r}: needs exactly one of heightfield, weave, knit, tile; got "
                             f"{', '.join(given) or 'none'}")
        if given[0] == "tile":
            if self.yarn is not None or self.mesh_settings is not None:
                raise InputError(f"preset {self.name!r}: yarn and mesh settings are for weave and knit presets")
        elif given[0] != "heightfield":
            if self.yarn is None:
                object.__setattr__(self, "yarn", YarnSpec())
            if self.mesh_settings is None:
                object.__setattr__(self, "mesh_settings", MeshSettings())
        elif self.yarn is not None or self.mesh_settings is not None:
            raise InputError(f"preset {self.name!r}: yarn and mesh settings are for weave and knit presets")

    def _table(self, kind: str):
        return self.tile_file if kind == "tile" else getattr(self, kind)

    @property
    def kind(self) -> str:
        """``"heightfield"``, ``"weave"``, ``"knit"`` or ``"tile"``: which geometry table the preset has."""
        return next(k for k in KINDS if self._table(k) is not None)

    @property
    def material_names(self) -> tuple:
        """The names of the materials, by id."""
        return tuple(m.name for m in self.materials)

    def tile(self) -> HeightfieldTile:
        """The heightfield tile, named after the preset.

        Raises
        ------
        InputError
            A weave or knit preset (it has no heightfield: use :meth:`mesh`
            or :meth:`cloth`), or an image that cannot be read (any more) or
            does not fit.
        """
        if self.heightfield is None:
            raise InputError(f"preset {self.name!r} is a {self.kind} preset without a heightfield tile; "
                             f"its geometry is a mesh: use Preset.mesh() or Preset.cloth() "
                             f"(on the command line: python -m precompute model)")
        return self.heightfield.tile(self.name)

    def cloth(self) -> ClothTile:
        """The yarns and strands of a weave or knit preset, material names from ``[[materials]]``.

        Raises
        ------
        InputError
            A heightfield preset (it has no yarns: use :meth:`tile`), or
            yarns that cannot be built.
        """
        if self.weave is not None:
            tile = build_weave(self.weave, self.yarn, name=self.name)
        elif self.knit is not None:
            tile = build_knit(self.knit, self.yarn, name=self.name)
        else:
            raise InputError(f"preset {self.name!r} is a heightfield preset: it has no yarns; use tile() or mesh()")
        return _dc_replace(tile, material_names=self.material_names)

    def mesh(self, cloth: Optional[ClothTile] = None) -> MeshTile:
        """A triangle mesh of the tile, named after the preset, with its period and material names.

        Weave and knit presets: the tubes around their strands
        (:func:`~precompute.geometry.yarn.cloth_mesh`, ``[mesh] sides``) or
        the implicit surface (``[mesh] mesher = "implicit"``). Heightfield
        presets: the surface through the texel centres
        (:func:`~precompute.visibility.heightfield_mesh`), two triangles per
        texel, each with the material of the texel at its first corner and
        uv = (x / X, y / Y).

        Parameters
        ----------
        cloth : ClothTile, optional
            The preset's :meth:`cloth`, when already built (weave and knit
            presets).
        """
        if self.heightfield is not None:
            return heightfield_mesh_tile(self.tile(), self.material_names)
        if self.tile_file is not None:
            return self.tile_file.mesh(self.name, self.material_names)
        if cloth is None:
            cloth = self.cloth()
        return self.mesh_settings.mesh(cloth)

    def to_dict(self) -> dict:
        """Every setting, defaults included, as TOML/JSON types; ``from_dict(p.to_dict()) == p``.

        Heightfield presets give the same dictionary (and digest) as before
        the weave and knit tables existed.
        """
        out = {"schema": self.schema, "name": self.name, "description": self.description}
        if self.heightfield is not None:
            out["heightfield"] = self.heightfield.to_dict()
        elif self.tile_file is not None:
            out["tile"] = self.tile_file.to_dict()
        else:
            out[self.kind] = getattr(self, self.kind).to_dict()
            out["yarn"] = {k: v for k, v in self.yarn.to_dict().items() if v is not None}
            out["mesh"] = self.mesh_settings.to_dict()
        out["materials"] = [m.to_dict() for m in self.materials]
        out["bake"] = self.bake.to_dict()
        return out

    def digest(self) -> str:
        """SHA-256 (hex) of the canonical JSON of the validated preset, for bundle provenance.

        Equal presets give equal digests whatever their TOML spelling
        (defaults, key order, pattern names vs. matrices). An image
        heightfield enters with the SHA-256 of the file's bytes instead of its
        path, so the digest follows the data, not where it lies.
        """
        data = self.to_dict()
        if self.heightfield is not None and self.heightfield.generator == "image":
            table = data["heightfield"]["image"]
            table["file_sha256"] = _file_sha256(table.pop("file"))
        if self.tile_file is not None:
            data["tile"]["file_sha256"] = _file_sha256(data["tile"].pop("file"))
        text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()


def heightfield_mesh_tile(tile: HeightfieldTile, material_names=()) -> MeshTile:
    """A :class:`MeshTile` through the texel centres of a heightfield tile.

    Parameters
    ----------
    tile : HeightfieldTile
    material_names : tuple of str

    Returns
    -------
    MeshTile
        :func:`~precompute.visibility.heightfield_mesh` (a periodic tile gets
        one extra row and column and covers exactly one period); the period
        is the tile's extent (None when not periodic); each triangle has the
        material of the texel at its first corner; uv = (x / X, y / Y) per
        corner; no normals.
    """
    from ..visibility import heightfield_mesh

    h = tile.height
    rows, cols = h.shape
    v, f = heightfield_mesh(h, tile.extent, tile.periodic)
    ncols = cols + 1 if tile.periodic else cols
    first = f[:, 0]
    mat = tile.material[(first // ncols) % rows, (first % ncols) % cols]
    uv = v[f][..., :2] / np.asarray(tile.extent, dtype=np.float64)
    return MeshTile(v, f, tuple(tile.extent) if tile.periodic else None, mat, None, uv,
                    tuple(material_names), tile.name)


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
    if "weave" in kinds:
        weave, used = _weave(data["weave"], problems)
    if "knit" in kinds:
        knit, used = _knit(data["knit"], problems)
    tile_file = _tile_file(data["tile"], problems, Path(base_dir)) if "tile" in kinds else None
    for key, cls in (("yarn", YarnSpec), ("mesh", MeshSettings)):
        if key not in data:
            continue
        if kind in ("heightfield", "tile") or kind is None:
            problems.append(f"{key}: a [{key}] table belongs to [weave] and [knit] presets"
                            + (f", not to [{kind}] ones" if kind is not None else ""))
        elif not isinstance(data[key], Mapping):
            problems.append(f"{key}: expected a table, got {describe(data[key])}")
        else:
            values, ps = record_problems(cls, data[key], key)
            problems += ps
            if not ps:
                obj = cls(**values)
                if key == "yarn":
                    yarn = obj
                else:
                    mesh = obj
    if weave is not None and len(kinds) == 1:
        # The yarns must not interpenetrate (a strong crimp with thick yarns); building
        # the bare centrelines is cheap.
        try:
            build_weave(weave, None, name="check")
        except InputError as exc:
            problems.append(str(exc))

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

    if problems:
        raise PresetError(path, problems)
    bake = BakeSettings(**bake_values)
    return Preset(schema, name, description, heightfield, tuple(materials), bake, weave, knit, yarn, mesh, tile_file)


_TILE_KEYS = ("file", "period")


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
        period, ps = coerce(Rule("number2", lo=0, lo_open=True), table["period"])
        problems += [f"tile.period{sub}: {msg}" for sub, msg in ps]
    if len(problems) > start:
        return None
    return TileFileSpec(file, None if period is None else tuple(float(v) for v in period))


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

"""The records of a preset's tables: materials, bake settings, heightfield, mesh settings, tile file.

Each is a frozen record; the :func:`~precompute.core.schema.param` records
(:class:`MaterialSpec`, :class:`BakeSettings`, :class:`MeshSettings`) check
themselves on construction, the others check their few fields by hand.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Optional

from ..core.errors import InputError
from ..core.limits import (MAX_BOUNCES, MAX_COORDINATE, MAX_DIRECTIONS, MAX_EXPONENT, MAX_RESOLUTION,
                           MIN_EXTENT)
from ..core.schema import Record, Rule, coerce, did_you_mean, param
from ..geometry.heightfields import GENERATORS, HeightfieldTile, tile_from_generator
from ..geometry.implicit import implicit_mesh
from ..geometry.tile import ClothTile, MeshTile
from ..geometry.tube import cloth_mesh
from ..tilefiles import read_mesh

__all__ = [
    "RESOLUTION_MIN",
    "RESOLUTION_MAX",
    "RESOLUTION_RULE",
    "EXTENT_RULE",
    "MaterialSpec",
    "BakeSettings",
    "HeightfieldSpec",
    "MeshSettings",
    "TileFileSpec",
]

RESOLUTION_MIN, RESOLUTION_MAX = 4, MAX_RESOLUTION
#: ``[heightfield] resolution``: two integers, each side in RESOLUTION_MIN..RESOLUTION_MAX.
RESOLUTION_RULE = Rule("integer2", lo=RESOLUTION_MIN, hi=RESOLUTION_MAX)
#: ``[heightfield] extent``: two numbers in MIN_EXTENT..MAX_COORDINATE scene units.
EXTENT_RULE = Rule("number2", lo=MIN_EXTENT, hi=MAX_COORDINATE)
_ENERGY_SLACK = 1e-9  # albedo + specular may exceed 1 by rounding only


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
    exponent: float = param(20.0, kind="number", lo=0.0, lo_open=True, hi=MAX_EXPONENT, doc="specular exponent")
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
    scatter_regions : int
        Light-direction regions K of a heightfield bundle's indirect light
        (``scatter_regions`` product), >= 1; left out of :meth:`to_dict` at
        its default (9).
    volume : bool
        Weave and knit presets: also bake the knit volume (``volume``
        product, thesis 9) with the ``[volume]`` table's settings; left out
        of :meth:`to_dict` when false.
    svbrdf : bool
        Mesh presets: also acquire and fit the SVBRDF (``svbrdf`` product,
        thesis 8; 32² points, 32 views × 32 lights, 2 lobes); left out of
        :meth:`to_dict` when false.
    """

    _label = "bake settings"
    directions: int = param(128, kind="integer", lo=3, hi=MAX_DIRECTIONS, doc="sample directions")
    direction_domain: str = param("sphere", kind="choice", choices=("sphere", "hemisphere"), doc="direction set domain")
    direction_method: str = param("fibonacci", kind="choice", choices=("fibonacci", "hammersley"),
                                  doc="direction set construction")
    bounces: int = param(2, kind="integer", lo=0, hi=MAX_BOUNCES, doc="indirect bounces")
    environment: tuple = param((0.0, 0.0, 0.0), kind="rgb", lo=0.0, hi=MAX_COORDINATE,
                               doc="radiance of escaped rays, RGB")
    lights: tuple = param(((0.5, 0.3, 0.81),), kind="directions", doc="light directions (z > 0)")
    view: tuple = param((0.0, 0.0, 1.0), kind="direction", doc="view direction (z > 0)")
    brdf_lights: int = param(16, kind="integer", lo=1, hi=MAX_DIRECTIONS, doc="BRDF table light directions")
    brdf_views: int = param(16, kind="integer", lo=1, hi=MAX_DIRECTIONS, doc="BRDF table view directions")
    curvature_step: float = param(0.05, kind="number", lo=0.0, lo_open=True, hi=MAX_COORDINATE,
                                  doc="curvature of the five-ellipse model")
    seed: int = param(0, kind="integer", lo=0, doc="random seed")
    btf_views: int = param(40, kind="integer", lo=1, hi=MAX_DIRECTIONS, doc="BTF view directions (mesh presets)")
    btf_lights: int = param(40, kind="integer", lo=1, hi=MAX_DIRECTIONS, doc="BTF light directions (mesh presets)")
    btf_resolution: int = param(64, kind="integer", lo=1, hi=MAX_RESOLUTION,
                                doc="BTF pixels per image side (mesh presets)")
    shadow_regions: int = param(32, kind="integer", lo=1, hi=MAX_DIRECTIONS,
                                doc="shadow-fraction regions K (mesh presets)")
    scatter_regions: int = param(9, kind="integer", lo=1, hi=MAX_DIRECTIONS,
                                 doc="light-direction regions of the indirect light (heightfield presets)")
    volume: bool = param(False, kind="boolean", doc="also bake the knit volume (thesis 9; knit and weave presets)")
    svbrdf: bool = param(False, kind="boolean", doc="also fit the SVBRDF (thesis 8; mesh presets)")

    #: Settings only one kind of bake uses (mesh: BTF sizes, shadow regions; heightfield: scatter regions);
    #: :meth:`to_dict` leaves them out at their defaults, so existing presets keep their digests.
    MESH_ONLY = {"btf_views": 40, "btf_lights": 40, "btf_resolution": 64, "shadow_regions": 32,
                 "scatter_regions": 9, "volume": False, "svbrdf": False}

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
        return replace(self, **overrides)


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
        for key, rule in (("resolution", RESOLUTION_RULE), ("extent", EXTENT_RULE)):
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
        (:func:`~precompute.geometry.tube.cloth_mesh`); ``"implicit"``: one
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

        ``"tubes"``: :func:`~precompute.geometry.tube.cloth_mesh` with
        ``sides``; ``"implicit"``:
        :func:`~precompute.geometry.implicit.implicit_mesh` with a grid
        spacing of ``voxel`` times the thinnest yarn radius, named like the
        tile.
        """
        if self.mesher == "implicit":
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
    units : str or None
        ``"m"`` when the mesh's coordinates are metres (a tile modelled at
        its real size, e.g. from a preset in textile units); None: unnamed.

    The faces' material ids index ``[[materials]]``.
    """

    file: str
    period: Optional[tuple] = None
    units: Optional[str] = None

    def mesh(self, name: str, material_names=()) -> MeshTile:
        """Read the mesh; its materials named after ``[[materials]]`` (the file's names otherwise).

        Raises
        ------
        InputError
            The file cannot be read, has no period, or uses more material
            ids than ``material_names`` holds.
        """
        mesh = read_mesh(self.file, period=self.period)
        if mesh.period is None:
            raise InputError(f"tile {self.file}: no period recorded in the file; give [tile] period = [px, py]")
        if material_names:
            if mesh.material_count > len(material_names) and len(mesh.face_material):
                raise InputError(f"tile {self.file}: faces use material ids 0..{int(mesh.face_material.max())}, "
                                 f"but the preset defines {len(material_names)} [[materials]]")
            mesh = replace(mesh, material_names=tuple(material_names), name=name)
        return mesh

    def to_dict(self) -> dict:
        out = {"file": self.file}
        if self.period is not None:
            out["period"] = list(self.period)
        if self.units is not None:
            out["units"] = self.units
        return out

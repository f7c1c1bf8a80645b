"""The validated preset: one geometry table, its materials and bake settings; its tile, yarns and mesh."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..geometry.heightfields import HeightfieldTile
from ..geometry.knit import KnitSpec, build_knit
from ..geometry.textile import TextileReport, textile_report
from ..geometry.tile import ClothTile, MeshTile
from ..geometry.weave import WeaveSpec, build_weave
from ..geometry.yarn import YarnSpec
from ..surfaces.heightfield import heightfield_mesh
from ..volume.settings import VolumeSettings
from .records import BakeSettings, HeightfieldSpec, MeshSettings, TileFileSpec
from .textile import TextileSpec

__all__ = ["SCHEMA_VERSION", "KINDS", "Preset", "heightfield_mesh_tile"]

SCHEMA_VERSION = 1
#: The geometry tables, one of which a preset names (its kind).
KINDS = ("heightfield", "weave", "knit", "tile")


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
    textile : TextileSpec or None
        The textile keys of a weave or knit preset in textile units (counts,
        tex, fibre; :mod:`.textile`): its lengths are metres. None: the
        lengths are tile units as given.
    volume : VolumeSettings or None
        The ``[volume]`` table of a weave or knit preset (thesis 9, the knit
        volume); None when the preset has none (the defaults are used).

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
    textile: Optional[TextileSpec] = None
    volume: Optional[VolumeSettings] = None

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
    def units(self) -> Optional[str]:
        """``"m"`` when the preset's lengths are metres (textile units, or ``[tile] units``), else None (unnamed)."""
        if self.tile_file is not None:
            return self.tile_file.units
        return None if self.textile is None else self.textile.units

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
        return replace(tile, material_names=self.material_names)

    def mesh(self, cloth: Optional[ClothTile] = None) -> MeshTile:
        """A triangle mesh of the tile, named after the preset, with its period and material names.

        Weave and knit presets: the tubes around their strands
        (:func:`~precompute.geometry.tube.cloth_mesh`, ``[mesh] sides``) or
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

    def textile_report(self, cloth: Optional[ClothTile] = None, mesh: Optional[MeshTile] = None, *,
                       resolution: int = 128) -> TextileReport:
        """Cover, crimp, yarn aspect, loop length, tightness and areal density of a weave or knit preset.

        Parameters
        ----------
        cloth : ClothTile, optional
            The preset's :meth:`cloth`, when already built.
        mesh : MeshTile, optional
            The mesh to measure the cover on (default: the cloth's tubes,
            16 sides).
        resolution : int
            Rays per side of the cover grids.

        Returns
        -------
        TextileReport
            Areal density and tightness factor only for presets in textile units.

        Raises
        ------
        InputError
            A heightfield or mesh-file preset (no yarns to measure).
        """
        if self.weave is None and self.knit is None:
            raise InputError(f"preset {self.name!r} is a {self.kind} preset: the textile figures need yarns "
                             f"(a weave or knit preset)")
        cloth = self.cloth() if cloth is None else cloth
        tex = None if self.textile is None else self.textile.tex_by_yarn(cloth)
        # The yarn envelopes: the same skeleton (relaxed as the preset says) without plies, for the trade's cover.
        envelope = None
        if self.yarn is not None:
            envelope = build_weave(self.weave, name=self.name) if self.weave is not None else \
                build_knit(self.knit, name=self.name)
        return textile_report(cloth, tex=tex, units=self.units, resolution=resolution, mesh=mesh, envelope=envelope)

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
            if self.textile is not None:  # the counts as given, not the lengths they stand for
                for key in self.textile.replaces():
                    out[self.kind].pop(key, None)
                for table, values in self.textile.tables().items():
                    out[table].update(values)
            out["mesh"] = self.mesh_settings.to_dict()
        if self.volume is not None:  # only presets with a [volume] table: the others keep their digests
            out["volume"] = self.volume.to_dict()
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

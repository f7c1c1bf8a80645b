"""Reading bundles: :func:`open` checks the manifest, :class:`Bundle` decodes products on first access.

Products are decoded by the codec registered under their name
(:mod:`precompute.bundle.products`); the properties below are named views of
:meth:`Bundle.product`.
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path

import numpy as np

from .. import directions as dirmod
from ..core.errors import BundleError, InputError
from ..core.images import image_info, read_image
from ..core.microbrdf import MicroBRDF
from . import products as codecs
from .layout import MANIFEST, SCHEMA, from_atlas
from .schema import (FILE_KEYS, MANIFEST_KEYS, MESH_TILE_KEYS, TILE_KEYS, Key, check, check_fields, check_inside,
                     channel_count, check_name, problem, shown)

#: Manifest keys of a product entry that ``summary`` replaces by their length.
_COUNTED = ("lights", "views", "maps", "centres", "directions")


class Bundle:
    """A bundle on disk; products are read on first access.

    Parameters
    ----------
    path : Path
        The ``NAME.loom`` directory.
    manifest : dict
        Parsed ``bundle.json``.
    """

    def __init__(self, path: Path, manifest: dict):
        self.path = path
        self.manifest = manifest
        self._decoded: dict = {}

    def __repr__(self) -> str:
        return f"<Bundle {self.path.name}: {', '.join(self.products)}>"

    @property
    def name(self) -> str:
        """The bundle's name (the manifest's, else the directory stem)."""
        return self.manifest.get("name", self.path.stem)

    @property
    def products(self) -> dict:
        """Product name → its manifest entry."""
        return self.manifest.get("products", {})

    @property
    def tile(self) -> dict:
        """The manifest's ``tile`` entry (``resolution``, ``extent``, ``periodic`` …)."""
        return self.manifest["tile"]

    @property
    def is_mesh(self) -> bool:
        """Whether this is a bundle of a mesh tile (weave, knit or mesh file)."""
        return self.manifest.get("kind") == "mesh"

    @property
    def tile_size(self) -> tuple:
        """(H, W) of the tile's maps (the manifest's ``tile.resolution``)."""
        return tuple(self.tile["resolution"])

    def fail(self, where: str, expected: str, got) -> None:
        """Raise the one-line :class:`BundleError` of manifest entry ``where`` (see :func:`.schema.problem`)."""
        raise problem(self.path, where, expected, got)

    def read_file(self, filename: str, *, where: str = None, key: Key = None, size=None) -> np.ndarray:
        """Read one image of the bundle and check it against the manifest.

        Parameters
        ----------
        filename : str
            Name inside the bundle (as in a product's manifest entry).
        where : str, optional
            Dotted manifest path that names the file (for messages);
            default ``files.<filename>``.
        key : Key, optional
            The file's schema: its ``channels`` are required.
        size : (int, int), optional
            Required (H, W).

        Returns
        -------
        (H,W,C) float32, every value finite

        Raises
        ------
        BundleError
            If the file is missing, unreadable, of another size or channel
            count, or holds NaN or infinite values.
        """
        where = where or f"files.{filename}"
        check_name(self.path, where, filename)
        check_inside(self.path, filename)
        p = self.path / filename
        if not p.is_file():
            raise BundleError(f"{self.path}: missing file {filename}")
        # The header first: no pixels are read (or memory taken) for a file of the wrong size.
        h, w, c = self.header_shape(filename)
        if key is not None and key.channels and c != key.channels:
            self.fail(where, f"{filename} with {channel_count(key.channels)}", channel_count(c))
        if size is not None and (h, w) != tuple(size):
            self.fail(where, f"{filename} of {size[1]}×{size[0]} pixels", f"{w}×{h}")
        meta = self.manifest.get("files", {}).get(filename)
        if meta is not None and [h, w, c] != list(meta["shape"]) + [1] * (3 - len(meta["shape"])):
            self.fail(f"files.{filename}.shape", f"{[h, w, c]} as {filename} is", f"{meta['shape']}")
        img = self.pixels(filename)
        bad = int(np.count_nonzero(~np.isfinite(img)))
        if bad:
            self.fail(where, f"finite values in {filename}", f"{bad} NaN or infinite values")
        return img

    def header_shape(self, filename: str) -> tuple:
        """(H, W, C) of an image of the bundle, from its header alone.

        Raises
        ------
        BundleError
            If the header cannot be read.
        """
        try:
            info = image_info(str(self.path / filename))
        except (InputError, UnicodeDecodeError) as e:
            raise self._unreadable(filename, e) from None
        return info["height"], info["width"], len(info["channels"])

    def pixels(self, filename: str) -> np.ndarray:
        """Every pixel of an image of the bundle, unchecked: (H,W,C) float32.

        Raises
        ------
        BundleError
            If the file cannot be read to its end (a truncated or corrupt EXR).
        """
        try:
            return read_image(str(self.path / filename))
        except (InputError, UnicodeDecodeError) as e:
            raise self._unreadable(filename, e) from None

    def _unreadable(self, filename: str, e: Exception) -> BundleError:
        # OpenImageIO's error text of a header with garbled bytes cannot be decoded at all.
        why = "its header is garbled" if isinstance(e, UnicodeDecodeError) else str(e)
        return BundleError(f"{self.path}: {filename} is unreadable ({why})")

    def unpack_atlas(self, where: str, atlas: np.ndarray, count: int, tile) -> np.ndarray:
        """:func:`~precompute.bundle.layout.from_atlas` of a file, its error naming the bundle and the entry.

        Parameters
        ----------
        where : str
            Dotted manifest path of the atlas file's name.
        atlas : (R·H, Q·W, C) array
        count : int
        tile : (int, int)

        Returns
        -------
        (count,H,W,C) array
        """
        try:
            return from_atlas(atlas, count, tuple(tile))
        except BundleError as e:
            raise BundleError(f"{self.path}: {MANIFEST} entry '{where}': {e}") from None

    def entry(self, name: str) -> dict:
        """The manifest entry of product ``name``.

        Raises
        ------
        BundleError
            If the bundle has no such product.
        """
        if name not in self.products:
            raise BundleError(f"{self.path}: bundle has no {name!r} product (it has {', '.join(self.products) or 'none'})")
        return self.products[name]

    def product(self, name: str):
        """Product ``name`` decoded by its codec (cached).

        Parameters
        ----------
        name : str
            A product of the bundle (see :attr:`products`).

        Returns
        -------
        object
            What the codec's ``read`` returns (see :mod:`precompute.bundle.products`).

        Raises
        ------
        BundleError
            If the bundle lacks the product or its files are missing or inconsistent.
        """
        if name not in self._decoded:
            self._decoded[name] = codecs.codec(name).read(self, self.entry(name))
        return self._decoded[name]

    @cached_property
    def directions(self) -> np.ndarray:
        """(N,3) float64 direction set of the visibility textures.

        Raises
        ------
        BundleError
            If the manifest has no ``directions`` entry.
        """
        if "directions" not in self.manifest:
            self.fail("directions", "the direction set", "nothing (the key is missing)")
        return np.asarray(self.manifest["directions"]["vectors"], dtype=np.float64)

    @cached_property
    def direction_set(self) -> dirmod.DirectionSet:
        """The triangulated :class:`~precompute.directions.DirectionSet` of :attr:`directions`.

        Generated sets are made again from their count, domain and method;
        ``"custom"`` sets from the stored vectors.

        Raises
        ------
        BundleError
            If the manifest's ``directions`` entry does not describe a valid set.
        """
        vectors = self.directions
        meta = self.manifest["directions"]
        try:
            if meta.get("method") in dirmod.METHODS:
                return dirmod.make(int(meta["count"]), meta["domain"], meta["method"])
            return dirmod.from_vectors(vectors, meta.get("domain", "sphere"))
        except (InputError, KeyError, TypeError, ValueError) as e:
            raise BundleError(f"{self.path}: the 'directions' entry of {MANIFEST} is not a valid direction set "
                              f"({type(e).__name__}: {e})") from None

    @property
    def height(self) -> np.ndarray:
        """(H,W) float32 heights."""
        return self.product("height")

    @property
    def normals(self) -> np.ndarray:
        """(H,W,3) float32 unit normals."""
        return self.product("normals")

    @property
    def surface(self):
        """:class:`~precompute.bundle.products.surface.SurfaceData` of a mesh bundle."""
        return self.product("surface")

    @property
    def shadow_fractions(self):
        """:class:`~precompute.visibility.shadows.fractions.ShadowFractions` of a mesh bundle's surface samples (thesis 7.2)."""
        return self.product("shadow_fractions")

    @property
    def material(self) -> dict:
        """Micro BRDF maps: ``albedo`` (H,W,3), ``specular`` (H,W), ``exponent`` (H,W), ``blinn`` (H,W) bool.

        Mesh bundles: per material id instead — ``names`` (list of str),
        ``albedo`` (M,3), ``specular`` (M,), ``exponent`` (M,), ``blinn`` (M,)
        bool, ``lobe`` (list of str) and ``materials`` (the manifest's dicts).
        """
        return self.product("mesh_materials" if self.is_mesh else "material")

    def micro_brdf(self) -> MicroBRDF:
        """The tile's :class:`~precompute.core.microbrdf.MicroBRDF`."""
        m = self.material
        return MicroBRDF(m["albedo"].astype(np.float32), m["specular"].astype(np.float32),
                         m["exponent"].astype(np.float32), m["blinn"])

    @property
    def visibility(self):
        """The :class:`~precompute.visibility.HeightfieldVisibility` stored in the bundle.

        For a mesh bundle: :class:`~precompute.bundle.products.mesh_visibility.MeshVisibilityData`
        of its surface samples.
        """
        return self.product("visibility")

    @property
    def ellipses(self):
        """:class:`~precompute.visibility.shadows.ellipses.ShadowEllipses` (thesis 6.3)."""
        return self.product("shadow_ellipses")

    @property
    def curvature(self):
        """:class:`~precompute.visibility.shadows.curvature.CurvatureEllipses` (thesis 6.4)."""
        return self.product("curvature_ellipses")

    @property
    def brdf(self):
        """:class:`~precompute.measure.gonio.BRDFTable`: ``lights`` (L,3), ``views`` (V,3), ``values`` (L,V,3), ``transparency`` (V,)."""
        return self.product("brdf")

    @property
    def scatter_regions(self):
        """:class:`~precompute.transport.scatter_regions.ScatterRegions`: ``centres`` (K,3), ``exponent``, ``maps`` (K,H,W,3)."""
        return self.product("scatter_regions")

    @property
    def btf(self):
        """:class:`~precompute.measure.btf.BTF` of a mesh tile: ``lights`` (L,3), ``views`` (V,3), ``images`` (V,L,R,R,4)."""
        return self.product("btf")

    @property
    def svbrdf(self):
        """:class:`~precompute.fitting.model.SVBRDF` (thesis 8): ``levels[k]`` with ``rho`` (R_k,R_k,3), ``lobes`` (n,R_k,R_k,3,4), ``frames`` (R_k,R_k,3,3), ``table`` (R_k,R_k,V,4), ``views`` (V,3)."""
        return self.product("svbrdf")

    @property
    def volume(self):
        """:class:`~precompute.volume.model.Volume` (thesis 9): ``levels[k]`` with ``direction`` (Z,Y,X,3), ``opacity``, ``material``, ``shadow`` (Z,Y,X,S); ``bounds`` (2,3)."""
        return self.product("volume")

    @property
    def illumination(self) -> list:
        """Baked radiance maps: a list of dicts with ``light``, ``view``, ``direct`` (H,W,3), ``total`` (H,W,3)."""
        return self.product("illumination")

    def verify(self) -> None:
        """Check every listed file's header: it exists and has the recorded size and channel count.

        Raises
        ------
        BundleError
            For the first missing, unreadable, wrongly sized or wrongly channelled file.
        """
        for fname, meta in self.manifest["files"].items():
            if not (self.path / fname).is_file():
                raise BundleError(f"{self.path}: missing file {fname}")
            h, w, c = self.header_shape(fname)
            shape = meta["shape"]
            if (h, w) != (shape[0], shape[1]):
                raise BundleError(f"{self.path}: {fname} is {w}×{h}, expected {shape[1]}×{shape[0]}")
            channels = shape[2] if len(shape) == 3 else 1
            if c != channels:
                self.fail(f"files.{fname}.shape", f"{channel_count(c)} as {fname} has", channel_count(channels))

    def summary(self) -> dict:
        """A short JSON-able description (what ``inspect`` prints)."""
        m = self.manifest
        out = {
            "path": str(self.path),
            "name": self.name,
            "kind": m.get("kind"),
            "schema": m.get("schema"),
            "tile": m.get("tile"),
            "directions": {k: v for k, v in m.get("directions", {}).items() if k != "vectors"},
            "products": {},
            "provenance": m.get("provenance", {}),
        }
        for name, p in self.products.items():
            out["products"][name] = {k: v for k, v in p.items() if k not in _COUNTED}
            if "centres" in p:
                out["products"][name]["regions"] = len(p["centres"])
            if "lights" in p:
                out["products"][name]["lights"] = len(p["lights"])
            if "views" in p and isinstance(p["views"], list):
                out["products"][name]["views"] = len(p["views"])
            if "maps" in p:
                out["products"][name]["maps"] = len(p["maps"])
            if isinstance(p.get("directions"), list):
                out["products"][name]["directions"] = len(p["directions"])
        out["bytes"] = sum(f.stat().st_size for f in self.path.iterdir() if f.is_file())
        return out


def open(path) -> Bundle:  # noqa: A001 - the documented API name
    """Open a bundle directory; raise :class:`BundleError` with one line if it is not one.

    Parameters
    ----------
    path : path-like
        ``NAME.loom``.

    Returns
    -------
    Bundle
    """
    p = Path(path).expanduser()
    if not p.exists():
        raise BundleError(f"{p}: no such bundle")
    if not p.is_dir():
        raise BundleError(f"{p}: not a bundle directory")
    mf = p / MANIFEST
    if not mf.is_file():
        raise BundleError(f"{p}: not a Loomlight bundle (no {MANIFEST})")
    try:
        with mf.open(encoding="utf-8") as f:
            manifest = json.load(f)
    except (OSError, ValueError, RecursionError) as e:
        raise BundleError(f"{p}: {MANIFEST} is corrupt ({type(e).__name__}: {e})") from None
    validate(p, manifest)
    return Bundle(p.absolute(), manifest)


def validate(path: Path, manifest) -> None:
    """Check a parsed manifest against the documented schema (``docs/bundle-format.md``).

    The top level, the tile, the direction set, the ``files`` table (plain
    names inside the bundle; links must not point outside it) and every
    product entry against its codec's ``ENTRY``. Reads no image.

    Parameters
    ----------
    path : Path
        The bundle directory (for messages and the link check).
    manifest : object
        The parsed ``bundle.json``.

    Raises
    ------
    BundleError
        One line naming the bundle and the first wrong entry.
    """
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_KEYS["format"].choices[0]:
        raise BundleError(f"{path}: {MANIFEST} is not a Loomlight bundle manifest")
    schema = manifest.get("schema")
    if schema != SCHEMA:
        raise BundleError(f"{path}: bundle schema {schema!r} is not supported (this version reads {SCHEMA})")
    for key in ("tile", "products"):
        if key not in manifest:
            raise BundleError(f"{path}: {MANIFEST} lacks {key!r}")
    files = manifest.get("files")
    files = files if isinstance(files, dict) else {}
    check_fields(path, "", manifest, MANIFEST_KEYS, files)
    mesh = manifest.get("kind") == "mesh"
    check_fields(path, "tile", manifest["tile"], MESH_TILE_KEYS if mesh else TILE_KEYS, files)
    d = manifest.get("directions", {"vectors": []})
    if "count" in d and d["count"] != len(d["vectors"]):
        raise problem(path, "directions.count", f"{len(d['vectors'])} (the number of vectors)", shown(d["count"]))
    for name, meta in files.items():
        check_name(path, "files", name)
        check(path, f"files.{name}", meta, Key("dict", fields=FILE_KEYS), files)
        check_inside(path, name)
    for name, entry in manifest["products"].items():
        if name not in codecs.CODECS:
            raise problem(path, f"products.{name}", f"a known product ({', '.join(sorted(codecs.CODECS))})", shown(name))
        keys = codecs.entry_keys(name, mesh)
        check(path, f"products.{name}", entry, Key("dict", fields=keys), files)

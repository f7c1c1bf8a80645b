"""Bundles: a directory ``NAME.loom/`` with ``bundle.json`` and OpenEXR files.

The format is documented in ``docs/bundle-format.md``. Writing is atomic: a
temporary sibling directory is filled and renamed into place at the end, so
a failed or cancelled bake leaves nothing half-written, and an existing
bundle is only replaced when asked (``force``).
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from functools import cached_property
from pathlib import Path
import numpy as np

from ..core.errors import BundleError, BundleExistsError, CancelledError, InputError
from ..core.images import read_image, write_image

FORMAT = "loomlight-bundle"
SCHEMA = 1
MANIFEST = "bundle.json"
SUFFIX = ".loom"


def check_output(out, force: bool = False) -> Path:
    """Check that a bundle can be written at ``out`` before any work starts.

    Parameters
    ----------
    out : path-like
        The bundle directory, ``NAME.loom``.
    force : bool
        Whether an existing bundle may be replaced.

    Returns
    -------
    Path
        ``out`` as an absolute path.
    """
    p = Path(out).expanduser().absolute()
    if p.suffix != SUFFIX:
        raise InputError(f"bundle path must end in {SUFFIX}: {p}")
    if p.exists() and not force:
        raise BundleExistsError(f"{p} exists; use --force to replace it")
    if p.exists() and not p.is_dir():
        raise InputError(f"{p} exists and is not a bundle directory")
    if p.exists() and force and not (p / MANIFEST).is_file() and any(p.iterdir()):
        raise InputError(f"{p} exists and is not a Loomlight bundle; not replacing it")
    parent = p.parent
    if not parent.is_dir():
        raise InputError(f"output folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"output folder {parent} is not writable")
    return p


class BundleWriter:
    """Collects files in a temporary sibling and moves them into place on commit.

    Use as a context manager; leaving the block without :meth:`commit` (an
    exception, a cancel) removes the temporary directory.

    Parameters
    ----------
    out : path-like
        Final bundle directory ``NAME.loom``.
    force : bool
        Replace an existing bundle.
    """

    def __init__(self, out, force: bool = False):
        self.out = check_output(out, force)
        self.force = force
        self.tmp = self.out.parent / f".{self.out.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self.files: dict[str, dict] = {}
        self._committed = False

    def __enter__(self) -> "BundleWriter":
        self.tmp.mkdir()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self._committed:
            shutil.rmtree(self.tmp, ignore_errors=True)

    def image(self, filename: str, array: np.ndarray, *, dtype: str = "half",
              channels=None) -> str:
        """Write one EXR into the bundle; returns ``filename``."""
        a = np.asarray(array)
        write_image(str(self.tmp / filename), a, dtype=dtype, channels=channels)
        self.files[filename] = {
            "shape": list(a.shape), "dtype": dtype,
            "channels": list(channels) if channels else None,
        }
        return filename

    def commit(self, manifest: dict) -> Path:
        """Write ``bundle.json`` and move the bundle into place."""
        doc = dict(manifest)
        doc["format"] = FORMAT
        doc["schema"] = SCHEMA
        doc["files"] = self.files
        with (self.tmp / MANIFEST).open("w", encoding="utf-8") as f:
            json.dump(_jsonable(doc), f, indent=2, sort_keys=True)
            f.write("\n")
        # The two renames below must not be split by a cancel (SIGTERM),
        # which could leave the old bundle moved aside and no new one.
        blocked = _block_cancel_signals()
        try:
            return self._move_into_place()
        finally:
            try:
                _unblock(blocked)
            except CancelledError:
                pass  # a cancel that arrived while moving the bundle into place is too late

    def _move_into_place(self) -> Path:
        old = None
        if self.out.exists():
            if not self.force:
                raise BundleExistsError(f"{self.out} exists; use --force to replace it")
            old = self.out.parent / f".{self.out.name}.old-{uuid.uuid4().hex[:8]}"
            os.rename(self.out, old)
        try:
            os.rename(self.tmp, self.out)
        except BaseException:
            if old is not None:
                os.rename(old, self.out)
            raise
        self._committed = True
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.out


def _block_cancel_signals():
    import signal
    import threading

    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        return None
    return signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})


def _unblock(previous) -> None:
    import signal

    if previous is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _jsonable(x):
    """Numpy scalars/arrays → plain JSON types (floats kept exactly as repr)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    return x


# ------------------------------------------------------------------ atlases
def atlas_layout(count: int) -> tuple[int, int]:
    """(rows, columns) of tiles for an atlas of ``count`` equally sized images."""
    cols = int(np.ceil(np.sqrt(count)))
    rows = int(np.ceil(count / cols))
    return rows, cols


def to_atlas(stack: np.ndarray) -> np.ndarray:
    """(N,H,W,C) images → (R·H, C·W, C) atlas; tile k at tile row k // C, column k % C (bottom-up)."""
    n, h, w, c = stack.shape
    rows, cols = atlas_layout(n)
    out = np.zeros((rows * h, cols * w, c), dtype=stack.dtype)
    for k in range(n):
        r, q = divmod(k, cols)
        out[r * h:(r + 1) * h, q * w:(q + 1) * w] = stack[k]
    return out


def from_atlas(atlas: np.ndarray, count: int, tile: tuple[int, int]) -> np.ndarray:
    """Inverse of :func:`to_atlas`: → (N,H,W,C)."""
    h, w = tile
    rows, cols = atlas_layout(count)
    if atlas.shape[0] != rows * h or atlas.shape[1] != cols * w:
        raise BundleError(f"atlas of {atlas.shape[1]}×{atlas.shape[0]} does not hold {count} tiles of {w}×{h}")
    out = np.empty((count, h, w, atlas.shape[2]), dtype=atlas.dtype)
    for k in range(count):
        r, q = divmod(k, cols)
        out[k] = atlas[r * h:(r + 1) * h, q * w:(q + 1) * w]
    return out


#: Entries per row of a vertex-table image (:func:`to_table_image`).
TABLE_WIDTH = 1024


def table_width(count: int) -> int:
    """Columns of the table image of ``count`` entries: ``min(count, TABLE_WIDTH)`` (at least 1)."""
    return max(1, min(int(count), TABLE_WIDTH))


def to_table_image(values: np.ndarray) -> np.ndarray:
    """(T,C) per-entry values → (ceil(T/W), W, C) image, entry e at row e // W, column e % W (zero padded)."""
    v = np.asarray(values)
    if v.ndim == 1:
        v = v[:, None]
    t, c = v.shape
    w = table_width(t)
    rows = -(-t // w)
    out = np.zeros((rows * w, c), dtype=v.dtype)
    out[:t] = v
    return out.reshape(rows, w, c)


def from_table_image(image: np.ndarray, count: int) -> np.ndarray:
    """Inverse of :func:`to_table_image`: (rows, W, C) → (T,C)."""
    a = np.asarray(image)
    if a.ndim == 2:
        a = a[..., None]
    w = table_width(count)
    if a.shape[1] != w or a.shape[0] * a.shape[1] < count:
        raise BundleError(f"table image of {a.shape[1]}×{a.shape[0]} does not hold {count} entries in rows of {w}")
    return a.reshape(-1, a.shape[2])[:count]


class SurfaceData:
    """The surface discretization of a mesh bundle (``Bundle.surface``).

    Attributes
    ----------
    kind : str
        ``"atlas"`` or ``"vertices"``.
    shape : tuple
        (rows, cols) of the atlas, (T,) of the vertex table.
    positions : (T,3) float32
        Tile-space point of each sample (gutter texels: their source's).
    normals : (T,3) float32
        Unit smooth normals.
    material : (T,) int32
        Material id per sample.
    sample : (T,) int8
        1 for samples (they cast rays), 2 for atlas gutter texels (copies
        of their nearest sample), 0 for empty texels.
    area : (T,) float32
        Surface area each sample stands for.
    """

    def __init__(self, kind, shape, positions, normals, material, sample, area):
        self.kind = kind
        self.shape = tuple(shape)
        self.positions = positions
        self.normals = normals
        self.material = material
        self.sample = sample
        self.area = area

    @property
    def n_samples(self) -> int:
        return int(np.prod(self.shape))

    @property
    def valid(self) -> np.ndarray:
        """(T,) bool: the entries that are samples."""
        return self.sample == 1

    def __repr__(self) -> str:
        return f"<SurfaceData {self.kind} {self.shape}>"


class MeshVisibilityData:
    """The visibility of a mesh bundle's surface samples (``Bundle.visibility`` of a mesh bundle).

    Attributes
    ----------
    kind : str
        ``"atlas"`` or ``"vertices"``.
    directions : (N,3) float64
    shape : tuple
        Sample shape (T = prod(shape)).
    hit, escaped, traced : (N,T) bool
        The ray of sample p along d_i hit the geometry / left it / was cast
        at all (samples only, above the tangent plane).
    distance : (N,T) float32
        Distance to the hit (or to where an escaped ray left the slab).
    hit_uv : (N,T,2) float32 or None
        Atlas: atlas UV of each hit (NaN where there is none).
    hit_entry : (N,T) int64 or None
        Vertex table: the table entry nearest to each hit (-1 where none).
    normals : (T,3) float32
        Sample normals (for :meth:`regions.ShadowFractions.fit`).
    """

    def __init__(self, kind, directions, shape, hit, escaped, traced, distance, normals,
                 hit_uv=None, hit_entry=None, direction_set=None):
        self.kind = kind
        self.directions = directions
        self.shape = tuple(shape)
        self.hit = hit
        self.escaped = escaped
        self.traced = traced
        self.distance = distance
        self.normals = normals
        self.hit_uv = hit_uv
        self.hit_entry = hit_entry
        self.direction_set = direction_set

    def blocked_fraction(self) -> np.ndarray:
        """(T,) float32: fraction of the traced rays of each sample that hit something."""
        n = self.traced.sum(axis=0)
        return np.where(n > 0, self.hit.sum(axis=0) / np.maximum(n, 1), 0.0).astype(np.float32)

    def __repr__(self) -> str:
        return f"<MeshVisibilityData {self.kind} {len(self.directions)} directions × {self.shape}>"


# ------------------------------------------------------------------ reading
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

    def __repr__(self) -> str:
        return f"<Bundle {self.path.name}: {', '.join(self.products)}>"

    @property
    def name(self) -> str:
        return self.manifest.get("name", self.path.stem)

    @property
    def products(self) -> dict:
        """Product name → its manifest entry."""
        return self.manifest.get("products", {})

    @property
    def tile(self) -> dict:
        return self.manifest["tile"]

    def _read(self, filename: str) -> np.ndarray:
        p = self.path / filename
        if not p.is_file():
            raise BundleError(f"{self.path}: missing file {filename}")
        try:
            return read_image(str(p))
        except InputError as e:
            raise BundleError(f"{self.path}: {filename} is unreadable ({e})") from None

    def _product(self, name: str) -> dict:
        if name not in self.products:
            raise BundleError(f"{self.path}: bundle has no {name!r} product (it has {', '.join(self.products) or 'none'})")
        return self.products[name]

    @cached_property
    def directions(self) -> np.ndarray:
        """(N,3) float64 direction set of the visibility textures."""
        d = np.asarray(self.manifest["directions"]["vectors"], dtype=np.float64)
        return d

    @cached_property
    def direction_set(self):
        from .. import directions as dirmod

        meta = self.manifest["directions"]
        try:
            return dirmod.make(int(meta["count"]), meta["domain"], meta["method"])
        except Exception:
            return dirmod.from_vectors(self.directions, meta.get("domain", "sphere"))

    @cached_property
    def height(self) -> np.ndarray:
        """(H,W) float32 heights."""
        return self._read(self._product("height")["file"])[..., 0]

    @cached_property
    def normals(self) -> np.ndarray:
        """(H,W,3) float32 unit normals."""
        n = self._read(self._product("normals")["file"])[..., :3].astype(np.float64)
        return (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)

    @property
    def is_mesh(self) -> bool:
        """Whether this is a bundle of a mesh tile (weave, knit or mesh file)."""
        return self.manifest.get("kind") == "mesh"

    @cached_property
    def surface(self) -> SurfaceData:
        """Surface discretization of a mesh bundle: ``kind``, ``shape``, ``positions``, ``normals``, ``material``."""
        p = self._product("surface")
        shape = tuple(int(x) for x in p["shape"])
        t = int(np.prod(shape))

        def per_sample(name, channels):
            img = self._read(p["files"][name])[..., :channels]
            if p["kind"] == "atlas":
                if img.shape[:2] != shape:
                    raise BundleError(f"{self.path}: {p['files'][name]} is {img.shape[:2]}, expected {shape}")
                return img.reshape(t, channels)
            return from_table_image(img, t)

        pos = per_sample("position", 4)
        nrm = per_sample("normal", 3).astype(np.float64)
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(ln > 0, nrm / np.where(ln > 0, ln, 1.0), 0.0).astype(np.float32)
        mat = per_sample("material", 2)
        return SurfaceData(kind=p["kind"], shape=shape, positions=pos[:, :3].astype(np.float32), normals=nrm,
                           material=np.rint(mat[:, 0]).astype(np.int32),
                           sample=np.rint(pos[:, 3]).astype(np.int8), area=mat[:, 1].astype(np.float32))

    @cached_property
    def shadow_fractions(self):
        """:class:`~precompute.directions.regions.ShadowFractions` of a mesh bundle's surface samples (thesis 7.2)."""
        from ..directions.regions import ShadowFractions

        p = self._product("shadow_fractions")
        centres = np.asarray(p["centres"], dtype=np.float64).reshape(-1, 3)
        shape = tuple(int(x) for x in p["shape"])
        t = int(np.prod(shape))
        packed = []
        for f in p["files"]:
            img = self._read(f)[..., :4]
            packed.append(img.reshape(shape + (4,)) if p["kind"] == "atlas" else from_table_image(img, t))
        return ShadowFractions.unpack(np.stack(packed), centres, float(p["exponent"]))

    def _mesh_visibility(self) -> MeshVisibilityData:
        p = self._product("visibility")
        n = len(self.directions)
        shape = tuple(int(x) for x in p["shape"])
        t = int(np.prod(shape))
        img = self._read(p["file"])
        if p["kind"] == "atlas":
            stack = from_atlas(img[..., :4], n, shape).reshape(n, t, 4)
            flag = stack[..., 3]
            dist = stack[..., 2]
        else:
            if img.shape[:2] != (n, t):
                raise BundleError(f"{self.path}: {p['file']} is {img.shape[:2]}, expected {(n, t)}")
            stack = img.reshape(n, t, -1)
            flag = stack[..., 2]
            dist = stack[..., 1]
        hit = flag > 0.5
        traced = flag > -0.5
        surf = self.surface
        out = MeshVisibilityData(kind=p["kind"], directions=self.directions, shape=shape, hit=hit,
                                 escaped=traced & ~hit, traced=traced, distance=dist.astype(np.float32),
                                 normals=surf.normals, direction_set=self.direction_set)
        if p["kind"] == "atlas":
            uv = stack[..., :2].astype(np.float32).copy()
            uv[~hit] = np.nan
            out.hit_uv = uv
        else:
            out.hit_entry = np.where(hit, np.rint(stack[..., 0]), -1).astype(np.int64)
        return out

    @cached_property
    def material(self) -> dict:
        """Micro BRDF maps: ``albedo`` (H,W,3), ``specular`` (H,W), ``exponent`` (H,W), ``blinn`` (H,W) bool.

        Mesh bundles: per material id instead — ``names`` (list of str),
        ``albedo`` (M,3), ``specular`` (M,), ``exponent`` (M,), ``blinn`` (M,)
        bool, ``lobe`` (list of str) and ``materials`` (the manifest's dicts).
        """
        if self.is_mesh:
            p = self._product("mesh_materials")
            mats = p["materials"]
            names = list(p.get("names") or [])
            names = [names[i] if i < len(names) and names[i] else (m.get("name") or f"material {i}")
                     for i, m in enumerate(mats)]
            return {
                "names": names,
                "albedo": np.asarray([m["albedo"] for m in mats], dtype=np.float32).reshape(-1, 3),
                "specular": np.asarray([m["specular"] for m in mats], dtype=np.float32),
                "exponent": np.asarray([m["exponent"] for m in mats], dtype=np.float32),
                "blinn": np.asarray([m["lobe"] == "blinn-phong" for m in mats], dtype=bool),
                "lobe": [m["lobe"] for m in mats],
                "materials": mats,
            }
        p = self._product("material")
        a = self._read(p["file"])
        lobe = self._read(p["lobe_file"])
        return {
            "albedo": a[..., :3], "specular": a[..., 3],
            "exponent": lobe[..., 0], "blinn": lobe[..., 1] > 0.5,
        }

    def micro_brdf(self):
        """The tile's :class:`~precompute.core.microbrdf.MicroBRDF`."""
        from ..core.microbrdf import MicroBRDF

        m = self.material
        return MicroBRDF(m["albedo"].astype(np.float32), m["specular"].astype(np.float32),
                         m["exponent"].astype(np.float32), m["blinn"])

    @cached_property
    def visibility(self):
        """The :class:`~precompute.visibility.HeightfieldVisibility` stored in the bundle.

        For a mesh bundle: :class:`MeshVisibilityData` of its surface samples.
        """
        from ..visibility import HeightfieldVisibility

        if self.is_mesh:
            return self._mesh_visibility()
        p = self._product("visibility")
        rows, cols = self.tile["resolution"]
        n = len(self.directions)
        stack = from_atlas(self._read(p["file"]), n, (rows, cols))
        hit = stack[..., 3] > 0.5
        uv = stack[..., :2].copy()
        uv[~hit] = np.nan
        return HeightfieldVisibility(
            directions=self.directions,
            hit_uv=uv.astype(np.float32),
            escaped=~hit,
            distance=stack[..., 2].astype(np.float32),
            normals=self.normals,
            height=self.height.astype(np.float64),
            extent=np.asarray(self.tile["extent"], dtype=np.float64),
            periodic=bool(self.tile["periodic"]),
            direction_set=self.direction_set,
        )

    @cached_property
    def ellipses(self):
        """:class:`~precompute.visibility.shadows.ellipses.ShadowEllipses` (thesis 6.3)."""
        from ..visibility.shadows.ellipses import ShadowEllipses

        p = self._product("shadow_ellipses")
        return ShadowEllipses.from_packed(self._read(p["files"][0])[..., :3], self._read(p["files"][1])[..., :3])

    @cached_property
    def curvature(self):
        """:class:`~precompute.visibility.shadows.curvature.CurvatureEllipses` (thesis 6.4)."""
        from ..visibility.shadows.curvature import CurvatureEllipses

        p = self._product("curvature_ellipses")
        parts = {}
        for key in ("base", "d_dx", "d_dy"):
            f0, f1 = p["files"][key]
            parts[key] = np.concatenate([self._read(f0)[..., :3], self._read(f1)[..., :3]], axis=-1)
        return CurvatureEllipses(step=float(p["step"]), **parts)

    @cached_property
    def brdf(self):
        """:class:`~precompute.measure.gonio.BRDFTable`: ``lights`` (L,3), ``views`` (V,3), ``values`` (L,V,3), ``transparency`` (V,)."""
        from ..measure.gonio import BRDFTable

        p = self._product("brdf")
        lights = np.asarray(p["lights"], dtype=np.float64)
        views = np.asarray(p["views"], dtype=np.float64)
        vals = self._read(p["files"]["values"])[..., :3]
        direct = self._read(p["files"]["direct"])[..., :3]
        if vals.shape[:2] != (len(lights), len(views)):
            raise BundleError(f"{self.path}: BRDF table is {vals.shape[:2]}, expected {(len(lights), len(views))}")
        return BRDFTable(
            lights=lights, views=views, values=vals.astype(np.float32), direct=direct.astype(np.float32),
            transparency=np.asarray(p["transparency"], dtype=np.float32), bounces=int(p["bounces"]),
        )

    @cached_property
    def scatter_regions(self):
        """:class:`~precompute.transport.scatter_regions.ScatterRegions`: ``centres`` (K,3), ``exponent``, ``maps`` (K,H,W,3)."""
        from ..transport import scatter_regions

        return scatter_regions.read(self, self._product("scatter_regions"))

    @cached_property
    def btf(self):
        """:class:`~precompute.measure.btf.BTF` of a mesh tile: ``lights`` (L,3), ``views`` (V,3), ``images`` (V,L,R,R,4)."""
        from ..measure import btf

        return btf.read(self, self._product("btf"))

    @cached_property
    def illumination(self) -> list:
        """Baked radiance maps: a list of dicts with ``light``, ``view``, ``direct`` (H,W,3), ``total`` (H,W,3)."""
        p = self._product("illumination")
        out = []
        for entry in p["maps"]:
            out.append({
                "light": np.asarray(entry["light"], dtype=np.float64),
                "view": np.asarray(p["view"], dtype=np.float64),
                "direct": self._read(entry["direct"])[..., :3],
                "total": self._read(entry["total"])[..., :3],
            })
        return out

    def verify(self) -> None:
        """Check that every listed file exists and has the recorded size; raise BundleError if not."""
        for fname, meta in self.manifest.get("files", {}).items():
            p = self.path / fname
            if not p.is_file():
                raise BundleError(f"{self.path}: missing file {fname}")
            from ..core.images import image_info

            try:
                info = image_info(str(p))
            except InputError as e:
                raise BundleError(f"{self.path}: {fname} is unreadable ({e})") from None
            shape = meta.get("shape")
            if shape and (info["height"], info["width"]) != (shape[0], shape[1]):
                raise BundleError(
                    f"{self.path}: {fname} is {info['width']}×{info['height']}, expected {shape[1]}×{shape[0]}"
                )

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
            out["products"][name] = {k: v for k, v in p.items() if k not in ("lights", "views", "maps", "centres")}
            if "centres" in p:
                out["products"][name]["regions"] = len(p["centres"])
            if "lights" in p:
                out["products"][name]["lights"] = len(p["lights"])
            if "views" in p and isinstance(p["views"], list):
                out["products"][name]["views"] = len(p["views"])
            if "maps" in p:
                out["products"][name]["maps"] = len(p["maps"])
        size = sum(f.stat().st_size for f in self.path.iterdir() if f.is_file())
        out["bytes"] = size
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
    except (OSError, ValueError) as e:
        raise BundleError(f"{p}: {MANIFEST} is corrupt ({e})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise BundleError(f"{p}: {MANIFEST} is not a Loomlight bundle manifest")
    schema = manifest.get("schema")
    if schema != SCHEMA:
        raise BundleError(f"{p}: bundle schema {schema!r} is not supported (this version reads {SCHEMA})")
    for key in ("tile", "products"):
        if key not in manifest:
            raise BundleError(f"{p}: {MANIFEST} lacks {key!r}")
    return Bundle(p.absolute(), manifest)


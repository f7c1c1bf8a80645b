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

from .errors import BundleError, BundleExistsError, CancelledError, InputError
from .images import read_image, write_image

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
        from . import directions as dirmod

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

    @cached_property
    def material(self) -> dict:
        """Micro BRDF maps: ``albedo`` (H,W,3), ``specular`` (H,W), ``exponent`` (H,W), ``blinn`` (H,W) bool."""
        p = self._product("material")
        a = self._read(p["file"])
        lobe = self._read(p["lobe_file"])
        return {
            "albedo": a[..., :3], "specular": a[..., 3],
            "exponent": lobe[..., 0], "blinn": lobe[..., 1] > 0.5,
        }

    def micro_brdf(self):
        """The tile's :class:`~precompute.microbrdf.MicroBRDF`."""
        from .microbrdf import MicroBRDF

        m = self.material
        return MicroBRDF(m["albedo"].astype(np.float32), m["specular"].astype(np.float32),
                         m["exponent"].astype(np.float32), m["blinn"])

    @cached_property
    def visibility(self):
        """The :class:`~precompute.visibility.HeightfieldVisibility` stored in the bundle."""
        from .visibility import HeightfieldVisibility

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
        """:class:`~precompute.shadows.ShadowEllipses` (thesis 6.3)."""
        from .shadows import ShadowEllipses

        p = self._product("shadow_ellipses")
        return ShadowEllipses.from_packed(self._read(p["files"][0])[..., :3], self._read(p["files"][1])[..., :3])

    @cached_property
    def curvature(self):
        """:class:`~precompute.curvature.CurvatureEllipses` (thesis 6.4)."""
        from .curvature import CurvatureEllipses

        p = self._product("curvature_ellipses")
        parts = {}
        for key in ("base", "d_dx", "d_dy"):
            f0, f1 = p["files"][key]
            parts[key] = np.concatenate([self._read(f0)[..., :3], self._read(f1)[..., :3]], axis=-1)
        return CurvatureEllipses(step=float(p["step"]), **parts)

    @cached_property
    def brdf(self):
        """:class:`~precompute.gonio.BRDFTable`: ``lights`` (L,3), ``views`` (V,3), ``values`` (L,V,3), ``transparency`` (V,)."""
        from .gonio import BRDFTable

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
        """:class:`~precompute.scatter_regions.ScatterRegions`: ``centres`` (K,3), ``exponent``, ``maps`` (K,H,W,3)."""
        from . import scatter_regions

        return scatter_regions.read(self, self._product("scatter_regions"))

    @cached_property
    def btf(self):
        """:class:`~precompute.btf.BTF` of a mesh tile: ``lights`` (L,3), ``views`` (V,3), ``images`` (V,L,R,R,4)."""
        from . import btf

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
            from .images import image_info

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
            out["products"][name] = {k: v for k, v in p.items() if k not in ("lights", "views", "maps")}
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


"""Bundle images inside Blender: loaded once, reloaded when the bundle changes.

A bundle image is an ``Image`` data-block tagged with the absolute path of its
file (``loomlight_file``) and the bundle's *stamp* (a hash of
``bundle.json``, which changes with every bake). :func:`load_images` reuses
a tagged image with the same stamp, reloads it when the stamp changed (a
rebake), and loads it otherwise; images are Non-Color with channel-packed
alpha (the material map keeps ks in A). Images that cannot be sampled as
stored (the lobe map, the re-packed BTF) are derived float images written
beside the bundle (:func:`derived_image`). Every bundle image stays an
external file by default, so a .blend does not carry the BTF's pixels;
:func:`pack` packs them on request.
"""

import contextlib
import hashlib
import os
from pathlib import Path

import bpy
import numpy as np

from ...precompute import bundle as bundlemod
from ...precompute.bundle.products import btf_grid as btf_grid_codec
from ...precompute.core import images
from ...precompute.core.atomic import WriteError
from ...precompute.core.errors import BundleError, LoomlightError
from ...precompute.shading import GRID_PRODUCT, AtlasLayout, BTFCloth, btf_grid_size
from .bundles import stored

FILE_KEY = "loomlight_file"
STAMP_KEY = "loomlight_stamp"
#: Suffix of the folder beside a bundle that holds its derived images.
CACHE_SUFFIX = ".cache"
#: Name start of the cached BTF atlases of bundles without a ``btf_grid`` product (then the stamp and grids).
BTF_CACHE_PREFIX = "btf_grid-"


def stamp(path: Path) -> str:
    """Hash of the bundle's manifest: changes whenever the bundle is rebaked."""
    try:
        data = (Path(path) / bundlemod.MANIFEST).read_bytes()
    except OSError as ex:
        raise BundleError(f"{path}: cannot read {bundlemod.MANIFEST} ({ex.strerror})") from None
    return hashlib.sha256(data).hexdigest()[:16]


def heightfield_files(b) -> list[str]:
    """The bundle files the heightfield-cloth group samples."""
    p = b.products
    files = [p["normals"]["file"], p["material"]["file"], p["material"]["lobe_file"], *p["shadow_ellipses"]["files"]]
    if "scatter_regions" in p:
        files.append(p["scatter_regions"]["file"])
    return files


def cache_dir(b) -> Path:
    """Folder of the derived images of bundle ``b``: ``NAME.loom.cache`` beside the bundle (never inside it)."""
    return b.path.parent / f"{b.path.name}{CACHE_SUFFIX}"


def derived_image(b, key: str, array, *, name: str, shape=None):
    """An image holding ``array`` (H,W,3) or (H,W,4) float, row 0 at the bottom, made from bundle ``b``.

    Used where a bundle file cannot be sampled as is (the 2-channel lobe
    map: Cycles reads two channels as grey + alpha, EEVEE as red + green;
    the re-packed BTF). The array is written as a float OpenEXR into
    :func:`cache_dir` and the image refers to that file, so the .blend
    stays small (:func:`pack` packs on request); where the folder cannot
    be written the image is packed instead. Reused while the bundle's stamp
    is unchanged, rewritten and reloaded after a rebake.

    ``array`` may be a callable returning the array: it is called only when
    neither the file nor the cache holds the image of this bake (of
    ``shape`` (H, W), where given: a cache file of another size, e.g. from
    an older version of the add-on, is made again). The cache
    file's name carries the key and the bundle's stamp
    (:func:`derived_file`), so a later session (or a new file) loads what
    an earlier one computed instead of computing it again; writing it is
    atomic (a temporary sibling renamed), and writing a new one removes the
    key's files of earlier bakes.
    """
    st = stamp(b.path)
    tag = f"{b.path / key}#derived"
    img = next((i for i in bpy.data.images if i.get(FILE_KEY) == tag), None)
    if img is not None and img.get(STAMP_KEY) == st:
        return img
    target = derived_file(b, key, st)
    if shape is None and not callable(array):
        shape = np.shape(array)[:2]
    if not _readable(target, shape):
        array = np.asarray(array() if callable(array) else array, dtype=np.float32)
        try:
            target.parent.mkdir(exist_ok=True)
            images.write_image(str(target), array, dtype="float", channels="RGBA"[:array.shape[2]])
            for old in target.parent.glob(f"{target.name.split('-')[0]}-*.exr"):
                if old != target:
                    old.unlink(missing_ok=True)
        except (OSError, WriteError):
            target = None  # a read-only place: kept inside the .blend instead
    was_packed = img is not None and img.packed_file is not None
    if img is not None and target is not None and img.source == 'FILE':
        if was_packed:
            img.unpack(method='REMOVE')
        img.filepath = stored(target)  # users of the image keep it
        img.reload()
    else:
        if img is not None:
            bpy.data.images.remove(img)
        if target is not None:
            img = bpy.data.images.load(str(target), check_existing=False)
            img.name = name
            img.filepath = stored(target)
        else:
            img = _packed_image(np.asarray(array() if callable(array) else array, dtype=np.float32), name)
    img[FILE_KEY] = tag
    img[STAMP_KEY] = st
    img.colorspace_settings.is_data = True
    img.alpha_mode = 'CHANNEL_PACKED'  # A is data (the BTF's coverage), never premultiplied
    if was_packed and img.packed_file is None:
        img.pack()
    return img


def derived_file(b, key: str, st: str | None = None) -> Path:
    """The cache file of derived image ``key`` of bundle ``b`` for the bake of stamp ``st`` (default: the current)."""
    st = stamp(b.path) if st is None else st
    return cache_dir(b) / f"{hashlib.sha256(key.encode()).hexdigest()[:12]}-{st[:12]}.exr"


def _readable(path: Path, shape=None) -> bool:
    """Whether ``path`` is an image file whose header reads, of ``shape`` (H, W) where given.

    A damaged cache file, or one of another size, is computed and written again.
    """
    if not path.is_file():
        return False
    try:
        info = images.image_info(str(path))
    except LoomlightError:
        return False
    return shape is None or (info["height"], info["width"]) == tuple(int(x) for x in shape)


def _packed_image(array, name: str):
    h, w, c = array.shape
    img = bpy.data.images.new(name, w, h, alpha=c == 4, float_buffer=True, is_data=True)
    px = np.ones((h, w, 4), dtype=np.float32)
    px[..., :c] = array
    img.pixels.foreach_set(px.ravel())
    img.pack()
    return img


def pack(b, on: bool = True) -> int:
    """Pack the images of bundle ``b`` into the .blend (``on``) or unpack them; returns how many changed.

    Unpacking drops the packed copy: the images read their files again
    (a derived image falls back to its cache file when it has one).
    """
    changed = 0
    prefix = os.path.join(str(b.path), "")  # not the files of "NAME.loom2"
    for img in bundle_images():
        if not img.get(FILE_KEY, "").startswith(prefix) or (img.packed_file is not None) == on:
            continue
        if on:
            img.pack()
        elif img.filepath:
            img.unpack(method='REMOVE')
        else:
            continue
        changed += 1
    return changed


def heightfield_images(b) -> dict:
    """Images of the heightfield-cloth group: bundle file name → Image (the lobe map derived)."""
    lobe_file = b.products["material"]["lobe_file"]
    out = load_images(b, [f for f in heightfield_files(b) if f != lobe_file])

    def lobe_rgb():  # only where no cache file of this bake holds it yet
        material = b.material
        rgb = np.zeros(material["exponent"].shape + (3,), dtype=np.float32)
        rgb[..., 0] = material["exponent"]
        rgb[..., 1] = material["blinn"]
        return rgb

    out[lobe_file] = derived_image(b, lobe_file, lobe_rgb, name=f"{b.name}/{lobe_file}",
                                   shape=tuple(b.tile["resolution"]))
    return out


def btf_cache_file(b, grid_lights: int, grid_views: int) -> Path:
    """Where the prepared atlas of an old bundle (no ``btf_grid`` product) is cached for these grids."""
    return cache_dir(b) / f"{BTF_CACHE_PREFIX}{stamp(b.path)}-{int(grid_lights)}x{int(grid_views)}.exr"


def btf_grids(b, grid=None) -> tuple:
    """(G_l, G_v) of bundle ``b``'s BTF material: ``grid`` (one side for both, or a pair), else the prepared
    product's, else the defaults of ``BTFCloth.from_btf``."""
    if isinstance(grid, (tuple, list)):
        return int(grid[0]), int(grid[1])
    if grid is not None:
        return int(grid), int(grid)
    prepared = b.products.get(GRID_PRODUCT)
    if prepared is not None:
        return int(prepared["grid_lights"]), int(prepared["grid_views"])
    p = b.products.get("btf")
    if p is None:
        raise BundleError(f"{b.path}: no btf product (bake the tile with the btf product to get a BTF material)")
    r = int(p.get("resolution") or p["layout"]["tile_size"][0])
    return btf_grid_size(len(p["lights"]), r), btf_grid_size(len(p["views"]), r)


def btf_model(b, grid=None) -> BTFCloth:
    """The grid model of bundle ``b``'s BTF: its ``btf_grid`` product, the cached atlas, or resampled once and cached.

    A bundle baked before the product existed is resampled here
    (``BTFCloth.from_bundle``) and the atlas written atomically to
    :func:`btf_cache_file`, so the next apply (in any session) only loads
    it. BundleError for a bundle without a btf product or with a broken one.
    """
    gl, gv = btf_grids(b, grid)
    prepared = b.products.get(GRID_PRODUCT)
    if prepared is not None and (int(prepared["grid_lights"]), int(prepared["grid_views"])) == (gl, gv):
        return b.product(GRID_PRODUCT)
    path = btf_cache_file(b, gl, gv)
    if path.is_file():
        r = int(b.products["btf"]["resolution"])
        try:
            return BTFCloth.from_atlas(images.read_image(str(path)), AtlasLayout.full(gl, gv, r))
        except LoomlightError:
            pass  # a damaged cache file: made again
    model = BTFCloth.from_bundle(b, gl, gv)
    _write_btf_cache(b, path, model)
    return model


def btf_layout(b, grid=None) -> AtlasLayout:
    """Grids, resolution and levels of the atlas bundle ``b``'s BTF material samples, without reading pixels.

    The ``btf_grid`` product's (its keys and its file's header checked:
    BundleError for a missing, unreadable or wrongly sized file), else a
    cache file of the right size, else :func:`btf_model` (resampled and
    cached once). What applying the material needs: Blender loads the pixels.
    """
    gl, gv = btf_grids(b, grid)
    prepared = b.products.get(GRID_PRODUCT)
    if prepared is not None and (int(prepared["grid_lights"]), int(prepared["grid_views"])) == (gl, gv):
        lay = btf_grid_codec.layout(b, prepared)
        check_header(b, b.path / prepared["file"], lay.shape, f"products.{GRID_PRODUCT}.file")
        return lay
    path = btf_cache_file(b, gl, gv)
    if "btf" in b.products and path.is_file():
        lay = AtlasLayout.full(gl, gv, int(b.products["btf"]["resolution"]))
        try:
            check_header(b, path, lay.shape, "cache")
            return lay
        except BundleError:
            pass  # made again below
    return btf_model(b, grid).layout


def check_header(b, path: Path, shape, where: str) -> None:
    """BundleError unless ``path`` is an RGBA image of ``shape`` (H, W) (its header only: no pixels read)."""
    if not path.is_file():
        raise BundleError(f"{b.path}: missing file {path.name}")
    try:
        info = images.image_info(str(path))
    except LoomlightError as e:
        raise BundleError(f"{b.path}: {where}: {path.name} cannot be read ({images.one_line(str(e))})") from None
    want = (int(shape[1]), int(shape[0]), 4)
    got = (info["width"], info["height"], len(info["channels"]))
    if got != want:
        raise BundleError(f"{b.path}: {where}: {path.name} must be {want[0]}×{want[1]} with 4 channels, "
                          f"got {got[0]}×{got[1]} with {got[2]}")


def _write_btf_cache(b, path: Path, model) -> bool:
    """Write ``model``'s atlas to ``path`` (atomic) and drop older caches of these grids; False where it cannot."""
    try:
        path.parent.mkdir(exist_ok=True)
        images.write_image(str(path), model.atlas(), dtype="half", channels="RGBA")
    except (OSError, WriteError):
        return False
    tail = path.name.rsplit("-", 1)[1]
    for old in path.parent.glob(f"{BTF_CACHE_PREFIX}*-{tail}"):
        if old != path:
            with contextlib.suppress(OSError):
                old.unlink()
    return True


def btf_image(b, grid=None, model=None, layout=None):
    """The prepared BTF atlas of bundle ``b`` as an image, and its layout: (Image, ``AtlasLayout``).

    The image is the bundle's ``btf_grid.exr`` where the bundle has the
    product for these grids, else the cache file of :func:`btf_model`
    (written here from ``model`` if missing; packed into the .blend where the
    folder is read-only). Reused while the bundle is unchanged. ``layout``
    (from :func:`btf_layout`) saves reading the atlas.
    """
    if layout is None:
        layout = model.layout if model is not None else btf_layout(b, grid)
    prepared = b.products.get(GRID_PRODUCT)
    if prepared is not None and (int(prepared["grid_lights"]), int(prepared["grid_views"]), int(prepared["levels"])) \
            == (layout.grid_lights, layout.grid_views, layout.levels):
        return load_images(b, [prepared["file"]])[prepared["file"]], layout
    path = btf_cache_file(b, layout.grid_lights, layout.grid_views)
    name = f"{b.name}/btf_grid{layout.grid_lights}x{layout.grid_views}"
    if not path.is_file():
        model = model if model is not None else btf_model(b, (layout.grid_lights, layout.grid_views))
        if not path.is_file() and not _write_btf_cache(b, path, model):
            return derived_image(b, path.name, model.atlas(), name=name), layout  # a read-only place: packed
    st = stamp(b.path)
    img = next((i for i in bpy.data.images if i.get(FILE_KEY) == str(path)), None)
    if img is None:
        img = bpy.data.images.load(str(path), check_existing=False)
        img.name = name
        img[FILE_KEY] = str(path)
    elif img.get(STAMP_KEY) != st:
        img.filepath = stored(path)
        img.reload()
    img.filepath = stored(path)
    img[STAMP_KEY] = st
    img.colorspace_settings.is_data = True
    img.alpha_mode = 'CHANNEL_PACKED'
    return img, layout


def load_images(b, filenames) -> dict:
    """Images of ``filenames`` in bundle ``b``: reused, reloaded on change, or loaded.

    Returns
    -------
    dict
        file name → ``bpy.types.Image``.
    """
    st = stamp(b.path)
    by_file = {img.get(FILE_KEY): img for img in bpy.data.images if img.get(FILE_KEY)}
    out = {}
    created = []
    try:
        for fname in filenames:
            path = b.path / fname
            if not path.is_file():
                raise BundleError(f"{b.path}: missing file {fname}")
            img = by_file.get(str(path))
            if img is None:
                img = bpy.data.images.load(str(path), check_existing=False)
                created.append(img)
                img.name = f"{b.name}/{fname}"
                img[FILE_KEY] = str(path)
                img[STAMP_KEY] = st
                img.filepath = stored(path)
            elif img.get(STAMP_KEY) != st:
                packed = img.packed_file is not None
                if packed:  # a packed copy is of the old bake
                    img.unpack(method='REMOVE')
                img.filepath = stored(path)
                img.reload()
                if packed:
                    img.pack()
                img[STAMP_KEY] = st
            img.colorspace_settings.is_data = True
            img.alpha_mode = 'CHANNEL_PACKED'
            out[fname] = img
    except BaseException:
        for img in created:
            bpy.data.images.remove(img)
        raise
    return out


def bundle_images() -> list:
    """Every image data-block that belongs to a bundle."""
    return [img for img in bpy.data.images if img.get(FILE_KEY)]

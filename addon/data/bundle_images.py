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

import hashlib
import os
from pathlib import Path

import bpy
import numpy as np

from ...precompute import bundle as bundlemod
from ...precompute.core import images
from ...precompute.core.atomic import WriteError
from ...precompute.core.errors import BundleError
from ...precompute.shading import BTFCloth
from .bundles import stored

FILE_KEY = "loomlight_file"
STAMP_KEY = "loomlight_stamp"
#: Suffix of the folder beside a bundle that holds its derived images.
CACHE_SUFFIX = ".cache"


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


def derived_image(b, key: str, array, *, name: str):
    """An image holding ``array`` (H,W,3) or (H,W,4) float, row 0 at the bottom, made from bundle ``b``.

    Used where a bundle file cannot be sampled as is (the 2-channel lobe
    map: Cycles reads two channels as grey + alpha, EEVEE as red + green;
    the re-packed BTF). The array is written as a float OpenEXR into
    :func:`cache_dir` and the image refers to that file, so the .blend
    stays small (:func:`pack` packs on request); where the folder cannot
    be written the image is packed instead. Reused while the bundle's stamp
    is unchanged, rewritten and reloaded after a rebake.
    """
    st = stamp(b.path)
    tag = f"{b.path / key}#derived"
    img = next((i for i in bpy.data.images if i.get(FILE_KEY) == tag), None)
    if img is not None and img.get(STAMP_KEY) == st:
        return img
    array = np.asarray(array, dtype=np.float32)
    target = cache_dir(b) / (hashlib.sha256(key.encode()).hexdigest()[:12] + ".exr")
    try:
        target.parent.mkdir(exist_ok=True)
        images.write_image(str(target), array, dtype="float", channels="RGBA"[:array.shape[2]])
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
            img = _packed_image(array, name)
    img[FILE_KEY] = tag
    img[STAMP_KEY] = st
    img.colorspace_settings.is_data = True
    img.alpha_mode = 'CHANNEL_PACKED'  # A is data (the BTF's coverage), never premultiplied
    if was_packed and img.packed_file is None:
        img.pack()
    return img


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
    material = b.material
    rgb = np.zeros(material["exponent"].shape + (3,), dtype=np.float32)
    rgb[..., 0] = material["exponent"]
    rgb[..., 1] = material["blinn"]
    out[lobe_file] = derived_image(b, lobe_file, rgb, name=f"{b.name}/{lobe_file}")
    return out


def btf_image(b, grid=None, model=None):
    """The re-packed BTF atlas of bundle ``b`` and its model: (Image, ``precompute.shading.BTFCloth``).

    The BTF is read (BundleError for a bundle without one or a broken
    ``btf.exr``) and resampled onto the light × view grids every call (the
    CPU twin of the nodes); the image is reused while the bundle and the
    grid are unchanged.
    """
    if model is None:
        model = BTFCloth.from_bundle(b, grid)
    key = f"{b.products['btf']['file']}#grid{model.grid_lights}x{model.grid_views}"
    img = derived_image(b, key, model.atlas(), name=f"{b.name}/btf_grid{model.grid_lights}")
    return img, model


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

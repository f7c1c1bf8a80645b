"""Bundles inside Blender: paths relative to the .blend, images loaded once and reloaded on change.

A bundle image is an ``Image`` data-block tagged with the absolute path of its
file (``loomlight_file``) and the bundle's *stamp* (a hash of
``bundle.json``, which changes with every bake). :func:`load_images` reuses
a tagged image with the same stamp, reloads it when the stamp changed (a
rebake), and loads it otherwise; images are Non-Color with channel-packed
alpha (the material map keeps ks in A).

No ``from __future__ import annotations``: Blender reads the operator's annotations.
"""

import hashlib
import os
from pathlib import Path

import bpy

from ..precompute import bundle as bundlemod
from ..precompute.core.errors import BundleError

FILE_KEY = "loomlight_file"
STAMP_KEY = "loomlight_stamp"


def absolute(path: str) -> Path:
    """Absolute path of a stored bundle path (``//`` = the .blend's folder)."""
    if path.startswith("//") and not bpy.data.filepath:
        raise BundleError(f"bundle path {path!r} is relative to the .blend file, which is not saved")
    return Path(bpy.path.abspath(path)).absolute()


def stored(path: os.PathLike | str) -> str:
    """How to store ``path``: relative to the .blend (``//…``) when it is saved and on the same drive."""
    p = str(Path(path).absolute())
    if bpy.data.filepath:
        try:
            return bpy.path.relpath(p)
        except ValueError:  # another drive (Windows)
            return p
    return p


def stamp(path: Path) -> str:
    """Hash of the bundle's manifest: changes whenever the bundle is rebaked."""
    try:
        data = (Path(path) / bundlemod.MANIFEST).read_bytes()
    except OSError as ex:
        raise BundleError(f"{path}: cannot read {bundlemod.MANIFEST} ({ex.strerror})") from None
    return hashlib.sha256(data).hexdigest()[:16]


def open_bundle(path: str):
    """Open a bundle from a stored or absolute path (BundleError with one line if it is not one)."""
    return bundlemod.open(absolute(path))


def heightfield_files(b) -> list[str]:
    """The bundle files the heightfield-cloth group samples."""
    p = b.products
    files = [p["normals"]["file"], p["material"]["file"], p["material"]["lobe_file"], *p["shadow_ellipses"]["files"]]
    if "scatter_regions" in p:
        files.append(p["scatter_regions"]["file"])
    return files


def derived_image(b, key: str, array, *, name: str):
    """A packed float image holding ``array`` (H,W,3) or (H,W,4), bottom-up, made from bundle ``b``.

    Reused while the bundle's stamp is unchanged, refilled after a rebake.
    Used where a bundle file cannot be sampled as is (the 2-channel lobe
    map: Cycles reads two channels as grey + alpha, EEVEE as red + green).
    """
    import numpy as np

    st = stamp(b.path)
    tag = f"{b.path / key}#derived"
    img = next((i for i in bpy.data.images if i.get(FILE_KEY) == tag), None)
    if img is not None and img.get(STAMP_KEY) == st:
        return img
    h, w = array.shape[:2]
    rgba = array.shape[2] == 4
    if img is None or tuple(img.size) != (w, h):
        if img is not None:
            bpy.data.images.remove(img)
        img = bpy.data.images.new(name, w, h, alpha=rgba, float_buffer=True, is_data=True)
        img[FILE_KEY] = tag
    if rgba:
        img.alpha_mode = 'CHANNEL_PACKED'  # A is data (the BTF's coverage), never premultiplied
    px = np.ones((h, w, 4), dtype=np.float32)
    px[..., :array.shape[2]] = array
    img.pixels.foreach_set(px.ravel())
    img.pack()
    img[STAMP_KEY] = st
    return img


def heightfield_images(b) -> dict:
    """Images of the heightfield-cloth group: bundle file name → Image (the lobe map derived)."""
    import numpy as np

    lobe_file = b.products["material"]["lobe_file"]
    out = load_images(b, [f for f in heightfield_files(b) if f != lobe_file])
    lobe = b._read(lobe_file)
    rgb = np.zeros(lobe.shape[:2] + (3,), dtype=np.float32)
    rgb[..., :min(2, lobe.shape[2])] = lobe[..., :2]
    out[lobe_file] = derived_image(b, lobe_file, rgb, name=f"{b.name}/{lobe_file}")
    return out


def btf_image(b, grid=None, model=None):
    """The re-packed BTF atlas of bundle ``b`` and its model: (Image, ``cloth_model.BTFCloth``).

    The BTF is read (BundleError for a bundle without one or a broken
    ``btf.exr``) and resampled onto the light × view grids every call (the
    CPU twin of the nodes); the image is reused while the bundle and the
    grid are unchanged.
    """
    from ..precompute.shading import cloth_model

    if model is None:
        model = cloth_model.BTFCloth.from_bundle(b, grid)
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
                img.filepath = stored(path)
                img.reload()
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


# ---------------------------------------------------------------------------
# Operator


class LOOMLIGHT_OT_load_bundle(bpy.types.Operator):
    """Load a Loomlight bundle (NAME.loom) to make cloth materials from"""

    bl_idname = "loomlight.load_bundle"
    bl_label = "Load Bundle"
    bl_options = {'REGISTER', 'UNDO'}

    filepath: bpy.props.StringProperty(
        name="Bundle", description="A NAME.loom folder, or its bundle.json", subtype='FILE_PATH',
        options={'PATH_SUPPORTS_BLEND_RELATIVE'} if bpy.app.version >= (4, 5, 0) else set())
    filter_glob: bpy.props.StringProperty(default="bundle.json", options={'HIDDEN'})

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        from ..precompute.core.errors import LoomlightError
        from . import materials

        raw = self.filepath.strip()
        if not raw:
            self.report({'ERROR'}, "choose a bundle (a NAME.loom folder or its bundle.json)")
            return {'CANCELLED'}
        try:
            path = absolute(raw)
            if path.name == bundlemod.MANIFEST:
                path = path.parent
            b = bundlemod.open(path)
            b.verify()
            # Materials of this bundle are refreshed first: if that fails, nothing changed.
            count = materials.refresh_materials(b, context.scene)
        except LoomlightError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        context.scene.loomlight.bundle_path = stored(b.path)
        extra = f", refreshed {count} material(s)" if count else ""
        self.report({'INFO'}, f"loaded bundle {b.name} ({', '.join(b.products)}){extra}")
        return {'FINISHED'}


classes = (LOOMLIGHT_OT_load_bundle,)

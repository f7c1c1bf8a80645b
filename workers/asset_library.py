"""The ``asset_library`` worker: the cloth asset library's .blend (``python -m precompute assets``).

Job (written by :mod:`precompute.library.build`): ``library`` (the library
folder), ``blend`` (the temporary .blend to save, inside that folder),
``assets`` (per material: ``name``, ``bundle`` relative to the library,
``level`` — VOLUME, SVBRDF, BTF or HEIGHTFIELD —, ``catalog``, ``catalog_id``,
``description``, ``preset``), ``catalogs`` (name → UUID), ``preview_size``,
``samples`` and ``sheet`` (a PNG for all previews side by side, or null).
No arrays.

The extension is enabled as Blender enables it (:mod:`.extension`) and
every material is made with its own operators, as an artist would:
``loomlight.load_bundle`` then ``loomlight.apply_material(kind=LEVEL)`` on
a draped panel (:mod:`.garment_scene`) lit by one sun. The file is saved
first, so the bundle and image paths are stored relative to the library
folder (``//bundles/NAME.loom``) and the folder can move. Each material is
made portable (``addon/nodes/asset_inputs.py``: the scene-dependent inputs
read from the object it is dropped on), marked as an asset in its catalog
with the preset's description, and gets a preview: an EEVEE render of the
panel (``preview_size``² pixels, ``samples`` samples) loaded into the
material's preview image. The scene objects are removed before the final
save; the file holds the materials, their node groups and images.

Result: ``materials`` (material names, in the order of ``assets``),
``previews`` (mean sRGB value of each preview: a check that something was drawn).
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from . import extension, garment_scene
from .jobfiles import EXIT_OK, JobError, read_job, write_result

__all__ = ["run", "PREVIEW_TILES", "build_asset", "preview_pixels"]

#: Tiles across the preview panel's width (the library materials themselves keep real scale).
PREVIEW_TILES = 5.0
#: Levels the worker knows (``loomlight.apply_material`` kinds).
LEVELS = ("VOLUME", "SVBRDF", "BTF", "HEIGHTFIELD")


def run(folder) -> int:
    """Build the library described by the job in ``folder``; returns the exit status."""
    job, _ = read_job(folder)
    folder = Path(folder)
    library = Path(job["library"])
    assets = job["assets"]
    for a in assets:
        if a["level"] not in LEVELS:
            raise JobError(f"{a['name']}: unknown material level {a['level']!r}")
        if not (library / a["bundle"] / "bundle.json").is_file():
            raise JobError(f"{a['name']}: no bundle at {library / a['bundle']}")
    ext = extension.load_extension()
    portable = ext.addon.nodes.asset_inputs
    bpy.ops.wm.read_homefile(use_empty=True)
    blend = str(job["blend"])
    bpy.ops.wm.save_as_mainfile(filepath=blend)  # from now on paths are stored relative to the library
    size, samples = int(job["preview_size"]), int(job["samples"])
    names, previews = [], []
    for i, a in enumerate(assets):
        mat, pixels = build_asset(a, library, folder / f"preview_{i}.png", size, samples, portable)
        names.append(mat.name)
        previews.append(pixels)
    _clear_scene()
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    if job.get("sheet"):
        _save_sheet(previews, size, job["sheet"])
    write_result(folder, status="ok", materials=names, previews=[float(p[..., :3].mean()) for p in previews])
    return EXIT_OK


def build_asset(asset: dict, library: Path, png: Path, size: int, samples: int, portable):
    """Make the material of ``asset`` on a preview panel, render its preview and mark it; returns (material, pixels).

    ``portable`` is the extension's ``addon.nodes.asset_inputs`` module.
    ``pixels`` is the preview as a (size, size, 4) float32 array, rows bottom-up.
    """
    _clear_scene()
    objs = garment_scene.build_draped_panel(48, 1, size, samples)
    objs["world"].node_tree.nodes["Background"].inputs["Strength"].default_value = 0.3
    garment = objs["garment"]
    bpy.ops.loomlight.load_bundle(filepath=str(library / asset["bundle"]))
    for ob in bpy.context.scene.objects:
        ob.select_set(ob == garment)
    bpy.context.view_layer.objects.active = garment
    bpy.ops.loomlight.apply_material(kind=asset["level"])
    mat = garment.active_material
    tile = tuple(mat.loomlight.tile_size)
    real = (1.0 / max(tile[0], 1e-9), 1.0 / max(tile[1], 1e-9), 1.0)  # real scale at 1 m per UV unit
    _set_tiling(mat, portable, PREVIEW_TILES / garment_scene.WIDTH * garment_scene.UV_UNIT)
    portable.make_portable(mat)  # the library values: this scene's light, world and camera (not fitted)
    _set_library_value(mat, portable, "UV Scale", (garment_scene.UV_UNIT, garment_scene.UV_UNIT, 1.0))
    bpy.context.scene.render.filepath = str(png)
    bpy.ops.render.render(write_still=True)
    pixels = preview_pixels(png, size)
    _set_tiling(mat, portable, real)
    mat.loomlight.uv_scale = (1.0, 1.0)
    _set_library_value(mat, portable, "UV Scale", (1.0, 1.0, 1.0))  # the default: 1 m per UV unit, as the Tiling
    mat.asset_mark()
    mat.use_fake_user = True
    meta = mat.asset_data
    meta.catalog_id = asset["catalog_id"]
    meta.description = asset.get("description") or f"Loomlight cloth from preset {asset['name']}"
    for tag in ("Loomlight", "cloth", asset["catalog"], asset["level"].lower()):
        meta.tags.new(tag, skip_if_exists=True)
    preview = mat.preview_ensure()
    preview.image_size = (size, size)
    preview.image_pixels_float = pixels.ravel()
    return mat, pixels


def preview_pixels(png: Path, size: int) -> np.ndarray:
    """The rendered PNG as (size, size, 4) float32 display values (rows bottom-up, as Blender stores them)."""
    img = bpy.data.images.load(str(png), check_existing=False)
    try:
        px = np.empty(len(img.pixels), dtype=np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return px.reshape(size, size, 4)


def _set_tiling(mat, portable, tiling) -> None:
    """Set the material's Tiling (before :func:`make_portable`: the input; after: the library value)."""
    t = (tiling, tiling, 1.0) if isinstance(tiling, float) else tuple(tiling)
    mat.loomlight.use_real_scale = False
    for node in mat.node_tree.nodes:
        if node.bl_idname == "ShaderNodeGroup" and "Tiling" in node.inputs:
            sock = node.inputs["Tiling"]
            (portable.library_socket(sock) if sock.is_linked else sock).default_value = t


def _set_library_value(mat, portable, name: str, value) -> None:
    """Set the library value of the portable input ``name`` of ``mat``'s group nodes."""
    for node in mat.node_tree.nodes:
        if node.bl_idname == "ShaderNodeGroup" and name in node.inputs and node.inputs[name].is_linked:
            portable.library_socket(node.inputs[name]).default_value = value


def _clear_scene() -> None:
    """Remove the preview scene's objects and world and whatever only they used (the assets have fake users)."""
    scene = bpy.context.scene
    for ob in list(scene.objects):
        bpy.data.objects.remove(ob)
    scene.world = None
    if hasattr(scene, "loomlight"):
        scene.loomlight.bundle_path = ""
    bpy.data.orphans_purge(do_local_ids=True, do_linked_ids=False, do_recursive=True)


def _save_sheet(previews, size: int, path: str) -> None:
    """All previews side by side (up to 8 a row) as one PNG."""
    cols = min(8, len(previews))
    rows = -(-len(previews) // cols)
    sheet = np.ones((rows * size, cols * size, 4), dtype=np.float32)
    for i, px in enumerate(previews):
        r, c = rows - 1 - i // cols, i % cols  # rows bottom-up
        sheet[r * size:(r + 1) * size, c * size:(c + 1) * size] = px
    img = bpy.data.images.new("loomlight previews", cols * size, rows * size, alpha=False)
    try:
        img.pixels.foreach_set(sheet.ravel())
        img.filepath_raw = str(path)
        img.file_format = 'PNG'
        img.save()
    finally:
        bpy.data.images.remove(img)

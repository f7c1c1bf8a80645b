"""Operators: thin adapters from Blender data to backend jobs.

No ``from __future__ import annotations`` here: Blender reads the property
annotations of registered classes as objects, not strings.
"""

import math
import shutil
import tempfile
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, FloatVectorProperty, IntProperty, StringProperty

from ..precompute.core.errors import BundleExistsError, InputError
from . import jobs

BUNDLE_SUFFIX = ".loom"
# Blender 4.5+ warns about "//" in path properties without this option (older ones lack it).
_BLEND_RELATIVE = {'PATH_SUPPORTS_BLEND_RELATIVE'} if bpy.app.version >= (4, 5, 0) else set()


# ---------------------------------------------------------------------------
# Helpers (no operator state)


def image_heights(image) -> np.ndarray:
    """Heights of an image data-block, top row first.

    Parameters
    ----------
    image : bpy.types.Image

    Returns
    -------
    numpy.ndarray
        float32, shape (H, W): the red channel of ``Image.pixels`` (grey
        images have R = G = B), values as Blender stores them (bytes / 255 for
        8-bit images, no colour conversion), rows flipped because Blender
        stores them bottom-up.

    Raises
    ------
    InputError
        The image has no pixels (missing file) or non-finite values.
    """
    width, height = image.size
    channels = image.channels
    if width == 0 or height == 0 or channels == 0:
        raise InputError(f"image {image.name!r} has no pixels (is its file missing?)")
    buf = np.empty(width * height * channels, dtype=np.float32)
    image.pixels.foreach_get(buf)
    heights = np.ascontiguousarray(buf.reshape(height, width, channels)[::-1, :, 0])
    if not np.isfinite(heights).all():
        raise InputError(f"image {image.name!r} has non-finite pixel values")
    return heights


def write_height_exr(path: Path, heights: np.ndarray) -> None:
    """Write ``heights`` (float32, (H, W), top row first) as a one-channel float OpenEXR."""
    import OpenImageIO as oiio  # ships with Blender; imported only when baking

    rows, cols = heights.shape
    spec = oiio.ImageSpec(cols, rows, 1, "float")
    spec.channelnames = ("Y",)
    spec.attribute("compression", "zip")
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise InputError(f"cannot write {path}: {oiio.geterror()}")
    try:
        # (H, W, 1): OpenImageIO reads a 2-D array as (pixels, channels).
        pixels = np.ascontiguousarray(heights, dtype=np.float32).reshape(rows, cols, 1)
        if not (out.open(str(path), spec) and out.write_image(pixels)):
            raise InputError(f"cannot write {path}: {out.geterror()}")
    finally:
        out.close()


def image_file_size(path: Path) -> tuple[int, int]:
    """(rows, columns) of an image file, read from its header."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(f"cannot read heightfield image {path}: {oiio.geterror()}")
    try:
        spec = inp.spec()
        return spec.height, spec.width
    finally:
        inp.close()


def toml_value(value) -> str:
    """A TOML literal for a bool, int, finite float, str or a list of those."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InputError(f"{value} is not a finite number")
        return repr(value)
    if isinstance(value, str):
        # JSON string escapes are valid TOML basic-string escapes.
        import json

        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML literal for {type(value).__name__}")


def heightfield_preset_toml(
    *, image_file: Path, resolution: tuple[int, int], extent: tuple[float, float], periodic: bool,
    height_scale: float, directions: int, bounces: int,
) -> str:
    """A job preset (schema 1) baking the heightfield in ``image_file``.

    ``resolution`` is (rows, columns) of the image, ``extent`` the tile's
    (x, y) size in scene units.
    """
    v = toml_value
    return "\n".join((
        "# Written by Loomlight's loomlight.bake_heightfield operator.",
        "schema = 1",
        'name = "heightfield"',
        "",
        "[heightfield]",
        'generator = "image"',
        f"resolution = {v([int(resolution[0]), int(resolution[1])])}",
        f"extent = {v([float(extent[0]), float(extent[1])])}",
        f"periodic = {v(bool(periodic))}",
        "",
        "[heightfield.image]",
        f"file = {v(str(image_file))}",
        f"height_scale = {v(float(height_scale))}",
        "",
        "[[materials]]",
        'name = "default"',
        "albedo = [0.8, 0.8, 0.8]",
        "specular = 0.0",
        "exponent = 20.0",
        'lobe = "phong"',
        "",
        "[bake]",
        f"directions = {v(int(directions))}",
        f"bounces = {v(int(bounces))}",
        "",
    ))


def resolve_bundle_path(raw: str, *, overwrite: bool) -> Path:
    """Absolute bundle directory for the ``output`` property (``//`` = next to the .blend).

    A missing ``.loom`` suffix is added. Raises InputError / BundleExistsError.
    """
    raw = raw.strip()
    if not raw:
        raise InputError("choose an output bundle path")
    if raw.startswith("//") and not bpy.data.filepath:
        raise InputError(f"output {raw!r} is relative to the .blend file, which is not saved yet; save it or choose an absolute path")
    path = Path(bpy.path.abspath(raw)).absolute()
    if path.suffix != BUNDLE_SUFFIX:
        path = path.with_name(path.name + BUNDLE_SUFFIX)
    if not path.parent.is_dir():
        raise InputError(f"output folder {path.parent} does not exist")
    if path.exists():
        if not path.is_dir():
            raise InputError(f"output {path} exists and is not a bundle directory")
        if not overwrite:
            raise BundleExistsError(f"bundle {path} exists; enable Overwrite to replace it")
    return path


# ---------------------------------------------------------------------------
# Operators


class LOOMLIGHT_OT_bake_heightfield(jobs.JobOperatorMixin, bpy.types.Operator):
    """Bake a heightfield image into a Loomlight bundle (visibility, shadows, indirect light)"""

    bl_idname = "loomlight.bake_heightfield"
    bl_label = "Bake Heightfield"
    # No UNDO: the operator writes files outside the .blend and changes no data-block,
    # so an undo step would be empty and could not take the bundle back anyway.
    bl_options = {'REGISTER'}

    image: StringProperty(
        name="Image",
        description="Image data-block with the heights (red channel); when empty, File is used",
    )
    filepath: StringProperty(
        name="File",
        description="Heightfield image file, used when no image data-block is given",
        subtype='FILE_PATH', options=_BLEND_RELATIVE,
    )
    extent: FloatVectorProperty(
        name="Extent",
        description="Size of the tile along x and y in scene units",
        size=2, default=(1.0, 1.0), min=0.0, soft_min=1e-3, unit='LENGTH',
    )
    height_scale: FloatProperty(
        name="Height Scale",
        description="Scene units per unit of image value",
        default=1.0,
    )
    periodic: BoolProperty(
        name="Periodic",
        description="The tile repeats: rays leaving one side re-enter at the other",
        default=True,
    )
    directions: IntProperty(
        name="Directions",
        description="Number of sampled directions over the sphere (half of them above the surface)",
        default=128, min=8,
    )
    bounces: IntProperty(
        name="Bounces",
        description="Indirect light bounces inside the micro geometry",
        default=2, min=0,
    )
    output: StringProperty(
        name="Output",
        description="Bundle directory to write (NAME.loom); // is the .blend file's folder",
        default="//heightfield.loom",
        subtype='FILE_PATH', options=_BLEND_RELATIVE,
    )
    overwrite: BoolProperty(
        name="Overwrite",
        description="Replace an existing bundle",
        default=False,
    )

    def invoke(self, context, event):
        if not self.image and not self.filepath:
            image = getattr(context.space_data, "image", None)
            if image is not None:
                self.image = image.name
        return self.run_job(context, invoked=True)

    def execute(self, context):
        return self.run_job(context, invoked=False)

    def make_job(self, context) -> jobs.Job:
        extent = tuple(self.extent)
        if not all(math.isfinite(e) and e > 0.0 for e in extent):
            raise InputError(f"extent must be two positive sizes, got ({extent[0]:g}, {extent[1]:g})")
        out = resolve_bundle_path(self.output, overwrite=self.overwrite)
        image = None
        if self.image:
            image = bpy.data.images.get(self.image)
            if image is None:
                raise InputError(f"there is no image data-block named {self.image!r}")
        elif self.filepath:
            image_file = Path(bpy.path.abspath(self.filepath)).absolute()
            if not image_file.is_file():
                raise InputError(f"heightfield image {image_file} not found")
        else:
            raise InputError("choose an image data-block or an image file with the heights")

        workdir = Path(tempfile.mkdtemp(prefix="loomlight-job-"))
        try:
            if image is not None:
                heights = image_heights(image)
                image_file = workdir / "height.exr"
                write_height_exr(image_file, heights)
                resolution = heights.shape
            else:
                resolution = image_file_size(image_file)
            preset = workdir / "job.toml"
            preset.write_text(
                heightfield_preset_toml(
                    image_file=image_file, resolution=resolution, extent=extent, periodic=self.periodic,
                    height_scale=self.height_scale, directions=self.directions, bounces=self.bounces,
                ),
                encoding="utf-8",
            )
        except BaseException:
            shutil.rmtree(workdir, ignore_errors=True)
            raise

        force = bool(self.overwrite)

        def run_inline(progress):
            from ..precompute import bake as pipeline  # heavy (embreex): imported when baking only

            pipeline.bake_preset(preset, out, force=force, progress=progress)

        cli_args = ("bake", str(preset), "--out", str(out), *(("--force",) if force else ()), "--progress-format", "json")
        return jobs.Job(title="Baking heightfield", cli_args=cli_args, run_inline=run_inline, workdir=workdir, output=out)


def draw_image_menu(self, context):
    """Entry in the Image editor's Image menu."""
    layout = self.layout
    layout.separator()
    op = layout.operator(LOOMLIGHT_OT_bake_heightfield.bl_idname, text="Bake Loomlight Heightfield", icon='RENDER_STILL')
    image = getattr(context.space_data, "image", None)
    if image is not None:
        op.image = image.name


classes = (LOOMLIGHT_OT_bake_heightfield,)

menus = (("IMAGE_MT_image", draw_image_menu),)

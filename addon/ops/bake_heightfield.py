"""``loomlight.bake_heightfield``: bake a heightfield image (a data-block or a file) into a bundle.

The image's heights go to a float OpenEXR and a heightfield job preset in a
temporary folder (:mod:`..data.height_images`, :mod:`..data.job_presets`),
then the backend bakes it like any preset (:func:`.bake.preset_bake_job`).
The bundle is named after the image and becomes the scene's bundle, like
the bundle of ``loomlight.bake`` (:class:`.bake.SceneBakeMixin`), so
``loomlight.apply_material`` can use it at once.
The Image editor's Image menu has an entry for it (:mod:`..ui.menus`).

Height scale 0 (the default) picks the scale from the image: the image's
value range becomes :data:`AUTO_RELIEF` × the tile's smaller side
(:func:`auto_height_scale`), a relief of about a yarn on a tile of a few.

No ``from __future__ import annotations`` here: Blender reads the property
annotations of registered classes as objects, not strings.
"""

import math
import re
import shutil
import tempfile
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, FloatVectorProperty, IntProperty, StringProperty

from ...precompute.core import images
from ...precompute.core.errors import InputError
from ..data.bundles import resolve_output
from ..data.height_images import image_heights, write_height_exr
from ..data.job_presets import bundle_name, heightfield_preset_toml
from ..data.settings import path_property
from .bake import SceneBakeMixin, preset_bake_job
from .jobs import Job

#: Relief (highest minus lowest point) of the automatic height scale, as a fraction of the tile's smaller side.
AUTO_RELIEF = 0.1


def auto_height_scale(heights: np.ndarray, extent: tuple[float, float]) -> float:
    """The height scale that gives ``heights`` a relief of :data:`AUTO_RELIEF` × the smaller tile side.

    Parameters
    ----------
    heights : numpy.ndarray
        Image values, any shape, float.
    extent : (float, float)
        Tile size along x and y in scene units.

    Returns
    -------
    float
        Scene units per unit of image value; 1 for a flat image.
    """
    span = float(np.max(heights) - np.min(heights)) if heights.size else 0.0
    if not math.isfinite(span) or span <= 0.0:
        return 1.0
    return AUTO_RELIEF * min(extent) / span


def image_stem(name: str) -> str:
    """An image's name without a file extension (``"denim.png"`` → ``"denim"``)."""
    return re.sub(r"\.(png|jpe?g|exr|tiff?|tga|bmp|hdr|webp)$", "", name, flags=re.IGNORECASE) or name


class LOOMLIGHT_OT_bake_heightfield(SceneBakeMixin, bpy.types.Operator):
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
    filepath: path_property("File", "Heightfield image file, used when no image data-block is given")
    extent: FloatVectorProperty(
        name="Extent",
        description="Size of the tile along x and y in scene units",
        size=2, default=(1.0, 1.0), min=0.0, soft_min=1e-3, unit='LENGTH',
    )
    height_scale: FloatProperty(
        name="Height Scale",
        description="Scene units per unit of image value; 0: automatic (the image's range becomes "
                    "a tenth of the tile's smaller side)",
        default=0.0, min=0.0,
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
    output: path_property("Output", "Bundle directory to write (NAME.loom); // is the .blend file's folder; "
                          "empty: //<image name>.loom")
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

    def make_job(self, context) -> Job:
        extent = tuple(self.extent)
        if not all(math.isfinite(e) and e > 0.0 for e in extent):
            raise InputError(f"extent must be two positive sizes, got ({extent[0]:g}, {extent[1]:g})")
        image = None
        if self.image:
            image = bpy.data.images.get(self.image)
            if image is None:
                raise InputError(f"there is no image data-block named {self.image!r}")
            name = image_stem(image.name)
        elif self.filepath:
            image_file = Path(bpy.path.abspath(self.filepath)).absolute()
            if not image_file.is_file():
                raise InputError(f"heightfield image {image_file} not found")
            name = image_file.stem
        else:
            raise InputError("choose an image data-block or an image file with the heights")
        name = bundle_name(name)
        out = resolve_output(self.output or f"//{name}.loom", overwrite=self.overwrite)

        workdir = Path(tempfile.mkdtemp(prefix="loomlight-job-"))
        try:
            if image is not None:
                heights = image_heights(image)
                image_file = workdir / "height.exr"
                write_height_exr(image_file, heights)
            else:
                heights = images.read_image(str(image_file))[..., 0]  # the channel the image generator reads
            scale = self.height_scale if self.height_scale > 0.0 else auto_height_scale(heights, extent)
            preset = workdir / "job.toml"
            preset.write_text(
                heightfield_preset_toml(
                    image_file=image_file, resolution=heights.shape[:2], extent=extent, periodic=self.periodic,
                    height_scale=scale, directions=self.directions, bounces=self.bounces, name=name,
                ),
                encoding="utf-8",
            )
        except BaseException:
            shutil.rmtree(workdir, ignore_errors=True)
            raise
        job = preset_bake_job(f"Baking heightfield {name}", preset, out, force=bool(self.overwrite), workdir=workdir)
        return self.keep_source(job)


classes = (LOOMLIGHT_OT_bake_heightfield,)

"""Images of the Knit Volume material: the packed volume atlas, its level table, the stitch chart.

Blender's shader nodes have no 3D textures, and the bundle's ``volume``
product keeps each quantity of each mip level in a file of its own
(``precompute.bundle.products.volume``). The material samples one float
image instead: every level's fields (direction and opacity, k_d and k_s,
N and the loop weight, the shadow fractions in groups of four) packed by
``precompute.volume.shade.atlas`` with one-texel periodic borders, plus a
1×L table of where each level lies. A bundle baked with the
``volume_atlas`` product (every volume bake since issue 16) holds both,
packed with its own materials: applying the material checks the entry and
the headers and loads them. For other materials, or a bundle baked before
the product existed, both are derived images
(:func:`..data.bundle_images.derived_image`): packed once, written beside
the bundle atomically, reused while the bundle is unchanged.

The chart is an image of its own, one pixel per stitch replication (linear
colours): the bundle's chart, or a chart file (PNG one pixel per stitch,
or a TOML matrix of palette indices, ``precompute.volume.read_chart``)
given in the panel; the material samples it with two reads (T_a and T_b).
"""

import hashlib
from pathlib import Path

from ...precompute.bundle.products import volume_atlas as volume_atlas_codec
from ...precompute.volume.chart import read_chart
from ...precompute.volume.shade import KnitMaterials, atlas, level_fields, quantities
from .bundle_images import check_header, derived_image, load_images


def stored_atlas(b, materials: KnitMaterials):
    """The (atlas, table) file names of bundle ``b``'s ``volume_atlas`` product packed with ``materials``, or None.

    The entry's keys and both files' headers are checked (BundleError, one line, for a broken one);
    no pixels are read.
    """
    entry = b.products.get(volume_atlas_codec.NAME)
    if entry is None or entry.get("materials") != volume_atlas_codec.materials_key(materials):
        return None
    where = f"products.{volume_atlas_codec.NAME}"
    check_header(b, b.path / entry["file"], volume_atlas_codec.check(b, entry), f"{where}.file")
    check_header(b, b.path / entry["table"], (1, len(entry["levels"])), f"{where}.table")
    return entry["file"], entry["table"]


def volume_atlas(b, volume, materials: KnitMaterials):
    """The packed atlas and level table of bundle ``b``'s volume: (atlas Image, table Image).

    The bundle's ``volume_atlas`` where it was packed with ``materials``
    (:func:`stored_atlas`), else derived images beside the bundle, packed
    (``precompute.volume.shade.level_fields`` and ``atlas``) only where no
    cache file of this bake and these materials exists.
    """
    stored = stored_atlas(b, materials)
    if stored is not None:
        imgs = load_images(b, stored)
        return imgs[stored[0]], imgs[stored[1]]
    packed = []

    def part(which):
        def make():
            if not packed:
                packed.extend(atlas(level_fields(volume, materials)))
            return packed[which]
        return make

    key = f"{b.products['volume']['levels'][0]['direction']}#knit-atlas-{volume_atlas_codec.materials_key(materials)}"
    shape = volume_atlas_codec.atlas_size(quantities(volume), [lv.shape for lv in volume.levels])
    atlas_img = derived_image(b, key, part(0), name=f"{b.name}/knit_volume", shape=shape)
    table_img = derived_image(b, key + "-table", part(1), name=f"{b.name}/knit_volume_levels",
                              shape=(1, len(volume.levels)))
    return atlas_img, table_img


def chart_image(b, chart, *, key: str = "bundle"):
    """An image of ``chart``'s colours (H×W stitches, row 0 the bottom row), derived beside bundle ``b``."""
    colours = chart.colours.astype("float32")
    digest = hashlib.sha256(chart.indices.tobytes() + chart.palette.tobytes()).hexdigest()[:8]
    return derived_image(b, f"knit-chart-{key}-{digest}", colours, name=f"{b.name}/chart {chart.source or key}")


def chart_from_file(path, materials: KnitMaterials):
    """Read a chart file (LoomlightError, one line, for a bad one): a TOML chart indexes the bundle's materials."""
    p = Path(path)
    palette = materials.diffuse if p.suffix.lower() == ".toml" else None
    return read_chart(p, palette=palette)

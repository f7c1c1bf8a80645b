"""Images of the Knit Volume material: the packed volume atlas, its level table, the stitch chart.

Blender's shader nodes have no 3D textures, and the bundle's ``volume``
product keeps each quantity of each mip level in a file of its own
(``precompute.bundle.products.volume``). The material samples one float
image instead: every level's fields (direction and opacity, k_d and k_s,
N and the loop weight, the shadow fractions in groups of four) packed by
``precompute.volume.shade.atlas`` with one-texel periodic borders, plus a
1×L table of where each level lies. Both are derived images
(:func:`..data.bundle_images.derived_image`): written beside the bundle,
reused while the bundle is unchanged.

The chart is an image of its own, one pixel per stitch replication (linear
colours): the bundle's chart, or a chart file (PNG one pixel per stitch,
or a TOML matrix of palette indices, ``precompute.volume.read_chart``)
given in the panel; the material samples it with two reads (T_a and T_b).
"""

import hashlib
from pathlib import Path

from ...precompute.volume.chart import read_chart
from ...precompute.volume.shade import KnitMaterials, atlas, level_fields
from .bundle_images import derived_image


def volume_atlas(b, volume, materials: KnitMaterials):
    """The packed atlas and level table of bundle ``b``'s volume: (atlas Image, table Image, fields).

    ``fields`` are the :func:`precompute.volume.shade.level_fields` packed
    (what the CPU twin shades), returned so callers do not rebuild them.
    """
    fields = level_fields(volume, materials)
    image, table = atlas(fields)
    key = f"{b.products['volume']['levels'][0]['direction']}#knit-atlas-{_materials_key(materials)}"
    atlas_img = derived_image(b, key, image, name=f"{b.name}/knit_volume")
    table_img = derived_image(b, key + "-table", table, name=f"{b.name}/knit_volume_levels")
    return atlas_img, table_img, fields


def _materials_key(materials: KnitMaterials) -> str:
    data = b"".join(a.tobytes() for a in (materials.diffuse, materials.specular, materials.exponent))
    return hashlib.sha256(data).hexdigest()[:8]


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

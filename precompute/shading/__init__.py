"""CPU twins of the add-on's node groups: the same formulas, evaluated with numpy.

Renders are checked against them (``tests/addon``) and pipelines can shade
without Blender.

* :mod:`.sampling` — tile coordinates and texture reads (Closest, Linear, Extend);
* :mod:`.heightfield_cloth` — :class:`HeightfieldCloth`, the near level of heightfield bundles (thesis 6.3, 6.5);
* :mod:`.btf_cloth` — :class:`BTFCloth`, the BTF of mesh bundles and the BRDF level of both (thesis 6.1, 7.4.2);
* :mod:`.btf_atlas` — the pre-filtered levels of the BTF grid images and their atlas (Closest reads, footprint level);
* :mod:`.svbrdf_cloth` — :class:`SVBRDFCloth`, the fitted SVBRDF of chapter 8 with per-pixel mip levels (8.5);
* :mod:`.grids` — the light and view grids over the hemisphere that BTF cloth blends;
* :mod:`.lights` — Blender lights' direction and irradiance, and the sRGB display transform.
"""

from __future__ import annotations

from .btf_atlas import (DITHER_STEPS, FOOTPRINT_COS_FLOOR, AtlasLayout, dither_threshold, dithered_levels, footprint_lod,
                        level_sizes, level_weights, prefilter)
from .btf_cloth import BTF_INTERPOLATIONS, BTF_MIN_ALPHA, GRID_PRODUCT, BTFCloth
from .grids import (BTF_ATLAS_BUDGET, EXACT_FIT_RIDGE, btf_grid_size, exact_grid_weights, grid_directions,
                    grid_taps, grid_to_hemisphere, hemisphere_to_grid)
from .heightfield_cloth import DEFAULT_SOFTNESS, HORIZON_WIDTH, HeightfieldCloth, ellipse_shadow, horizon, lobe
from .lights import IRRADIANCE_PER_WATT, LIGHT_KINDS, local_light, to_srgb
from .svbrdf_cloth import SVBRDFAtlas, SVBRDFCloth, camera_pixel_size, read_svbrdf, view_grid
from .sampling import INTERPOLATIONS, pixel_uvs, sample, sample_extend, tile_coordinates

__all__ = [
    "BTF_ATLAS_BUDGET", "BTF_INTERPOLATIONS", "BTF_MIN_ALPHA", "FOOTPRINT_COS_FLOOR", "GRID_PRODUCT", "DEFAULT_SOFTNESS", "EXACT_FIT_RIDGE", "HORIZON_WIDTH", "INTERPOLATIONS",
    "IRRADIANCE_PER_WATT", "LIGHT_KINDS",
    "AtlasLayout", "BTFCloth", "HeightfieldCloth",
    "btf_grid_size", "dither_threshold", "dithered_levels", "DITHER_STEPS", "ellipse_shadow", "footprint_lod", "level_sizes", "level_weights", "prefilter", "exact_grid_weights", "grid_directions", "grid_taps", "grid_to_hemisphere",
    "hemisphere_to_grid", "horizon", "lobe", "local_light", "pixel_uvs", "sample", "sample_extend",
    "tile_coordinates", "to_srgb",
    "SVBRDFAtlas", "SVBRDFCloth", "camera_pixel_size", "read_svbrdf", "view_grid",
]

"""Textile units and measures: yarn counts → metres, and the figures the trade checks on a tile.

:mod:`.units` converts tex / Ne / denier, fibre densities, packing fractions
and thread counts into the tile's lengths (metres); :mod:`.measures` measures
cover factor (from above and oblique), crimp, yarn aspect ratio, loop length,
tightness factor and areal density on a built tile.
"""

from .measures import (COVER_AZIMUTHS, TextileReport, areal_density, cover_factor, crimp, loop_length,
                       textile_report, yarn_aspect, yarn_family, yarn_length)
from .units import (DEFAULT_PACKING, FIBRE_DENSITY, MUNDEN_KC, MUNDEN_KW, NE_TEX, UNITS, KnitCount, WeaveCount,
                    YarnCount, munden_counts, spacing, tex_from, tightness_factor, yarn_diameter)

__all__ = [
    "UNITS", "FIBRE_DENSITY", "DEFAULT_PACKING", "MUNDEN_KC", "MUNDEN_KW", "NE_TEX",
    "tex_from", "yarn_diameter", "spacing", "munden_counts", "tightness_factor",
    "YarnCount", "WeaveCount", "KnitCount",
    "COVER_AZIMUTHS", "cover_factor", "yarn_length", "yarn_family", "crimp", "yarn_aspect", "loop_length",
    "areal_density", "TextileReport", "textile_report",
]

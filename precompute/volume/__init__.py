"""Knit volumes (thesis chapter 9): voxelized strands, mip levels, self-shadow volumes, scattering, colour charts.

:func:`build` turns a knit (or weave) tile into a :class:`Volume`; the
steps are :func:`voxelize` (strands → level-0 sums), :func:`mip_levels`,
:func:`shadow_fractions` and :func:`scatter_factors`, run in the parts of
:mod:`.parts` (voxel slabs, shadow blocks: a batch bake's tasks). Charts are read by
:func:`read_chart`. The ``[volume]`` preset table is :class:`VolumeSettings`;
:class:`~.job.VolumeJob` is a bake stage's picklable input. :func:`shade` is
the CPU twin of the Knit Volume material (module ``precompute.volume.shade``:
the attribute of this package is the function).
"""

from .build import build, estimate_volume_memory, level_shapes  # noqa: F401
from .chart import chart_from_image, chart_from_rows, read_chart  # noqa: F401
from .job import VolumeJob, volume_job  # noqa: F401
from .mips import coarsen_opacity, coarsen_sums, mip_levels  # noqa: F401
from .model import ROLE_LEG, ROLE_LOOP, ROLES, Chart, Volume, VolumeLevel, voxel_centres  # noqa: F401
from .scatter import diffuse_term, scatter_factors  # noqa: F401
from .settings import VolumeSettings  # noqa: F401
from .shade import KnitMaterials, shade, shells  # noqa: F401 - the CPU twin of the Knit Volume material
from .shadows import shadow_directions, shadow_fractions, shadow_weights, transmittance  # noqa: F401
from .voxelize import Segments, VoxelSums, grid_bounds, principal_directions, segments_of, voxelize  # noqa: F401

"""Farm bakes: many presets, each split below the preset, on ``dask.distributed`` (docs/farm.md).

- :mod:`.plan`: presets → blocks (visibility directions, BRDF/BTF lights, SVBRDF, volume parts, surface);
- :mod:`.tasks`: the picklable top-level task functions, run in worker processes;
- :mod:`.merge`: block results → the bundle, through the bake's own writers (byte-identical to a local bake);
- :mod:`.run`: the driver (:func:`run_batch`): local cluster or a running scheduler, progress, resume.

Nothing here imports dask when it loads; the Blender add-on never imports this package.
"""

from .plan import LIGHT_BLOCK, VISIBILITY_BLOCK, Block, PresetPlan, plan_preset
from .run import DEFAULT_WORKERS, WORK_DIR, Outcome, run_batch

__all__ = ["DEFAULT_WORKERS", "LIGHT_BLOCK", "VISIBILITY_BLOCK", "WORK_DIR", "Block", "Outcome", "PresetPlan",
           "plan_preset", "run_batch"]

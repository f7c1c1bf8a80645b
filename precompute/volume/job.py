"""A knit-volume job: everything :func:`~.build.build` needs, made from a preset, picklable (a bake stage's input)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import InputError
from .build import build, estimate_volume_memory
from .chart import read_chart
from .model import Chart, Volume
from .settings import VolumeSettings

__all__ = ["VolumeJob", "volume_job", "require_yarns", "mean_albedo"]


def mean_albedo(materials) -> float:
    """k̄_d of the scattering pass: the mean over the materials of their mean albedo (0.5 without materials)."""
    if not materials:
        return 0.5
    return float(np.mean([np.mean(m.albedo) for m in materials]))


@dataclass(frozen=True, eq=False)
class VolumeJob:
    """The knit volume of one tile.

    Attributes
    ----------
    tile : ClothTile
        A knit or weave tile with strands.
    settings : VolumeSettings
    chart : Chart or None
    albedo : float
        k̄_d of the scattering pass.
    seed : int
    """

    tile: object
    settings: VolumeSettings
    chart: Optional[Chart] = None
    albedo: float = 0.5
    seed: int = 0

    def memory(self) -> int:
        """Rough peak bytes (:func:`~.build.estimate_volume_memory`)."""
        return estimate_volume_memory(self.settings, max(1, len(self.tile.material_names)))

    def run(self, progress=None) -> Volume:
        """Build the volume (:func:`~.build.build`)."""
        return build(self.tile, self.settings, chart=self.chart, albedo=self.albedo, seed=self.seed,
                     progress=progress)


def require_yarns(preset) -> None:
    """Refuse a preset without strands to voxelize (heightfield, mesh file), saying which kind it is.

    Raises
    ------
    InputError
    """
    if preset.kind not in ("knit", "weave"):
        raise InputError(f"a knit volume needs a knit (or weave) preset, whose strands it voxelizes; "
                         f"{preset.name!r} is a {preset.kind} preset")


def volume_job(preset, cloth=None, *, settings: VolumeSettings = None, chart=None) -> VolumeJob:
    """The volume job of a loaded knit (or weave) preset.

    Parameters
    ----------
    preset : Preset
    cloth : ClothTile, optional
        The preset's tile, when already built.
    settings : VolumeSettings, optional
        Default: the preset's ``[volume]`` table (or the defaults).
    chart : path-like, optional
        Overrides ``settings.chart``; its palette is the preset's ``[[materials]]``.

    Raises
    ------
    InputError
        A heightfield or mesh-file preset (say which); a chart for a weave;
        a chart that is not an image or does not fit the palette.
    """
    require_yarns(preset)
    settings = settings or preset.volume or VolumeSettings()
    path = chart if chart is not None else (settings.chart or None)
    read = None
    if path is not None:
        if preset.kind != "knit":
            raise InputError(f"a stitch colour chart needs a knit preset; {preset.name!r} is a {preset.kind} preset")
        read = read_chart(path, palette=np.array([m.albedo for m in preset.materials], dtype=np.float64),
                          names=tuple(m.name for m in preset.materials))
    tile = cloth if cloth is not None else preset.cloth()
    return VolumeJob(tile=tile, settings=settings, chart=read, albedo=mean_albedo(preset.materials),
                     seed=int(preset.bake.seed))

"""The ``[volume]`` preset table (thesis chapter 9): how a knit volume is built."""

from __future__ import annotations

from dataclasses import dataclass

from ..core.schema import Record, param

__all__ = ["VolumeSettings", "MAX_SIDE", "MAX_LAYERS"]

#: Largest number of voxels along x or y.
MAX_SIDE = 1024
#: Largest number of voxels along z (layers).
MAX_LAYERS = 64


@dataclass(frozen=True)
class VolumeSettings(Record):
    """How a knit volume is built (the ``[volume]`` table of a preset; the ``volume`` command's flags).

    Attributes
    ----------
    resolution : (int, int)
        (X, Y) voxels of level 0 over one period, each 1..MAX_SIDE.
    layers : int
        Z voxels of level 0 (the strands' height range), 1..MAX_LAYERS.
    shadow_directions : int
        S stored shadow directions (Hammersley over the sphere), 4..256.
    shadow_rays : int
        R traced directions each stored one is averaged from (9.3.1), 4..4096.
    scatter : bool
        Whether to run the view-independent scattering pass (9.3.3).
    scatter_rays : int
        Monte-Carlo directions per voxel and bounce of the scattering pass, 4..1024.
    scatter_bounces : int
        Scattering orders the pass adds, >= 1.
    diffuse : str
        The diffuse term of eq. 9.1 the scattering pass uses: ``"banks"``
        ((√(1 − ⟨g,ω⟩²))^4.8) or ``"squared"`` (the thesis's (1 − ⟨g,ω⟩²)²).
    chart : str
        A stitch colour chart (PNG, one pixel per stitch, or TOML matrix of
        palette indices), relative to the preset file; empty for none.
    """

    _label = "volume settings"
    resolution: tuple = param((128, 128), kind="integer2", lo=1, hi=MAX_SIDE, doc="X Y voxels over one period")
    layers: int = param(8, kind="integer", lo=1, hi=MAX_LAYERS, doc="Z voxels (layers) over the strands' height")
    shadow_directions: int = param(32, kind="integer", lo=4, hi=256, doc="stored shadow directions (Hammersley)")
    shadow_rays: int = param(128, kind="integer", lo=4, hi=4096, doc="traced directions averaged into them")
    scatter: bool = param(False, kind="boolean", doc="view-independent scattering pass (9.3.3)")
    scatter_rays: int = param(16, kind="integer", lo=4, hi=1024, doc="Monte-Carlo directions per voxel and bounce")
    scatter_bounces: int = param(2, kind="integer", lo=1, hi=16, doc="scattering orders added")
    diffuse: str = param("banks", kind="choice", choices=("banks", "squared"), doc="diffuse term of eq. 9.1")
    chart: str = param("", kind="string", doc="stitch colour chart file (PNG or TOML), relative to the preset")

    @property
    def shape(self) -> tuple:
        """(Z, Y, X) of level 0."""
        return (int(self.layers), int(self.resolution[1]), int(self.resolution[0]))

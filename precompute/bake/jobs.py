"""What a bake is asked to do: job records of plain data, and how a preset becomes one.

A job holds arrays, records and numbers only (no open scenes or files), so
it can be pickled and handed to another process; the drivers
(:mod:`.heightfield`, :mod:`.mesh`) build everything else from it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from .. import presets
from ..core.errors import InputError
from ..core.limits import MAX_COORDINATE, MAX_RESOLUTION, MIN_EXTENT
from ..surfaces.sampling import SAMPLING_RULES
from ..volume.job import VolumeJob, volume_job

#: Products a heightfield bake can make, in the order they are computed; the
#: last, indirect light per direction region (:mod:`precompute.transport.scatter_regions`),
#: is made by every bake unless left out.
PRODUCTS = ("visibility", "shadow_ellipses", "curvature_ellipses", "illumination", "brdf", "scatter_regions")

#: Products a mesh bake can make: the simulated BRDF/BSDF table (7.4.1) and the BTF (7.4.2).
MESH_PRODUCTS = ("brdf", "btf")

#: Defaults of the mesh-only bake settings when a settings record lacks them.
MESH_DEFAULTS = {"btf_views": 40, "btf_lights": 40, "btf_resolution": 64, "shadow_regions": 32}


@dataclass(frozen=True)
class BakeJob:
    """Everything a bake needs, independent of where it came from (preset, CLI flags, Blender).

    Attributes
    ----------
    name : str
    height : (H,W) float64
    extent : (2,) float
    periodic : bool
    material_ids : (H,W) int
    materials : sequence of (albedo, specular, exponent, lobe) or MaterialSpec
    settings : BakeSettings-like
        ``directions``, ``direction_domain``, ``direction_method``, ``bounces``,
        ``environment``, ``lights``, ``view``, ``brdf_lights``, ``brdf_views``,
        ``curvature_step``, ``seed``.
    products : tuple of str
        Which of :data:`PRODUCTS` to make.
    source : dict
        Provenance of the inputs (preset path and digest, image file …).
    """

    name: str
    height: np.ndarray
    extent: tuple
    periodic: bool
    material_ids: np.ndarray
    materials: Sequence
    settings: object
    products: tuple = PRODUCTS
    source: dict = field(default_factory=dict)


@dataclass(frozen=True)
class MeshBakeJob:
    """A bake of a periodic triangle-mesh tile (a mesh file, a weave or knit preset).

    Attributes
    ----------
    name : str
    mesh : MeshTile
        Periodic tile; prepared (``surfaces.prepare_mesh``) by the job.
    materials : sequence of (albedo, specular, exponent, lobe) or MaterialSpec
        One per material id of the mesh's faces.
    settings : BakeSettings-like
        ``directions``, ``direction_domain``, ``direction_method``,
        ``bounces``, ``brdf_lights``, ``brdf_views``, ``seed`` and (defaults
        :data:`MESH_DEFAULTS`) ``btf_views``, ``btf_lights``, ``btf_resolution``,
        ``shadow_regions``.
    products : tuple of str
        Which of :data:`MESH_PRODUCTS` to make.
    discretization : {"vertices", "atlas"}
        Surface samples of the indirect light: a vertex table (thesis 7.3,
        the default: tube meshes are fine and uniform) or an atlas (7.2).
    resolution : int
        Atlas texels per side.
    max_edge : float or None
        Vertex table: split longer edges (replaces the ``sampling`` rule).
    sampling : {"auto", "mesh"}
        How densely the surface is sampled (:func:`precompute.surfaces.sample_surface`):
        ``"auto"`` (default) splits vertex-table edges whose normals turn
        more than 30° and grows an atlas that holds too few samples;
        ``"mesh"`` keeps the mesh's vertices and the requested atlas.
    sphere : bool
        BRDF/BTF directions over the whole sphere (a BSDF).
    rays : int
        Rays per side of the ray grid of the BRDF table.
    source : dict
        Provenance of the inputs.
    surface_products : bool
        Also store the surface discretization, its visibility and the
        shadow fractions (``surface``, ``visibility``, ``shadow_fractions``;
        docs/bundle-format.md).
    units : str or None
        ``"m"`` when the mesh is in metres (a preset in textile units); the
        bundle's ``tile.units``.
    volume : VolumeJob or None
        Also bake the knit volume (``[bake] volume = true``, thesis 9).
    textile : dict or None
        The textile figures of a weave or knit preset
        (:meth:`~precompute.presets.Preset.textile_report`), the bundle's
        ``statistics.textile``.
    """

    name: str
    mesh: object
    materials: Sequence
    settings: object
    products: tuple = ("brdf",)
    discretization: str = "vertices"
    resolution: int = 64
    max_edge: Optional[float] = None
    sampling: str = "auto"
    sphere: bool = False
    rays: int = 64
    source: dict = field(default_factory=dict)
    surface_products: bool = True
    units: Optional[str] = None
    textile: Optional[dict] = None
    volume: Optional[VolumeJob] = None

    def __post_init__(self):
        # Sizes that drive allocations, refused before the memory estimate (which divides by max_edge²).
        for what, value in (("resolution", self.resolution), ("rays", self.rays)):
            if not 1 <= int(value) <= MAX_RESOLUTION:
                raise InputError(f"mesh bake {self.name!r}: {what} must be in 1..{MAX_RESOLUTION}, got {value}")
        if self.sampling not in SAMPLING_RULES:
            raise InputError(f"mesh bake {self.name!r}: surface sampling must be one of "
                             f"{', '.join(SAMPLING_RULES)}, got {self.sampling!r}")
        if self.max_edge is not None and not MIN_EXTENT <= float(self.max_edge) <= MAX_COORDINATE:
            raise InputError(f"mesh bake {self.name!r}: max_edge must be in {MIN_EXTENT:g}..{MAX_COORDINATE:g} "
                             f"scene units, got {self.max_edge:g}")


def mesh_setting(settings, key: str) -> int:
    """A mesh-only bake setting of ``settings``, or its default from :data:`MESH_DEFAULTS`.

    Parameters
    ----------
    settings : BakeSettings-like
    key : str
        One of the keys of :data:`MESH_DEFAULTS`.

    Returns
    -------
    int
    """
    return int(getattr(settings, key, MESH_DEFAULTS[key]))


def load_preset(preset):
    """``preset`` loaded (a path-like is read with :func:`precompute.presets.load`; a loaded preset is kept)."""
    return presets.load(preset) if isinstance(preset, (str, os.PathLike)) else preset


def preset_source(preset, loaded) -> dict:
    """Provenance of a job made from ``preset``: its name and digest, and its file when it was given as a path.

    Parameters
    ----------
    preset : path-like or preset
        What the caller passed.
    loaded : preset
        ``preset`` loaded.

    Returns
    -------
    dict
        ``preset``, ``preset_sha256`` and, for a path, ``preset_file`` (absolute).
    """
    source = {"preset": loaded.name, "preset_sha256": loaded.digest()}
    if isinstance(preset, (str, os.PathLike)):
        source["preset_file"] = str(Path(preset).absolute())
    return source


def job_from_preset(preset, products: Sequence[str] = PRODUCTS) -> BakeJob:
    """A :class:`BakeJob` from a heightfield preset (a file path or a loaded preset)."""
    p = load_preset(preset)
    tile = p.tile()
    return BakeJob(
        name=p.name, height=tile.height, extent=tuple(tile.extent), periodic=tile.periodic,
        material_ids=tile.material, materials=tuple(p.materials), settings=p.bake,
        products=tuple(products), source=preset_source(preset, p),
    )


def mesh_job_from_preset(preset, products: Sequence[str] = MESH_PRODUCTS) -> MeshBakeJob:
    """A :class:`MeshBakeJob` from a weave, knit or tile preset (a file path or a loaded preset)."""
    p = load_preset(preset)
    cloth = p.cloth() if p.kind in ("weave", "knit") else None
    mesh = p.mesh(cloth)
    textile = None if cloth is None else p.textile_report(cloth, mesh, resolution=64).to_dict()
    return MeshBakeJob(name=p.name, mesh=mesh, materials=tuple(p.materials), settings=p.bake,
                       products=tuple(products), source=preset_source(preset, p), units=p.units, textile=textile,
                       volume=volume_job(p, cloth) if p.bake.volume else None)


def preset_job(preset) -> Union[BakeJob, MeshBakeJob]:
    """The job of a preset with every product of its kind.

    Heightfield presets give a :class:`BakeJob`; weave, knit and tile
    presets are meshes and give a :class:`MeshBakeJob` (BRDF table and BTF,
    thesis 7.4). The preset is loaded once.
    """
    p = load_preset(preset)
    make = job_from_preset if getattr(p, "kind", "heightfield") == "heightfield" else mesh_job_from_preset
    # Made from the loaded preset: record the file it came from as well.
    return replace(make(p), source=preset_source(preset, p))

"""How densely a mesh tile's surface is sampled for the transport, chosen from the mesh (docs/method.md).

The indirect light of a mesh tile is computed at surface samples and
interpolated between them (thesis 7.2, 7.3). Where the smooth normal turns
quickly — around a thin yarn — the light a sample receives changes quickly
too (the shadow terminator of a grazing light runs along the yarn), and a
vertex table of the modelling mesh (8 sides around a tube, 45° of turn per
edge) interpolates it badly: against a path tracer the BRDF of the shipped
knit was up to 5–6 % off at grazing light and view. The ``"auto"`` rule
splits every edge whose ends' normals differ by more than
:data:`AUTO_MAX_TURN_DEG` — the edge length relative to the local radius of
curvature — so thin, curved yarns get more samples and straight runs and
flat faces none (:func:`~precompute.surfaces.vertex_table.refine`). A given
``max_edge`` replaces the rule (the user's own choice); ``"mesh"`` keeps
the mesh's vertices.

An atlas whose requested resolution holds too few samples for the mesh
(charts thinner than a texel give no texel centres) grows to the smallest
power of two that holds :data:`ATLAS_MIN_SAMPLES_PER_VERTEX` samples per mesh
vertex, with a note saying so (:func:`sample_surface`).

:class:`SurfaceSampling` records what was chosen; the mesh bake stores it in
the bundle's ``provenance.surface_sampling`` and prints its
:meth:`~SurfaceSampling.describe` line.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.limits import MAX_RESOLUTION
from ..geometry.tile import MeshTile
from .atlas import atlas_surface
from .prepare import DEFAULT_TOL, periodic_twins, tile_scale
from .protocol import Surface
from .vertex_table import edge_turns, vertex_surface

__all__ = ["ATLAS_MIN_SAMPLES_PER_VERTEX", "AUTO_MAX_TURN_DEG", "MAX_AUTO_SAMPLES", "SAMPLING_RULES",
           "SurfaceSampling", "sample_surface"]

#: Largest angle (degrees) between the smooth normals of an edge's ends that the ``"auto"`` rule keeps.
#: 30° gives 16 samples around an 8-sided tube; measured in docs/benchmarks.md ("Surface sampling").
AUTO_MAX_TURN_DEG = 30.0

#: The ``"auto"`` rule stops splitting before a round would take the vertex table past this many entries.
MAX_AUTO_SAMPLES = 250_000

#: An atlas should hold at least this many samples per vertex of the mesh, else it grows (auto rule).
ATLAS_MIN_SAMPLES_PER_VERTEX = 1.0

#: How the surface samples are chosen: from the mesh's curvature, or the mesh's own vertices/texels as asked.
SAMPLING_RULES = ("auto", "mesh")


@dataclass(frozen=True)
class SurfaceSampling:
    """What surface sampling a mesh bake used.

    Attributes
    ----------
    discretization : {"vertices", "atlas"}
    rule : {"auto", "max_edge", "mesh"}
        ``"auto"``: edges split by turn (vertex table) or the atlas grown
        to hold enough samples; ``"max_edge"``: the user's longest edge;
        ``"mesh"``: the mesh's vertices / the requested atlas as they are.
    samples : int
        Surface samples (vertex-table entries, covered atlas texels).
    mesh_vertices : int
        Distinct vertices of the prepared mesh before refinement (copies
        on opposite tile borders counted once: the entries of its own
        vertex table).
    max_turn_deg : float or None
        Largest edge turn kept (``"auto"`` vertex tables).
    max_edge : float or None
        Longest edge kept, scene units (``"max_edge"``).
    max_turn_after_deg : float or None
        Largest edge turn of the sampled mesh (vertex tables).
    resolution : int or None
        Atlas texels per side used; ``requested_resolution`` the one asked for.
    requested_resolution : int or None
    note : str or None
        Why the sampling differs from what was asked (atlas grown, cap reached).
    """

    discretization: str
    rule: str
    samples: int
    mesh_vertices: int
    max_turn_deg: Optional[float] = None
    max_edge: Optional[float] = None
    max_turn_after_deg: Optional[float] = None
    resolution: Optional[int] = None
    requested_resolution: Optional[int] = None
    note: Optional[str] = None

    def to_dict(self) -> dict:
        """Plain JSON data (the bundle's ``provenance.surface_sampling``)."""
        return asdict(self)

    def describe(self) -> str:
        """One line: ``vertex table of 4,280 entries (auto: edges turning > 30°, 3.0× the mesh's 1,408 vertices)``."""
        if self.discretization == "atlas":
            head = f"{self.resolution}×{self.resolution} atlas with {self.samples:,} samples"
            how = "as asked" if self.note is None else self.note
            return f"{head} ({self.rule}: {how})"
        ratio = self.samples / max(self.mesh_vertices, 1)
        if self.rule == "auto":
            how = f"edges turning > {self.max_turn_deg:g}°"
        elif self.rule == "max_edge":
            how = f"edges longer than {self.max_edge:g}"
        else:
            how = "the mesh's vertices"
        line = f"vertex table of {self.samples:,} entries ({self.rule}: {how}, {ratio:.1f}× the mesh's " \
               f"{self.mesh_vertices:,} vertices)"
        return line if self.note is None else f"{line}; {self.note}"


def sample_surface(mesh: MeshTile, discretization: str = "vertices", *, rule: str = "auto",
                   resolution: int = 64, max_edge: Optional[float] = None,
                   max_turn_deg: float = AUTO_MAX_TURN_DEG,
                   max_samples: int = MAX_AUTO_SAMPLES) -> tuple[Surface, SurfaceSampling]:
    """The surface samples of a prepared mesh tile and the record of how they were chosen.

    Parameters
    ----------
    mesh : MeshTile
        Prepared (:func:`~precompute.surfaces.prepare_mesh`).
    discretization : {"vertices", "atlas"}
    rule : {"auto", "mesh"}
        ``"auto"``: refine a vertex table by edge turn (or by ``max_edge``
        when given), grow an atlas that holds too few samples; ``"mesh"``:
        the mesh's vertices (refined only by ``max_edge``) / the requested
        atlas.
    resolution : int
        Requested atlas texels per side.
    max_edge : float, optional
        Vertex table: the user's longest edge, scene units (replaces the
        turn rule).
    max_turn_deg : float
        The turn rule's largest edge turn, degrees.
    max_samples : int
        Cap on the vertex table's entries of the auto rule.

    Returns
    -------
    surface : Surface
    sampling : SurfaceSampling

    Raises
    ------
    InputError
        Unknown discretization or rule, a turn outside (0°, 180°).
    """
    if rule not in SAMPLING_RULES:
        raise InputError(f"surface sampling must be one of {', '.join(SAMPLING_RULES)}, got {rule!r}")
    if not (np.isfinite(max_turn_deg) and 0 < max_turn_deg < 180):
        raise InputError(f"the largest edge turn must be in (0, 180) degrees, got {max_turn_deg!r}")
    used = np.unique(mesh.faces)
    # Distinct vertices of the periodic surface: copies on opposite borders are one (one table entry).
    n_v = int(len(np.unique(periodic_twins(mesh, DEFAULT_TOL * tile_scale(mesh) * 10)[used])))
    if discretization == "atlas":
        return _atlas(mesh, rule, int(resolution), n_v)
    if discretization not in ("vertices", "vertex"):
        raise InputError(f"unknown discretization {discretization!r}; use atlas or vertices")
    if max_edge is not None:
        s = vertex_surface(mesh, max_edge=float(max_edge))
        used, turn = "max_edge", None
    elif rule == "auto":
        s = vertex_surface(mesh, max_angle=np.radians(max_turn_deg), max_vertices=int(max_samples))
        used, turn = "auto", float(max_turn_deg)
    else:
        s = vertex_surface(mesh)
        used, turn = "mesh", None
    after = float(np.degrees(edge_turns(s.mesh.normals, s.mesh.faces).max()))
    note = None
    if used == "auto" and after > max_turn_deg + 1e-6:
        note = f"stopped at the cap of {max_samples:,} entries (largest edge turn {after:.0f}°)"
    return s, SurfaceSampling("vertices", used, int(np.prod(s.shape)), n_v, max_turn_deg=turn,
                              max_edge=None if max_edge is None else float(max_edge),
                              max_turn_after_deg=round(after, 2), note=note)


def _atlas(mesh: MeshTile, rule: str, resolution: int, n_vertices: int) -> tuple[Surface, SurfaceSampling]:
    """An atlas of the requested resolution, grown by powers of two (auto) until it holds enough samples."""
    want = ATLAS_MIN_SAMPLES_PER_VERTEX * n_vertices
    res, tried = resolution, []
    while True:
        try:
            s = atlas_surface(mesh, res)
            samples = int(np.count_nonzero(s.valid))
        except InputError as exc:  # xatlas could not pack this resolution
            if rule != "auto" or 2 * res > MAX_RESOLUTION:
                raise
            s, samples = None, 0
            tried.append(f"{res}² did not pack ({exc})")
        if s is not None and (rule != "auto" or samples >= want or 2 * res > MAX_RESOLUTION):
            break
        if s is not None:
            tried.append(f"{res}² held {samples:,}")
        res *= 2
    note = None
    if res != resolution:
        note = (f"grown from {resolution}×{resolution} to {res}×{res} to hold at least {want:,.0f} samples "
                f"({'; '.join(tried)})")
    return s, SurfaceSampling("atlas", rule, samples, n_vertices, resolution=res, requested_resolution=resolution,
                              note=note)

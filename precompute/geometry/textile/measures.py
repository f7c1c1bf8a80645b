"""What the textile trade measures on a cloth tile: cover, crimp, yarn aspect, loop length, areal density.

All figures are measured on the tile's geometry (the yarn centrelines, their
strands or the tube mesh), so they follow whatever built the tile —
parametric, flattened or relaxed yarns.

Cover factor
------------
The geometric cover is the fraction of the tile's area that a parallel
projection of the yarns covers: rays from low-discrepancy points over one period, cast
toward the cloth at an elevation (90° = seen from above) and an azimuth,
through the periodic tile (:class:`~precompute.core.raycast.TileScene`, which
re-enters the neighbouring periods), count as covered when they hit a yarn.
For straight round yarns of diameters ``d₁, d₂`` at spacings ``p₁, p₂``
seen from above this is Peirce's ``c₁ + c₂ − c₁c₂`` with ``cᵢ = dᵢ / pᵢ``.

Crimp
-----
``crimp = L / p − 1``: the yarn length ``L`` of one period (Gauss–Legendre
arc length of the Bézier centreline) over the period ``p`` along the yarn.
Warps are the yarns that repeat along y, wefts along x.

Yarn aspect ratio
-----------------
Width over height of the yarn's cross-section: the yarn curve's own
``section.aspect`` when it records a flattened section
(:class:`~precompute.geometry.sections.YarnSection`), a solid strand's own
section, else measured on its plies or fibres: the strand points, each in
the normal plane of its nearest centreline sample, spread over ``width`` (in
the fabric plane, across the yarn) and ``height`` (perpendicular to it),
each plus one strand diameter — the envelope the plies or fibres sweep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ...core.errors import InputError
from ...core.raycast import TileScene
from ..bezier import bezier_eval
from ..tile import ClothTile, MeshTile
from ..tube import cloth_mesh
from .units import tightness_factor

__all__ = ["COVER_AZIMUTHS", "cover_factor", "yarn_length", "yarn_family", "crimp", "yarn_aspect",
           "loop_length", "areal_density", "TextileReport", "textile_report"]

#: Azimuths (degrees) averaged by :func:`cover_factor` when none is given and the view is oblique.
COVER_AZIMUTHS = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
_GAUSS = np.polynomial.legendre.leggauss(12)


def _tile_mesh(tile, sides: int) -> MeshTile:
    if isinstance(tile, ClothTile):
        return cloth_mesh(tile, sides=sides)
    if isinstance(tile, MeshTile):
        if tile.period is None:
            raise InputError(f"cover factor: mesh {tile.name!r} has no period")
        return tile
    raise InputError(f"cover factor needs a ClothTile or MeshTile, got {type(tile).__name__}")


def _wrapped_scene(mesh: MeshTile) -> TileScene:
    """A periodic scene of ``mesh`` with each triangle moved into the base period by its centroid."""
    p = np.asarray(mesh.period, dtype=np.float64)
    tri = mesh.vertices[mesh.faces].copy()  # (F,3,3)
    tri[:, :, :2] -= (np.floor(tri[:, :, :2].mean(axis=1) / p) * p)[:, None, :]
    return TileScene(tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3), period=p, origin=(0.0, 0.0))


def _r2_points(count: int):
    """``count`` points of the R2 low-discrepancy sequence in [0, 1)² (x, y) float64: no aliasing with yarn rows."""
    g = 1.32471795724474602596  # the plastic number: x³ = x + 1
    i = np.arange(count, dtype=np.float64) + 0.5
    return (i / g) % 1.0, (i / (g * g)) % 1.0


def cover_factor(tile, elevation_deg: float = 90.0, azimuth_deg: Optional[float] = None, *,
                 resolution: int = 128, sides: int = 16) -> float:
    """Fraction of the tile covered by yarns seen from ``elevation_deg`` above the fabric plane.

    Parameters
    ----------
    tile : ClothTile or MeshTile
        A periodic tile; a ClothTile is meshed with
        :func:`~precompute.geometry.tube.cloth_mesh` (``sides`` per ring).
    elevation_deg : float
        View elevation in (0, 90]; 90 looks straight down.
    azimuth_deg : float, optional
        Azimuth of the view direction (0 = looking along +x); None averages
        :data:`COVER_AZIMUTHS` (one azimuth suffices at 90°).
    resolution : int
        ``resolution²`` rays per azimuth over one period, at the points of the
        R2 low-discrepancy sequence (a square grid aliases with the yarn rows).
    sides : int
        Tube sides of a ClothTile's mesh.

    Returns
    -------
    float
        In [0, 1].
    """
    if not 0.0 < float(elevation_deg) <= 90.0:
        raise InputError(f"cover factor: elevation must be in (0, 90] degrees, got {elevation_deg!r}")
    if not 2 <= int(resolution) <= 4096:
        raise InputError(f"cover factor: resolution must be in 2..4096, got {resolution!r}")
    mesh = _tile_mesh(tile, sides)
    scene = _wrapped_scene(mesh)
    px, py = (float(v) for v in mesh.period)
    n = int(resolution)
    gx, gy = _r2_points(n * n)
    gx, gy = gx * px, gy * py
    if azimuth_deg is not None:
        azimuths = (float(azimuth_deg),)
    else:
        azimuths = (0.0,) if float(elevation_deg) == 90.0 else COVER_AZIMUTHS
    e = math.radians(float(elevation_deg))
    top = scene.z_range[1]
    covered = []
    for a in azimuths:
        az = math.radians(a)
        d = np.array([math.cos(e) * math.cos(az), math.cos(e) * math.sin(az), -math.sin(e)])
        if float(elevation_deg) == 90.0:
            d = np.array([0.0, 0.0, -1.0])
        # Start on the plane z = top, over the grid point the ray reaches at z = 0 (wrapped).
        o = np.stack([gx.ravel(), gy.ravel(), np.zeros(n * n)], axis=1) - d * (top / -d[2])
        o[:, 0] %= px
        o[:, 1] %= py
        hits = scene.trace(o, np.broadcast_to(d, o.shape).copy())
        covered.append(float(np.mean(hits.hit)))
    return float(np.mean(covered))


def yarn_length(curve) -> float:
    """Arc length of a yarn centreline (one period of a periodic one), in its units (12-point Gauss–Legendre)."""
    x, w = _GAUSS
    _, der = bezier_eval(curve.control, 0.5 * (x + 1.0))
    return float(np.sum(np.linalg.norm(der, axis=2) @ (0.5 * w)))


def yarn_family(curve) -> Optional[str]:
    """``"warp"`` (repeats along y), ``"weft"`` (along x) or None (open, or repeating diagonally)."""
    if curve.shift is None:
        return None
    sx, sy = abs(float(curve.shift[0])), abs(float(curve.shift[1]))
    if sx == 0.0 and sy > 0.0:
        return "warp"
    if sy == 0.0 and sx > 0.0:
        return "weft"
    return None


def crimp(tile: ClothTile) -> dict:
    """Mean crimp ``L / p − 1`` per yarn family of a tile: ``{"warp": c, "weft": c}`` (families present only)."""
    out = {}
    for fam in ("warp", "weft"):
        cs = [yarn_length(y) / float(np.linalg.norm(y.shift)) - 1.0 for y in tile.yarns if yarn_family(y) == fam]
        if cs:
            out[fam] = float(np.mean(cs))
    return out


def _section_from_strands(curve, strands, samples: int = 8) -> Optional[float]:
    """Width / height of the envelope of the strands around ``curve`` (see the module notes), or None."""
    if not strands:
        return None
    pts = np.concatenate([s.points for s in strands])
    rad = float(np.mean([s.radius for s in strands]))
    c, der = bezier_eval(curve.control, np.arange(samples) / samples)
    c, der = c.reshape(-1, 3), der.reshape(-1, 3)
    if curve.shift is not None:  # the neighbouring periods, for strand points beyond the period's ends
        s = np.asarray(curve.shift)
        c = np.concatenate([c - s, c, c + s])
        der = np.concatenate([der, der, der])
    tan = der / np.maximum(np.linalg.norm(der, axis=1, keepdims=True), 1e-300)
    b = np.cross(tan, [0.0, 0.0, 1.0])
    bl = np.linalg.norm(b, axis=1, keepdims=True)
    b = np.where(bl > 1e-9, b / np.maximum(bl, 1e-300), [1.0, 0.0, 0.0])
    nrm = np.cross(b, tan)
    near = np.empty(len(pts), dtype=np.int64)
    for a in range(0, len(pts), 4096):
        d2 = ((pts[a:a + 4096, None, :] - c[None]) ** 2).sum(axis=2)
        near[a:a + 4096] = np.argmin(d2, axis=1)
    q = pts - c[near]
    # The envelope of every strand point in its centreline sample's normal plane: twisted plies
    # sweep a circle (aspect 1) whatever their number, flattened ones the section.
    u, v = np.einsum("ij,ij->i", q, b[near]), np.einsum("ij,ij->i", q, nrm[near])
    return float((np.ptp(u) + 2 * rad) / (np.ptp(v) + 2 * rad))


def _solid(curve, strands) -> bool:
    """Whether ``strands`` are the yarn itself (each of the yarn's radius), not plies or fibres."""
    return bool(strands) and all(abs(s.radius - curve.radius) <= 1e-9 * curve.radius for s in strands)


def yarn_aspect(tile: ClothTile) -> float:
    """Mean width / height of the yarns' cross-sections (1 for round yarns; see the module notes)."""
    ratios = []
    for y in tile.yarns:
        section = getattr(y, "section", None)
        if section is not None:
            ratios.append(float(section.aspect))
            continue
        strands = [s for s in tile.strands if s.yarn == y.yarn]
        if _solid(y, strands):  # the strands are the yarn itself: their own section, round without one
            sec = getattr(strands[0], "section", None)
            ratios.append(1.0 if sec is None else float(sec.aspect))
            continue
        r = _section_from_strands(y, strands)
        ratios.append(1.0 if r is None else r)
    return float(np.mean(ratios)) if ratios else 1.0


def _stitches_per_row(tile: ClothTile) -> int:
    layout = tile.params.get("layout") if isinstance(tile.params, dict) else None
    return len(layout[0]) if layout else 1


def loop_length(tile: ClothTile) -> Optional[float]:
    """Yarn length of one stitch of a knit tile (a course's length over its stitches), tile units; None for weaves."""
    if tile.kind != "knit":
        return None
    k = _stitches_per_row(tile)
    return float(np.mean([yarn_length(y) for y in tile.yarns])) / k


def areal_density(tile: ClothTile, tex) -> float:
    """Mass per area in g/m² of a tile in metres.

    Parameters
    ----------
    tile : ClothTile
        Lengths in metres.
    tex : float or Mapping
        Linear density in tex of every yarn, or per yarn id (missing ids: error).

    Returns
    -------
    float
        ``Σ tex_i · L_i / 1000 / (px · py)``: grams of yarn per square metre.
    """
    grams = 0.0
    for y in tile.yarns:
        t = tex if isinstance(tex, (int, float)) else tex.get(y.yarn)
        if t is None:
            raise InputError(f"areal density: no yarn count for yarn {y.yarn}")
        grams += float(t) * yarn_length(y) / 1000.0
    return grams / float(tile.period[0] * tile.period[1])


@dataclass(frozen=True)
class TextileReport:
    """The figures of :func:`textile_report`.

    Attributes
    ----------
    cover_top, cover_45 : float
        Cover factor seen from above and at 45° elevation (mean over azimuths), [0, 1], of the surface
        measured (the tile's plies and fibres, with the grooves between twisted plies).
    envelope_top, envelope_45 : float or None
        The same of the yarn envelopes (each yarn as one solid of its section): the trade's cover factor,
        which counts a yarn as opaque across its width; None when no envelope tile was given.
    crimp : dict
        ``{"warp": c, "weft": c}`` of a weave (empty for knits).
    aspect : float
        Yarn width / height.
    loop_length : float or None
        Knits: yarn per stitch, tile units (mm when the tile is in metres: see ``units``).
    tightness : float or None
        Knits with a yarn count and a tile in metres: ``√tex / loop length (mm)``.
    areal_density : float or None
        g/m² (tiles in metres with yarn counts only).
    units : str or None
        ``"m"`` when the tile's lengths are metres.
    """

    cover_top: float
    cover_45: float
    crimp: dict
    aspect: float
    loop_length: Optional[float]
    tightness: Optional[float]
    areal_density: Optional[float]
    units: Optional[str]
    envelope_top: Optional[float] = None
    envelope_45: Optional[float] = None

    def lines(self) -> list:
        """Human-readable lines, one figure each."""
        out = []
        if self.envelope_top is not None:
            out.append(f"cover factor of the yarn envelopes: {self.envelope_top * 100:.1f}% from above, "
                       f"{self.envelope_45 * 100:.1f}% at 45°")
        out.append(f"cover factor{' of the plies and fibres' if self.envelope_top is not None else ''}: "
                   f"{self.cover_top * 100:.1f}% from above, {self.cover_45 * 100:.1f}% at 45°")
        if self.crimp:
            out.append("crimp: " + ", ".join(f"{k} {v * 100:.2f}%" for k, v in self.crimp.items()))
        out.append(f"yarn aspect ratio (width/height): {self.aspect:.3f}")
        if self.loop_length is not None:
            ll = f"{self.loop_length * 1000:.3f} mm" if self.units == "m" else f"{self.loop_length:.4g} tile units"
            out.append(f"loop length: {ll}")
        if self.tightness is not None:
            out.append(f"tightness factor (√tex / loop length in mm): {self.tightness:.3f}")
        if self.areal_density is not None:
            out.append(f"areal density: {self.areal_density:.1f} g/m²")
        elif self.units != "m":
            out.append("areal density: not known (give the preset in textile units: counts and tex)")
        return out

    def to_dict(self) -> dict:
        """Plain JSON types."""
        return {"cover_top": self.cover_top, "cover_45": self.cover_45, "crimp": dict(self.crimp),
                "aspect": self.aspect, "loop_length": self.loop_length, "tightness": self.tightness,
                "areal_density": self.areal_density, "units": self.units,
                **({} if self.envelope_top is None else {"envelope_top": self.envelope_top,
                                                         "envelope_45": self.envelope_45})}


def textile_report(tile: ClothTile, *, tex=None, units: Optional[str] = None, resolution: int = 128,
                   mesh: Optional[MeshTile] = None, envelope: Optional[ClothTile] = None) -> TextileReport:
    """Every figure of :class:`TextileReport` for a weave or knit tile.

    Parameters
    ----------
    tile : ClothTile
    tex : float or Mapping, optional
        Yarn counts (every yarn, or per yarn id); areal density and
        tightness need them and ``units == "m"``.
    units : str, optional
        ``"m"`` when the tile's lengths are metres.
    resolution : int
        Rays per side of the cover grids.
    mesh : MeshTile, optional
        The surface to measure the cover on (default: the tile's tubes).
    envelope : ClothTile, optional
        The same yarns as solid tubes of their sections (no plies): its cover is reported too.
    """
    loop = loop_length(tile)
    surface = tile if mesh is None else mesh
    metric = units == "m" and tex is not None
    tight = None
    if metric and loop is not None:
        t = tex if isinstance(tex, (int, float)) else float(np.mean(list(tex.values())))
        tight = tightness_factor(t, loop * 1000.0)
    return TextileReport(
        cover_top=cover_factor(surface, 90.0, resolution=resolution),
        cover_45=cover_factor(surface, 45.0, resolution=max(2, resolution // 2)),
        crimp=crimp(tile) if tile.kind == "weave" else {},
        aspect=yarn_aspect(tile),
        loop_length=loop,
        tightness=tight,
        areal_density=areal_density(tile, tex) if metric else None,
        units=units,
        envelope_top=None if envelope is None else cover_factor(envelope, 90.0, resolution=resolution),
        envelope_45=None if envelope is None else cover_factor(envelope, 45.0, resolution=max(2, resolution // 2)),
    )

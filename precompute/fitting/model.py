"""The fitted SVBRDF of thesis chapter 8: data classes of its levels and their frames.

An SVBRDF is a stack of fitted mip levels. Level k is an R_k×R_k array of
BRDF entries (R_k = R / 2^k, down to 1×1), each with

* a diffuse term ``rho`` and ``n`` Lafortune lobes (C_x, C_y, C_z, N) per
  colour channel (eq. 8.2), evaluated in the entry's own frame;
* the frame (tangent, binormal, normal) made from the entry's average
  normal (8.3): tangent ⟂ normal in the x–z plane, binormal = n × t;
* the view table T(v) (eq. 8.1): RGB factors per stored view and the
  acquired coverage alpha (not fitted).

Entry (i, j) of level k covers the tile cell x ∈ [j, j+1)·px/R_k,
y ∈ [i, i+1)·py/R_k (row i along y, bottom-up as every Loomlight image).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .. import directions as dirmod
from ..core.errors import InputError

#: Parameters of one lobe, in the order of the last axis of ``lobes``.
LOBE_PARAMETERS = ("C_x", "C_y", "C_z", "N")


@dataclass(frozen=True)
class FitStats:
    """How well one level was fitted (the product's fit statistics).

    Attributes
    ----------
    rmse : float
        Root mean square error of the fitted model against every acquired
        level-0 sample its entries stand for, relative to their mean (radiance
        for a light of irradiance 1, i.e. BTF values × cos θ_l): the spread
        of the samples inside a group, which no entry can follow, included.
    rmse_fit : float
        The same against the group means the entries were fitted to (what
        the model reaches on its own data; equal to ``rmse`` at level 0).
    iterations : int
        Alternations of the lobe fit and the table fit (eq. 8.4) until the
        mean change of T fell below the threshold (or the cap).
    lm_iterations : int
        Levenberg–Marquardt steps of the slowest point, summed over the alternations.
    clamped : int
        Entries where a constraint was active at the end (N at 1, ρ at 0, a
        lobe limited so the BRDF stays non-negative).
    albedo_over_one : int
        Entries whose hemispherical albedo (any channel, toward any stored
        view under a uniform white sky: the furnace test) exceeds 1.
    empty : int
        Entries with no coverage in any view (ρ = 0, no lobes, alpha 0).
    max_albedo : float
        Largest hemispherical albedo of the level.
    """

    rmse: float = 0.0
    rmse_fit: float = 0.0
    iterations: int = 0
    lm_iterations: int = 0
    clamped: int = 0
    albedo_over_one: int = 0
    empty: int = 0
    max_albedo: float = 0.0

    def as_dict(self) -> dict:
        """The statistics as the manifest stores them."""
        return {"rmse": float(self.rmse), "rmse_fit": float(self.rmse_fit), "iterations": int(self.iterations),
                "lm_iterations": int(self.lm_iterations), "clamped": int(self.clamped),
                "albedo_over_one": int(self.albedo_over_one), "empty": int(self.empty),
                "max_albedo": float(self.max_albedo)}


@dataclass(frozen=True, eq=False)
class SVBRDFLevel:
    """One fitted mip level of an SVBRDF.

    Attributes
    ----------
    rho : (R,R,3) float32
        Diffuse term ρ = k_d/π per channel (1/sr), ≥ 0.
    lobes : (n,R,R,3,4) float32
        Per lobe, entry and channel (C_x, C_y, C_z, N), N ≥ 1.
    frames : (R,R,3,3) float32
        Rows tangent, binormal, normal in tile space: l′ = frames @ l.
    table : (R,R,V,4) float32
        T(v) per stored view: RGB factor, A = acquired coverage in [0, 1].
    views : (V,3) float64
        The stored views of the table (unit, z > 0).
    stats : FitStats
    """

    rho: np.ndarray
    lobes: np.ndarray
    frames: np.ndarray
    table: np.ndarray
    views: np.ndarray
    stats: FitStats = FitStats()

    def __post_init__(self):
        rho = np.asarray(self.rho, dtype=np.float32)
        if rho.ndim != 3 or rho.shape[0] != rho.shape[1] or rho.shape[2] != 3:
            raise InputError(f"SVBRDF rho must be (R,R,3), got {rho.shape}")
        r = rho.shape[0]
        lobes = np.asarray(self.lobes, dtype=np.float32)
        if lobes.ndim != 5 or lobes.shape[1:] != (r, r, 3, 4):
            raise InputError(f"SVBRDF lobes must be (n,{r},{r},3,4), got {lobes.shape}")
        frames = np.asarray(self.frames, dtype=np.float32)
        if frames.shape != (r, r, 3, 3):
            raise InputError(f"SVBRDF frames must be ({r},{r},3,3), got {frames.shape}")
        views = np.asarray(self.views, dtype=np.float64).reshape(-1, 3)
        table = np.asarray(self.table, dtype=np.float32)
        if table.shape != (r, r, len(views), 4):
            raise InputError(f"SVBRDF table must be ({r},{r},{len(views)},4), got {table.shape}")
        for name, a in (("rho", rho), ("lobes", lobes), ("frames", frames), ("table", table)):
            if not np.all(np.isfinite(a)):
                raise InputError(f"SVBRDF {name} holds NaN or infinite values")
        for name, a in (("rho", rho), ("lobes", lobes), ("frames", frames), ("table", table), ("views", views)):
            object.__setattr__(self, name, a)

    @property
    def resolution(self) -> int:
        """R_k, entries per side."""
        return int(self.rho.shape[0])

    @property
    def n_lobes(self) -> int:
        """Lobes per entry and channel."""
        return int(self.lobes.shape[0])


@dataclass(frozen=True, eq=False)
class SVBRDF:
    """A fitted SVBRDF: mip levels from R×R down to 1×1 (thesis 8.2, 8.4.1).

    Attributes
    ----------
    levels : tuple of SVBRDFLevel
        Level k has R / 2^k entries per side.
    lights : (L,3) float64
        The light directions the samples were acquired with.
    period : (2,) float64 or None
        Tile period the entries cover.
    threshold : float
        Stopping threshold of the alternation (mean change of T).
    """

    levels: tuple
    lights: np.ndarray
    period: Optional[np.ndarray] = None
    threshold: float = 0.1
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        levels = tuple(self.levels)
        if not levels:
            raise InputError("an SVBRDF needs at least one level")
        for k, lv in enumerate(levels):
            if lv.resolution != levels[0].resolution >> k or lv.n_lobes != levels[0].n_lobes:
                raise InputError(f"SVBRDF level {k} is {lv.resolution}² with {lv.n_lobes} lobes; expected "
                                 f"{levels[0].resolution >> k}² with {levels[0].n_lobes}")
            if lv.views.shape != levels[0].views.shape:
                raise InputError("every SVBRDF level must store the same views")
        object.__setattr__(self, "levels", levels)
        object.__setattr__(self, "lights", np.asarray(self.lights, dtype=np.float64).reshape(-1, 3))
        if self.period is not None:
            object.__setattr__(self, "period", np.asarray(self.period, dtype=np.float64).reshape(2))
        object.__setattr__(self, "threshold", float(self.threshold))

    @property
    def views(self) -> np.ndarray:
        """(V,3) float64 stored views (the same for every level)."""
        return self.levels[0].views

    @property
    def resolution(self) -> int:
        """R, entries per side of level 0."""
        return self.levels[0].resolution

    @property
    def n_lobes(self) -> int:
        """Lobes per entry and channel."""
        return self.levels[0].n_lobes

    def view_weights(self, query: np.ndarray):
        """The ≤ 3 stored views around each query direction and their barycentric weights.

        As a renderer interpolates the table: over the triangulated stored
        views (:meth:`~precompute.directions.DirectionSet.lookup`), the
        weights continuous in the direction; with fewer than three views
        (no triangulation) the nearest view.

        Parameters
        ----------
        query : (Q,3) float
            Unit view directions in the tile frame.

        Returns
        -------
        index : (Q,3) int64
        weight : (Q,3) float64
        """
        q = np.asarray(query, dtype=np.float64).reshape(-1, 3)
        if "views" not in self._cache:
            try:
                self._cache["views"] = dirmod.from_vectors(self.views, "hemisphere")
            except InputError:
                self._cache["views"] = None
        dset = self._cache["views"]
        if dset is None:
            idx = np.argmax(q @ self.views.T, axis=-1)[:, None].repeat(3, axis=1)
            w = np.zeros(idx.shape)
            w[:, 0] = 1.0
            return idx.astype(np.int64), w
        idx, w = dset.lookup(q)
        return idx.astype(np.int64), np.asarray(w, dtype=np.float64)

    @property
    def entries(self) -> int:
        """BRDF entries over all levels (1365 for 32² with 6 levels)."""
        return int(sum(lv.resolution ** 2 for lv in self.levels))


def level_count(resolution: int) -> int:
    """Mip levels of an R×R array, down to 1×1: log2(R) + 1.

    Raises
    ------
    InputError
        If ``resolution`` is not a power of two ≥ 1.
    """
    r = resolution
    if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 1 or (int(r) & (int(r) - 1)):
        raise InputError(f"the SVBRDF resolution must be a power of two (1, 2, 4 … 256), got {resolution!r}")
    return int(r).bit_length()


def frames_from_normals(normals: np.ndarray) -> np.ndarray:
    """Frames (tangent, binormal, normal) from average normals (thesis 8.3).

    The tangent is perpendicular to the normal in the x–z plane,
    t ∝ (n_z, 0, −n_x), the binormal b = n × t, so the flat normal (0,0,1)
    gives the tile's own axes. A normal along ±y (no such tangent) takes
    the x axis made perpendicular to it; a zero normal (no coverage) the
    tile's frame.

    Parameters
    ----------
    normals : (...,3) float
        Average normals, not necessarily unit.

    Returns
    -------
    (...,3,3) float32
        Rows t, b, n.
    """
    n = np.asarray(normals, dtype=np.float64)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(length > 1e-9, n / np.maximum(length, 1e-300), np.array([0.0, 0.0, 1.0]))
    t = np.stack([n[..., 2], np.zeros_like(n[..., 0]), -n[..., 0]], axis=-1)
    tl = np.linalg.norm(t, axis=-1, keepdims=True)
    x = np.array([1.0, 0.0, 0.0])
    alt = x - (n @ x)[..., None] * n
    t = np.where(tl > 1e-6, t / np.maximum(tl, 1e-300), alt / np.linalg.norm(alt, axis=-1, keepdims=True))
    b = np.cross(n, t)
    return np.stack([t, b, n], axis=-2).astype(np.float32)

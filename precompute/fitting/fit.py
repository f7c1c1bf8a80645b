"""Fitting an SVBRDF to acquired samples (thesis 8.4, 8.4.1): lobes and view table alternately, every level.

Per level (:mod:`precompute.fitting.levels`: 2^k × 2^k groups of points,
normals summed, samples averaged), for all entries at once:

1. the frame from the average normal (:func:`~precompute.fitting.model.frames_from_normals`);
2. the lobes, started as the thesis says (:func:`~precompute.fitting.lafortune.initial`:
   a grey ρ at the level of the samples, a moderate highlight, C_x = 1.22·C_y
   for lobe 1 and the reverse for lobe 2) with T(v) white, fitted by the
   batched Levenberg–Marquardt of :mod:`precompute.fitting.lm`;
3. T(v) by eq. 8.4 (:mod:`precompute.fitting.table`), normalized;
4. 2–3 again, for the entries whose mean change of T (over views and
   channels) is still at or above the threshold (default 0.1, as in the
   thesis), up to ``max_alternations``.

An entry with no coverage in any view gets ρ = 0, lobes 0 with N = 1 and a
table of zeros. ``use_table=False`` fits the lobes alone (T ≡ 1: the
ablation of Fig. 8.6).

Statistics per level: the RMSE of the model (in BTF units, 1/sr) against
the acquired level-0 samples relative to their mean — the spread inside a
group included exactly —, the alternations, the LM steps, the entries at a
constraint, and the entries whose hemispherical albedo exceeds 1 in the
furnace sense (:func:`albedo`: the radiance sent toward a stored view under
a uniform white sky, a quadrature over the stored lights, which are
equal-area Fibonacci directions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.progress import Progress, report
from . import lafortune, lm, table as tablemod
from .acquire import Acquisition
from .levels import pyramid, within_group
from .model import FitStats, SVBRDF, SVBRDFLevel, frames_from_normals, level_count


@dataclass(frozen=True)
class FitSettings:
    """How an SVBRDF is fitted.

    Attributes
    ----------
    lobes : int
        Lafortune lobes per entry and channel, 1 or 2.
    threshold : float
        Stop alternating when the mean change of T is below it (> 0).
    max_alternations : int
        Cap of lobe/table alternations.
    max_iter : int
        Levenberg–Marquardt steps per problem and alternation.
    use_table : bool
        Fit T(v) (False: the lobes alone, T ≡ 1).
    levels : int or None
        Levels to fit (None: all, down to 1×1).
    tol : float
        A problem's LM stops when an accepted step lowers its cost by less than this fraction.
    lm_samples : int or None
        Samples per entry the lobes are fitted to: with more (64 × 64
        directions give 4096) a stratified subset — per view every m-th light,
        rotating with the view, so every light and view is used — is taken for
        the LM steps; the table (eq. 8.4) and the statistics always use every
        sample. None: all.
    residuals : {"radiance", "btf"}
        What the least squares compare: radiance for a light of irradiance 1
        (BTF × cos θ_l, the thesis's samples and what a rendered pixel
        receives; the default) or BTF values (1/sr), which weight grazing
        lights up — there the samples are few and noisy, and on the shipped
        weaves the fit then overshoots the furnace bound.
    threads : int or None
        Chunks of points solved at the same time (None: the cores, at most 4).
    """

    lobes: int = 2
    threshold: float = 0.1
    max_alternations: int = 12
    max_iter: int = 20
    use_table: bool = True
    levels: object = None
    tol: float = 1e-3
    lm_samples: object = 1024
    residuals: str = "radiance"
    threads: object = None

    def __post_init__(self):
        if self.residuals not in ("btf", "radiance"):
            raise InputError(f"residuals must be 'btf' or 'radiance', got {self.residuals!r}")
        if self.lobes not in (1, 2):
            raise InputError(f"the SVBRDF takes 1 or 2 lobes, got {self.lobes!r}")
        if not (isinstance(self.threshold, (int, float)) and np.isfinite(self.threshold) and self.threshold > 0):
            raise InputError(f"the SVBRDF threshold must be a positive number, got {self.threshold!r}")
        for name in ("max_alternations", "max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InputError(f"{name} must be a whole number >= 1, got {v!r}")


@dataclass(frozen=True)
class PointFit:
    """The fit of P entries of one level.

    Attributes
    ----------
    theta : (P,3,K) float32
    table : (P,V,4) float32
        T RGB and the coverage.
    frames : (P,3,3) float32
    model : (P,V,L,3) float32
        The fitted model in BTF units (1/sr, without cos θ_l).
    alternations, lm_iterations : int
    clamped : (P,) bool
    empty : (P,) bool
    """

    theta: np.ndarray
    table: np.ndarray
    frames: np.ndarray
    model: np.ndarray
    alternations: int
    lm_iterations: int
    clamped: np.ndarray
    empty: np.ndarray


def fit_points(radiance: np.ndarray, alpha: np.ndarray, normal_sum: np.ndarray, views: np.ndarray,
               lights: np.ndarray, settings: FitSettings = FitSettings()) -> PointFit:
    """Fit lobes and table of P entries, all at once.

    Parameters
    ----------
    radiance : (P,V,L,3) float
        Premultiplied samples in 1/sr without cos θ_l.
    alpha : (P,V) float
        Coverage.
    normal_sum : (P,3) float
        Summed normals (their direction is the average normal).
    views : (V,3) float
    lights : (L,3) float
    settings : FitSettings

    Returns
    -------
    PointFit
    """
    p, nv, nl, _ = radiance.shape
    lights = np.asarray(lights, np.float64)
    frames = frames_from_normals(normal_sum)
    empty = ~(np.asarray(alpha).max(axis=1) > 0)
    k = lafortune.n_params(settings.lobes)
    theta = np.zeros((p, 3, k), np.float32)
    theta[..., 4::4] = 1.0
    table = np.zeros((p, 3, nv), np.float32)
    model = np.zeros((p, nv, nl, 3), np.float32)
    fit = np.nonzero(~empty)[0]
    alternations = lm_steps = 0
    clamped = np.zeros(p, bool)
    if len(fit):
        a, lz = lafortune.lobe_inputs(frames[fit], lights, views)
        cos_l = np.abs(lights[:, 2]).astype(np.float32)
        # Residuals in radiance (samples × cos θ_l) or in BTF units: the model's l′_z over cos θ_l then.
        w = cos_l if settings.residuals == "radiance" else np.ones_like(cos_l)
        lz = lz * np.tile(w / cos_l, nv)[None, :]
        data = (radiance[fit] * w[None, None, :, None]).transpose(0, 3, 1, 2).reshape(len(fit), 3, -1)
        grey = data.sum(axis=(1, 2)) / np.maximum(3.0 * lz.sum(axis=1), 1e-12)
        th = lafortune.initial(0.7 * grey[:, None].repeat(3, axis=1), settings.lobes)
        t = np.ones((len(fit), 3, nv), np.float32)
        al = np.asarray(alpha, np.float32)[fit]
        todo = np.arange(len(fit))
        sub = lm_subset(nv, nl, settings.lm_samples)
        a_s, lz_s, d_s = a[:, sub], lz[:, sub], data[:, :, sub]
        for _ in range(settings.max_alternations if settings.use_table else 1):
            alternations += 1
            res = lm.fit_lobes(th[todo], np.repeat(t[todo], nl, axis=-1)[:, :, sub], a_s[todo], lz_s[todo],
                               d_s[todo], max_iter=settings.max_iter, tol=settings.tol, threads=settings.threads)
            th[todo] = res.theta
            lm_steps += int(res.iterations.max(initial=0))
            if not settings.use_table:
                break
            f = lafortune.evaluate(th[todo], a[todo], lz[todo])
            t_new = tablemod.fit_table(f, data[todo], t[todo], nl)
            t_new, th[todo] = tablemod.normalize(t_new, th[todo], al[todo])
            change = np.abs(t_new - t[todo]).mean(axis=(1, 2))
            t[todo] = t_new
            todo = todo[change >= settings.threshold]
            if not len(todo):
                break
        m = np.repeat(t, nl, axis=-1) * lafortune.evaluate(th, a, lz)  # (F,3,S) radiance
        model[fit] = (m.reshape(len(fit), 3, nv, nl).transpose(0, 2, 3, 1) / w[None, None, :, None])
        theta[fit] = th
        table[fit] = t
        clamped[fit] = np.any(lafortune.at_bounds(th), axis=1)
    tab = np.concatenate([table.transpose(0, 2, 1), np.asarray(alpha, np.float32)[..., None]], axis=-1)
    tab[empty] = 0.0
    return PointFit(theta=theta, table=tab, frames=frames, model=model, alternations=alternations,
                    lm_iterations=lm_steps, clamped=clamped, empty=empty)


def lm_subset(n_views: int, n_lights: int, most) -> np.ndarray:
    """Indices (view-major) of the samples the lobes are fitted to: all, or per view every m-th light.

    Parameters
    ----------
    n_views, n_lights : int
    most : int or None
        Samples wanted at most (None: all).

    Returns
    -------
    (S',) int64, sorted; view j keeps the lights i with (i + j) mod m = 0.
    """
    s = n_views * n_lights
    if most is None or s <= int(most):
        return np.arange(s)
    m = -(-s // int(most))
    j, i = np.divmod(np.arange(s), n_lights)
    return np.nonzero((i + j) % m == 0)[0]


def albedo(model: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """(P,V,3) hemispherical albedo ∫ f(l, v) cos θ_l dω_l per entry and stored view: the furnace test.

    Under a uniform white sky of radiance 1 an entry sends radiance
    ∫ f cos θ_l dω_l toward v, which energy conservation keeps at most 1
    (by reciprocity it is also the directional albedo of light arriving
    from v). The integral is the quadrature over the stored lights,
    equal-area Fibonacci directions (weight 2π/L each).

    Parameters
    ----------
    model : (P,V,L,3) float
        BRDF values in 1/sr without cos θ_l.
    lights : (L,3) float
    """
    lz = np.clip(np.asarray(lights, np.float64)[:, 2], 0.0, None)
    return (2.0 * np.pi / len(lz)) * np.einsum("pvlc,l->pvc", model, lz)


def fit_svbrdf(acq: Acquisition, settings: FitSettings = FitSettings(), *, progress: Progress = None) -> SVBRDF:
    """Fit every mip level of an SVBRDF to an acquisition (thesis 8.4, 8.4.1).

    Parameters
    ----------
    acq : Acquisition
    settings : FitSettings
    progress : callable, optional

    Returns
    -------
    SVBRDF
        ``levels[k]`` of R/2^k entries per side with its :class:`FitStats`.
    """
    n_levels = level_count(acq.resolution)
    if settings.levels is not None:
        n_levels = max(1, min(n_levels, int(settings.levels)))
    cos_l = np.abs(acq.lights[:, 2]).astype(np.float32)[None, None, None, :, None]
    rad0 = acq.radiance
    n_samples = rad0.size
    mean = float((rad0 * cos_l).mean(dtype=np.float64))
    sum_sq = float(np.sum(np.square(rad0 * cos_l, dtype=np.float64)))
    levels = []
    report(progress, 0.0, "fitting the SVBRDF")
    pyr = zip(pyramid(rad0), pyramid(acq.alpha), pyramid(acq.normal_sum, reduce="sum"))
    for k, (rad, al, ns) in enumerate(pyr):
        if k >= n_levels:
            break
        r = rad.shape[0]
        pf = fit_points(rad.reshape(r * r, *rad.shape[2:]), al.reshape(r * r, -1), ns.reshape(r * r, 3),
                        acq.views, acq.lights, settings)
        members = 4 ** k
        own = float(np.sum(np.square((pf.model.reshape(rad.shape) - rad) * cos_l[0], dtype=np.float64)))
        sse = members * own + within_group(sum_sq, rad * cos_l[0], members)
        rmse = np.sqrt(sse / n_samples) / mean if mean > 0 else 0.0
        rmse_fit = np.sqrt(own * members / n_samples) / mean if mean > 0 else 0.0
        alb = albedo(pf.model, acq.lights).max(axis=(1, 2))
        stats = FitStats(rmse=float(rmse), rmse_fit=float(rmse_fit), iterations=pf.alternations,
                         lm_iterations=pf.lm_iterations,
                         clamped=int(pf.clamped.sum()), albedo_over_one=int(np.count_nonzero(alb > 1.0)),
                         empty=int(pf.empty.sum()), max_albedo=float(alb.max(initial=0.0)))
        th = pf.theta.reshape(r, r, 3, -1)
        lobes = th[..., 1:].reshape(r, r, 3, settings.lobes, 4).transpose(3, 0, 1, 2, 4)
        levels.append(SVBRDFLevel(rho=th[..., 0], lobes=lobes, frames=pf.frames.reshape(r, r, 3, 3),
                                  table=pf.table.reshape(r, r, -1, 4), views=acq.views, stats=stats))
        report(progress, (k + 1) / n_levels, f"SVBRDF level {k} ({r}x{r}) fitted")
    return SVBRDF(levels=tuple(levels), lights=acq.lights, period=acq.period, threshold=settings.threshold)

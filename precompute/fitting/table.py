"""The view table T(v) of thesis eq. 8.4: a least-squares colour factor per stored view.

For one point, channel and view v, with f the current lobes evaluated at the
samples of that view (all lights) and r the radiance samples,

    T(v) = ⟨f(v), r(v)⟩ / ⟨f(v), f(v)⟩        (eq. 8.4),

separately per colour channel. Where ⟨f, f⟩ = 0 (no light reaches the
point's frame in that view) the previous factor is kept.

T and the lobes share one global scale (T·c with the lobes /c fit the same
data), so after each table step the factors are normalized — the mean of T
over the views equals the mean acquired coverage (T is about the coverage
where the lobes alone fit) — and the inverse scale goes into the lobes
(:func:`~precompute.fitting.lafortune.rescale`), the model unchanged. This
makes the fit unique, which is what lets a synthetic test recover known
parameters.
"""

from __future__ import annotations

import numpy as np

from . import lafortune


def fit_table(f: np.ndarray, data: np.ndarray, previous: np.ndarray, n_lights: int) -> np.ndarray:
    """Eq. 8.4 for every point, channel and view.

    Parameters
    ----------
    f : (P,C,V·L) float
        The lobes (without T) at every sample, view-major.
    data : (P,C,V·L) float
        The radiance samples.
    previous : (P,C,V) float
        The table before this step (kept where ⟨f, f⟩ = 0).
    n_lights : int
        L.

    Returns
    -------
    (P,C,V) float32
    """
    p, c, s = f.shape
    ff = f.reshape(p, c, -1, n_lights).astype(np.float64)
    dd = data.reshape(p, c, -1, n_lights).astype(np.float64)
    num = np.einsum("pcvl,pcvl->pcv", ff, dd)
    den = np.einsum("pcvl,pcvl->pcv", ff, ff)
    scale = 1e-12 * np.maximum(den.max(axis=-1, keepdims=True), 1e-300)
    t = np.where(den > scale, num / np.where(den > scale, den, 1.0), previous)
    return np.clip(t, 0.0, None).astype(np.float32)


def normalize(table: np.ndarray, theta: np.ndarray, alpha: np.ndarray):
    """Move the shared scale of T and the lobes so that mean_v T = mean_v alpha.

    Parameters
    ----------
    table : (P,C,V) float
    theta : (P,C,K) float
    alpha : (P,V) float
        Acquired coverage per view.

    Returns
    -------
    table : (P,C,V) float32
    theta : (P,C,K) float32
        The same model T·f, the factors normalized.
    """
    target = np.asarray(alpha, np.float64).mean(axis=-1)[:, None]  # (P,1)
    mean = np.asarray(table, np.float64).mean(axis=-1)  # (P,C)
    ok = (mean > 0) & (target > 0)
    c = np.where(ok, target / np.where(ok, mean, 1.0), 1.0)
    return ((table * c[..., None]).astype(np.float32),
            lafortune.rescale(theta, 1.0 / c))

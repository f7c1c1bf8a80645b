"""The Lafortune model of thesis eqs. 8.1–8.2 and its Jacobian, batched over points and channels.

Per point and colour channel, with the light l′ and view v′ in the point's frame,

    f(l → v) = T(v) · l′_z · (ρ + Σ_i max(0, C_x,i l′_x v′_x + C_y,i l′_y v′_y + C_z,i l′_z v′_z)^N_i),

l′_z clamped at 0 (no light from below the point's frame). The lobe base is
clamped at 0, so no lobe can make the BRDF negative (ρ ≥ 0, N ≥ 1 are the
other constraints, kept by :func:`project`). ``f`` is the radiance toward
the viewer for a light of irradiance 1 (the thesis includes the cosine in
the BRDF): a BTF sample (1/sr, without cos θ_l) times |l_z|.

Parameters of one problem are a vector θ = (ρ, C_x,0, C_y,0, C_z,0, N_0,
C_x,1 …) of K = 1 + 4n numbers.
"""

from __future__ import annotations

import numpy as np

#: Largest exponent N a fit may reach (a mirror-like lobe; keeps the powers finite).
N_MAX = 1000.0
#: Largest value a lobe may reach anywhere (1/sr): |C_q| ≤ PEAK_MAX^(1/N). The lobe base is at most
#: max_q |C_q| over the hemisphere, so this bounds the lobe between the fitted directions too (a lobe
#: with |C| > 1 and a large N would otherwise explode where no sample holds it down).
PEAK_MAX = 100.0


def n_params(n_lobes: int) -> int:
    """K = 1 + 4n parameters of one problem."""
    return 1 + 4 * int(n_lobes)


def local_directions(frames: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Directions in each point's frame.

    Parameters
    ----------
    frames : (P,3,3) float
        Rows tangent, binormal, normal.
    dirs : (D,3) float

    Returns
    -------
    (P,D,3) float32
    """
    return np.einsum("pab,db->pda", np.asarray(frames, np.float32), np.asarray(dirs, np.float32))


def lobe_inputs(frames: np.ndarray, lights: np.ndarray, views: np.ndarray):
    """The products l′⊙v′ and the cosine l′_z of every (view, light) pair in each point's frame.

    Parameters
    ----------
    frames : (P,3,3) float
    lights : (L,3) float
    views : (V,3) float

    Returns
    -------
    a : (P,V·L,3) float32
        (l′_x v′_x, l′_y v′_y, l′_z v′_z), view-major (sample j·L + i).
    lz : (P,V·L) float32
        max(l′_z, 0).
    """
    lp = local_directions(frames, lights)  # (P,L,3)
    vp = local_directions(frames, views)  # (P,V,3)
    p = lp.shape[0]
    a = (vp[:, :, None, :] * lp[:, None, :, :]).reshape(p, -1, 3)
    lz = np.broadcast_to(np.clip(lp[:, None, :, 2], 0.0, None), (p, vp.shape[1], lp.shape[1])).reshape(p, -1)
    return a, np.ascontiguousarray(lz)


def evaluate(theta: np.ndarray, a: np.ndarray, lz: np.ndarray) -> np.ndarray:
    """l′_z · (ρ + Σ lobes) for every problem and sample (T not applied).

    Parameters
    ----------
    theta : (P,C,K) float
        Parameters per point and channel.
    a : (P,S,3) float
        Products l′⊙v′ (:func:`lobe_inputs`).
    lz : (P,S) float
        Clamped cosines.

    Returns
    -------
    (P,C,S) float32
    """
    value, _ = _model(theta, a, lz, jacobian=False)
    return value


def value_and_jacobian(theta: np.ndarray, a: np.ndarray, lz: np.ndarray):
    """The model and its derivatives by every parameter.

    Parameters
    ----------
    theta : (P,C,K) float
    a : (P,S,3) float
    lz : (P,S) float

    Returns
    -------
    value : (P,C,S) float32
    jacobian : (P,C,K,S) float32
        ∂value/∂θ_k (where a lobe base is ≤ 0 its derivatives are 0).
    """
    return _model(theta, a, lz, jacobian=True)


def _model(theta, a, lz, *, jacobian: bool):
    th = np.asarray(theta, np.float32)
    p, c, k = th.shape
    n = (k - 1) // 4
    s = a.shape[1]
    lz = np.asarray(lz, np.float32)
    lzc = lz[:, None, :] if lz.ndim == 2 else lz  # (P,1,S) or (P,C,S): T may be folded in
    at = np.ascontiguousarray(np.asarray(a, np.float32).transpose(0, 2, 1))  # (P,3,S)
    total = np.empty((p, c, s), np.float32)
    total[...] = th[..., 0:1]
    jac = np.empty((p, c, k, s), np.float32) if jacobian else None
    if jacobian:
        jac[:, :, 0, :] = lzc
    for i in range(n):
        base = np.matmul(np.ascontiguousarray(th[..., 1 + 4 * i:4 + 4 * i]), at)  # (P,C,S)
        nn = th[..., 4 + 4 * i][..., None]  # (P,C,1)
        live = base > 0
        np.maximum(base, np.float32(1e-30), out=base)
        lb = np.log(base)
        pw = np.multiply(nn, lb)
        np.minimum(pw, np.float32(80.0), out=pw)  # keeps the powers finite (e^80 ~ 5e34)
        np.exp(pw, out=pw)
        pw *= live  # (a multiply by the mask: much faster than assigning through it)
        total += pw
        if jacobian:
            # d base^N / dC_q = N base^(N-1) a_q ;  d base^N / dN = base^N ln base
            g = pw / base
            g *= nn
            g *= lzc
            for q in range(3):
                np.multiply(g, at[:, None, q, :], out=jac[:, :, 1 + 4 * i + q, :])
            lb *= pw
            np.multiply(lb, lzc, out=jac[:, :, 4 + 4 * i, :])
    total *= lzc
    return total, jac


def project(theta: np.ndarray) -> np.ndarray:
    """θ with the constraints kept: ρ ≥ 0, 1 ≤ N ≤ N_MAX, |C| ≤ PEAK_MAX^(1/N) (a copy).

    Parameters
    ----------
    theta : (...,K) float

    Returns
    -------
    (...,K) same dtype
    """
    th = np.array(theta, copy=True)
    th[..., 0] = np.clip(th[..., 0], 0.0, None)
    n = (th.shape[-1] - 1) // 4
    for i in range(n):
        th[..., 4 + 4 * i] = np.clip(th[..., 4 + 4 * i], 1.0, N_MAX)
        cap = np.power(PEAK_MAX, 1.0 / th[..., 4 + 4 * i])[..., None]
        th[..., 1 + 4 * i:4 + 4 * i] = np.clip(th[..., 1 + 4 * i:4 + 4 * i], -cap, cap)
    return th


def at_bounds(theta: np.ndarray) -> np.ndarray:
    """(...,) bool: a constraint of θ is active (ρ = 0, N = 1 or N_MAX, |C| at PEAK_MAX^(1/N))."""
    th = np.asarray(theta)
    n = (th.shape[-1] - 1) // 4
    hit = th[..., 0] <= 0.0
    for i in range(n):
        nn = th[..., 4 + 4 * i]
        cap = np.power(PEAK_MAX, 1.0 / np.maximum(nn, 1.0))[..., None] * (1 - 1e-5)
        hit |= (nn <= 1.0) | (nn >= N_MAX) | np.any(np.abs(th[..., 1 + 4 * i:4 + 4 * i]) >= cap, axis=-1)
    return hit


def initial(rho: np.ndarray, n_lobes: int, exponent: float = 8.0) -> np.ndarray:
    """The thesis's starting point (8.4): a grey BRDF with a moderate, slightly anisotropic highlight.

    ρ is the grey level given; lobe 1 has C_x = 1.22·C_y, lobe 2 the reverse
    (C_y = 1.22·C_x), each with exponent ``exponent`` and a peak of about ρ
    at normal incidence. The thesis leaves the signs open: lobe 1 reflects
    toward the mirror direction (C_x, C_y < 0), lobe 2 back toward the light
    (C_x, C_y > 0, the retro-reflection of fibres and yarns), which on the
    shipped knits and weaves ends nearer the best of many random starts.

    Parameters
    ----------
    rho : (...,) float
        Grey level per problem.
    n_lobes : int
    exponent : float

    Returns
    -------
    (...,K) float32
    """
    r = np.asarray(rho, np.float64)
    th = np.zeros(r.shape + (n_params(n_lobes),), np.float64)
    th[..., 0] = r
    mag = np.power(np.maximum(r, 1e-6), 1.0 / exponent)  # (mag)^N ≈ rho at the peak
    for i in range(int(n_lobes)):
        ax, ay = (-1.22, -1.0) if i % 2 == 0 else (1.0, 1.22)
        th[..., 1 + 4 * i] = ax * mag
        th[..., 2 + 4 * i] = ay * mag
        th[..., 3 + 4 * i] = mag
        th[..., 4 + 4 * i] = exponent
    return th.astype(np.float32)


def rescale(theta: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Parameters whose model is ``scale`` times that of θ (ρ·s, C·s^(1/N)).

    Parameters
    ----------
    theta : (...,K) float
    scale : (...,) float, > 0

    Returns
    -------
    (...,K) float32
    """
    th = np.array(theta, np.float64, copy=True)
    s = np.asarray(scale, np.float64)
    th[..., 0] *= s
    n = (th.shape[-1] - 1) // 4
    for i in range(n):
        th[..., 1 + 4 * i:4 + 4 * i] *= np.power(s, 1.0 / th[..., 4 + 4 * i])[..., None]
    return th.astype(np.float32)

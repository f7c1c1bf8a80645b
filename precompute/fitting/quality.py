"""How well a fitted SVBRDF reproduces the BTF it came from, level by level (thesis 8.6, Fig. 8.6).

Level k is read with :func:`~precompute.fitting.evaluate.evaluate` at the
centre of each of its entries, for every stored light and view, and
compared with the BTF's images box-filtered over the same 2^k × 2^k group
of points (the BTF's pixels are the sampling points when its resolution is
the SVBRDF's; a finer BTF is box-filtered down first). The error is in BTF
units (1/sr, premultiplied) and, like the fit statistics, weighted by
cos θ_l (radiance for a light of irradiance 1), relative to the mean.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .evaluate import evaluate
from .model import SVBRDF


def level_errors(svbrdf: SVBRDF, btf) -> list:
    """Relative RMSE of every level of ``svbrdf`` against ``btf`` (see the module docstring).

    Parameters
    ----------
    svbrdf : SVBRDF
    btf : BTF
        With the SVBRDF's views and lights; resolution a multiple of the SVBRDF's.

    Returns
    -------
    list of float
        One per level.
    """
    if btf.views.shape != svbrdf.views.shape or not np.allclose(btf.views, svbrdf.views, atol=1e-6) \
            or btf.lights.shape != svbrdf.lights.shape or not np.allclose(btf.lights, svbrdf.lights, atol=1e-6):
        raise InputError("the BTF and the SVBRDF must share their views and lights")
    if btf.resolution % svbrdf.resolution:
        raise InputError(f"the BTF's resolution {btf.resolution} is no multiple of {svbrdf.resolution}")
    cos_l = np.abs(svbrdf.lights[:, 2])[None, :, None, None, None]
    out = []
    for k, lv in enumerate(svbrdf.levels):
        r = lv.resolution
        f = btf.resolution // r
        v, l = len(btf.views), len(btf.lights)
        box = btf.images.reshape(v, l, r, f, r, f, 4).mean(axis=(3, 5), dtype=np.float64)  # (V,L,r,r,4)
        i, j = np.meshgrid(np.arange(r), np.arange(r), indexing="ij")
        uv = np.stack([(j + 0.5) / r, (i + 0.5) / r], -1)  # (r,r,2)
        got = evaluate(svbrdf, uv[None, None], svbrdf.lights[None, :, None, None, :],
                       svbrdf.views[:, None, None, None, :], level=k)  # (V,L,r,r,4)
        err = (got[..., :3] - box[..., :3]) * cos_l
        mean = float((box[..., :3] * cos_l).mean())
        out.append(float(np.sqrt(np.mean(err ** 2)) / mean) if mean > 0 else 0.0)
    return out

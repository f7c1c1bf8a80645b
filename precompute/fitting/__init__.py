"""Fitted SVBRDF of thesis chapter 8: acquisition, Lafortune lobes × view table, batched LM, fitted mip levels.

* :mod:`.model` — :class:`SVBRDF`, :class:`SVBRDFLevel`, :class:`FitStats`, frames from normals;
* :mod:`.acquire` — the samples of an R×R grid of points through the BTF's ray grid (8.3);
* :mod:`.lafortune` — the model of eqs. 8.1–8.2 and its Jacobian;
* :mod:`.lm` — batched, projected Levenberg–Marquardt over all points and channels;
* :mod:`.table` — T(v) by eq. 8.4;
* :mod:`.levels` — the 2×2, 4×4 … groups of the mip levels (8.4.1);
* :mod:`.fit` — the alternation of lobes and table, every level;
* :mod:`.evaluate` — reading it back, the same quantity as :func:`precompute.measure.btf.sample`;
* :mod:`.quality` — level-by-level error against the BTF it came from.
"""

from __future__ import annotations

from .acquire import (DEFAULT_LIGHTS, DEFAULT_RESOLUTION, DEFAULT_SUPERSAMPLE, DEFAULT_VIEWS, Acquisition, acquire,
                      from_btf)
from .evaluate import evaluate
from .fit import FitSettings, fit_points, fit_svbrdf
from .model import FitStats, SVBRDF, SVBRDFLevel, frames_from_normals, level_count
from .quality import level_errors

__all__ = [
    "Acquisition", "DEFAULT_LIGHTS", "DEFAULT_RESOLUTION", "DEFAULT_SUPERSAMPLE", "DEFAULT_VIEWS", "FitSettings",
    "FitStats", "SVBRDF", "SVBRDFLevel", "acquire", "evaluate", "fit_points", "fit_svbrdf", "frames_from_normals",
    "from_btf", "level_count", "level_errors",
]

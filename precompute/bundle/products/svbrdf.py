"""Codec of the ``svbrdf`` product: a fitted SVBRDF (thesis chapter 8), two EXR atlases per mip level.

Per level k (R_k = R / 2^k entries per side):

* ``svbrdf_K_parameters.exr`` — float RGB atlas of 1 + 4n + 3 tiles of
  R_k×R_k: ρ, then per lobe C_x, C_y, C_z, N, then the frame's tangent,
  binormal and normal (one channel per colour channel; a frame vector's
  x, y, z in R, G, B);
* ``svbrdf_K_table.exr`` — half RGBA atlas of V tiles of R_k×R_k, tile j
  the table T(v_j): RGB factor, A the acquired coverage.

Atlas layout as every bundle atlas (:func:`~precompute.bundle.layout.to_atlas`).
"""

from __future__ import annotations

import numpy as np

from ...fitting.model import LOBE_PARAMETERS, FitStats, SVBRDF, SVBRDFLevel
from ..layout import atlas_layout, to_atlas
from ..schema import Key

NAME = "svbrdf"

#: Schema of the fit statistics of one level.
_STATS = {
    "rmse": Key("number", "RMSE against the acquired samples, relative to their mean", minimum=0),
    "rmse_fit": Key("number", "RMSE against the group means the level was fitted to, relative", minimum=0),
    "iterations": Key("int", "alternations of lobe fit and table fit", minimum=0),
    "lm_iterations": Key("int", "Levenberg–Marquardt steps (slowest point, all alternations)", minimum=0),
    "clamped": Key("int", "entries with an active constraint", minimum=0),
    "albedo_over_one": Key("int", "entries with hemispherical albedo > 1", minimum=0),
    "empty": Key("int", "entries with no coverage", minimum=0),
    "max_albedo": Key("number", "largest hemispherical albedo", minimum=0),
}

#: Schema of one level.
_LEVEL = {
    "resolution": Key("int", "R_k, entries per side", minimum=1),
    "parameters": Key("file", "atlas of 1 + 4n + 3 RGB tiles: rho, (C_x, C_y, C_z, N) per lobe, tangent, "
                              "binormal, normal", channels=3, dtype="float"),
    "table": Key("file", "atlas of V RGBA tiles: T(v) RGB factor, A = coverage", channels=4, dtype="half",
                 ranges=((0, None), (0, None), (0, None), (0, 1))),
    "stats": Key("dict", "fit statistics", fields=_STATS),
    "columns": Key("dict", "tiles per atlas row of `parameters` and `table`", required=False),
}

#: Schema of the manifest entry (``docs/bundle-format.md``).
ENTRY = {
    "views": Key("vectors", "V stored views of the table", unit=True),
    "lights": Key("vectors", "L light directions of the acquisition", unit=True),
    "lobes": Key("int", "n, Lafortune lobes per entry and channel", minimum=1),
    "resolution": Key("int", "R, entries per side of level 0 (a power of two)", minimum=1),
    "threshold": Key("number", "stopping threshold: mean change of T", minimum=0),
    "period": Key("numbers", "the tile period [px, py]", length=2, nullable=True),
    "levels": Key("list", "mip levels, R_k = R / 2^k down to 1", item=Key("dict", fields=_LEVEL)),
    "tiles": Key("strs", "order of the parameter atlas tiles"),
    "units": Key("str", "what the values mean", required=False),
}


def tile_names(n_lobes: int) -> list:
    """Names of the parameter atlas tiles in order: ``rho``, ``lobe0.C_x`` … ``normal``."""
    return (["rho"] + [f"lobe{i}.{p}" for i in range(n_lobes) for p in LOBE_PARAMETERS]
            + ["tangent", "binormal", "normal"])


def write(writer, svbrdf: SVBRDF) -> dict:
    """Write every level's two atlases; return the manifest entry.

    Parameters
    ----------
    writer : BundleWriter
    svbrdf : SVBRDF

    Returns
    -------
    dict
        The manifest entry (views, lights, lobes, levels with files and statistics …).
    """
    n = svbrdf.n_lobes
    levels = []
    for k, lv in enumerate(svbrdf.levels):
        stack = np.concatenate([lv.rho[None], lv.lobes.transpose(0, 4, 1, 2, 3).reshape(4 * n, *lv.rho.shape),
                                lv.frames.transpose(2, 0, 1, 3)], axis=0)
        table = lv.table.transpose(2, 0, 1, 3)
        levels.append({
            "resolution": lv.resolution,
            "parameters": writer.image(f"svbrdf_{k}_parameters.exr", to_atlas(stack.astype(np.float32)),
                                       dtype="float", channels=["R", "G", "B"]),
            "table": writer.image(f"svbrdf_{k}_table.exr", to_atlas(table), dtype="half",
                                  channels=["R", "G", "B", "A"]),
            "stats": lv.stats.as_dict(),
            "columns": {"parameters": atlas_layout(len(stack))[1], "table": atlas_layout(len(table))[1]},
        })
    return {
        "views": svbrdf.views.tolist(),
        "lights": svbrdf.lights.tolist(),
        "lobes": n,
        "resolution": svbrdf.resolution,
        "threshold": svbrdf.threshold,
        "period": None if svbrdf.period is None else [float(x) for x in svbrdf.period],
        "levels": levels,
        "tiles": tile_names(n),
        "units": "rho and lobes in 1/sr (f = T(v) l'_z (rho + sum lobes), eqs. 8.1-8.2); T RGB a factor; "
                 "A coverage",
    }


def read(bundle, entry: dict) -> SVBRDF:
    """The :class:`~precompute.fitting.model.SVBRDF` of a manifest entry.

    Parameters
    ----------
    bundle : Bundle
    entry : dict
        The ``svbrdf`` manifest entry.

    Returns
    -------
    SVBRDF
    """
    views = np.asarray(entry["views"], dtype=np.float64).reshape(-1, 3)
    n = int(entry["lobes"])
    r0 = int(entry["resolution"])
    names = tile_names(n)
    if list(entry["tiles"]) != names:
        bundle.fail(f"products.{NAME}.tiles", f"{names}", entry["tiles"])
    levels = []
    for k, le in enumerate(entry["levels"]):
        r = int(le["resolution"])
        if r != r0 >> k or r < 1:
            bundle.fail(f"products.{NAME}.levels[{k}].resolution", f"{r0 >> k}", r)
        where = f"products.{NAME}.levels[{k}]"
        p = bundle.read_file(le["parameters"], where=where + ".parameters", key=_LEVEL["parameters"])
        stack = bundle.unpack_atlas(where + ".parameters", p, len(names), (r, r))
        t = bundle.read_file(le["table"], where=where + ".table", key=_LEVEL["table"])
        table = bundle.unpack_atlas(where + ".table", t, len(views), (r, r)).transpose(1, 2, 0, 3)
        lobes = stack[1:1 + 4 * n].reshape(n, 4, r, r, 3).transpose(0, 2, 3, 4, 1)
        frames = stack[1 + 4 * n:].transpose(1, 2, 0, 3)
        stats = FitStats(**{key: le["stats"][key] for key in _STATS})
        levels.append(SVBRDFLevel(rho=stack[0], lobes=lobes, frames=frames, table=table, views=views, stats=stats))
    if len(levels) != r0.bit_length():
        bundle.fail(f"products.{NAME}.levels", f"{r0.bit_length()} levels for resolution {r0}", len(levels))
    period = entry.get("period")
    return SVBRDF(levels=tuple(levels), lights=np.asarray(entry["lights"], dtype=np.float64),
                  period=None if period is None else np.asarray(period, dtype=np.float64),
                  threshold=float(entry["threshold"]))

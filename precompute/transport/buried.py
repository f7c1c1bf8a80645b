"""Buried samples: surface samples inside other geometry, and lookups that skip them.

Overlapping plies bury surface samples inside the other ply: most of their
cosine-weighted hemisphere meets the back of triangles. Their radiance
(computed from a dark, blocked hemisphere) is not that of the visible
surface around them, so lookups — the transport's and those of the hits a
viewer sees — skip them. See docs/method.md, "Buried samples and crease
gathers".
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .lookup import LookupTable

#: A sample is buried when more than this share of its cosine-weighted hemisphere
#: meets the back of triangles (it lies inside another ply or yarn).
BURIED_SHARE = 0.5


def buried_samples(table: LookupTable) -> np.ndarray:
    """Samples whose rays mostly run inside the geometry (inside another ply or yarn).

    A traced ray that neither escaped nor is an active pair met the back of
    a triangle (:func:`precompute.visibility.mesh.back_face_hits`); a sample
    whose hemisphere is mostly such rays is not on the visible surface.

    Parameters
    ----------
    table : LookupTable

    Returns
    -------
    (T,) bool
    """
    w = table.weights.astype(np.float64)
    t = w.shape[1]
    lit = np.where(table.escaped, w, 0.0).sum(axis=0)
    lit += np.bincount(table.pair_texel, weights=table.pair_weights.astype(np.float64), minlength=t)
    total = w.sum(axis=0)
    return (total > 0) & (total - lit > BURIED_SHARE * total)


def unburied_weights(w: np.ndarray, buried: np.ndarray) -> np.ndarray:
    """Interpolation weights with the buried taps dropped and the rest rescaled to the same sum.

    Parameters
    ----------
    w : (R,k) float
        Interpolation weights of R lookups.
    buried : (R,k) bool
        Which taps are buried.

    Returns
    -------
    (R,k) array of ``w``'s dtype
        Rows whose taps are all buried keep their weights.
    """
    keep = np.where(buried, 0.0, w).astype(w.dtype)
    s_old, s_new = w.sum(axis=1), keep.sum(axis=1)
    ok = s_new > 1e-6 * np.maximum(s_old, 1e-30)
    scale = np.where(ok, s_old / np.where(ok, s_new, 1.0), 1.0).astype(w.dtype)
    return np.where(ok[:, None], keep * scale[:, None], w)


def skip_buried(table: LookupTable, buried: np.ndarray) -> LookupTable:
    """A copy of a lookup table whose lookups do not read buried samples.

    A hit on a triangle that crosses into another ply interpolates its
    vertices; those inside the other ply carry no radiance of the visible
    surface, so their share of the primary lookups goes to the other taps,
    and a secondary (nearest) lookup of a buried sample reads the heaviest
    unburied tap instead. Hits whose taps are all buried are left as they
    are. The table's total weights (Σ_i w_i = π) are unchanged.

    Parameters
    ----------
    table : LookupTable
    buried : (T,) bool
        From :func:`buried_samples`.

    Returns
    -------
    LookupTable
    """
    if not np.any(buried) or len(table.pairs) == 0:
        return table
    tb = buried[table.target_texel[table.taps]]  # (M,k)
    tw = unburied_weights(table.tap_weights, tb)
    near = table.nearest
    bad = buried[table.target_texel[near]]
    alt = np.argmax(np.where(tb, -1.0, tw), axis=1)
    swap = bad & ~tb[np.arange(len(tb)), alt]
    near = np.where(swap, table.taps[np.arange(len(tb)), alt], near)
    return replace(table, tap_weights=tw.astype(np.float32), nearest=near)

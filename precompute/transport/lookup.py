"""Lookup tables of the Method of Dependent Tests: what each sample sees along each direction.

A :class:`LookupTable` holds, per sample p and direction d_i of the
visibility, the cosine-weighted solid angle w_i(p) of the direction
(normalized per sample so that Σ_i w_i(p) = π), whether the ray escaped,
and for the *active* pairs (ray above the tangent plane, hitting the
geometry) which radiance entries Y[i, q] the hit reads: k interpolation
taps (primary lookups) and one nearest sample (secondary lookups). Only
the entries some lookup reads (*targets*) are stored.

Any discretization builds one, with the same cosine weights
(:func:`cosine_weights`): heightfield textures through
:func:`heightfield_lookup` / :func:`table_from_hits` (bilinear on the hit
UVs, k = 4), atlas textures and vertex tables through :func:`surface_lookup`
/ :func:`table_from_taps` (the surface's own lookups of the hit triangle:
bilinear on the atlas, k = 4, or barycentric over the triangle's vertices,
k = 3). A mesh ray that meets the back of a triangle (⟨d_i, n_face⟩ > 0: a
sample inside an overlapping ply or yarn, or behind an open sheet) gathers
nothing — the stored radiance belongs to the side the normals point to — but
keeps its weight: blocked and dark
(:func:`~precompute.visibility.mesh.back_face_hits`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.texels import bilinear_taps, nearest_texel
from ..surfaces import Surface
from ..visibility.mesh import SurfaceVisibility, back_face_hits, traced_mask

#: Values (pairs × taps × channels) gathered at once by :meth:`LookupTable.primary`.
PRIMARY_CHUNK = 1 << 22


def csr(keys: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Group positions by key: a stable order and the offsets of each key value.

    Parameters
    ----------
    keys : (P,) int
        Values in 0..size-1.
    size : int

    Returns
    -------
    order : (P,) int64
        Positions sorted by key (stable).
    offsets : (size+1,) int64
        ``order[offsets[k]:offsets[k+1]]`` are the positions of key k.
    """
    order = np.argsort(keys, kind="stable")
    counts = np.bincount(keys, minlength=size)
    offsets = np.zeros(size + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    return order, offsets


@dataclass
class LookupTable:
    """Per texel and direction: what the texel sees (from visibility data).

    Attributes
    ----------
    directions : (N,3) float64
        Sample directions d_i.
    normals : (T,3) float32
        Texel normals (T texels, flattened).
    weights : (N,T) float32
        w_i(p): cosine-weighted solid angle of direction i at texel p
        (importance-weighted for curved bases), Σ_i w_i(p) = π.
    cosines : (N,T) float32
        Signed ⟨n_p, d_i⟩.
    escaped : (N,T) bool
        Ray i from texel p left the geometry.
    pairs : (M,) int64
        Flat indices i·T + p of the active pairs (ray above the tangent
        plane, hitting the geometry).
    pair_texel, pair_dir : (M,) int64
        Their texel p and direction i.
    pair_weights : (M,) float32
        w_i(p).
    targets : (K,) int64
        Sorted flat indices i·T + q of the radiance entries Y[i, q] that
        lookups read.
    target_texel, target_dir : (K,) int64
    taps : (M,k) int64
        Positions in ``targets`` of the k samples each hit interpolates
        (k = 4 bilinear texels, k = 3 triangle vertices).
    tap_weights : (M,k) float32
        w_i(p) times the interpolation weights.
    nearest : (M,) int64
        Position in ``targets`` of the texel nearest to each hit.
    sky : (S,) int64
        Flat indices of the pairs whose ray escaped with weight > 0 (they
        see the environment).
    local_directions : (N,T,3) float32 or None
        Per-texel directions when the base is curved (thesis 6.4).
    shape : tuple
        Shape the T samples come from, e.g. (H, W) of a texture or (T,)
        of a vertex table; results come back in it.
    fill : (T,) int64 or None
        Where results are read from for each entry: the entry itself for
        samples, another sample for atlas gutter texels, -1 for entries
        that are not surface (their results are 0). None: every entry is
        its own sample.
    """

    directions: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    cosines: np.ndarray
    escaped: np.ndarray
    pairs: np.ndarray
    pair_texel: np.ndarray
    pair_dir: np.ndarray
    pair_weights: np.ndarray
    targets: np.ndarray
    target_texel: np.ndarray
    target_dir: np.ndarray
    taps: np.ndarray
    tap_weights: np.ndarray
    nearest: np.ndarray
    sky: np.ndarray
    local_directions: Optional[np.ndarray] = None
    shape: tuple = field(default=())
    fill: Optional[np.ndarray] = None

    @property
    def n_directions(self) -> int:
        """N, the number of sample directions."""
        return len(self.directions)

    @property
    def n_texels(self) -> int:
        """T, the number of samples (texels, atlas texels or vertex-table entries)."""
        return self.normals.shape[0]

    def primary(self, y: np.ndarray) -> np.ndarray:
        """w_i(p) · Y[i, S_i[p]], interpolated over the taps, for the active pairs: y (K,C) → (M,C) float32.

        In chunks of pairs, so many channels (several lights) need no (M,k,C) temporary.
        """
        m, k = self.taps.shape
        out = np.empty((m, y.shape[1]), np.float32)
        step = max(1, PRIMARY_CHUNK // max(1, k * y.shape[1]))
        for a in range(0, m, step):
            b = min(m, a + step)
            np.einsum("mkc,mk->mc", y[self.taps[a:b]], self.tap_weights[a:b], out=out[a:b], casting="same_kind")
        return out

    def secondary(self, y: np.ndarray) -> np.ndarray:
        """w_i(p) · Y[i, S_i[p]] at the nearest texel: y (K,C) → (M,C) float32."""
        return (y[self.nearest] * self.pair_weights[:, None]).astype(np.float32, copy=False)

    def filled(self, values: np.ndarray) -> np.ndarray:
        """Per-sample results (T,C) with :attr:`fill` applied (gutters copied, non-surface 0)."""
        if self.fill is None:
            return values
        src = self.fill
        return np.where((src >= 0)[:, None], values[np.maximum(src, 0)], 0).astype(values.dtype, copy=False)


def solid_angles(vis) -> np.ndarray:
    """(N,) solid angle per direction: triangle-fan areas when the set is known, else 4π/N."""
    dset = getattr(vis, "direction_set", None)
    n = len(vis.directions)
    if dset is not None and hasattr(dset, "fan_areas") and len(dset) == n:
        return np.asarray(dset.fan_areas(), dtype=np.float64)
    return np.full(n, 4 * np.pi / n)


def cosine_weights(solid_angle: np.ndarray, cosines: np.ndarray, importance: Optional[np.ndarray] = None,
                   valid: Optional[np.ndarray] = None) -> np.ndarray:
    """w_i(p): cosine-weighted solid angles, normalized per sample to the exact cosine integral π.

    Parameters
    ----------
    solid_angle : (N,) float
        Solid angle of each direction (:func:`solid_angles`).
    cosines : (N,T) float
        Signed ⟨n_p, d_i⟩.
    importance : (N,T) float, optional
        Relative importance of each direction per sample; 1 if omitted.
    valid : (T,) bool, optional
        Samples that carry light; the others get weight 0.

    Returns
    -------
    (N,T) float64
        Σ_i w_i(p) = π for every sample with a direction above its tangent
        plane, 0 elsewhere.
    """
    n, t = cosines.shape
    w = solid_angle[:, None] * np.clip(cosines, 0.0, None)
    if valid is not None:
        w[:, ~valid] = 0.0
    if importance is not None:
        w = w * np.asarray(importance, dtype=np.float64).reshape(n, t)
    total = w.sum(axis=0)
    return np.where(total > 0, w * (np.pi / np.where(total > 0, total, 1.0)), 0.0)


def heightfield_lookup(vis, importance: Optional[np.ndarray] = None,
                       local_directions: Optional[np.ndarray] = None) -> LookupTable:
    """Build the :class:`LookupTable` of heightfield visibility textures.

    Parameters
    ----------
    vis : HeightfieldVisibility
    importance : (N,H,W) float, optional
        Relative importance of each direction per texel (thesis 6.4,
        :func:`precompute.visibility.shadows.curvature.importance_weights`); 1 if omitted.
    local_directions : (N,H,W,3) float, optional
        Per-texel directions for a curved base (thesis 6.4); cosines are
        taken against these.

    Returns
    -------
    LookupTable
    """
    rows, cols = vis.shape
    t = rows * cols
    d = np.asarray(vis.directions, dtype=np.float64)
    n = len(d)
    normals = np.asarray(vis.normals, dtype=np.float64).reshape(t, 3)
    if local_directions is not None:
        ld = np.asarray(local_directions, dtype=np.float64).reshape(n, t, 3)
        cos = np.einsum("ntc,tc->nt", ld, normals)
    else:
        ld = None
        cos = d @ normals.T  # (N,T)
    w = cosine_weights(solid_angles(vis), cos, importance)
    return table_from_hits(
        directions=d, normals=normals, weights=w, cosines=cos, escaped=vis.escaped.reshape(n, t),
        hit_uv=vis.hit_uv.reshape(n, t, 2), texture_shape=(rows, cols), periodic=vis.periodic,
        local_directions=ld,
    )


def surface_lookup(surface: Surface, vis: SurfaceVisibility, importance: Optional[np.ndarray] = None) -> LookupTable:
    """The :class:`LookupTable` of a surface's triangle-hit visibility (any :class:`Surface` kind).

    Mesh tiles' atlases and vertex tables come this way; a heightfield
    surface gives the same table as :func:`heightfield_lookup` up to float
    rounding of the hit UVs (``tests/precompute/test_surface.py``).

    Parameters
    ----------
    surface : Surface
    vis : SurfaceVisibility
        From :func:`~precompute.visibility.mesh.surface_visibility` of the same surface.
    importance : (N,T) float, optional
        Relative importance of each direction per sample; 1 if omitted.

    Returns
    -------
    LookupTable
        ``shape`` is the surface's shape; gutter texels are filled from
        their source samples in transport results (``fill``).
    """
    if vis.surface is not surface and vis.escaped.shape[1] != surface.n_samples:
        raise InputError("visibility and surface do not match")
    d = vis.directions
    cos, _ = traced_mask(surface, d)
    w = cosine_weights(solid_angles(vis), cos, importance, surface.valid)
    # A ray that meets the back of a triangle runs inside the geometry (a sample
    # inside an overlapping ply or yarn, or behind an open sheet): it sees no
    # radiance, which is kept for the side the normals point to. Such pairs keep
    # their weight (blocked and dark) but gather nothing.
    active = vis.hit & (w > 0) & ~back_face_hits(surface, vis)
    pairs = np.flatnonzero(active)
    fa = vis.face.reshape(-1)[pairs].astype(np.int64)
    ba = vis.barycentric.reshape(-1, 2)[pairs].astype(np.float64)
    taps, tw = surface.locate(fa, ba)
    near = surface.nearest(fa, ba)
    return table_from_taps(
        directions=d, normals=surface.normals, weights=w, cosines=cos, escaped=vis.escaped & (w > 0),
        active=active, taps=taps, tap_weights=tw, nearest=near, shape=tuple(surface.shape),
        fill=surface.source,
    )


def table_from_hits(*, directions, normals, weights, cosines, escaped, hit_uv, texture_shape,
                    periodic, local_directions=None) -> LookupTable:
    """A :class:`LookupTable` from per-pair hit UVs on a texture of ``texture_shape``.

    Parameters
    ----------
    directions : (N,3) float
    normals : (T,3) float
    weights, cosines : (N,T) float
    escaped : (N,T) bool
    hit_uv : (N,T,2) float
        UV of each hit on the texture (anything where escaped).
    texture_shape : (rows, cols)
        The texture the UVs address; T = rows·cols.
    periodic : bool
        Whether lookups wrap around the texture.
    local_directions : (N,T,3) float, optional

    Returns
    -------
    LookupTable
    """
    rows, cols = texture_shape
    weights = np.asarray(weights)
    escaped = np.asarray(escaped, dtype=bool)
    n, t = weights.shape
    active = (~escaped) & (weights > 0)
    pairs = np.flatnonzero(active)
    uv = np.asarray(hit_uv).reshape(n * t, 2)[pairs]
    idx, wts = bilinear_taps(uv, rows, cols, periodic)
    near = nearest_texel(uv, rows, cols, periodic)
    return table_from_taps(
        directions=directions, normals=normals, weights=weights, cosines=cosines, escaped=escaped,
        active=active, taps=idx, tap_weights=wts, nearest=near, shape=tuple(texture_shape),
        local_directions=local_directions,
    )


def table_from_taps(*, directions, normals, weights, cosines, escaped, active, taps, tap_weights, nearest,
                    shape, fill=None, local_directions=None) -> LookupTable:
    """A :class:`LookupTable` from generic per-pair lookups (any discretization).

    Parameters
    ----------
    directions : (N,3) float
    normals : (T,3) float
    weights, cosines : (N,T) float
        w_i(p) (0 for pairs that carry nothing) and signed ⟨n_p, d_i⟩.
    escaped : (N,T) bool
        Rays that left the geometry; those with weight > 0 see the sky.
    active : (N,T) bool
        Pairs that gather light through a hit (weight > 0, ray hit).
    taps : (M,k) int
        For the M active pairs in flat order (``np.flatnonzero(active)``),
        the samples the hit interpolates (primary lookups).
    tap_weights : (M,k) float
        Interpolation weights (summing to 1 per pair).
    nearest : (M,) int
        The sample nearest to each hit (secondary lookups).
    shape : tuple
        Sample shape, prod(shape) = T.
    fill : (T,) int, optional
        See :attr:`LookupTable.fill`.
    local_directions : (N,T,3) float, optional

    Returns
    -------
    LookupTable
    """
    weights = np.asarray(weights)
    escaped = np.asarray(escaped, dtype=bool)
    active = np.asarray(active, dtype=bool)
    n, t = weights.shape
    if int(np.prod(shape)) != t:
        raise InputError(f"shape {tuple(shape)} does not hold {t} samples")
    pairs = np.flatnonzero(active)
    m = len(pairs)
    idx = np.asarray(taps, dtype=np.int64)
    if idx.ndim != 2 or len(idx) != m:
        raise InputError(f"taps must be (M,k) for the {m} active pairs, got shape {idx.shape}")
    k = idx.shape[1]
    wts = np.asarray(tap_weights, dtype=np.float64).reshape(m, k)
    near = np.asarray(nearest, dtype=np.int64).reshape(m)
    d_idx = pairs // t
    pw = weights.reshape(-1)[pairs]
    # Y[i, q] is read where a ray along d_i lands on q (lookups keep the direction).
    flat_taps = d_idx[:, None] * t + idx
    flat_near = d_idx * t + near
    targets, inverse = np.unique(np.concatenate([flat_taps.ravel(), flat_near]), return_inverse=True)
    inverse = inverse.reshape(-1)
    tap_pos = inverse[: k * m].reshape(m, k)
    near_pos = inverse[k * m:]
    sky = np.flatnonzero(escaped & (weights > 0))
    return LookupTable(
        directions=np.asarray(directions, dtype=np.float64),
        normals=np.asarray(normals, dtype=np.float32),
        weights=weights.astype(np.float32),
        cosines=np.asarray(cosines, dtype=np.float32),
        escaped=np.ascontiguousarray(escaped),
        pairs=pairs.astype(np.int64),
        pair_texel=(pairs % t).astype(np.int64),
        pair_dir=d_idx.astype(np.int64),
        pair_weights=pw.astype(np.float32),
        targets=targets.astype(np.int64),
        target_texel=(targets % t).astype(np.int64),
        target_dir=(targets // t).astype(np.int64),
        taps=tap_pos.astype(np.int64),
        tap_weights=(wts * pw[:, None]).astype(np.float32),
        nearest=near_pos.astype(np.int64),
        sky=sky.astype(np.int64),
        local_directions=None if local_directions is None else np.asarray(local_directions, np.float32),
        shape=tuple(shape),
        fill=None if fill is None else np.asarray(fill, dtype=np.int64).reshape(t),
    )

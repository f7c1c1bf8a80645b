"""Indirect light in micro geometry with the Method of Dependent Tests (thesis 6.2.2–6.2.5).

All texels share the same sample directions d_i (the direction set of the
visibility textures), so each step of a light path is one SIMD-style
operation over the whole texture: a "bump mapping" evaluation of the micro
BRDF with fixed directions, and a dependent lookup through S_i of what the
texels see.

Radiance is tracked per texel q and per *outgoing* direction −d_i (back
toward whoever sees q along d_i), because a non-Lambertian micro BRDF makes
it direction dependent:

    Y_0[i, q]  = f(q, l → −d_i) ⟨n_q, l⟩⁺ V(q, l) E  +  environment seen by q, reflected toward −d_i
    Z^k_j(q)   = w_j(q) · Y_{k−1}[j, S_j[q]]                (0 where ray j escaped)
    Y_k[i, q]  = Σ_j f(q, d_j → −d_i) Z^k_j(q)
    L_k(p, v)  = Σ_j f(p, d_j → v) w_j(p) Y_{k−1}[j, S_j[p]]   (the eye's point, bilinear)

with w_j(p) = ω_j ⟨n_p, d_j⟩⁺ the cosine-weighted solid angle of direction j
at p, normalized per texel so that Σ_j w_j(p) = π (the exact cosine
integral): a Lambertian surface then conserves energy exactly in the
discrete system, whatever the direction count. As in the thesis (6.2.2),
primary lookups (from the point the viewer sees) interpolate bilinearly,
secondary ones take the nearest texel.

Only what is used is computed. A (direction, texel) pair is *active* when
its ray is above the texel's tangent plane and hits the geometry — only
those gather light (rays to the sky gather the environment instead). An
entry Y[i, q] is a *target* when some active pair's lookup reads it. Both
sets are usually a small part of N×T, so radiance is stored per target and
incident light per active pair, and the specular part of a bounce runs over
the (target, active pair) combinations of each texel instead of all N×N
direction pairs. This is still the exact quadrature over the direction set.

The same code serves any discretization that provides, per sample and
direction, which samples the hit interpolates (a :class:`LookupTable` of
k generic taps plus one nearest sample per active pair, built by
:func:`table_from_taps`): heightfield textures (bilinear, k = 4, through
:func:`table_from_hits`), atlas textures (bilinear on the atlas, k = 4) and
vertex tables (barycentric over the hit triangle, k = 3), the last two from
:func:`precompute.visibility.mesh.surface_lookup`. "Texel" below means any sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..core.errors import InputError
from ..core.microbrdf import MicroBRDF, lobe_from_cosines
from ..core.progress import Progress, report
from ..core.texels import bilinear_taps, nearest_texel

#: Specular lobe values of the (target, incident pair) combinations are
#: kept for later lights and bounces when they fit in this many bytes
#: (12 bytes per combination: two int32 positions and a float32 lobe).
LOBE_CACHE_BYTES = 512 * 2**20

#: Combinations evaluated per chunk when they are not cached.
COMBINATION_CHUNK = 1 << 21

#: View directions whose per-pair lobes are kept.
VIEW_CACHE_SIZE = 64


def _csr(keys: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Order of ``keys`` (stable) and offsets of each key value 0..size-1."""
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
        return len(self.directions)

    @property
    def n_texels(self) -> int:
        return self.normals.shape[0]

    def primary(self, y: np.ndarray) -> np.ndarray:
        """w_i(p) · Y[i, S_i[p]], interpolated over the taps, for the active pairs: y (K,C) → (M,C) float32."""
        g = y[self.taps]  # (M,k,C)
        return np.einsum("mkc,mk->mc", g, self.tap_weights).astype(np.float32, copy=False)

    def secondary(self, y: np.ndarray) -> np.ndarray:
        """w_i(p) · Y[i, S_i[p]] at the nearest texel: y (K,C) → (M,C) float32."""
        return (y[self.nearest] * self.pair_weights[:, None]).astype(np.float32, copy=False)

    def texel_sum(self, z: np.ndarray, texel: Optional[np.ndarray] = None) -> np.ndarray:
        """Σ over the pairs of each texel: z (M,C) → (T,C) float32 (``texel`` defaults to pair_texel)."""
        key = self.pair_texel if texel is None else texel
        out = np.empty((self.n_texels, z.shape[1]), np.float32)
        for c in range(z.shape[1]):
            out[:, c] = np.bincount(key, weights=z[:, c], minlength=self.n_texels)
        return out

    def dense_targets(self, y: np.ndarray) -> np.ndarray:
        """Target values (K,C) → (N,T,C) float32 with zeros where nothing is read."""
        out = np.zeros((self.n_directions * self.n_texels, y.shape[1]), np.float32)
        out[self.targets] = y
        return out.reshape(self.n_directions, self.n_texels, y.shape[1])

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
    w = solid_angles(vis)[:, None] * np.clip(cos, 0.0, None)
    if importance is not None:
        w = w * np.asarray(importance, dtype=np.float64).reshape(n, t)
    total = w.sum(axis=0)
    # Normalize to the exact cosine integral π (see module docstring).
    w = np.where(total > 0, w * (np.pi / np.where(total > 0, total, 1.0)), 0.0)
    return table_from_hits(
        directions=d, normals=normals, weights=w, cosines=cos, escaped=vis.escaped.reshape(n, t),
        hit_uv=vis.hit_uv.reshape(n, t, 2), texture_shape=(rows, cols), periodic=vis.periodic,
        local_directions=ld,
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


@dataclass(frozen=True)
class TransportResult:
    """Radiance toward the viewer, per texel, by path length.

    Attributes
    ----------
    direct : (*shape,3) float32
        Light reflected once (sun and, if given, environment); shape is
        the table's sample shape ((H, W) texture, (T,) vertex table).
    bounces : tuple of (*shape,3) float32
        ``bounces[k-1]``: light scattered k times inside the micro geometry
        before reaching the viewer.
    light, view : (3,) float64
    """

    direct: np.ndarray
    bounces: tuple
    light: np.ndarray
    view: np.ndarray

    @property
    def indirect(self) -> np.ndarray:
        """(H,W,3) sum of all bounces."""
        if not self.bounces:
            return np.zeros_like(self.direct)
        return np.sum(self.bounces, axis=0).astype(np.float32)

    @property
    def total(self) -> np.ndarray:
        """(H,W,3) direct + indirect."""
        return (self.direct + self.indirect).astype(np.float32)


class _Combinations:
    """Per texel, every (target entry, incident pair) combination, for the specular lobe.

    Parameters
    ----------
    target_texel : (K,) int
        Texel of each target entry.
    incident_texel : (M,) int
        Texel of each incident pair.
    n_texels : int
    """

    def __init__(self, target_texel: np.ndarray, incident_texel: np.ndarray, n_texels: int):
        self.t_order, self.t_off = _csr(target_texel, n_texels)
        self.i_order, self.i_off = _csr(incident_texel, n_texels)
        self.per_texel = np.diff(self.t_off) * np.diff(self.i_off)
        self.total = int(self.per_texel.sum())
        self.n_texels = n_texels

    def chunks(self, size: int):
        """Yield (target positions, incident positions) arrays of at most ~``size`` combinations."""
        cum = np.concatenate([[0], np.cumsum(self.per_texel)])
        start = 0
        while start < self.n_texels:
            stop = int(np.searchsorted(cum, cum[start] + size, side="right")) - 1
            stop = max(stop, start + 1)
            yield self._expand(start, min(stop, self.n_texels))
            start = stop

    def _expand(self, a: int, b: int):
        counts = self.per_texel[a:b]
        total = int(counts.sum())
        if total == 0:
            return np.empty(0, np.int64), np.empty(0, np.int64)
        texel = np.repeat(np.arange(a, b), counts)
        first = np.repeat(np.cumsum(counts) - counts, counts)
        r = np.arange(total) - first
        n_inc = (self.i_off[texel + 1] - self.i_off[texel])
        ti = self.t_order[self.t_off[texel] + r // n_inc]
        ii = self.i_order[self.i_off[texel] + r % n_inc]
        return ti, ii


class Transport:
    """Multi-bounce light transport over one :class:`LookupTable` and micro BRDF.

    Parameters
    ----------
    table : LookupTable
    brdf : MicroBRDF
        Per-texel micro BRDF (same texel count as the table).
    cache_bytes : int
        Memory allowed for caching lobe values between lights and bounces.
    """

    def __init__(self, table: LookupTable, brdf: MicroBRDF, *, cache_bytes: int = LOBE_CACHE_BYTES):
        if int(np.prod(brdf.shape)) != table.n_texels:
            raise InputError(
                f"micro BRDF has {int(np.prod(brdf.shape))} texels but the visibility has {table.n_texels}"
            )
        self.table = table
        self.brdf = brdf.flat()
        self.cache_bytes = int(cache_bytes)
        self._combos: dict = {}
        self._view_cache: dict = {}

    # ------------------------------------------------------------ directions
    def _dirs_at(self, dir_idx: np.ndarray, texel: np.ndarray) -> np.ndarray:
        """(P,3) float32 direction d_i as seen at texel p for index pairs (i, p)."""
        t = self.table
        if t.local_directions is not None:
            return t.local_directions[dir_idx, texel]
        return t.directions[dir_idx].astype(np.float32)

    # ------------------------------------------------------------ primitives
    def gather(self, y: np.ndarray, wo, *, specular: bool = True) -> np.ndarray:
        """One scattering pass: every texel gathers through S_i (bilinear) the
        radiance ``y`` its surroundings send toward it and reflects it toward ``wo``.

        Parameters
        ----------
        y : (K,3) float
            Radiance of the target entries (texel q toward −d_i).
        wo : (3,) float
            Outgoing direction.

        Returns
        -------
        (T,3) float32
        """
        return self.reflect_pairs(self.table.primary(y), wo, specular=specular)

    def reflect_pairs(self, z: np.ndarray, wo, *, specular: bool = True, sky: bool = False) -> np.ndarray:
        """Σ_j f(p, d_j → ω_o) z_j(p) for per-pair incident light z (M,3) → (T,3) float32.

        ``sky`` selects the escaped pairs (:attr:`LookupTable.sky`) instead
        of the active ones.
        """
        t = self.table
        b = self.brdf
        flat = t.sky if sky else t.pairs
        texel = flat % t.n_texels
        wo = np.asarray(wo, dtype=np.float32)
        ndo = t.normals @ wo  # (T,)
        if specular and b.has_specular:
            lobe = self._view_lobe(wo, ndo, sky)
            zz = np.concatenate([z, z * (lobe * b.specular[texel])[:, None]], axis=1)
            sums = t.texel_sum(zz, texel)
            out = (b.albedo / np.pi) * sums[:, :3] + sums[:, 3:]
        else:
            out = (b.albedo / np.pi) * t.texel_sum(z, texel)
        out[ndo <= 0] = 0.0
        return out.astype(np.float32, copy=False)

    def _view_lobe(self, wo: np.ndarray, ndo: np.ndarray, sky: bool) -> np.ndarray:
        """Lobe (no ks) for each pair's incident direction and one outgoing direction (cached)."""
        key = (tuple(np.round(wo.astype(np.float64), 9)), sky)
        lobe = self._view_cache.get(key)
        if lobe is None:
            t = self.table
            flat = t.sky if sky else t.pairs
            texel = flat % t.n_texels
            d = self._dirs_at(flat // t.n_texels, texel)
            cos_in = t.cosines.reshape(-1)[flat]
            lobe = lobe_from_cosines(cos_in, ndo[texel], d @ wo,
                                     self.brdf.exponent[texel], self.brdf.blinn[texel])
            if len(self._view_cache) >= VIEW_CACHE_SIZE:
                self._view_cache.pop(next(iter(self._view_cache)))
            self._view_cache[key] = lobe
        return lobe

    def scatter_pairs(self, z: np.ndarray, *, sky: bool = False) -> np.ndarray:
        """Y[i, q] = Σ_j f(q, d_j → −d_i) z_j(q) at the target entries.

        Parameters
        ----------
        z : (M,3) float
            Incident light times w_j(q) of the active pairs (or of the sky
            pairs when ``sky``).

        Returns
        -------
        (K,3) float32
        """
        t = self.table
        b = self.brdf
        flat = t.sky if sky else t.pairs
        texel = flat % t.n_texels
        # The Lambert part leaves q the same way toward every −d_i: whoever
        # reads Y[i, q] sees q along d_i, so −d_i is above q's actual
        # surface (no test against the shading normal, which would only
        # lose energy on a triangulated surface).
        y = ((b.albedo / np.pi) * t.texel_sum(z, texel))[t.target_texel]
        if not b.has_specular:
            return y.astype(np.float32, copy=False)
        combos, cache = self._combinations(sky)
        spec = np.zeros((len(t.targets), 3), np.float64)
        for ti, ii, lobe in self._combination_lobes(combos, cache, flat, texel):
            w = lobe * b.specular[t.target_texel[ti]]
            for c in range(3):
                spec[:, c] += np.bincount(ti, weights=w * z[ii, c], minlength=len(t.targets))
        return (y + spec).astype(np.float32)

    def _combinations(self, sky: bool):
        key = "sky" if sky else "active"
        if key not in self._combos:
            t = self.table
            flat = t.sky if sky else t.pairs
            combos = _Combinations(t.target_texel, flat % t.n_texels, t.n_texels)
            cache = [] if combos.total * 12 <= self.cache_bytes else None
            self._combos[key] = (combos, cache)
        return self._combos[key]

    def _combination_lobes(self, combos: _Combinations, cache, flat, texel):
        """Yield (target positions, incident positions, lobe values) chunk by chunk."""
        if cache:
            yield from cache
            return
        t = self.table
        b = self.brdf
        for ti, ii in combos.chunks(COMBINATION_CHUNK):
            if len(ti) == 0:
                continue
            q = t.target_texel[ti]
            d_in = self._dirs_at(flat[ii] // t.n_texels, q)  # incident d_j at q
            d_out = -self._dirs_at(t.target_dir[ti], q)  # outgoing −d_i
            n = t.normals[q]
            lobe = lobe_from_cosines(np.einsum("pc,pc->p", n, d_in), np.einsum("pc,pc->p", n, d_out),
                                     np.einsum("pc,pc->p", d_in, d_out), b.exponent[q], b.blinn[q])
            item = (ti.astype(np.int32), ii.astype(np.int32), lobe)
            if cache is not None:
                cache.append(item)
            yield item

    def sun(self, light, irradiance=(1.0, 1.0, 1.0), light_visibility=None) -> np.ndarray:
        """Y_0 from a distant light: f(q, l → −d_i) ⟨n_q, l⟩⁺ V(q, l) E at the targets → (K,3) float32."""
        t = self.table
        l = _unit(light, "light")
        e = np.broadcast_to(np.asarray(irradiance, dtype=np.float32), (3,))
        vis_l = np.ones(t.n_texels, np.float32) if light_visibility is None else \
            np.asarray(light_visibility, dtype=np.float32).reshape(t.n_texels)
        e_q = (np.clip(t.normals @ l.astype(np.float32), 0.0, None) * vis_l)[:, None] * e[None]
        return self.reflect_light(l) * e_q[t.target_texel]

    def reflect_light(self, l: np.ndarray, *, check_outgoing: bool = False) -> np.ndarray:
        """f(q, l → −d_i) at the target entries → (K,3) float32 (no outgoing test, see scatter_pairs)."""
        t = self.table
        b = self.brdf
        q = t.target_texel
        n = t.normals[q]
        wo = -self._dirs_at(t.target_dir, q)
        lf = l.astype(np.float32)
        ndl = n @ lf
        ndo = np.einsum("pc,pc->p", n, wo)
        above = (ndl > 0) & ((ndo > 0) | (not check_outgoing))
        out = np.where(above[:, None], (b.albedo / np.pi)[q], 0.0).astype(np.float32)
        if b.has_specular:
            lobe = lobe_from_cosines(ndl, ndo, wo @ lf, b.exponent[q], b.blinn[q])
            out += (b.specular[q] * lobe)[:, None]
        return out

    def _reflect_light_toward(self, l: np.ndarray, wo: np.ndarray) -> np.ndarray:
        """f(p, l → ω_o) for every texel and one outgoing direction → (T,3) float32."""
        t = self.table
        b = self.brdf
        lf = l.astype(np.float32)
        wo = np.asarray(wo, dtype=np.float32)
        ndl = t.normals @ lf
        ndo = t.normals @ wo
        out = np.where(((ndl > 0) & (ndo > 0))[:, None], b.albedo / np.pi, 0.0).astype(np.float32)
        if b.has_specular:
            lobe = lobe_from_cosines(ndl, ndo, np.float32(wo @ lf), b.exponent, b.blinn)
            out += (b.specular * lobe)[:, None]
        return out

    # ----------------------------------------------------------------- paths
    def run(
        self,
        light,
        view,
        *,
        bounces: int = 1,
        irradiance=(1.0, 1.0, 1.0),
        light_visibility: Optional[np.ndarray] = None,
        environment=None,
        views: Optional[Sequence] = None,
        progress: Progress = None,
    ):
        """Radiance toward ``view`` (or each of ``views``) for a distant light.

        Parameters
        ----------
        light : (3,) float
            Direction toward the light (normalized here).
        view : (3,) float
            Direction toward the viewer.
        bounces : int
            Scattering events inside the micro geometry before the viewer (0 = direct only).
        irradiance : (3,) float
            RGB irradiance of the light on a surface facing it.
        light_visibility : (H,W) or (T,) float, optional
            V(q, l) in [0, 1] (shadows); all lit if omitted.
        environment : float or (3,) or (N,3) float, optional
            Radiance arriving along escaped rays (constant, or per direction).
        views : sequence of (3,) float, optional
            Several view directions at once (the light transport is shared);
            ``view`` is then ignored and a list of results is returned.
        progress : callable, optional

        Returns
        -------
        TransportResult, or list of them when ``views`` is given.
        """
        t = self.table
        if bounces < 0:
            raise InputError("bounces must be >= 0")
        l = _unit(light, "light")
        e = np.broadcast_to(np.asarray(irradiance, dtype=np.float32), (3,))
        vis_l = np.ones(t.n_texels, np.float32) if light_visibility is None else \
            np.asarray(light_visibility, dtype=np.float32).reshape(t.n_texels)
        cos_l = np.clip(t.normals @ l.astype(np.float32), 0.0, None)
        e_q = (cos_l * vis_l)[:, None] * e[None]  # (T,3) irradiance at each texel
        # Y_0[i, q]: sun light reflected at q toward −d_i.
        y = self.reflect_light(l) * e_q[t.target_texel]
        z_env = None
        if environment is not None:
            env = np.asarray(environment, dtype=np.float32)
            if env.ndim <= 1:
                env = np.broadcast_to(np.broadcast_to(env, (3,)), (t.n_directions, 3))
            z_env = t.weights.reshape(-1)[t.sky][:, None] * env[t.sky // t.n_texels]
            y = y + self.scatter_pairs(z_env, sky=True)
        report(progress, 0.05, "direct light")
        # Y_k for k = 1 .. bounces-1 (internal bounces: nearest lookups).
        ys = [y]
        for k in range(1, bounces):
            ys.append(self.scatter_pairs(t.secondary(ys[-1])))
            report(progress, 0.05 + 0.8 * k / max(1, bounces), f"bounce {k + 1}/{bounces}")
        # Primary lookups (bilinear) for the final gathers toward the viewer.
        zb = [t.primary(yk) for yk in ys[:bounces]]
        view_list = [view] if views is None else list(views)
        results = []
        for v in view_list:
            vv = _unit(v, "view")
            direct = self._reflect_light_toward(l, vv) * e_q
            if z_env is not None:
                direct = direct + self.reflect_pairs(z_env, vv, sky=True)
            bl = tuple(t.filled(self.reflect_pairs(z, vv)).reshape(t.shape + (3,)) for z in zb)
            results.append(TransportResult(
                direct=t.filled(direct).reshape(t.shape + (3,)).astype(np.float32),
                bounces=bl, light=l, view=vv,
            ))
        report(progress, 1.0, "transport done")
        return results[0] if views is None else results


def _unit(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
        raise InputError(f"{what} direction must be three finite numbers, not all zero")
    return a / np.linalg.norm(a)

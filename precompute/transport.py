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

The same code serves any discretization that provides, per texel and
direction, the hit texel (a :class:`LookupTable`): heightfield textures now,
atlas textures and vertex tables later.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from .errors import InputError
from .microbrdf import MicroBRDF, lobe_from_cosines
from .progress import Progress, report
from .texels import bilinear_taps, nearest_texel

#: Direction pairs per chunk in the N×N specular scattering step (small
#: enough that its element-wise passes stay in cache).
SCATTER_CHUNK_ELEMENTS = 1 << 20

#: The specular lobe of every texel for every pair of sample directions does
#: not depend on the light, so it is kept (as float16) for later lights and
#: bounces when it fits in this many bytes.
LOBE_CACHE_BYTES = 640 * 2**20

#: View directions whose per-texel lobes are kept (one (N,T) array each).
VIEW_CACHE_SIZE = 64


@dataclass
class LookupTable:
    """Per texel and direction: what the texel sees (from visibility data).

    Only the *active* (direction, texel) pairs — a ray above the texel's
    tangent plane that hits the geometry — take part in lookups; they are
    kept as flat lists, which is usually a small part of N×T (rays toward
    the sky escape, rays below the tangent plane have no weight).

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
        Flat indices i·T + p of the active pairs.
    pair_texel : (M,) int64
        Their texel p.
    taps : (M,4) int64
        Flat indices i·T + q of the four texels q around each hit (bilinear).
    tap_weights : (M,4) float32
        w_i(p) times the bilinear weights.
    nearest : (M,) int64
        Flat index i·T + q of the texel nearest to each hit.
    pair_weights : (M,) float32
        w_i(p) of each active pair.
    local_directions : (N,T,3) float32 or None
        Per-texel directions when the base is curved (thesis 6.4); None for
        the flat case where every texel uses ``directions``.
    shape : tuple
        Texture shape the T texels come from, e.g. (H, W).
    """

    directions: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    cosines: np.ndarray
    escaped: np.ndarray
    pairs: np.ndarray
    pair_texel: np.ndarray
    taps: np.ndarray
    tap_weights: np.ndarray
    nearest: np.ndarray
    pair_weights: np.ndarray
    local_directions: Optional[np.ndarray] = None
    shape: tuple = field(default=())

    @property
    def n_directions(self) -> int:
        return len(self.directions)

    @property
    def n_texels(self) -> int:
        return self.normals.shape[0]

    def primary(self, y: np.ndarray) -> np.ndarray:
        """w_i(p) · y[i, S_i[p]] with bilinear interpolation, for the active pairs.

        Parameters
        ----------
        y : (N,T,C) float
            Radiance leaving each texel toward −d_i.

        Returns
        -------
        (M,C) float32
        """
        flat = y.reshape(-1, y.shape[-1])
        g = flat[self.taps]  # (M,4,C)
        return np.einsum("mkc,mk->mc", g, self.tap_weights).astype(np.float32, copy=False)

    def secondary(self, y: np.ndarray) -> np.ndarray:
        """w_i(p) · y[i, S_i[p]] at the nearest texel, for the active pairs → (M,C) float32."""
        flat = y.reshape(-1, y.shape[-1])
        return (flat[self.nearest] * self.pair_weights[:, None]).astype(np.float32, copy=False)

    def texel_sum(self, z: np.ndarray) -> np.ndarray:
        """Σ over the directions of per-pair values z (M,C) → (T,C) float32."""
        out = np.empty((self.n_texels, z.shape[1]), np.float32)
        for c in range(z.shape[1]):
            out[:, c] = np.bincount(self.pair_texel, weights=z[:, c], minlength=self.n_texels)
        return out

    def dense(self, z: np.ndarray) -> np.ndarray:
        """Per-pair values (M,C) → (N,T,C) float32, zero for inactive pairs."""
        out = np.zeros((self.n_directions * self.n_texels, z.shape[1]), np.float32)
        out[self.pairs] = z
        return out.reshape(self.n_directions, self.n_texels, z.shape[1])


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
        :func:`precompute.curvature.importance_weights`); 1 if omitted.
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
    escaped = vis.escaped.reshape(n, t)
    return table_from_hits(
        directions=d, normals=normals, weights=w, cosines=cos, escaped=escaped,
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
        UV of each hit on the texture (NaN or anything where escaped).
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
    n, t = weights.shape
    active = (~escaped) & (weights > 0)
    pairs = np.flatnonzero(active)
    d_idx = pairs // t
    uv = hit_uv.reshape(n * t, 2)[pairs]
    idx, wts = bilinear_taps(uv, rows, cols, periodic)
    near = nearest_texel(uv, rows, cols, periodic)
    base = (d_idx * t)[:, None]
    pw = weights.reshape(-1)[pairs]
    return LookupTable(
        directions=np.asarray(directions, dtype=np.float64),
        normals=np.asarray(normals, dtype=np.float32),
        weights=np.asarray(weights, dtype=np.float32),
        cosines=np.asarray(cosines, dtype=np.float32),
        escaped=np.ascontiguousarray(escaped),
        pairs=pairs.astype(np.int64),
        pair_texel=(pairs % t).astype(np.int64),
        taps=(base + idx).astype(np.int64),
        tap_weights=(wts * pw[:, None]).astype(np.float32),
        nearest=(d_idx * t + near).astype(np.int64),
        pair_weights=pw.astype(np.float32),
        local_directions=None if local_directions is None else np.asarray(local_directions, np.float32),
        shape=tuple(texture_shape),
    )


@dataclass(frozen=True)
class TransportResult:
    """Radiance toward the viewer, per texel, by path length.

    Attributes
    ----------
    direct : (H,W,3) float32
        Light reflected once (sun and, if given, environment).
    bounces : tuple of (H,W,3) float32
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


class Transport:
    """Multi-bounce light transport over one :class:`LookupTable` and micro BRDF.

    Parameters
    ----------
    table : LookupTable
    brdf : MicroBRDF
        Per-texel micro BRDF (same texel count as the table).
    """

    def __init__(self, table: LookupTable, brdf: MicroBRDF, *, cache_bytes: int = LOBE_CACHE_BYTES):
        if int(np.prod(brdf.shape)) != table.n_texels:
            raise InputError(
                f"micro BRDF has {int(np.prod(brdf.shape))} texels but the visibility has {table.n_texels}"
            )
        self.table = table
        self.brdf = brdf.flat()
        d = table.directions
        self._gram = (d @ d.T).astype(np.float32)  # G[i,j] = d_i·d_j
        self._spec_texels = np.nonzero(self.brdf.specular > 0)[0]
        n = table.n_directions
        self._lobe_cache = None
        self._cache_ok = len(self._spec_texels) * n * n * 2 <= cache_bytes
        self._view_cache: dict = {}

    # ------------------------------------------------------------ primitives
    def _per_texel_dirs(self) -> np.ndarray:
        """(N,T,3) directions d_j as seen at each texel."""
        t = self.table
        if t.local_directions is not None:
            return t.local_directions
        return np.broadcast_to(t.directions[:, None, :].astype(np.float32), (t.n_directions, t.n_texels, 3))

    def reflect_toward(self, z: np.ndarray, wo: np.ndarray, *, specular: bool = True) -> np.ndarray:
        """Σ_j f(p, d_j → ω_o) z_j(p): light arriving along all d_j reflected toward one direction.

        Parameters
        ----------
        z : (N,T,3) float
            Incident radiance times w_j(p) per direction and texel.
        wo : (3,) float
            Outgoing direction (the same for all texels).
        specular : bool

        Returns
        -------
        (T,3) float32
        """
        t = self.table
        b = self.brdf
        n = t.normals
        wo = np.asarray(wo, dtype=np.float32)
        ndo = n @ wo  # (T,)
        above = ndo > 0
        out = (b.albedo / np.pi) * z.sum(axis=0)
        if specular and b.has_specular:
            lobe = self._view_lobe(wo, ndo)
            out = out + b.specular[:, None] * np.einsum("nt,ntc->tc", lobe, z)
        out[~above] = 0.0
        return out.astype(np.float32)

    def gather(self, y: np.ndarray, wo, *, specular: bool = True) -> np.ndarray:
        """One scattering pass: every texel gathers through S_i (bilinear) the
        radiance ``y`` its surroundings send toward it and reflects it toward ``wo``.

        Parameters
        ----------
        y : (N,T,3) float
            Radiance leaving each texel q toward −d_i.
        wo : (3,) float
            Outgoing direction.

        Returns
        -------
        (T,3) float32
        """
        return self.reflect_pairs(self.table.primary(y), wo, specular=specular)

    def reflect_pairs(self, z: np.ndarray, wo, *, specular: bool = True) -> np.ndarray:
        """Like :meth:`reflect_toward` for per-pair incident light z (M,3) → (T,3) float32."""
        t = self.table
        b = self.brdf
        wo = np.asarray(wo, dtype=np.float32)
        ndo = t.normals @ wo  # (T,)
        if specular and b.has_specular:
            lobe = self._view_lobe(wo, ndo).reshape(-1)[t.pairs]
            zz = np.concatenate([z, z * (lobe * b.specular[t.pair_texel])[:, None]], axis=1)
            sums = t.texel_sum(zz)
            out = (b.albedo / np.pi) * sums[:, :3] + sums[:, 3:]
        else:
            out = (b.albedo / np.pi) * t.texel_sum(z)
        out[ndo <= 0] = 0.0
        return out.astype(np.float32, copy=False)

    def _view_lobe(self, wo: np.ndarray, ndo: np.ndarray) -> np.ndarray:
        """(N,T) lobe values for incident d_j and one outgoing direction (cached per view)."""
        key = tuple(np.round(wo.astype(np.float64), 9))
        lobe = self._view_cache.get(key)
        if lobe is None:
            t = self.table
            djwo = self._per_texel_dirs() @ wo  # (N,T)
            lobe = self._lobe_values(t.cosines, ndo[None, :], djwo)
            if len(self._view_cache) >= VIEW_CACHE_SIZE:
                self._view_cache.pop(next(iter(self._view_cache)))
            self._view_cache[key] = lobe
        return lobe

    def _lobe_values(self, cos_in, cos_out, in_dot_out):
        """Lobe values (no ks) for arrays whose last axis runs over the texels."""
        b = self.brdf
        return lobe_from_cosines(cos_in, cos_out, in_dot_out, b.exponent, b.blinn)

    def scatter(self, z: np.ndarray) -> np.ndarray:
        """Y[i, q] = Σ_j f(q, d_j → −d_i) z_j(q): reflect toward every −d_i.

        Parameters
        ----------
        z : (N,T,3) float
            Incident radiance times w_j(q).

        Returns
        -------
        (N,T,3) float32
        """
        t = self.table
        b = self.brdf
        # The Lambert part leaves q the same way toward every −d_i: whoever
        # looks up Y[i, q] sees q along d_i, so −d_i is above q's actual
        # surface (no test against the shading normal, which would only
        # lose energy on a triangulated surface).
        diffuse = (b.albedo / np.pi) * z.sum(axis=0)  # (T,3)
        y = np.broadcast_to(diffuse[None], (t.n_directions, t.n_texels, 3)).astype(np.float32)
        if not b.has_specular:
            return y
        n = t.n_directions
        spec_texels = self._spec_texels
        step = max(1, SCATTER_CHUNK_ELEMENTS // (n * n))
        if self._cache_ok and self._lobe_cache is None:
            self._lobe_cache = np.empty((len(spec_texels), n, n), dtype=np.float16)
            self._cached_upto = 0
        for s in range(0, len(spec_texels), step):
            q = spec_texels[s:s + step]
            lobe = self._scatter_lobe(s, q)  # lobe[c, i, j]: incident d_j, outgoing −d_i
            ys = np.matmul(lobe, z[:, q, :].transpose(1, 0, 2))  # (c,N,3)
            y[:, q, :] += (b.specular[q][:, None, None] * ys).transpose(1, 0, 2)
        return y

    def scatter_pairs(self, z: np.ndarray) -> np.ndarray:
        """:meth:`scatter` for per-pair incident light z (M,3) → (N,T,3) float32."""
        t = self.table
        b = self.brdf
        if not b.has_specular:
            diffuse = (b.albedo / np.pi) * t.texel_sum(z)
            return np.broadcast_to(diffuse[None], (t.n_directions, t.n_texels, 3))
        return self.scatter(t.dense(z))

    def _scatter_lobe(self, start: int, q: np.ndarray) -> np.ndarray:
        """(c,N,N) float32 lobe of texels ``q`` (positions start… in the specular list) for all pairs."""
        cache = self._lobe_cache
        if cache is not None and start + len(q) <= self._cached_upto:
            return cache[start:start + len(q)].astype(np.float32)
        t = self.table
        b = self.brdf
        ci = t.cosines[:, q].T  # (c,N) n·d_j  (incident)
        co = -ci  # n·(−d_i)  (outgoing), same texel
        if t.local_directions is None:
            g = -self._gram[None]  # d_j·(−d_i), the same at every texel
        else:
            dq = t.local_directions[:, q, :].transpose(1, 0, 2)  # (c,N,3)
            g = -np.einsum("cix,cjx->cij", dq, dq)
        lobe = lobe_from_cosines(
            ci[:, None, :], co[:, :, None], g,
            b.exponent[q][:, None, None], b.blinn[q][:, None, None],
        )
        if cache is not None and start == self._cached_upto:
            cache[start:start + len(q)] = lobe
            self._cached_upto = start + len(q)
        return lobe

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
        environment : (3,) or (N,3) float, optional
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
        b = self.brdf
        if bounces < 0:
            raise InputError("bounces must be >= 0")
        l = _unit(light, "light")
        e = np.broadcast_to(np.asarray(irradiance, dtype=np.float32), (3,))
        vis_l = np.ones(t.n_texels, np.float32) if light_visibility is None else \
            np.asarray(light_visibility, dtype=np.float32).reshape(t.n_texels)
        n = t.normals
        cos_l = np.clip(n @ l.astype(np.float32), 0.0, None)
        e_q = (cos_l * vis_l)[:, None] * e[None]  # (T,3) irradiance at each texel
        dirs = self._per_texel_dirs()
        # Y_0[i, q]: sun light reflected at q toward −d_i.
        y = self._reflect_light(l, -dirs, check_outgoing=False) * e_q[None]
        z_env = None
        if environment is not None:
            env = np.asarray(environment, dtype=np.float32)
            if env.ndim <= 1:
                env = np.broadcast_to(np.broadcast_to(env, (3,)), (t.n_directions, 3))
            z_env = np.where(t.escaped[..., None], t.weights[..., None] * env[:, None, :], 0.0).astype(np.float32)
            y = y + self.scatter(z_env)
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
            direct = self._reflect_light(l, vv[None, None, :])[0] * e_q
            if z_env is not None:
                direct = direct + self.reflect_toward(z_env, vv)
            bl = tuple(self.reflect_pairs(z, vv).reshape(t.shape + (3,)) for z in zb)
            results.append(TransportResult(
                direct=direct.reshape(t.shape + (3,)).astype(np.float32),
                bounces=bl, light=l, view=vv,
            ))
        report(progress, 1.0, "transport done")
        return results[0] if views is None else results

    def _reflect_light(self, l: np.ndarray, wo: np.ndarray, check_outgoing: bool = True) -> np.ndarray:
        """f(q, l → ω_o) for outgoing directions wo (K,T,3) or (1,1,3) → (K,T,3) float32."""
        t = self.table
        b = self.brdf
        n = t.normals.astype(np.float32)
        wo = np.asarray(wo, dtype=np.float32)
        k = wo.shape[0]
        wo = np.broadcast_to(wo, (k, t.n_texels, 3))
        ndl = n @ l.astype(np.float32)  # (T,)
        ndo = np.einsum("ktc,tc->kt", wo, n)
        # As in scatter(): no outgoing test for light sent to other surface points.
        above = (ndl[None] > 0) & ((ndo > 0) | (not check_outgoing))
        out = np.where(above[..., None], (b.albedo / np.pi)[None], 0.0).astype(np.float32)
        if b.has_specular:
            ldo = wo @ l.astype(np.float32)  # (K,T)
            lobe = self._lobe_values(np.broadcast_to(ndl[None], ndo.shape), ndo, ldo)
            out = out + (b.specular[None] * lobe)[..., None]
        return out


def _unit(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
        raise InputError(f"{what} direction must be three finite numbers, not all zero")
    return a / np.linalg.norm(a)

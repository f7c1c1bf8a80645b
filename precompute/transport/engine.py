"""Indirect light in micro geometry with the Method of Dependent Tests (thesis 6.2.2–6.2.5).

All samples share the same sample directions d_i (the direction set of the
visibility), so each step of a light path is one SIMD-style operation over
the whole surface: a "bump mapping" evaluation of the micro BRDF with fixed
directions, and a dependent lookup through S_i of what the samples see
(a :class:`~precompute.transport.lookup.LookupTable`).

Radiance is tracked per sample q and per *outgoing* direction −d_i (back
toward whoever sees q along d_i), because a non-Lambertian micro BRDF makes
it direction dependent:

    Y_0[i, q]  = f(q, l → −d_i) ⟨n_q, l⟩⁺ V(q, l) E  +  environment seen by q, reflected toward −d_i
    Z^k_j(q)   = w_j(q) · Y_{k−1}[j, S_j[q]]                (0 where ray j escaped)
    Y_k[i, q]  = Σ_j f(q, d_j → −d_i) Z^k_j(q)
    L_k(p, v)  = Σ_j f(p, d_j → v) w_j(p) Y_{k−1}[j, S_j[p]]   (the eye's point, interpolated)

with w_j(p) = ω_j ⟨n_p, d_j⟩⁺ the cosine-weighted solid angle of direction j
at p, normalized per sample so that Σ_j w_j(p) = π (the exact cosine
integral): a Lambertian surface then conserves energy exactly in the
discrete system, whatever the direction count. As in the thesis (6.2.2),
primary lookups (from the point the viewer sees) interpolate, secondary
ones take the nearest sample.

Only what is used is computed: radiance is stored per *target* entry (one
some lookup reads) and incident light per active pair, and the specular
sums run over small dense blocks per sample
(:class:`~precompute.transport.blocks.SampleBlocks`). This is still the
exact quadrature over the direction set.

One engine, two entry points sharing one bounce step
(:meth:`Transport.next_bounce`): :meth:`Transport.run` (one light, every
bounce separately, environment light; heightfield bakes and BRDFs) and
:meth:`Transport.run_many` (a batch of lights at once, bounces summed; the
mesh gonioreflectometer and BTF). Given the samples' areas, the engine
keeps the discrete gathers energy-consistent (:meth:`Transport.conserve_factor`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from ..core.errors import InputError
from ..core.microbrdf import MicroBRDF, lobe_from_cosines
from ..core.progress import Progress, report
from .blocks import LOBE_CACHE_BYTES, SampleBlocks
from .lookup import LookupTable


@dataclass(frozen=True)
class TransportResult:
    """Radiance toward the viewer, per sample, by path length.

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
        """(*shape,3) float32 sum of all bounces."""
        if not self.bounces:
            return np.zeros_like(self.direct)
        return np.sum(self.bounces, axis=0).astype(np.float32)

    @property
    def total(self) -> np.ndarray:
        """(*shape,3) float32 direct + indirect."""
        return (self.direct + self.indirect).astype(np.float32)


@dataclass(frozen=True)
class BatchResult:
    """Indirect light of a batch of lights (:meth:`Transport.run_many`).

    Attributes
    ----------
    indirect : (V,B,T,3) float32
        Light scattered 1..bounces times toward each of V views, per light
        of the batch and sample (T samples, flat; gutters filled).
    sample_radiance : (T,B,3) float32
        Per sample the mean over its radiance entries of all bounces (each
        scaled by its conservation factor): what a final gather at a point
        next to the samples reads (0 for samples nothing reads).
    """

    indirect: np.ndarray
    sample_radiance: np.ndarray


class Transport:
    """Multi-bounce light transport over one :class:`LookupTable` and micro BRDF.

    Parameters
    ----------
    table : LookupTable
    brdf : MicroBRDF
        Per-sample micro BRDF (same sample count as the table).
    areas : (T,) float, optional
        Surface area of each sample. Given, every gather is scaled down
        (never up) so the samples receive no more flux than was sent into
        the geometry (:meth:`conserve_factor`); heightfield texels, equal
        and exact, need none.
    cache_bytes : int
        Memory allowed for caching lobe values between lights and bounces.
    """

    def __init__(self, table: LookupTable, brdf: MicroBRDF, *, areas=None, cache_bytes: int = LOBE_CACHE_BYTES):
        if int(np.prod(brdf.shape)) != table.n_texels:
            raise InputError(
                f"micro BRDF has {int(np.prod(brdf.shape))} texels but the visibility has {table.n_texels}"
            )
        self.table = table
        self.brdf = brdf.flat()
        self.cache_bytes = int(cache_bytes)
        self.areas = None if areas is None else np.asarray(areas, dtype=np.float64).reshape(table.n_texels)
        self._blocks: dict = {}
        self._cache: dict = {}

    # ------------------------------------------------------------ building blocks
    def blocks(self, sky: bool = False) -> SampleBlocks:
        """The per-sample blocks of the active pairs (or, with ``sky``, of the pairs that see the sky)."""
        key = "sky" if sky else "active"
        if key not in self._blocks:
            t = self.table
            self._blocks[key] = SampleBlocks(t, self.brdf, t.sky if sky else t.pairs, cache_bytes=self.cache_bytes)
        return self._blocks[key]

    def _lambert(self, sums: np.ndarray) -> np.ndarray:
        """(albedo/π) times per-sample sums (T,C), C = 3 per light → (T,C) float32."""
        n = len(sums)
        alb = (self.brdf.albedo / np.pi).astype(np.float32)[:, None, :]
        return (sums.reshape(n, -1, 3) * alb).reshape(n, -1)

    def _targets(self) -> dict:
        """What the light reflected at the targets needs and does not depend on the light (kept)."""
        c = self._cache.get("targets")
        if c is None:
            t, b = self.table, self.brdf
            q = t.target_texel
            n = t.normals[q]
            wo = -self._dirs_at(t.target_dir, q)
            c = self._cache["targets"] = {
                "q": q, "n": n, "wo": wo, "ndo": np.einsum("pc,pc->p", n, wo),
                "alb": (b.albedo / np.pi).astype(np.float32)[q],
                "spec": (b.specular[q], b.exponent[q], b.blinn[q]) if b.has_specular else None,
            }
        return c

    def _dirs_at(self, dir_idx: np.ndarray, texel: np.ndarray) -> np.ndarray:
        """(P,3) float32 direction d_i as seen at sample p for index pairs (i, p)."""
        t = self.table
        if t.local_directions is not None:
            return t.local_directions[dir_idx, texel]
        return t.directions[dir_idx].astype(np.float32)

    def _irradiance(self, l: np.ndarray, irradiance, light_visibility, scale: float = 1.0) -> np.ndarray:
        """(T,3) float32 irradiance E ⟨n_q, l⟩⁺ V(q, l) of every sample."""
        t = self.table
        e = np.broadcast_to(np.asarray(irradiance, dtype=np.float32), (3,))
        vis_l = np.ones(t.n_texels, np.float32) if light_visibility is None else \
            np.asarray(light_visibility, dtype=np.float32).reshape(t.n_texels)
        cos_l = np.clip(t.normals @ l.astype(np.float32), 0.0, None)
        return (cos_l * vis_l * np.float32(scale))[:, None] * e[None]

    # ------------------------------------------------------------ primitives
    def reflect_light(self, l: np.ndarray, *, check_outgoing: bool = False) -> np.ndarray:
        """f(q, l → −d_i) at the target entries → (K,3) float32.

        No outgoing test by default: whoever reads Y[i, q] sees q along d_i,
        so −d_i is above q's actual surface (a test against the shading
        normal would only lose energy on a triangulated surface).
        """
        c = self._targets()
        lf = np.asarray(l, dtype=np.float32)
        ndl = c["n"] @ lf
        above = (ndl > 0) & ((c["ndo"] > 0) | (not check_outgoing))
        out = np.where(above[:, None], c["alb"], 0.0).astype(np.float32)
        if c["spec"] is not None:
            ks, ex, bl = c["spec"]
            out += (ks * lobe_from_cosines(ndl, c["ndo"], c["wo"] @ lf, ex, bl))[:, None]
        return out

    def sun(self, light, irradiance=(1.0, 1.0, 1.0), light_visibility=None) -> np.ndarray:
        """Y_0 from a distant light: f(q, l → −d_i) ⟨n_q, l⟩⁺ V(q, l) E at the targets → (K,3) float32."""
        l = _unit(light, "light")
        return self.reflect_light(l) * self._irradiance(l, irradiance, light_visibility)[self.table.target_texel]

    def scatter_pairs(self, z: np.ndarray, *, sky: bool = False) -> np.ndarray:
        """Y[i, q] = Σ_j f(q, d_j → −d_i) z_j(q) at the target entries.

        Parameters
        ----------
        z : (M,C) float32
            Incident light times w_j(q) of the active pairs (or of the sky
            pairs when ``sky``); C = 3 per light.

        Returns
        -------
        (K,C) float32
        """
        blocks = self.blocks(sky)
        # The Lambert part leaves q the same way toward every −d_i (no outgoing test, see reflect_light).
        y = self._lambert(blocks.pair_sum(z))[self.table.target_texel]
        if self.brdf.has_specular:
            y += blocks.scatter(z)
        return y

    def gather_views(self, z: np.ndarray, views, *, sky: bool = False, specular: bool = True,
                     lambert_behind: bool = False) -> np.ndarray:
        """Σ_j f(p, d_j → v) z_j(p) toward each view for per-pair incident light z.

        Parameters
        ----------
        z : (M,C) float32
            Incident light of the active pairs (or the sky pairs).
        views : (V,3) float
        specular : bool
            Include the specular lobe.
        lambert_behind : bool
            Keep the Lambert part toward views a sample's normal faces away
            from (when the result is interpolated at hits the viewer sees);
            otherwise such samples send nothing.

        Returns
        -------
        (T,V,C) float32
        """
        blocks = self.blocks(sky)
        vv = np.asarray(views, dtype=np.float32).reshape(-1, 3)
        facing = (self.table.normals @ vv.T > 0)[:, :, None]  # (T,V,1)
        lam = self._lambert(blocks.pair_sum(z))[:, None, :]
        if specular and self.brdf.has_specular:
            spec = blocks.gather(z, vv)
            if lambert_behind:
                return lam + np.where(facing, spec, 0.0).astype(np.float32)
            return np.where(facing, lam + spec, 0.0).astype(np.float32)
        if lambert_behind:
            return np.broadcast_to(lam, (len(lam), len(vv), lam.shape[2])).copy()
        return np.where(facing, lam, 0.0).astype(np.float32)

    def reflect_pairs(self, z: np.ndarray, wo, *, specular: bool = True, sky: bool = False) -> np.ndarray:
        """Σ_j f(p, d_j → ω_o) z_j(p) for per-pair incident light z (M,3) → (T,3) float32."""
        return self.gather_views(z, np.asarray(wo)[None], sky=sky, specular=specular)[:, 0]

    def gather(self, y: np.ndarray, wo, *, specular: bool = True) -> np.ndarray:
        """One scattering pass: every sample gathers through S_i (interpolated) the
        radiance ``y`` its surroundings send toward it and reflects it toward ``wo``.

        Parameters
        ----------
        y : (K,3) float
            Radiance of the target entries (sample q toward −d_i).
        wo : (3,) float
            Outgoing direction.

        Returns
        -------
        (T,3) float32
        """
        return self.reflect_pairs(self.table.primary(y), wo, specular=specular)

    def _reflect_light_toward(self, l: np.ndarray, wo: np.ndarray) -> np.ndarray:
        """f(p, l → ω_o) for every sample and one outgoing direction → (T,3) float32."""
        t, b = self.table, self.brdf
        lf = l.astype(np.float32)
        wo = np.asarray(wo, dtype=np.float32)
        ndl = t.normals @ lf
        ndo = t.normals @ wo
        out = np.where(((ndl > 0) & (ndo > 0))[:, None], b.albedo / np.pi, 0.0).astype(np.float32)
        if b.has_specular:
            out += (b.specular * lobe_from_cosines(ndl, ndo, np.float32(wo @ lf), b.exponent, b.blinn))[:, None]
        return out

    # ------------------------------------------------------------ energy
    def conserve_factor(self, y: np.ndarray, lookup: str) -> np.ndarray:
        """Factors ≤ 1 so a gather of radiance ``y`` receives no more flux than the samples send.

        The flux the samples send into the geometry is Σ_q area_q · π (1 − esc_q) · Ȳ_q
        (esc_q the escaping share of q's weights, Ȳ_q the mean of q's
        radiance entries: exact for Lambert); the flux a gather receives is
        Σ_pairs area_p · z_pair, with z the ``"primary"`` (interpolating) or
        ``"secondary"`` (nearest) lookup of y — linear in y, so both sums
        are one dot product per channel with vectors prepared once. In the
        continuum the two are equal (reciprocity of the form factors); on a
        discrete direction set and sample grid the receivers can see a
        sharply lit region more often than it sends light (grazing light on
        crests: +1–2 %). Per channel, the gather is scaled down to the sent
        flux when it exceeds it, never up.

        Parameters
        ----------
        y : (K,C) float32
            Radiance of the target entries.
        lookup : {"primary", "secondary"}

        Returns
        -------
        (C,) float32
            All 1 when the engine has no sample areas.
        """
        if self.areas is None:
            return np.ones(y.shape[1], np.float32)
        t = self.table
        c = self._cache.get("conserve")
        if c is None:
            area = self.areas
            hitw = np.bincount(t.pair_texel, weights=t.pair_weights.astype(np.float64), minlength=t.n_texels)
            count = np.bincount(t.target_texel, minlength=t.n_texels).astype(np.float64)
            send = area * hitw / np.maximum(count, 1.0)  # per target entry: area·π(1−esc)/K_q of its sample
            recv = area[t.pair_texel]
            n = len(t.targets)
            prim = np.bincount(t.taps.ravel(), weights=(t.tap_weights * recv[:, None]).ravel(), minlength=n)
            sec = np.bincount(t.nearest, weights=t.pair_weights * recv, minlength=n)
            c = self._cache["conserve"] = {"send": send[t.target_texel].astype(np.float32),
                                           "primary": prim.astype(np.float32), "secondary": sec.astype(np.float32)}
        sent = (c["send"] @ y).astype(np.float64)  # (C,) float32 sums: ample for a scale-down test
        got = (c[lookup] @ y).astype(np.float64)
        return np.where(got > sent, sent / np.where(got > 0, got, 1.0), 1.0).astype(np.float32)

    def sample_mean(self, y: np.ndarray) -> np.ndarray:
        """Mean of each sample's radiance entries: y (K,C) → (T,C) float32 (0 for samples nothing reads)."""
        t = self.table
        c = self._cache.get("mean")
        if c is None:
            order = np.argsort(t.target_texel, kind="stable")
            cnt = np.bincount(t.target_texel, minlength=t.n_texels)
            has = np.flatnonzero(cnt)
            starts = (np.cumsum(cnt) - cnt)[has]
            c = self._cache["mean"] = (order, has, starts, (1.0 / cnt[has]).astype(np.float32))
        order, has, starts, inv = c
        out = np.zeros((t.n_texels, y.shape[1]), np.float32)
        if len(has):
            out[has] = np.add.reduceat(y[order], starts, axis=0) * inv[:, None]
        return out

    # ------------------------------------------------------------ paths
    def next_bounce(self, y: np.ndarray) -> np.ndarray:
        """Y_k from Y_{k−1}: each sample gathers through S_j (nearest sample) and scatters toward every −d_i.

        Parameters
        ----------
        y : (K,C) float32

        Returns
        -------
        (K,C) float32
        """
        z = self.table.secondary(y)
        if self.areas is not None:
            z *= self.conserve_factor(y, "secondary")
        return self.scatter_pairs(z)

    def _final_lookup(self, y: np.ndarray) -> np.ndarray:
        """Primary (interpolating) lookup of the final gathers, conserving: (K,C) → (M,C) float32."""
        z = self.table.primary(y)
        if self.areas is not None:
            z *= self.conserve_factor(y, "primary")
        return z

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
        e_q = self._irradiance(l, irradiance, light_visibility)  # (T,3)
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
            ys.append(self.next_bounce(ys[-1]))
            report(progress, 0.05 + 0.8 * k / max(1, bounces), f"bounce {k + 1}/{bounces}")
        vv = np.stack([_unit(v, "view") for v in ([view] if views is None else list(views))])
        # Final gathers toward the viewers through the primary (interpolating) lookups.
        gathered = [self.gather_views(self._final_lookup(yk), vv) for yk in ys[:bounces]]  # (T,V,3) each
        env_direct = None if z_env is None else self.gather_views(z_env, vv, sky=True)
        results = []
        for j, v in enumerate(vv):
            direct = self._reflect_light_toward(l, v) * e_q
            if env_direct is not None:
                direct = direct + env_direct[:, j]
            bl = tuple(t.filled(g[:, j]).reshape(t.shape + (3,)) for g in gathered)
            results.append(TransportResult(
                direct=t.filled(direct).reshape(t.shape + (3,)).astype(np.float32),
                bounces=bl, light=l, view=v,
            ))
        report(progress, 1.0, "transport done")
        return results[0] if views is None else results

    def run_many(self, lights, views, *, bounces: int, light_visibility=None, irradiance_scale=None) -> BatchResult:
        """Indirect light of several lights at once toward several views, bounces summed.

        The sums of :meth:`run` (the same bounce step, :meth:`next_bounce`)
        with the lights' RGB stacked as channels: the final gathers of all
        bounces are summed first (they are linear), and the Lambert part of
        a gather is kept toward views a sample faces away from, for the
        result is interpolated at hits the viewer sees.

        Parameters
        ----------
        lights : (B,3) float
            Unit directions toward the lights (irradiance 1).
        views : sequence of (3,) float
        bounces : int
            ≥ 1.
        light_visibility : (B,T) float, optional
            V(q, l) per light; all lit if omitted.
        irradiance_scale : (B,) float, optional
            Per light, a factor on the samples' irradiance (e.g. where smooth
            sample normals over-count a light's flux); 1 if omitted.

        Returns
        -------
        BatchResult
        """
        t = self.table
        if isinstance(bounces, bool) or int(bounces) < 1:
            raise InputError(f"run_many needs bounces >= 1, got {bounces!r}")
        ls = np.asarray(lights, dtype=np.float64).reshape(-1, 3)
        n_l, k = len(ls), len(t.targets)
        y = np.empty((k, n_l, 3), np.float32)
        for i, l in enumerate(ls):
            vis = None if light_visibility is None else light_visibility[i]
            scale = 1.0 if irradiance_scale is None else float(irradiance_scale[i])
            y[:, i] = self.reflect_light(l) * self._irradiance(l, 1.0, vis, scale)[t.target_texel]
        y = y.reshape(k, n_l * 3)
        # The final gathers are linear in y: the radiance of all bounces, each scaled
        # by its conservation factor, is summed first and gathered once.
        y_sum = y * self.conserve_factor(y, "primary")
        for _ in range(1, int(bounces)):
            y = self.next_bounce(y)
            y_sum += y * self.conserve_factor(y, "primary")
        g = self.gather_views(t.primary(y_sum), views, lambert_behind=True)  # (T,V,3B)
        out = np.stack([t.filled(g[:, j]) for j in range(g.shape[1])])  # (V,T,3B)
        out = out.reshape(len(out), t.n_texels, n_l, 3).transpose(0, 2, 1, 3)
        return BatchResult(indirect=np.ascontiguousarray(out, dtype=np.float32),
                           sample_radiance=self.sample_mean(y_sum).reshape(-1, n_l, 3))


def _unit(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
        raise InputError(f"{what} direction must be three finite numbers, not all zero")
    return a / np.linalg.norm(a)

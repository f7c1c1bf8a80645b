"""The micro BRDF on the surface of the micro geometry: Lambert + a Phong lobe.

Per texel: a Lambert albedo (RGB), a specular coefficient ks and an exponent
n, with either the energy-normalized Phong lobe

    f_s = ks · (n+2)/(2π) · max(0, r·ω_o)^n,   r = 2(n·ω_i)n − ω_i,

or the normalized Blinn–Phong lobe

    f_s = ks · (n+8)/(8π) · max(0, n·h)^n,     h = (ω_i+ω_o)/|ω_i+ω_o|.

Both lobes reflect at most ks of the incident energy at normal incidence, so
albedo + ks ≤ 1 per channel keeps the micro surface energy conserving. The
BRDF is zero unless both directions are above the surface (n·ω > 0).
Directions point away from the surface (ω_i toward the light).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError

LOBES = ("phong", "blinn-phong")


@dataclass(frozen=True)
class MicroBRDF:
    """Per-texel micro BRDF parameters.

    The sample axes are those of the discretization: (H, W) for a texture,
    (T,) for a vertex table or a flattened atlas.

    Attributes
    ----------
    albedo : (H,W,3) float32
        Lambert albedo, linear Rec.709.
    specular : (H,W) float32
        ks of the lobe.
    exponent : (H,W) float32
        Lobe exponent n > 0.
    blinn : (H,W) bool
        True where the lobe is Blinn–Phong, False for Phong.
    """

    albedo: np.ndarray
    specular: np.ndarray
    exponent: np.ndarray
    blinn: np.ndarray

    @property
    def shape(self) -> tuple:
        """(H, W)."""
        return self.specular.shape

    @property
    def has_specular(self) -> bool:
        """True if any texel has ks > 0."""
        return bool(np.any(self.specular > 0))

    def flat(self) -> "MicroBRDF":
        """The same parameters with the texel axes flattened to one: (HW, …)."""
        n = int(np.prod(self.shape))
        return MicroBRDF(
            self.albedo.reshape(n, 3), self.specular.reshape(n),
            self.exponent.reshape(n), self.blinn.reshape(n),
        )

    def take(self, index) -> "MicroBRDF":
        """Parameters of a subset of (flattened) texels."""
        f = self.flat()
        return MicroBRDF(f.albedo[index], f.specular[index], f.exponent[index], f.blinn[index])

    def resampled(self, rows: int, cols: int) -> "MicroBRDF":
        """Nearest-texel resampling to another resolution (material maps stay crisp)."""
        h, w = self.shape
        ri = (np.arange(rows) * h) // rows
        ci = (np.arange(cols) * w) // cols
        sel = np.ix_(ri, ci)
        return MicroBRDF(self.albedo[sel], self.specular[sel], self.exponent[sel], self.blinn[sel])


def uniform(shape, albedo=(0.8, 0.8, 0.8), specular=0.0, exponent=20.0, lobe="phong") -> MicroBRDF:
    """One micro BRDF for every texel of an (H, W) tile or every sample of a (T,) table."""
    return from_materials(np.zeros(shape, dtype=np.int16), [(albedo, specular, exponent, lobe)])


def from_materials(material_ids: np.ndarray, materials) -> MicroBRDF:
    """Per-sample parameters from a material id map.

    Parameters
    ----------
    material_ids : (H,W) or (T,) int
        Material index per texel of a texture, or per sample of a flat
        discretization (a vertex table, ``Surface.material`` of an atlas);
        the result has the same shape.
    materials : sequence of (albedo (3,), specular, exponent, lobe)
        One entry per material id; objects with attributes ``albedo``,
        ``specular``, ``exponent``, ``lobe`` work too.

    Returns
    -------
    MicroBRDF
    """
    ids = np.asarray(material_ids)
    rows = []
    for m in materials:
        if hasattr(m, "albedo"):
            m = (m.albedo, m.specular, m.exponent, m.lobe)
        alb, ks, n, lobe = m
        alb = np.broadcast_to(np.asarray(alb, dtype=np.float64), (3,))
        if lobe not in LOBES:
            raise InputError(f"unknown lobe {lobe!r}; use one of {', '.join(LOBES)}")
        if not (np.all((alb >= 0) & (alb <= 1)) and 0 <= ks <= 1 and n > 0 and np.isfinite(n)):
            raise InputError("albedo and specular must lie in [0, 1] and the exponent be a positive number")
        if np.any(alb + ks > 1 + 1e-9):
            raise InputError(
                f"albedo + specular must not exceed 1 in any channel (got {np.round(alb + ks, 3).tolist()}): "
                "the micro surface would reflect more light than it receives"
            )
        rows.append((alb, float(ks), float(n), lobe == "blinn-phong"))
    if len(rows) == 0:
        raise InputError("at least one material is needed")
    if ids.size and (ids.min() < 0 or ids.max() >= len(rows)):
        raise InputError(f"material ids run up to {int(ids.max())} but {len(rows)} material(s) are defined")
    alb = np.array([r[0] for r in rows], dtype=np.float32)
    ks = np.array([r[1] for r in rows], dtype=np.float32)
    ex = np.array([r[2] for r in rows], dtype=np.float32)
    bl = np.array([r[3] for r in rows], dtype=bool)
    return MicroBRDF(alb[ids], ks[ids], ex[ids], bl[ids])


def lobe_from_cosines(cos_in, cos_out, in_dot_out, exponent, blinn) -> np.ndarray:
    """Normalized lobe value (without ks) from the cosines of a direction pair.

    Parameters
    ----------
    cos_in, cos_out : array_like of float
        n·ω_i and n·ω_o.
    in_dot_out : array_like of float
        ω_i·ω_o.
    exponent : array_like of float
        Lobe exponent, broadcastable against the cosines.
    blinn : array_like of bool
        Blinn–Phong where True, Phong where False.

    Returns
    -------
    ndarray of float32, the broadcast shape
        Zero where either direction is below the surface.

    Notes
    -----
    Phong:  r·ω_o = 2 (n·ω_i)(n·ω_o) − ω_i·ω_o  (r the mirror of ω_i).
    Blinn:  n·h = (n·ω_i + n·ω_o) / sqrt(2 + 2 ω_i·ω_o).
    Written with cosines only, so the N×N direction pairs of a texel need
    no 3-vectors.
    """
    blinn = np.asarray(blinn, dtype=bool)
    exponent = np.asarray(exponent, dtype=np.float32)
    cos_in = np.asarray(cos_in, dtype=np.float32)
    cos_out = np.asarray(cos_out, dtype=np.float32)
    in_dot_out = np.asarray(in_dot_out, dtype=np.float32)
    # Most tiles use one lobe kind: compute only that one.
    if not blinn.any():
        c = 2.0 * cos_in * cos_out - in_dot_out
    else:
        c_bl = (cos_in + cos_out) / np.sqrt(np.maximum(2.0 + 2.0 * in_dot_out, np.float32(1e-12)))
        c = c_bl if blinn.all() else np.where(blinn, c_bl, 2.0 * cos_in * cos_out - in_dot_out)
    norm = np.where(blinn, (exponent + 8.0) / (8.0 * np.pi), (exponent + 2.0) / (2.0 * np.pi)).astype(np.float32)
    valid = (cos_in > 0) & (cos_out > 0) & (c > 0)
    # exp(n log c) is about twice as fast as pow; masked below where c <= 0.
    val = norm * np.exp(exponent * np.log(np.clip(c, np.float32(1e-30), np.float32(1.0))))
    return np.where(valid, val, np.float32(0.0)).astype(np.float32, copy=False)


def evaluate(brdf: MicroBRDF, normals, wi, wo, *, specular: bool = True,
             check_outgoing: bool = True) -> np.ndarray:
    """BRDF values f(ω_i → ω_o) in 1/sr.

    Parameters
    ----------
    brdf : MicroBRDF
        Parameters with shape S (e.g. (H,W) or flattened (HW,)).
    normals : (...,3) float
        Surface normals, broadcastable against S + (3,).
    wi, wo : (...,3) float
        Unit incident (toward the light) and outgoing directions.
    specular : bool
        Include the lobe (False gives the Lambert part only).
    check_outgoing : bool
        Require ω_o above the (shading) normal for the Lambert part. Light
        leaving a point toward another point that *sees* it is above the
        actual surface by construction; on a triangulated surface with
        smooth normals the test against the shading normal would only drop
        energy, so transport between surface points passes False.

    Returns
    -------
    (...,3) float
        RGB BRDF; zero where either direction is below the surface.
    """
    n = np.asarray(normals)
    wi = np.asarray(wi)
    wo = np.asarray(wo)
    ndi = np.sum(n * wi, axis=-1)
    ndo = np.sum(n * wo, axis=-1)
    above = ((ndi > 0) & ((ndo > 0) | (not check_outgoing)))[..., None]
    out = np.where(above, brdf.albedo / np.pi, 0.0)
    if specular and brdf.has_specular:
        lobe = lobe_from_cosines(ndi, ndo, np.sum(wi * wo, axis=-1), brdf.exponent, brdf.blinn)
        out = out + (brdf.specular * lobe)[..., None]
    return out


def directional_albedo(brdf: MicroBRDF, normal, wi, samples: int = 4096, seed: int = 0) -> np.ndarray:
    """Monte Carlo hemispherical reflectance ∫ f cos dω_o for one texel's BRDF (tests, docs).

    Parameters
    ----------
    brdf : MicroBRDF
        Parameters of one texel (scalar shape).
    normal, wi : (3,) float
    samples : int
    seed : int

    Returns
    -------
    (3,) float
    """
    rng = np.random.default_rng(seed)
    n = np.asarray(normal, dtype=np.float64)
    # Uniform hemisphere around n: pdf 1/(2π).
    v = rng.normal(size=(samples, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v *= np.sign(v @ n)[:, None]
    f = evaluate(brdf, n[None], np.asarray(wi)[None], v)
    return (f * (v @ n)[:, None]).mean(axis=0) * 2 * np.pi

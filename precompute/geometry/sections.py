"""Yarn cross-sections: round, elliptical and lenticular sections of equal area (thesis 3.1, issue 11).

A yarn pressed against its crossing yarns flattens: its section widens in
the fabric plane and thins along the fabric normal while its area — the
fibres it holds and their packing — stays the same. A :class:`YarnSection`
records the shape and the aspect ratio ``e = width / height``; the size
comes from the yarn's *equivalent radius* ``r`` (the radius of the round
section of the same area, :attr:`~precompute.geometry.tile.YarnCurve.radius`),
so the section scales with the yarn and a tile keeps its meaning in any unit.

Shapes (``a`` half-width, ``b`` half-height, ``e = a / b``):

* ``"ellipse"``: ``a = r √e``, ``b = r / √e`` (area ``π a b = π r²``);
* ``"lenticular"``: two circular arcs of radius ``ρ = (a² + b²) / 2b`` meeting
  at the tips ``(±a, 0)``, area ``2 (ρ² acos((ρ - b)/ρ) - a (ρ - b))``, scaled so
  it equals ``π r²``. A lens of half-axes ``(a, b)`` lies inside the ellipse
  of the same half-axes, so the ellipse's support function bounds the lens's.

Section coordinates are ``(x, y)`` along the section's *width* axis ``w`` and
*height* axis ``u`` (:func:`~precompute.geometry.frames.flat_frames`: ``w``
horizontal and perpendicular to the tangent, ``u = t × w`` towards +z).

Fibres and plies are redistributed by :meth:`YarnSection.map_disk`, which
takes a point of the round section of radius ``r`` to the flattened one:
``x' = a x / r`` and each vertical chord of the disk onto the section's
chord at ``x'`` (``y' = y · h(x') / √(r² - x²)``, ``h`` the section's
half-height at ``x'``). For the ellipse the map is linear with determinant 1,
so fibres keep their density exactly; for the lens it keeps the order of the
fibres and their share of every chord.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError

__all__ = ["SHAPES", "MAX_ASPECT", "YarnSection", "support", "unit_half_axes", "oriented_support"]

#: Section shapes; ``"round"`` is no section at all (``YarnCurve.section`` None).
SHAPES = ("round", "ellipse", "lenticular")
#: Largest aspect ratio a section may have.
MAX_ASPECT = 12.0


def _lens_area(a: float, b: float) -> float:
    """Area of a lens of half-width ``a`` and half-height ``b`` (two circular segments)."""
    rho = (a * a + b * b) / (2.0 * b)
    return 2.0 * (rho * rho * math.acos((rho - b) / rho) - a * (rho - b))


def _axes_array(shape: str, aspect, radius):
    """Half-axes ``(a, b)`` of sections of aspect ratios ``aspect (…,)`` and equivalent radius ``radius``."""
    a, b, _, _ = unit_half_axes(shape, aspect)
    return a * radius, b * radius


@dataclass(frozen=True)
class YarnSection:
    """A flattened yarn cross-section of the same area as the round one.

    Attributes
    ----------
    shape : str
        ``"ellipse"`` or ``"lenticular"``.
    aspect : float
        Width / height, in ``[1, MAX_ASPECT]`` (1: an ellipse is the circle);
        with a ``profile``, its mean.
    profile : tuple of float
        Optional aspect ratio at every knot along the yarn (empty: ``aspect``
        everywhere). The knots of a :class:`~precompute.geometry.tile.YarnCurve`
        are its segment starts (parameter ``k``), those of a
        :class:`~precompute.geometry.tile.Strand` its points; in between
        the aspect is linear in the parameter, and a periodic yarn's last
        knot is followed by its first (:meth:`aspect_at`). A relaxed yarn is
        flatter where it is pressed at the crossings and rounder between.
    """

    shape: str = "ellipse"
    aspect: float = 1.0
    profile: tuple = ()

    def __post_init__(self):
        if self.shape not in SHAPES[1:]:
            raise InputError(f"yarn section: shape must be one of {SHAPES[1:]}, got {self.shape!r}")
        prof = tuple(float(v) for v in np.asarray(self.profile, dtype=np.float64).reshape(-1))
        for e in prof + (float(self.aspect),):
            if not math.isfinite(e) or e < 1.0 or e > MAX_ASPECT:
                raise InputError(f"yarn section: aspect must be in 1..{MAX_ASPECT:g}, got {e!r}")
        object.__setattr__(self, "profile", prof)
        object.__setattr__(self, "aspect", float(np.mean(prof)) if prof else float(self.aspect))

    @classmethod
    def along(cls, shape: str, profile) -> "YarnSection":
        """A section whose aspect ratio varies along the yarn: ``profile (K,)`` at the knots (see the class notes)."""
        prof = np.asarray(profile, dtype=np.float64).reshape(-1)
        if len(prof) == 0:
            raise InputError("yarn section: an empty aspect profile")
        if np.all(prof == prof[0]):
            return cls(shape, float(prof[0]))
        return cls(shape, float(np.mean(prof)), tuple(prof))

    @property
    def widest(self) -> float:
        """Largest aspect ratio along the yarn."""
        return max(self.profile) if self.profile else self.aspect

    def aspect_at(self, u) -> np.ndarray:
        """Aspect ratio at knot parameters ``u (…,)`` (knot k at u = k, cyclic over the profile), float64."""
        u = np.asarray(u, dtype=np.float64)
        if not self.profile:
            return np.full(u.shape, self.aspect)
        p = np.asarray(self.profile)
        K = len(p)
        k = np.floor(u)
        f = u - k
        k = k.astype(np.int64) % K
        return p[k] * (1.0 - f) + p[(k + 1) % K] * f

    def half_axes(self, radius: float) -> tuple:
        """``(a, b)``: half-width and half-height of the section of equivalent radius ``radius`` (at ``aspect``)."""
        r, e = float(radius), self.aspect
        if self.shape == "ellipse":
            s = math.sqrt(e)
            return r * s, r / s
        if e == 1.0:
            # A lens of equal half-axes is the disk of radius a.
            return r, r
        s = r * math.sqrt(math.pi / _lens_area(e, 1.0))
        return s * e, s

    def _axes(self, radius, aspect):
        """Half-axes at ``aspect`` (None: the section's own), scalars or arrays."""
        if aspect is None:
            return self.half_axes(radius)
        return _axes_array(self.shape, aspect, float(radius))

    def half_height_at(self, x, radius: float, aspect=None) -> np.ndarray:
        """Half-height ``h(x)`` of the section at ``x`` along its width, ``(…,)`` float64 (0 outside).

        ``aspect`` (broadcast with ``x``) overrides the section's aspect ratio point by point.
        """
        a, b = self._axes(radius, aspect)
        x = np.minimum(np.abs(np.asarray(x, dtype=np.float64)), a)
        ell = b * np.sqrt(np.maximum(1.0 - (x / a) ** 2, 0.0))
        if self.shape == "ellipse":
            return ell
        rho = (a * a + b * b) / (2.0 * b)
        lens = np.maximum(np.sqrt(np.maximum(rho * rho - x * x, 0.0)) - (rho - b), 0.0)
        return np.where(a == b, ell, lens)

    def map_disk(self, x, y, radius: float, aspect=None):
        """Points of the round section of radius ``radius`` → the flattened section.

        Parameters
        ----------
        x, y : (…,) array_like of float
            Coordinates along the width and height axes, ``x² + y² <= radius²``.
        radius : float
        aspect : (…,) array_like of float or None
            Aspect ratio at every point (broadcast with ``x``; a profiled
            yarn's :meth:`aspect_at`); None: ``aspect``.

        Returns
        -------
        (…,) float64, (…,) float64
            The mapped coordinates (see the module notes).
        """
        a, b = self._axes(radius, aspect)
        r = float(radius)
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        xs = a * x / r
        if self.shape == "ellipse":
            return xs, y * (b / r)
        chord = np.sqrt(np.maximum(r * r - x * x, 0.0))
        ratio = np.where(chord > 1e-12 * r, self.half_height_at(xs, r, aspect) / np.maximum(chord, 1e-300), 0.0)
        return xs, np.where(a == b, y * (b / r), y * ratio)

    def boundary(self, theta, radius: float, aspect=None):
        """Outline points and outward unit normals at ring angles ``theta``.

        Parameters
        ----------
        theta : (S,) array_like of float
            Angles; the outline point is :meth:`map_disk` of
            ``radius (cos θ, sin θ)``.
        radius : float
        aspect : (P,) array_like of float or None
            Aspect ratios of P rings (a profiled strand's :meth:`aspect_at`
            of its points); None: one ring at ``aspect``.

        Returns
        -------
        points : (S,2) or (P,S,2) float64
            ``(x, y)`` in section coordinates.
        normals : (S,2) or (P,S,2) float64
            Outward unit normals (at a lens tip, the width axis ±w).
        """
        th = np.asarray(theta, dtype=np.float64)
        if aspect is not None:
            aspect = np.asarray(aspect, dtype=np.float64)[:, None]
        c, s = np.cos(th), np.sin(th)
        x, y = self.map_disk(radius * c, radius * s, radius, aspect)
        a, b = self._axes(radius, aspect)
        x, y = np.broadcast_arrays(x, y)
        if self.shape == "ellipse":
            nx, ny = b * c, a * s
        else:
            rho = (a * a + b * b) / (2.0 * b)
            # Upper arc centred at (0, -(ρ - b)), lower at (0, ρ - b).
            nx, ny = x, y + np.sign(y) * (rho - b)
            tip = np.abs(y) < 1e-12 * radius
            nx, ny = np.where(tip, np.sign(c), nx), np.where(tip, 0.0, ny)
            disk = np.broadcast_to(a == b, x.shape)
            nx, ny = np.where(disk, b * c, nx), np.where(disk, a * s, ny)
        nx, ny = np.broadcast_arrays(nx, ny)
        norm = np.hypot(nx, ny)
        return np.stack([x, y], axis=-1), np.stack([nx / norm, ny / norm], axis=-1)

    def rings(self, theta, radius: float, count: int):
        """:meth:`boundary` of ``count`` rings at the knots ``0 .. count-1`` (``(count,S,2)`` each)."""
        if not self.profile:
            xy, nxy = self.boundary(theta, radius)
            return np.broadcast_to(xy, (count,) + xy.shape), np.broadcast_to(nxy, (count,) + nxy.shape)
        return self.boundary(theta, radius, self.aspect_at(np.arange(count)))


def support(section, radius, dw, du) -> np.ndarray:
    """Support function of sections: their extent along a direction ``d = dw w + du u``.

    Parameters
    ----------
    section : YarnSection or None
        None: the round section.
    radius : float or (…,) array_like
        Equivalent radius.
    dw, du : (…,) array_like of float
        Components of a unit direction along the width and height axes (the
        component along the tangent adds nothing: the section is flat).

    Returns
    -------
    (…,) float64
        ``√(a² dw² + b² du²)``: exact for the ellipse and the circle, an upper
        bound for the lens (which lies inside the ellipse of its half-axes).
    """
    r = np.asarray(radius, dtype=np.float64)
    if section is None:
        a = b = r
    else:
        a, b = section.half_axes(1.0)
        a, b = a * r, b * r
    return np.sqrt((a * np.asarray(dw)) ** 2 + (b * np.asarray(du)) ** 2)


def unit_half_axes(shape: str, aspect) -> tuple:
    """Half-axes of sections of equivalent radius 1 and their derivatives in the aspect ratio.

    Parameters
    ----------
    shape : str
        ``"ellipse"`` or ``"lenticular"``.
    aspect : (Y,) array_like of float
        Aspect ratios >= 1.

    Returns
    -------
    a, b, da, db : (Y,) float64
        Half-width, half-height and ``d/de`` of both (the lens's by a
        central difference).
    """
    e = np.asarray(aspect, dtype=np.float64)
    if shape == "ellipse":
        a, b = np.sqrt(e), 1.0 / np.sqrt(e)
        return a, b, a / (2 * e), -b / (2 * e)

    def axes(v):
        v = np.maximum(v, 1.0)
        rho = (v * v + 1.0) / 2.0
        area = 2.0 * (rho * rho * np.arccos(np.clip((rho - 1.0) / rho, -1.0, 1.0)) - v * (rho - 1.0))
        s = np.sqrt(np.pi / area)
        return s * v, s

    a, b = axes(e)
    h = 1e-6
    ap, bp = axes(e + h)
    am, bm = axes(np.maximum(e - h, 1.0))
    step = (e + h) - np.maximum(e - h, 1.0)
    return a, b, (ap - am) / step, (bp - bm) / step


def oriented_support(a, b, d, c, *, derivatives: bool = True):
    """Extent ``h`` of node sections along unit directions ``d`` and its derivatives.

    The section lies in the plane normal to the chord ``c`` (the node's
    tangent ``t = c / |c|``), its width along ``w = (ẑ × c) / |ẑ × c|``
    (horizontal) and its height along ``u = t × w``; for unit d,
    ``h² = a² d_w² + b² d_u² = b² (1 - d_t²) + (a² - b²) d_w²``.

    Parameters
    ----------
    a, b : (K,) float64
    d : (K,3) float64
        Unit directions.
    c : (K,3) float64
        Chords.
    derivatives : bool
        False: only ``h`` (the same values; for the many pairs whose
        gradient is not needed).

    Returns
    -------
    h : (K,) float64
    dh_dd, dh_dc : (K,3) float64
        Derivatives in d (as a free vector) and in c.
    dw2, du2 : (K,) float64
        ``d_w²`` and ``d_u² = 1 - d_t² - d_w²``.
    """
    cl = np.sqrt(np.sum(c * c, axis=1))
    t = c / np.maximum(cl, 1e-300)[:, None]
    dt = np.sum(d * t, axis=1)
    m = np.maximum(np.hypot(c[:, 0], c[:, 1]), 1e-12 * np.maximum(cl, 1e-300))
    n = d[:, 1] * c[:, 0] - d[:, 0] * c[:, 1]
    dw = n / m
    a2, b2 = a * a, b * b
    h = np.sqrt(np.maximum(b2 * (1.0 - dt * dt) + (a2 - b2) * dw * dw, 1e-300))
    if not derivatives:
        return (h,)
    w = np.stack([-c[:, 1], c[:, 0], np.zeros_like(m)], axis=1) / m[:, None]
    du2 = np.maximum(1.0 - dt * dt - dw * dw, 0.0)
    dh_dd = (-b2 * dt)[:, None] * t + ((a2 - b2) * dw)[:, None] * w
    dn_dc = np.stack([d[:, 1], -d[:, 0], np.zeros_like(m)], axis=1)
    cxy = np.stack([c[:, 0], c[:, 1], np.zeros_like(m)], axis=1)
    ddw_dc = dn_dc / m[:, None] - (n / m ** 3)[:, None] * cxy
    ddt_dc = (d - dt[:, None] * t) / np.maximum(cl, 1e-300)[:, None]
    dh_dc = ((-b2 * dt)[:, None] * ddt_dc + ((a2 - b2) * dw)[:, None] * ddw_dc)
    return h, dh_dd / h[:, None], dh_dc / h[:, None], dw * dw, du2

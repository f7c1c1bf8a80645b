"""SVBRDF cloth on the CPU: the model of the "SVBRDF Cloth" node group (thesis 8.5).

A fitted SVBRDF (:class:`precompute.fitting.SVBRDF`, chapter 8) is drawn on
a garment per pixel:

* **Frames (8.5.2).** Light and view are taken into the garment's tangent
  frame (the UV map's tangent, binormal, normal: ``l``, ``v``) and then, by
  the entry's own frame (rows tangent, binormal, normal of the fitted
  level), into the point's frame (``l′ = F l``, ``v′ = F v``), where the
  Lafortune lobes are evaluated — by :func:`precompute.fitting.evaluate`
  itself, on a copy of the SVBRDF whose table is white (there is one
  Lafortune implementation, the fit's).
* **The view table (8.5.1), per pixel.** T(v) is read at the tangent-frame
  view from a regular G×G grid of view nodes over the disk
  (:func:`~precompute.shading.grids.hemisphere_to_grid`) with bilinear taps
  (:func:`~precompute.shading.grids.grid_taps`), continuous in v, so no
  slice popping. The node values are the fit's own interpolation of the
  stored views at the node directions (barycentric,
  :meth:`precompute.fitting.SVBRDF.view_weights`), on a grid of half the
  stored views' spacing (:func:`view_grid`): convex combinations of stored
  values, so no overshoot between views. RGB is clamped at 0 and alpha to
  [0, 1] after the blend. The thesis picked the nearest slice per vertex and
  blended three slices over a triangle because per-pixel selection needed
  fragment programs; here it is per pixel.
* **Ambient.** The response to a uniform unit sky, ``A(v) = T(v) ∫ f dω``
  (quadrature over the acquisition's lights, :func:`sky_response`, at the
  stored views), at the same view-grid nodes.
* **Mip levels (8.5.3), per pixel.** The level is chosen from the screen
  footprint of one tile point, never from Blender's automatic mipmaps of
  the parameter images (those would average parameters; every image is read
  Closest, which has no mipmaps). The footprint is the BTF cloth's
  (:func:`~precompute.shading.btf_atlas.footprint_lod`, one formula for both
  materials): a pixel covers ``(pixel size + pixel angle · distance) /
  max(|v·n|, 0.1)`` world units on the garment (orthographic: ortho scale /
  pixels; perspective: sensor / (focal length · pixels) per unit of
  distance, :func:`camera_pixel_size`), i.e. ``λ = log2(that · Tiling / UV
  scale · R) + bias`` level-0 entries; clamped to [0, K − 1]. Of the two
  nearest *fitted* levels k₀ = min(⌊λ⌋, K − 2) and k₀ + 1 one is shaded:
  k₀ + 1 where its weight ``λ − k₀`` exceeds the dither threshold of its
  entry (:func:`~precompute.shading.btf_atlas.dithered_levels`), so a
  region shows level k₀ + 1 on that fraction of its entries — the blend of
  both (``blend=True``) on average, at half the reads and lobes: parameters
  are never averaged, each level is the one the fit made for that group of
  points (8.4.1).

Shading, per pixel with tile coordinate ``t = fract(uv · tiling)`` and the
entry of level k that holds t (Closest):

* ``F_k = T_k(v) · l′_z · (ρ + Σ lobes)`` (premultiplied RGB, the radiance
  per unit irradiance, cosine included as in the thesis; 0 for l_z ≤ 0 or
  v_z ≤ 0), ``α_k = T_k,a(v)``;
* ``F, α, A`` of the dithered level (or blended over the two, ``blend``);
* ``c = tint · (E · F + ambient · A)``; with hole strength s,
  ``α_s = clamp(1 − s·(1 − α), 0, 1)``;
* pixel = ``α_s · c / max(α, 1e-4) + (1 − α_s) · background`` (the node
  group mixes with a Transparent BSDF by α_s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import BundleError, InputError
from ..fitting import SVBRDF, SVBRDFLevel, evaluate, lafortune
from .btf_atlas import dithered_levels, level_weights
from .btf_cloth import BTF_MIN_ALPHA
from .grids import btf_grid_size, grid_directions, grid_taps
from .sampling import tile_coordinates

#: Names of the parameter pages of the atlas before the lobes (then C_x, C_y, C_z, N per lobe).
FRAME_PAGES = ("rho", "tangent", "binormal", "normal")


# --------------------------------------------------------------------------- level of detail
def camera_pixel_size(*, orthographic: bool, lens: float = 50.0, sensor_width: float = 36.0,
                      ortho_scale: float = 1.0, resolution=(1920, 1080), percentage: float = 100.0) -> float:
    """World size of one render pixel: per unit of distance (perspective) or everywhere (orthographic).

    What the footprint drivers give the Pixel Angle and Pixel Size inputs
    (``addon/nodes/btf_cloth.py`` ``drive_footprint``; square pixels, the
    sensor fitting the larger image side as Blender's *Auto* fit):
    ``sensor_width / (lens · N)`` or ``ortho_scale / N``, N = max(x, y) ·
    percentage / 100 pixels.

    Parameters
    ----------
    orthographic : bool
    lens, sensor_width : float
        Millimetres (``Camera.lens``, ``Camera.sensor_width``).
    ortho_scale : float
    resolution : (int, int)
        ``render.resolution_x``, ``resolution_y``.
    percentage : float
        ``render.resolution_percentage``.

    Returns
    -------
    float
    """
    side = max(float(r) for r in resolution) * float(percentage) / 100.0
    return float(ortho_scale) / side if orthographic else float(sensor_width) / (float(lens) * side)


# --------------------------------------------------------------------------- atlas layout
@dataclass(frozen=True)
class SVBRDFAtlas:
    """Where the node group reads everything: one float RGBA image of pages, each holding a mip chain.

    A page is R wide and 2R high and holds every level: level k (R_k = R/2^k
    entries per side) at columns 0 … R_k − 1, rows ``2R − 2R_k`` … ``2R − R_k − 1``
    (level 0 at the bottom, then R/2 above it, …). Pages lie on a grid of
    ``columns = G`` pages across: view-table pages T at page (i, j) for view
    node k = j·G + i (rows 0 … G − 1), ambient pages A at (i, G + j), then the
    parameter pages (``rho``, ``tangent``, ``binormal``, ``normal``, then
    ``lobeL.C_x`` … ``lobeL.N``) in order, G per page row from row 2G.

    Attributes
    ----------
    resolution : int
        R, entries per side of level 0 (a power of two: log2(R) + 1 levels, down to 1×1).
    grid_views : int
        G.
    pages : tuple of str
        The parameter pages, in order (:func:`parameter_pages`).
    """

    resolution: int
    grid_views: int
    pages: tuple

    @classmethod
    def of(cls, svbrdf: SVBRDF, grid: Optional[int] = None) -> "SVBRDFAtlas":
        """The layout of ``svbrdf``'s atlas with a G×G view grid (:func:`view_grid`)."""
        return cls(svbrdf.resolution, view_grid(len(svbrdf.views), grid), parameter_pages(svbrdf.n_lobes))

    @property
    def n_levels(self) -> int:
        """K = log2(R) + 1 fitted levels."""
        return int(self.resolution).bit_length()

    @property
    def n_lobes(self) -> int:
        return (len(self.pages) - len(FRAME_PAGES)) // 4

    @property
    def columns(self) -> int:
        return self.grid_views

    @property
    def page_rows(self) -> int:
        """Pages along the image height."""
        g = self.grid_views
        return 2 * g + -(-len(self.pages) // g)

    @property
    def size(self) -> tuple:
        """(width, height) of the atlas in texels."""
        return self.columns * self.resolution, self.page_rows * 2 * self.resolution

    def page_of(self, name: str) -> tuple:
        """(column, row) of parameter page ``name``."""
        s = self.pages.index(name)
        return s % self.grid_views, 2 * self.grid_views + s // self.grid_views

    def level_origin(self, level: int) -> tuple:
        """(x, y) texel offset of level ``level`` inside a page."""
        rk = self.resolution >> int(level)
        return 0, 2 * self.resolution - 2 * rk

    def texel(self, page: tuple, level, t) -> np.ndarray:
        """Integer texel (x, y) (...,2) of the entry of level(s) ``level`` holding tile coordinates ``t`` (...,2)."""
        level = np.asarray(level, dtype=np.int64)
        rk = self.resolution >> level
        ij = np.minimum(np.floor(np.asarray(t, np.float64) * rk[..., None]).astype(np.int64), rk[..., None] - 1)
        x = page[0] * self.resolution + ij[..., 0]
        y = page[1] * 2 * self.resolution + 2 * self.resolution - 2 * rk + ij[..., 1]
        return np.stack([x, y], axis=-1)


def view_grid(n_views: int, grid: Optional[int] = None) -> int:
    """G, the side of the view grid for ``n_views`` stored views.

    Default ``2 · btf_grid_size(V) − 1`` (:func:`~precompute.shading.grids.btf_grid_size`: about one
    cell per stored view; here half that node spacing, so the bilinear taps follow the barycentric
    interpolation between the stored views closely: 9 for 16 views, 13 for 32, 19 for 64).
    InputError for G < 2.
    """
    g = int(grid) if grid is not None else 2 * btf_grid_size(int(n_views), 1) - 1
    if g < 2:
        raise InputError(f"the SVBRDF view grid needs at least 2 nodes per side, got {g}")
    return g


def read_svbrdf(b) -> SVBRDF:
    """The ``svbrdf`` product of bundle ``b`` (BundleError, naming the bundle, for a missing or broken one)."""
    try:
        return b.product("svbrdf")
    except (BundleError, InputError) as e:
        if str(e).startswith(str(b.path)):
            raise
        raise BundleError(f"{b.path}: the svbrdf product is inconsistent ({e})") from None


def parameter_pages(n_lobes: int) -> tuple:
    """Names of the parameter pages: :data:`FRAME_PAGES`, then ``lobe{i}.C_x`` … ``lobe{i}.N`` per lobe."""
    return FRAME_PAGES + tuple(f"lobe{i}.{p}" for i in range(int(n_lobes)) for p in ("C_x", "C_y", "C_z", "N"))


# --------------------------------------------------------------------------- the model
@dataclass(frozen=True, eq=False)
class SVBRDFCloth:
    """A fitted SVBRDF prepared for the node group (see the module docstring).

    Attributes
    ----------
    svbrdf : precompute.fitting.SVBRDF
        The fitted levels.
    tables : tuple of (R_k,R_k,G²,4) float32
        Per level, T at the view-grid nodes (RGB factor, A coverage): the fit's barycentric
        interpolation between the stored views, at the node directions.
    ambient : tuple of (R_k,R_k,G²,3) float32
        Per level, the ambient response ``T(v) ∫ f dω`` at the view-grid nodes.
    grid_views : int
        G.
    lobes_only : precompute.fitting.SVBRDF
        :func:`white_table` of ``svbrdf``: what :func:`~precompute.fitting.evaluate` reads for the lobes.
    """

    svbrdf: SVBRDF
    tables: tuple
    ambient: tuple
    grid_views: int
    lobes_only: SVBRDF

    @property
    def resolution(self) -> int:
        """R, entries per side of level 0."""
        return self.svbrdf.resolution

    @property
    def n_levels(self) -> int:
        return len(self.svbrdf.levels)

    @property
    def n_lobes(self) -> int:
        return self.svbrdf.n_lobes

    @property
    def layout(self) -> SVBRDFAtlas:
        return SVBRDFAtlas.of(self.svbrdf, self.grid_views)

    @classmethod
    def from_svbrdf(cls, svbrdf: SVBRDF, grid: Optional[int] = None) -> "SVBRDFCloth":
        """Resample the view tables of every level at the nodes of a G×G view grid (:func:`view_grid`).

        A node's T is the fit's own interpolation between the stored views there
        (:meth:`precompute.fitting.SVBRDF.view_weights`, barycentric); its ambient response is
        ``T(v) · ∫ f dω``, the integral (:func:`sky_response`) taken at the stored views and
        interpolated to the node the same way (the lobes' integral varies slowly with the view).
        """
        g = view_grid(len(svbrdf.views), grid)
        nodes = grid_directions(g)  # (G²,3); nodes outside the disk lie on the horizon
        index, weight = svbrdf.view_weights(nodes)
        tables, ambient = [], []
        for k, lv in enumerate(svbrdf.levels):
            t = np.einsum("gk,ijgkc->ijgc", weight, lv.table.astype(np.float64)[:, :, index])
            tables.append(t.astype(np.float32))
            sky = np.einsum("gk,ijgkc->ijgc", weight, sky_response(svbrdf, k)[:, :, index])
            ambient.append((t[..., :3] * sky * (nodes[:, 2] > 0)[:, None]).astype(np.float32))
        return cls(svbrdf=svbrdf, tables=tuple(tables), ambient=tuple(ambient), grid_views=g,
                   lobes_only=white_table(svbrdf))

    @classmethod
    def from_bundle(cls, b, grid: Optional[int] = None) -> "SVBRDFCloth":
        """From a bundle's ``svbrdf`` product (BundleError for a bundle without one or a broken one)."""
        return cls.from_svbrdf(read_svbrdf(b), grid)

    # -- the image the group samples ------------------------------------------------------------------------
    def atlas(self) -> np.ndarray:
        """(H, W, 4) float32, bottom-up: every page of :attr:`layout` (unused texels 0, parameter A = 1)."""
        lay = self.layout
        w, h = lay.size
        out = np.zeros((h, w, 4), np.float32)
        r, g = self.resolution, self.grid_views

        def put(col, row, k, rgba):
            x0, y0 = lay.level_origin(k)
            rk = rgba.shape[0]
            y = row * 2 * r + y0
            out[y:y + rk, col * r + x0:col * r + x0 + rk] = rgba

        for k, lv in enumerate(self.svbrdf.levels):
            rk = lv.resolution
            one = np.ones((rk, rk, 1), np.float32)
            for node in range(g * g):
                i, j = node % g, node // g
                put(i, j, k, self.tables[k][:, :, node])
                put(i, g + j, k, np.concatenate([self.ambient[k][:, :, node], one], axis=-1))
            params = {"rho": lv.rho, "tangent": lv.frames[..., 0, :], "binormal": lv.frames[..., 1, :],
                      "normal": lv.frames[..., 2, :]}
            for li in range(lv.n_lobes):
                for p, name in enumerate(("C_x", "C_y", "C_z", "N")):
                    params[f"lobe{li}.{name}"] = lv.lobes[li, ..., p]
            for name in lay.pages:
                put(*lay.page_of(name), k, np.concatenate([params[name], one], axis=-1))
        return out

    # -- shading --------------------------------------------------------------------------------------------
    def level_lookup(self, t, light, view, level) -> tuple:
        """F (premultiplied RGB per unit irradiance), α and A of level(s) ``level`` at tile coordinates ``t``.

        Parameters
        ----------
        t : (...,2) float
            Tile coordinates in [0, 1).
        light, view : (...,3) float
            Unit directions in the tangent frame (broadcast against ``t``).
        level : (...) int

        Returns
        -------
        F : (...,3) float64
        alpha : (...,1) float64
        A : (...,3) float64
        """
        t = np.asarray(t, np.float64)
        lead = t.shape[:-1]
        l = np.broadcast_to(np.asarray(light, np.float64), lead + (3,))
        v = np.broadcast_to(np.asarray(view, np.float64), lead + (3,))
        level = np.broadcast_to(np.asarray(level, np.int64), lead)
        vi, vw = grid_taps(v, self.grid_views)
        f = np.zeros(lead + (3,))
        alpha = np.zeros(lead + (1,))
        amb = np.zeros(lead + (3,))
        for k in np.unique(level):
            sel = level == k
            rk = self.svbrdf.levels[k].resolution
            ij = np.minimum(np.floor(t[sel] * rk).astype(np.int64), rk - 1)
            tab = self.tables[k][ij[:, 1], ij[:, 0]]  # (Q,G²,4)
            am = self.ambient[k][ij[:, 1], ij[:, 0]]
            w = vw[sel]
            rows = np.arange(len(w))[:, None]
            tt = np.einsum("qk,qkc->qc", w, tab[rows, vi[sel]].astype(np.float64))
            aa = np.einsum("qk,qkc->qc", w, am[rows, vi[sel]].astype(np.float64))
            lz = l[sel][:, 2:3]
            # evaluate gives f / l_z (the BTF's quantity) of the white-table copy: × l_z is the lobes' radiance.
            lobes = evaluate(self.lobes_only, t[sel], l[sel], v[sel], level=int(k))[:, :3].astype(np.float64) * lz
            f[sel] = np.maximum(tt[:, :3], 0.0) * lobes
            alpha[sel] = np.clip(tt[:, 3:4], 0.0, 1.0)
            amb[sel] = np.maximum(aa, 0.0) * (v[sel][:, 2:3] > 0)
        return f, alpha, amb

    def lookup(self, uv, light, view, lam, *, tiling=1.0, blend: bool = False) -> tuple:
        """F, α, A of the level the node group reads around λ, at garment UVs (...,2).

        The level ``btf_atlas.dithered_levels`` picks per pixel (k₀ or k₀ + 1 by the dither of the coarser
        level's entry, what the node group does); ``blend``: both levels shaded and blended by
        ``btf_atlas.level_weights`` (the dither's average, the group before issue 16's budget).
        """
        t = tile_coordinates(uv, tiling)
        lead = t.shape[:-1]
        lam = np.broadcast_to(np.asarray(lam, np.float64), lead)
        if not blend:
            sizes = [lv.resolution for lv in self.svbrdf.levels][: self.n_levels]
            return self.level_lookup(t, light, view, dithered_levels(lam, t, sizes))
        k0, w = level_weights(lam, self.n_levels)
        f0, a0, m0 = self.level_lookup(t, light, view, k0)
        if self.n_levels < 2:
            return f0, a0, m0
        f1, a1, m1 = self.level_lookup(t, light, view, k0 + 1)
        w = w[..., None]
        return (1 - w) * f0 + w * f1, (1 - w) * a0 + w * a1, (1 - w) * m0 + w * m1

    def shade(self, uv, light, view, irradiance=(1.0, 1.0, 1.0), *, lam=0.0, tiling=1.0, strength: float = 1.0,
              tint=(1.0, 1.0, 1.0), ambient=(0.0, 0.0, 0.0), background=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Pixel radiance (...,3) float64: the cloth composited over ``background`` (module docstring).

        ``light`` and ``view`` are unit directions in the tangent frame, (3,) or per pixel (...,3); ``lam``
        the mip level λ per pixel (``btf_atlas.footprint_lod``); ``irradiance`` E (RGB) without the receiver's cosine.
        """
        f, alpha, amb = self.lookup(uv, light, view, lam, tiling=tiling)
        e = np.asarray(irradiance, dtype=np.float64)
        c = np.asarray(tint, np.float64) * (e * f + np.asarray(ambient, np.float64) * amb)
        a_s = np.clip(1.0 - float(strength) * (1.0 - alpha), 0.0, 1.0)
        return a_s * c / np.maximum(alpha, BTF_MIN_ALPHA) + (1.0 - a_s) * np.asarray(background, np.float64)


def white_table(svbrdf: SVBRDF) -> SVBRDF:
    """A copy of ``svbrdf`` with T = 1 and alpha = 1 everywhere: :func:`evaluate` of it is the lobes alone."""
    levels = tuple(SVBRDFLevel(rho=lv.rho, lobes=lv.lobes, frames=lv.frames, table=np.ones_like(lv.table),
                               views=lv.views, stats=lv.stats) for lv in svbrdf.levels)
    return SVBRDF(levels=levels, lights=svbrdf.lights, period=svbrdf.period, threshold=svbrdf.threshold)


def sky_response(svbrdf: SVBRDF, level: int, views=None) -> np.ndarray:
    """``∫ l′_z (ρ + Σ lobes) dω_l`` per entry, view and channel of one level: (R_k,R_k,V,3) float64.

    ``views`` (V,3) in the tile frame (default the stored views); 0 for a view at or below the horizon.

    The lobes as the fit evaluates them (:func:`precompute.fitting.lafortune.evaluate` of every entry, stored
    view and acquisition light in the entry's frame); the integral is the quadrature over the acquisition's
    lights above the tile with equal solid angles 2π / L, as the BTF's ambient column. T is not applied.
    """
    lv = svbrdf.levels[level]
    rk, n = lv.resolution, lv.n_lobes
    lights = svbrdf.lights[svbrdf.lights[:, 2] > 0]
    if len(lights) == 0:
        raise InputError("the SVBRDF has no acquisition lights above the tile: no ambient response")
    # θ per entry and channel: (ρ, C_x, C_y, C_z, N of lobe 0, …), the order of the fit's parameter vectors.
    theta = np.concatenate([lv.rho.reshape(rk * rk, 3, 1),
                            lv.lobes.transpose(1, 2, 3, 0, 4).reshape(rk * rk, 3, 4 * n)], axis=-1)
    views = lv.views if views is None else np.asarray(views, np.float64).reshape(-1, 3)
    frames = lv.frames.reshape(rk * rk, 3, 3)
    weight = 2.0 * np.pi / len(lights)
    out = np.empty((rk * rk, len(views), 3))
    step = max(1, 2 ** 22 // (len(views) * len(lights)))  # entries per batch (a few tens of MB)
    for p0 in range(0, rk * rk, step):
        a, lz = lafortune.lobe_inputs(frames[p0:p0 + step], lights, views)
        f = lafortune.evaluate(theta[p0:p0 + step], a, lz)  # (P,3,V·L), view-major
        f = f.reshape(f.shape[0], 3, len(views), len(lights)).sum(axis=-1, dtype=np.float64)
        out[p0:p0 + step] = weight * f.transpose(0, 2, 1)
    out[:, views[:, 2] <= 0] = 0.0
    return out.reshape(rk, rk, len(views), 3)

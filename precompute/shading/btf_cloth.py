"""BTF cloth on the CPU: the model of the "BTF Cloth" node group and of the BRDF level (thesis 6.1, 6.5, 7.4.2).

The BTF (or a BRDF table as a BTF of 1×1 images) is resampled onto regular
light × view grids (:mod:`.grids`); per pixel 16 image reads are blended,
continuous in the light and view directions. For a mesh bundle the BRDF
level is resampled like the near level's BTF, on its grids, so the far level
is the tile average of the near one, holes included; for a heightfield
bundle (transparency 0) the grid nodes are fitted so the taps give back the
table exactly at its stored directions (``exact=True``,
:func:`~precompute.shading.grids.exact_grid_weights`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.errors import BundleError, InputError
from ..measure.btf import BTF, direction_weights
from .grids import btf_grid_size, exact_grid_weights, grid_directions, grid_taps
from .btf_atlas import AtlasLayout, dithered_levels, level_weights, pack, prefilter, unpack
from .sampling import texel_closest, tile_coordinates, units

#: Product name of the prepared atlas in a bundle (``precompute.bundle.products.btf_grid``).
GRID_PRODUCT = "btf_grid"
#: How the CPU twin reads the grid images (the node group: "closest" or "mipmap").
BTF_INTERPOLATIONS = ("closest", "linear", "mipmap", "trilinear")

#: Floor of the coverage that un-premultiplies the BTF colour (holes: colour and coverage are both ~0).
BTF_MIN_ALPHA = 1e-4


@dataclass(frozen=True, eq=False)
class BTFCloth:
    """A BTF resampled onto regular light × view grids: what the "BTF Cloth" node group samples.

    Light and view directions in the tangent frame are mapped to the disk by
    :func:`hemisphere_to_grid`; the BTF is resampled (with
    :func:`precompute.measure.btf.sample`, the barycentric interpolation over the
    stored directions) at the nodes of a G_l×G_l light grid and a G_v×G_v
    view grid over [−1, 1]². Per pixel the nodes evaluate a bilinear blend
    over the 4 light nodes around l × a bilinear blend over the 4 view nodes
    around v = 16 image reads; both blends are continuous in the directions,
    so a slowly rotating light or camera shows no popping.

    Attributes
    ----------
    tiles : (G_v², G_l²+1, R, R, 4) float32
        ``tiles[view node, light node]``: RGB in 1/sr without cos θ_l,
        premultiplied, A = coverage. Light node G_l² (the extra column) holds
        per view node the response to a uniform unit sky,
        ``A_rgb = ∫ BTF cos θ_l dω`` (quadrature over the stored lights), and
        the coverage.
    grid_lights, grid_views : int
        G_l, G_v.
    levels : tuple of (G_v², G_l²+1, R_k, R_k, 4) float32
        The pre-filtered levels (:func:`~precompute.shading.btf_atlas.prefilter`),
        level 0 = ``tiles``; computed from ``tiles`` when not given (a bundle's
        ``btf_grid`` product gives the stored ones).

    Shading, per pixel with tile coordinate ``t = fract(uv · tiling)``:

    * ``F, α`` = the 16-tap blend at t: ``"closest"`` reads the level-0 texel
      containing t, ``"linear"`` reads level 0 bilinearly with periodic wrap,
      ``"mipmap"`` reads the texel containing t on one of the levels ⌊λ⌋ and
      ⌊λ⌋ + 1 of the pixel's footprint λ, dithered by their weights
      (:func:`~precompute.shading.btf_atlas.dithered_levels`) — what the node
      group does; ``"trilinear"`` blends both levels in every pixel
      (:func:`~precompute.shading.btf_atlas.level_weights`: the dither's
      average, the node group's before issue 16's tap budget);
    * ``c = tint · (Σ_lights E · max(l_z, 0) · F + ambient · A_rgb)`` (premultiplied);
    * coverage α (from the view taps of the extra column); with hole
      strength s, ``α_s = 1 − s·(1 − α)``;
    * pixel = ``α_s · c / max(α, 1e-4) + (1 − α_s) · background`` — for s = 1
      exactly ``c + (1 − α) · background``.
    """

    tiles: np.ndarray
    grid_lights: int
    grid_views: int
    levels: tuple = ()

    def __post_init__(self):
        if not self.levels:
            object.__setattr__(self, "levels", prefilter(self.tiles))
        elif self.levels[0] is not self.tiles:
            raise InputError("BTF levels must start with the tiles themselves")

    @property
    def resolution(self) -> int:
        """R, pixels per side of each image."""
        return int(self.tiles.shape[2])

    @property
    def layout(self) -> AtlasLayout:
        """Where :meth:`atlas` puts each level of each image."""
        return AtlasLayout(self.grid_lights, self.grid_views, self.resolution, len(self.levels))

    @classmethod
    def from_atlas(cls, atlas, layout: AtlasLayout) -> "BTFCloth":
        """The model stored in an :meth:`atlas` image of ``layout`` (InputError for a wrong shape)."""
        levels = unpack(atlas, layout)
        return cls(tiles=levels[0], grid_lights=layout.grid_lights, grid_views=layout.grid_views, levels=levels)

    @classmethod
    def from_btf(cls, btf, grid: Optional[int] = None, grid_views: Optional[int] = None) -> "BTFCloth":
        """Resample ``btf`` (:class:`precompute.measure.btf.BTF`); G defaults to :func:`btf_grid_size`.

        Node (view j, light i) is the barycentric blend of
        :func:`precompute.measure.btf.sample` over the ≤ 3 × 3 stored images
        around the node's directions, evaluated at every texel centre (where
        sample's bilinear read is the texel itself) — done here as one blend
        of whole images per stored pair instead of per pixel.
        """
        r = btf.resolution
        gl = int(grid) if grid is not None else btf_grid_size(len(btf.lights), r)
        gv = int(grid_views) if grid_views is not None else (
            int(grid) if grid is not None else btf_grid_size(len(btf.views), r))
        if gl < 2 or gv < 2:
            raise InputError(f"BTF grids need at least 2 nodes per side, got {gl} and {gv}")
        dl, dv = grid_directions(gl), grid_directions(gv)
        lights = np.asarray(btf.lights)
        li, lw = direction_weights(btf, "lights", dl)  # (G_l²,3)
        vi, vw = direction_weights(btf, "views", dv)  # (G_v²,3)
        images = btf.images
        # Ambient and coverage per stored view: the quadrature over the stored lights (read at themselves).
        up = np.flatnonzero(lights[:, 2] > 0)
        si, sw = direction_weights(btf, "lights", lights[up])
        solid = (4.0 if btf.sphere else 2.0) * np.pi / len(lights)
        c_rgb = np.zeros(len(lights))
        c_alpha = np.zeros(len(lights))
        np.add.at(c_rgb, si.ravel(), (sw * lights[up, 2, None]).ravel() * solid)
        np.add.at(c_alpha, si.ravel(), sw.ravel() / max(len(up), 1))
        amb = np.empty(images.shape[:1] + images.shape[2:], np.float64)  # (V,R,R,4)
        amb[..., :3] = np.einsum("l,vlyxc->vyxc", c_rgb, images[..., :3], optimize=True)
        amb[..., 3] = np.einsum("l,vlyx->vyx", c_alpha, images[..., 3], optimize=True)
        tiles = np.zeros((len(dv), len(dl) + 1, r, r, 4), np.float64)
        for b in range(vi.shape[1]):
            for a in range(li.shape[1]):
                w = vw[:, b, None] * lw[None, :, a]  # (G_v², G_l²)
                if np.any(w > 0):
                    tiles[:, :-1] += w[..., None, None, None] * images[vi[:, b, None], li[None, :, a]]
            tiles[:, -1] += vw[:, b, None, None, None] * amb[vi[:, b]]
        return cls(tiles=tiles.astype(np.float32), grid_lights=gl, grid_views=gv)

    @classmethod
    def from_brdf(cls, table, grid: Optional[int] = None, grid_views: Optional[int] = None, *,
                  sphere: bool = False, exact: bool = False) -> "BTFCloth":
        """The BRDF level of a mesh tile in the same form: its BRDF table as a BTF of 1×1-pixel images.

        A BTF image's mean over the tile is the BRDF sample of the same pair
        (thesis 6.1; ``precompute.measure.btf``: RGB premultiplied, passing rays count
        0, as in the BRDF), so the table (``Bundle.brdf``: lights (L,3),
        views (V,3), values (L,V,3), transparency (V,)) is the BTF with one
        pixel per image, RGB = the BRDF value, A = coverage = 1 − transparency
        of the view. Resampled like :meth:`from_btf`; with the near level's
        grids the light and view taps are the same, so the BRDF level shaded
        by :meth:`shade` is the tile average of the BTF model up to the
        difference between the two simulated tables (holes included: the
        pixel is ``c + (1 − α)·background`` on both levels). G defaults to
        :func:`btf_grid_size` of the table's direction counts.

        ``exact=True`` (the BRDF level of heightfield cloth, whose near level
        is no BTF): instead of resampling, the node values are fitted with
        :func:`exact_grid_weights` (separately over lights and views, the
        taps being a tensor product), so :meth:`lookup` gives back the table
        at every stored pair and blends smoothly between; the ambient column
        is the same quadrature over the stored lights. G defaults to
        ``2·btf_grid_size − 1`` (half the node spacing; the atlas of 1×1
        images stays small). Hemisphere tables only.
        """
        lights = np.asarray(table.lights, dtype=np.float64)
        views = np.asarray(table.views, dtype=np.float64)
        values = np.asarray(table.values, dtype=np.float32)
        if values.shape != (len(lights), len(views), 3):
            raise InputError(f"BRDF table values must be (L={len(lights)}, V={len(views)}, 3), got {values.shape}")
        trans = getattr(table, "transparency", None)
        trans = np.zeros(len(views), np.float32) if trans is None else np.asarray(trans, dtype=np.float32)
        if exact:
            return cls._fit_brdf(lights, views, values, trans, grid, grid_views, sphere)
        images = np.empty((len(views), len(lights), 1, 1, 4), np.float32)
        images[..., :3] = values.transpose(1, 0, 2)[:, :, None, None, :]
        images[..., 3] = np.clip(1.0 - trans, 0.0, 1.0)[:, None, None, None]
        as_btf = BTF(lights=lights, views=views, images=images, bounces=int(getattr(table, "bounces", 0)),
                            sphere=bool(sphere))
        gl = int(grid) if grid is not None else btf_grid_size(len(lights), 1)
        gv = int(grid_views) if grid_views is not None else (
            int(grid) if grid is not None else btf_grid_size(len(views), 1))
        return cls.from_btf(as_btf, gl, gv)

    @classmethod
    def _fit_brdf(cls, lights, views, values, trans, grid, grid_views, sphere) -> "BTFCloth":
        if sphere or (lights[:, 2] <= 0).any() or (views[:, 2] <= 0).any():
            raise InputError("an exact BRDF level needs a hemisphere table (all directions above the horizon)")
        gl = int(grid) if grid is not None else 2 * btf_grid_size(len(lights), 1) - 1
        gv = int(grid_views) if grid_views is not None else (
            int(grid) if grid is not None else 2 * btf_grid_size(len(views), 1) - 1)
        if gl < 2 or gv < 2:
            raise InputError(f"BRDF-level grids need at least 2 nodes per side, got {gl} and {gv}")
        if gl * gl < len(lights) or gv * gv < len(views):
            raise InputError(f"grids {gl}² and {gv}² have fewer nodes than the table's {len(lights)} lights and "
                             f"{len(views)} views")
        al, av = exact_grid_weights(lights, gl), exact_grid_weights(views, gv)
        vals = values.astype(np.float64)
        tiles = np.zeros((gv * gv, gl * gl + 1, 1, 1, 4), np.float32)
        tiles[:, :-1, 0, 0, :3] = np.einsum("jv,il,lvc->jic", av, al, vals)
        # Ambient response: the quadrature of from_btf over the stored lights, at the fitted view nodes.
        solid = 2.0 * np.pi / len(lights)
        tiles[:, -1, 0, 0, :3] = solid * np.einsum("jv,l,lvc->jc", av, lights[:, 2], vals)
        tiles[:, :, 0, 0, 3] = np.clip(av @ (1.0 - trans.astype(np.float64)), 0.0, 1.0)[:, None]
        return cls(tiles=tiles, grid_lights=gl, grid_views=gv)

    @classmethod
    def from_bundle(cls, b, grid: Optional[int] = None, grid_views: Optional[int] = None) -> "BTFCloth":
        """From a bundle: its prepared ``btf_grid`` product when the grids match, else its ``btf`` resampled.

        BundleError for a bundle without a btf product or with a broken atlas.
        """
        prepared = b.products.get(GRID_PRODUCT)
        if prepared is not None:
            gl = int(grid) if grid is not None else int(prepared["grid_lights"])
            gv = int(grid_views) if grid_views is not None else (int(grid) if grid is not None
                                                                   else int(prepared["grid_views"]))
            if (gl, gv) == (int(prepared["grid_lights"]), int(prepared["grid_views"])):
                return b.product(GRID_PRODUCT)
        try:
            btf = b.btf
        except (BundleError, InputError) as e:
            if str(e).startswith(str(b.path)):
                raise
            # e.g. an atlas that does not hold the manifest's views × lights (reported without the bundle)
            raise BundleError(f"{b.path}: the btf product is inconsistent ({e})") from None
        return cls.from_btf(btf, grid, grid_views)

    def atlas(self) -> np.ndarray:
        """The image the node group samples: :attr:`layout`'s shape + (4,) float32, bottom-up.

        Cell (view node j, light node i) has its lower-left corner at
        x = i·C_w, y = j·C_h; in it each level with a one-texel periodic
        border (:func:`~precompute.shading.btf_atlas.pack`). With one level
        this is the plain atlas of (R+2)² cells.
        """
        return pack(self.levels, self.layout)

    # -- sampling ---------------------------------------------------------------------------------------------

    def _read(self, level: int, vidx, lidx, t, interpolation: str) -> np.ndarray:
        """Texel reads of level ``level`` of images (vidx, lidx) (...) at tile coordinates t (...,2) → (...,4)."""
        lev = self.levels[level]
        rk = lev.shape[2]
        if interpolation != "linear":
            return lev[vidx, lidx, texel_closest(t[..., 1], rk), texel_closest(t[..., 0], rk)].astype(np.float64)
        x, y = t[..., 0] * rk - 0.5, t[..., 1] * rk - 0.5
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0)[..., None], (y - y0)[..., None]
        xs = np.mod([x0, x0 + 1], rk).astype(np.int64)
        ys = np.mod([y0, y0 + 1], rk).astype(np.int64)
        px = [[lev[vidx, lidx, ys[i], xs[j]].astype(np.float64) for j in (0, 1)] for i in (0, 1)]
        return (px[0][0] * (1 - fx) + px[0][1] * fx) * (1 - fy) + (px[1][0] * (1 - fx) + px[1][1] * fx) * fy

    def _level_blend(self, t, interpolation: str, lod):
        """[(level, weight (...,1))] the reads are blended with (one level unless ``"mipmap"``)."""
        if interpolation not in BTF_INTERPOLATIONS:
            raise InputError(f"interpolation must be one of {BTF_INTERPOLATIONS}, got {interpolation!r}")
        if interpolation not in ("mipmap", "trilinear"):
            return [(0, np.ones(t.shape[:-1] + (1,)))]
        if lod is None:
            raise InputError(f"{interpolation} sampling needs the footprint level (lod)")
        if interpolation == "mipmap":
            k = dithered_levels(lod, t, [lev.shape[2] for lev in self.levels])
            return [(j, (k == j)[..., None].astype(np.float64)) for j in np.unique(k)]
        k0, w = level_weights(np.broadcast_to(lod, t.shape[:-1]), len(self.levels))
        out = []
        for k in range(len(self.levels)):
            wk = np.where(k0 == k, 1.0 - w, 0.0) + np.where(k0 + 1 == k, w, 0.0)
            if np.any(wk > 0):
                out.append((k, wk[..., None]))
        return out

    def lookup(self, uv, light, view, *, tiling: float = 1.0, interpolation: str = "closest",
               lod=None) -> np.ndarray:
        """The 16-tap blend F (RGB, premultiplied) and coverage: (...,4) float64 at garment UVs (...,2).

        ``light`` and ``view`` are (3,) or per-pixel (...,3) directions in the
        tangent frame (normalized here); ``lod`` the footprint level λ (scalar
        or (...)) for ``"mipmap"`` (:func:`~precompute.shading.btf_atlas.footprint_lod`).
        """
        t = tile_coordinates(uv, tiling)
        lead = t.shape[:-1]
        l = np.broadcast_to(units(light), lead + (3,))
        v = np.broadcast_to(units(view), lead + (3,))
        li, lw = grid_taps(l, self.grid_lights)
        vi, vw = grid_taps(v, self.grid_views)
        extra = self.tiles.shape[1] - 1
        out = np.zeros(lead + (4,))
        for k, wk in self._level_blend(t, interpolation, lod):
            for c in range(4):
                for a in range(4):
                    w = (lw[..., a] * vw[..., c])[..., None]
                    out[..., :3] += wk * w * self._read(k, vi[..., c], li[..., a], t, interpolation)[..., :3]
                out[..., 3:] += wk * vw[..., c, None] * self._read(k, vi[..., c], extra, t, interpolation)[..., 3:]
        return out

    def ambient_response(self, uv, view, *, tiling: float = 1.0, interpolation: str = "closest",
                         lod=None) -> np.ndarray:
        """A_rgb (...,3) float64: radiance toward ``view`` under a uniform sky of radiance 1."""
        t = tile_coordinates(uv, tiling)
        v = np.broadcast_to(units(view), t.shape[:-1] + (3,))
        vi, vw = grid_taps(v, self.grid_views)
        extra = self.tiles.shape[1] - 1
        out = np.zeros(t.shape[:-1] + (3,))
        for k, wk in self._level_blend(t, interpolation, lod):
            for c in range(4):
                out += wk * vw[..., c, None] * self._read(k, vi[..., c], extra, t, interpolation)[..., :3]
        return out

    def shade(self, uv, light, view, irradiance=(1.0, 1.0, 1.0), *, tiling: float = 1.0, strength: float = 1.0,
              tint=(1.0, 1.0, 1.0), ambient=(0.0, 0.0, 0.0), background=(0.0, 0.0, 0.0),
              interpolation: str = "closest", lod=None) -> np.ndarray:
        """Pixel radiance (...,3) float64 for one light: the cloth composited over ``background`` (class docstring)."""
        return self.shade_lights(uv, [(light, irradiance)], view, tiling=tiling, strength=strength, tint=tint,
                                 ambient=ambient, background=background, interpolation=interpolation, lod=lod)

    def shade_lights(self, uv, lights, view, *, tiling: float = 1.0, strength: float = 1.0,
                     tint=(1.0, 1.0, 1.0), ambient=(0.0, 0.0, 0.0), background=(0.0, 0.0, 0.0),
                     interpolation: str = "closest", lod=None) -> np.ndarray:
        """Pixel radiance (...,3) float64 for several lights, what the Per-Light output sums.

        ``lights`` is a sequence of (direction, irradiance): (3,) or (...,3)
        tangent-frame directions toward the light and (3,) or (...,3) linear
        RGB irradiance (facing the light, shadows included); ``view`` (3,)
        or (...,3); ``background`` (3,) or (...,3).
        """
        opts = dict(tiling=tiling, interpolation=interpolation, lod=lod)
        rgb = np.asarray(ambient, dtype=np.float64) * self.ambient_response(uv, view, **opts)
        alpha = None
        for light, irradiance in lights:
            fa = self.lookup(uv, light, view, **opts)
            cos = np.maximum(units(light)[..., 2:3], 0.0)
            rgb = rgb + np.asarray(irradiance, dtype=np.float64) * cos * fa[..., :3]
            alpha = fa[..., 3:]
        if alpha is None:
            alpha = self.lookup(uv, (0.0, 0.0, 1.0), view, **opts)[..., 3:]
        c = np.asarray(tint, dtype=np.float64) * rgb
        a_s = 1.0 - float(strength) * (1.0 - alpha)
        return a_s * c / np.maximum(alpha, BTF_MIN_ALPHA) + (1.0 - a_s) * np.asarray(background, dtype=np.float64)

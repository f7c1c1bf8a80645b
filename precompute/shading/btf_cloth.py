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
from ..measure.btf import BTF, sample as sample_btf
from .grids import btf_grid_size, exact_grid_weights, grid_directions, grid_taps
from .sampling import sample, tile_coordinates, unit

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

    Shading, per pixel with tile coordinate ``t = fract(uv · tiling)``:

    * ``F, α`` = the 16-tap blend at t (``"closest"`` texel or ``"linear"``
      with periodic wrap inside each image);
    * ``c = tint · (E · max(l_z, 0) · F + ambient · A_rgb)`` (premultiplied);
    * coverage α (from the view taps of the extra column); with hole
      strength s, ``α_s = 1 − s·(1 − α)``;
    * pixel = ``α_s · c / max(α, 1e-4) + (1 − α_s) · background`` — for s = 1
      exactly ``c + (1 − α) · background``.
    """

    tiles: np.ndarray
    grid_lights: int
    grid_views: int

    @property
    def resolution(self) -> int:
        """R, pixels per side of each image."""
        return int(self.tiles.shape[2])

    @classmethod
    def from_btf(cls, btf, grid: Optional[int] = None, grid_views: Optional[int] = None) -> "BTFCloth":
        """Resample ``btf`` (:class:`precompute.measure.btf.BTF`); G defaults to :func:`btf_grid_size`."""
        r = btf.resolution
        gl = int(grid) if grid is not None else btf_grid_size(len(btf.lights), r)
        gv = int(grid_views) if grid_views is not None else (
            int(grid) if grid is not None else btf_grid_size(len(btf.views), r))
        if gl < 2 or gv < 2:
            raise InputError(f"BTF grids need at least 2 nodes per side, got {gl} and {gv}")
        dl, dv = grid_directions(gl), grid_directions(gv)
        centres = (np.arange(r) + 0.5) / r
        uv = np.stack(np.meshgrid(centres, centres), axis=-1)  # (R,R,2) bottom-up rows
        uvl = np.broadcast_to(uv, (len(dl), r, r, 2))
        lights = np.asarray(btf.lights)
        up = lights[:, 2] > 0
        solid = (4.0 if btf.sphere else 2.0) * np.pi / len(lights)
        uvs = np.broadcast_to(uv, (int(up.sum()), r, r, 2))
        tiles = np.zeros((len(dv), len(dl) + 1, r, r, 4), np.float32)
        for j, v in enumerate(dv):
            tiles[j, :-1] = sample_btf(btf, uvl, dl[:, None, None, :], v)
            stored = sample_btf(btf, uvs, lights[up][:, None, None, :], v).astype(np.float64)
            amb = solid * np.einsum("l,lyxc->yxc", lights[up, 2], stored[..., :3])
            tiles[j, -1, ..., :3] = amb
            tiles[j, -1, ..., 3] = stored[..., 3].mean(axis=0)
        return cls(tiles=tiles, grid_lights=gl, grid_views=gv)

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
        """From a bundle's ``btf`` product (BundleError for a bundle without one or a broken atlas)."""
        try:
            btf = b.btf
        except (BundleError, InputError) as e:
            if str(e).startswith(str(b.path)):
                raise
            # e.g. an atlas that does not hold the manifest's views × lights (reported without the bundle)
            raise BundleError(f"{b.path}: the btf product is inconsistent ({e})") from None
        return cls.from_btf(btf, grid, grid_views)

    def atlas(self) -> np.ndarray:
        """The image the node group samples: (G_v²·(R+2), (G_l²+1)·(R+2), 4) float32, bottom-up.

        Tile (view node j, light node i) is the block of rows j·P … j·P+P−1
        and columns i·P … i·P+P−1, P = R + 2: the image with a one-texel
        periodic border (so Linear sampling wraps inside each image).
        """
        nv, nl, r = self.tiles.shape[0], self.tiles.shape[1], self.resolution
        p = r + 2
        padded = np.pad(self.tiles, ((0, 0), (0, 0), (1, 1), (1, 1), (0, 0)), mode="wrap")
        return np.ascontiguousarray(padded.transpose(0, 2, 1, 3, 4).reshape(nv * p, nl * p, 4))

    def lookup(self, uv, light, view, *, tiling: float = 1.0, interpolation: str = "closest") -> np.ndarray:
        """The 16-tap blend F (RGB, premultiplied) and coverage: (...,4) float64 at garment UVs (...,2).

        ``light`` and ``view`` are (3,) directions in the tangent frame (normalized here).
        """
        l, v = unit(light), unit(view)
        t = tile_coordinates(uv, tiling)
        li, lw = grid_taps(l, self.grid_lights)
        vi, vw = grid_taps(v, self.grid_views)
        rgb = 0.0
        for a in range(4):
            for c in range(4):
                w = lw[a] * vw[c]
                rgb = rgb + w * sample(self.tiles[vi[c], li[a], ..., :3].astype(np.float64), t, interpolation)
        extra = self.tiles.shape[1] - 1
        alpha = sum(vw[c] * sample(self.tiles[vi[c], extra, ..., 3:].astype(np.float64), t, interpolation)
                    for c in range(4))
        return np.concatenate([rgb, alpha], axis=-1)

    def ambient_response(self, uv, view, *, tiling: float = 1.0, interpolation: str = "closest") -> np.ndarray:
        """A_rgb (...,3) float64: radiance toward ``view`` under a uniform sky of radiance 1."""
        v = unit(view)
        t = tile_coordinates(uv, tiling)
        vi, vw = grid_taps(v, self.grid_views)
        extra = self.tiles.shape[1] - 1
        return sum(vw[c] * sample(self.tiles[vi[c], extra, ..., :3].astype(np.float64), t, interpolation)
                   for c in range(4))

    def shade(self, uv, light, view, irradiance=(1.0, 1.0, 1.0), *, tiling: float = 1.0, strength: float = 1.0,
              tint=(1.0, 1.0, 1.0), ambient=(0.0, 0.0, 0.0), background=(0.0, 0.0, 0.0),
              interpolation: str = "closest") -> np.ndarray:
        """Pixel radiance (...,3) float64: the cloth composited over ``background`` (see the class docstring)."""
        l = unit(light)
        fa = self.lookup(uv, light, view, tiling=tiling, interpolation=interpolation)
        amb = self.ambient_response(uv, view, tiling=tiling, interpolation=interpolation)
        e = np.asarray(irradiance, dtype=np.float64)
        c = np.asarray(tint, dtype=np.float64) * (e * max(l[2], 0.0) * fa[..., :3]
                                                  + np.asarray(ambient, dtype=np.float64) * amb)
        alpha = fa[..., 3:]
        a_s = 1.0 - float(strength) * (1.0 - alpha)
        return a_s * c / np.maximum(alpha, BTF_MIN_ALPHA) + (1.0 - a_s) * np.asarray(background, dtype=np.float64)

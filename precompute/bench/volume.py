"""Knit-volume benchmark: ``python -m precompute.bench volume``.

Measures (best of ``repeat`` runs, one process) on a fibre-level jersey
tile (2 plies × 12 fibres, 48 strands):

* the 128 × 128 × 8 volume with every mip level — segments, voxelization,
  directions, opacity, materials, roles, levels down to 1×1×1; target ≤ 2 s
  (thesis 9.4: about half an hour on a 1 GHz Athlon);
* the shadow fractions of level 0, 32 directions each from 128 traced
  ones; target ≤ 3 s (thesis: another 10 minutes);
* for information, the shadows of the coarser levels and the optional
  scattering pass (16 rays, 2 orders) of level 1.
"""

from __future__ import annotations

import sys

from ..geometry.knit import KnitSpec, build_knit
from ..geometry.yarn import YarnSpec
from ..volume import VolumeSettings, scatter_factors, shadow_directions, shadow_fractions
from ..volume.build import volume_levels
from .timing import best_of, targets_line

__all__ = ["TARGETS", "run_volume", "print_volume"]

#: Targets in seconds.
TARGETS = {"volume_s": 2.0, "shadows_s": 3.0}
#: The benchmark tile's yarn.
YARN = YarnSpec(plies=2, ply_twist=4.0, fibres_per_ply=12, fibre_twist=6.0)
WORKLOAD = "jersey 1 x 2 stitches, 2 plies x 12 fibres"


def _tile():
    return build_knit(KnitSpec(stitch="jersey", stitch_width=1.0, stitch_height=0.8, loop_depth=0.3,
                               yarn_radius=0.12, rows=2), YARN, name="bench")


def run_volume(repeat: int = 3) -> dict:
    """Knit-volume figures as a dict (seconds, sizes, ratios to the targets)."""
    tile = _tile()
    settings = VolumeSettings()
    shape = settings.shape

    def volume():
        seg, bounds, _, levels = volume_levels(tile, shape)
        return bounds, levels, len(seg.start)

    t_vol, (bounds, levels, n_seg) = best_of(volume, repeat)
    directions = shadow_directions(settings.shadow_directions)
    t_sh, frac = best_of(lambda: shadow_fractions(levels[0], bounds, directions, settings.shadow_rays), repeat)
    t_rest, _ = best_of(lambda: [shadow_fractions(lv, bounds, directions, settings.shadow_rays)
                                 for lv in levels[1:]], 1)
    lv1 = levels[1].with_(shadow=shadow_fractions(levels[1], bounds, directions, settings.shadow_rays))
    t_sc, _ = best_of(lambda: scatter_factors(lv1, bounds, directions, albedo=0.5, rays=16, bounces=2), 1)
    return {
        "workload": WORKLOAD,
        "strands": len(tile.strands),
        "segments": n_seg,
        "size": [shape[2], shape[1], shape[0]],
        "levels": len(levels),
        "volume_s": t_vol,
        "shadows_s": t_sh,
        "shadows_coarser_levels_s": t_rest,
        "scatter_level1_s": t_sc,
        "mean_opacity": float(levels[0].opacity.mean()),
        "mean_shadow": float(frac.mean()),
        "ratio_to_target": {"volume": t_vol / TARGETS["volume_s"], "shadows": t_sh / TARGETS["shadows_s"]},
        "targets": {
            "128x128x8 volume with every mip level <= 2 s": t_vol <= TARGETS["volume_s"],
            "shadows 32 from 128 directions <= 3 s": t_sh <= TARGETS["shadows_s"],
        },
    }


def print_volume(res: dict, out=sys.stdout) -> None:
    """Human-readable report of :func:`run_volume`."""
    x, y, z = res["size"]
    print(f"volume: {res['workload']}: {res['strands']} strands, {res['segments']:,} segments", file=out)
    print(f"  {x}×{y}×{z} volume, {res['levels']} levels:  {res['volume_s']:.3f} s  "
          f"({res['ratio_to_target']['volume']:.2f} of the 2 s target)", file=out)
    print(f"  shadows 32 from 128 directions (level 0):  {res['shadows_s']:.3f} s  "
          f"({res['ratio_to_target']['shadows']:.2f} of the 3 s target)", file=out)
    print(f"  shadows of the coarser levels:  {res['shadows_coarser_levels_s']:.3f} s;  "
          f"scattering of level 1 (16 rays, 2 orders):  {res['scatter_level1_s']:.2f} s", file=out)
    print(f"  mean opacity {res['mean_opacity']:.3f}, mean shadow fraction {res['mean_shadow']:.3f}", file=out)
    print("  " + targets_line(res["targets"]), file=out)

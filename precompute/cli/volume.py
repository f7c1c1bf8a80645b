"""``volume PRESET.toml --out K.loom``: the knit volume of a knit (or weave) preset (thesis chapter 9).

Voxelizes the preset's strands into an X×Y×Z grid (``--size``, default the
preset's ``[volume]`` table or 128 128 8), builds every mip level, the
shadow fractions (``--shadow-directions`` stored, each from
``--shadow-rays`` traced) and optionally the scattering pass
(``--scatter``); ``--chart`` stores a stitch colour chart (PNG or TOML)
whose palette is the preset's ``[[materials]]``. The bundle holds the
``volume`` and ``mesh_materials`` products (docs/bundle-format.md).
"""

from __future__ import annotations

from .. import presets
from ..bake.jobs import load_preset
from ..bake.volume import bake_volume, volume_settings
from ..bundle import check_output
from ..core.errors import InputError
from .options import add_common, add_output, job_written, progress
from .reports import print_mesh_summary

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``volume`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("volume", help="the knit volume of a knit preset: directions, opacity, shadows (thesis 9)")
    p.add_argument("preset", metavar="PRESET.toml", help="knit (or weave) preset file or bundled preset name")
    add_output(p)
    p.add_argument("--size", type=int, nargs=3, metavar=("X", "Y", "Z"),
                   help="voxels over one period in x and y, and layers in z (default: [volume] or 128 128 8)")
    p.add_argument("--shadow-directions", type=int, metavar="S", help="stored shadow directions (default 32)")
    p.add_argument("--shadow-rays", type=int, metavar="R",
                   help="traced directions each stored one averages (default 128)")
    p.add_argument("--scatter", action="store_true", default=None,
                   help="also the view-independent scattering pass (thesis 9.3.3)")
    p.add_argument("--scatter-rays", type=int, metavar="N", help="Monte-Carlo directions per voxel and bounce")
    p.add_argument("--chart", metavar="CHART.png|CHART.toml",
                   help="stitch colour chart (one pixel per stitch, or a TOML matrix of palette indices)")
    add_common(p)


def run(args) -> int:
    """Check the flags, build the volume and write the bundle; returns the exit status."""
    out = check_output(args.out, args.force)  # before loading or building anything
    preset = load_preset(presets.find(args.preset))
    size = args.size
    if size is not None and min(size) < 1:
        raise InputError(f"--size must be at least 1 voxel on each axis, got {' '.join(map(str, size))}")
    settings = volume_settings(preset, resolution=None if size is None else (size[0], size[1]),
                               layers=None if size is None else size[2],
                               shadow_directions=args.shadow_directions, shadow_rays=args.shadow_rays,
                               scatter=args.scatter, scatter_rays=args.scatter_rays)
    path = bake_volume(preset, out, settings=settings, chart=args.chart, force=args.force, progress=progress(args),
                       max_memory=args.max_memory)
    job_written()
    print_mesh_summary(path, args.quiet)
    return 0

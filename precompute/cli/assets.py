"""``assets [PRESET…] --out-dir DIR [--scale F] [--local N | --scheduler URL] [--resume] [--force]``: the asset library.

Bakes the presets (default: every shipped one) through the batch into
``DIR/bundles/`` and writes ``DIR/Loomlight Cloth.blend`` (one ready material
per preset, marked as an asset, with a preview rendered by Blender) and
``DIR/blender_assets.cats.txt`` (catalogs Woven / Knitted / Heightfield)
— :mod:`precompute.library`. ``make assets`` runs it on ``assets/``. Needs
``bpy`` (the PyPI module) for the .blend; ``dask[distributed]`` for the bake.
Prints one line per material and exits 0; a user error prints one line
and exits 2 with no .blend or catalog file written or replaced.
"""

from __future__ import annotations

from .. import presets
from ..library import PREVIEW_SIZE, build_library
from .options import progress

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``assets`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("assets", help="bake presets and write the Blender asset library of cloth (needs bpy)")
    p.add_argument("presets", nargs="*", metavar="PRESET.toml",
                   help="preset files or bundled preset names (default: every shipped preset)")
    p.add_argument("--out-dir", required=True, metavar="DIR", help="the library folder (e.g. assets)")
    p.add_argument("--scale", type=float, default=1.0, metavar="F",
                   help="sample counts × F, in (0, 1]: a quick, coarse library for tests (default 1)")
    p.add_argument("--no-bake", dest="bake", action="store_false",
                   help="use the bundles already in DIR/bundles instead of baking")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--local", type=int, metavar="N", help="local cluster of N worker processes (default 2)")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a running dask scheduler (a farm)")
    p.add_argument("--resume", action="store_true", help="keep bundles (and blocks) baked by an earlier run")
    p.add_argument("--force", action="store_true", help="bake every bundle afresh, replacing those there")
    p.add_argument("--threads", type=int, metavar="N", help="ray tracing threads per bake task")
    p.add_argument("--preview-size", type=int, default=PREVIEW_SIZE, metavar="PX",
                   help=f"preview side in pixels, 16..512 (default {PREVIEW_SIZE})")
    p.add_argument("--samples", type=int, default=8, help="EEVEE samples per preview, 1..256 (default 8)")
    p.add_argument("--sheet", metavar="PREVIEWS.png", help="also write the previews side by side into a PNG")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--progress-format", choices=("bar", "json", "none"), default="bar",
                   help="progress on stderr: a bar, JSON lines, or nothing")


def run(args) -> int:
    """Build the library and print what it holds; returns the exit status."""
    files = args.presets or [str(p) for p in presets.bundled()]
    result = build_library(files, args.out_dir, scale=args.scale, bake=args.bake, workers=args.local,
                           scheduler=args.scheduler, resume=args.resume, force=args.force, threads=args.threads,
                           preview_size=args.preview_size, samples=args.samples, sheet=args.sheet,
                           progress=progress(args))
    for a in result.assets:
        print(f"{a['catalog']:<12} {a['level']:<11} {a['material'] or a['name']}  ({a['bundle']})")
    print(f"wrote {result.blend}: {len(result.assets)} materials, catalogs in {result.catalogs.name} "
          f"({result.seconds:.1f} s)")
    return 0

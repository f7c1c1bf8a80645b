"""``btf --mesh TILE.ply --out NAME.loom``: the BTF of a periodic mesh tile (thesis 7.4.2)."""

from __future__ import annotations

from ..core.errors import InputError
from .options import add_common, add_mesh, add_micro_brdf, add_output, check_micro_brdf
from .tile_jobs import run_mesh_job

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``btf`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("btf", help="the BTF of a periodic mesh tile (thesis 7.4.2)")
    add_mesh(p, directions=True)
    p.add_argument("--views", type=int, default=40, help="view directions (default 40)")
    p.add_argument("--lights", type=int, default=40, help="light directions (default 40)")
    p.add_argument("--res", type=int, default=64, help="pixels per side of each image (default 64)")
    add_micro_brdf(p)
    add_output(p)
    add_common(p)


def run(args) -> int:
    """Check the flags and bake the BTF; returns the exit status."""
    if args.lights < 1 or args.views < 1 or args.res < 1:
        raise InputError("--lights, --views and --res must be at least 1")
    check_micro_brdf(args)
    return run_mesh_job(args, ("btf",), {"btf_views": args.views, "btf_lights": args.lights,
                                         "btf_resolution": args.res})

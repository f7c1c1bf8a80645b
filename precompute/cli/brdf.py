"""``brdf``: the BRDF table of a height image (``--heightfield``) or the BRDF/BSDF of a mesh tile (``--mesh``)."""

from __future__ import annotations

from ..core.errors import InputError
from .options import add_common, add_heightfield, add_mesh, add_micro_brdf, add_output, check_micro_brdf
from .tile_jobs import image_job, run_image_job, run_mesh_job

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``brdf`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("brdf", help="the BRDF (or BSDF) table of a heightfield image or a periodic mesh tile")
    add_heightfield(p, required=False)
    add_mesh(p, directions=False)
    p.add_argument("--lights", type=int, default=16, help="light directions of the table (default 16)")
    p.add_argument("--views", type=int, default=16, help="view directions of the table (default 16)")
    add_micro_brdf(p)
    add_output(p)
    add_common(p)


def run(args) -> int:
    """Check the flags, bake the table of the one tile given; returns the exit status."""
    if args.lights < 1 or args.views < 1:
        raise InputError("--lights and --views must be at least 1")
    check_micro_brdf(args)
    if args.mesh is not None and args.heightfield is not None:
        raise InputError("--mesh and --heightfield are mutually exclusive: give one tile")
    if args.mesh is not None:
        return run_mesh_job(args, ("brdf",), {"brdf_lights": args.lights, "brdf_views": args.views})
    if args.heightfield is None or args.extent is None:
        raise InputError("give a tile: --heightfield FILE --extent X Y, or --mesh TILE.ply --period X Y")
    if args.sphere:
        raise InputError("--sphere (a BSDF) needs a mesh tile: a heightfield has no transmission")
    materials = [(tuple(args.albedo), args.ks, args.exponent, args.lobe)]
    job = image_job(args, ("visibility", "shadow_ellipses", "brdf"), materials,
                    {"brdf_lights": args.lights, "brdf_views": args.views, "bounces": args.bounces})
    return run_image_job(job, args)

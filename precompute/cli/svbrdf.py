"""``svbrdf IN.loom --out OUT.loom``: fit the SVBRDF of thesis chapter 8 to a mesh bundle's tile.

The tile is rebuilt from the bundle's provenance (its preset or mesh file),
the samples are acquired through the BTF's ray grid (or taken from the
bundle's BTF when its directions are the ones asked for), the lobes and the
view table are fitted for every mip level, and OUT.loom is the input with
the ``svbrdf`` product added (docs/bundle-format.md).
"""

from __future__ import annotations

import math
import time

from .. import bundle
from ..bake import svbrdf as stage
from ..core.errors import InputError
from ..fitting import DEFAULT_RESOLUTION, DEFAULT_SUPERSAMPLE, FitSettings, level_count
from .options import add_common, add_output, job_written, progress

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``svbrdf`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("svbrdf", help="fit a spatially varying BRDF with mip levels to a mesh bundle (thesis 8)")
    p.add_argument("bundle", metavar="IN.loom", help="a mesh bundle (weave, knit or mesh tile)")
    p.add_argument("--lobes", type=int, choices=(1, 2), default=2, help="Lafortune lobes per entry (default 2)")
    p.add_argument("--resolution", type=int, default=DEFAULT_RESOLUTION,
                   help=f"sampling points per side, a power of two (default {DEFAULT_RESOLUTION})")
    p.add_argument("--views", type=int, help="view directions (default: the bundle's BTF's, else 32)")
    p.add_argument("--lights", type=int, help="light directions (default: the bundle's BTF's, else 32)")
    p.add_argument("--supersample", type=int, default=DEFAULT_SUPERSAMPLE,
                   help=f"rays per point side for the coverage (default {DEFAULT_SUPERSAMPLE})")
    p.add_argument("--threshold", type=float, default=0.1,
                   help="stop alternating lobes and table when T changes less than this on average (default 0.1)")
    p.add_argument("--no-table", action="store_true", help="fit the lobes alone, T = 1 (the ablation of Fig. 8.6)")
    add_output(p)
    add_common(p)


def check_args(args) -> None:
    """One-line :class:`InputError` for bad flags, before anything is read."""
    level_count(args.resolution)
    for flag, v in (("--views", args.views), ("--lights", args.lights), ("--supersample", args.supersample)):
        if v is not None and v < 1:
            raise InputError(f"{flag} must be at least 1, got {v}")
    if not (math.isfinite(args.threshold) and args.threshold > 0):
        raise InputError(f"--threshold must be a positive number, got {args.threshold}")
    if args.threads is not None and args.threads < 1:
        raise InputError("--threads must be at least 1")


def run(args) -> int:
    """Check, acquire, fit and write; returns the exit status."""
    check_args(args)
    out = bundle.check_output(args.out, args.force)
    b = bundle.open(args.bundle)
    if not b.is_mesh:
        stage.source_tile(b)  # raises the heightfield error
    views, lights = stage.direction_counts(b, args.views, args.lights, args.resolution)
    est = stage.check_svbrdf_memory(args.resolution, views, lights, args.supersample, args.max_memory)
    settings = FitSettings(lobes=args.lobes, threshold=float(args.threshold), use_table=not args.no_table,
                           threads=args.threads)
    prog = progress(args)
    t0 = time.perf_counter()
    sv = stage.svbrdf_from_bundle(b, resolution=args.resolution, views=args.views, lights=args.lights,
                                  supersample=args.supersample, settings=settings, threads=args.threads,
                                  progress=prog)
    seconds = time.perf_counter() - t0
    extra = {"statistics": stage.fit_statistics(sv), "timings": {"svbrdf": seconds},
             "settings": {"lobes": args.lobes, "resolution": args.resolution, "views": len(sv.views),
                          "lights": len(sv.lights), "supersample": args.supersample,
                          "threshold": float(args.threshold), "table": not args.no_table,
                          "memory_estimate": est}}
    path = stage.write_with_svbrdf(b, out, sv, extra, force=args.force, progress=prog)
    job_written()
    if not args.quiet:
        for k, lv in enumerate(sv.levels):
            s = lv.stats
            print(f"level {k}: {lv.resolution}x{lv.resolution}, RMSE {100 * s.rmse_fit:.1f} % of the mean against "
                  f"its group means ({100 * s.rmse:.1f} % against every point's samples), {s.iterations} "
                  f"alternations, {s.clamped} clamped, {s.albedo_over_one} with albedo > 1, {s.empty} empty")
    print(f"wrote {path}; SVBRDF {sv.resolution}² with {len(sv.levels)} levels ({sv.entries} entries), "
          f"{sv.n_lobes} lobe{'s' if sv.n_lobes > 1 else ''}, {len(sv.views)} views × {len(sv.lights)} lights, "
          f"{seconds:.1f} s")
    return 0

"""Bake jobs made from command-line tiles: a height image (``visibility``, ``brdf``) or a mesh file (``brdf --mesh``, ``btf``)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from .. import bake as pipeline, bundle, presets, tilefiles
from ..core.errors import InputError
from ..geometry import heightfields
from ..surfaces import prepare_mesh
from .options import job_written, progress
from .reports import print_mesh_summary, print_summary

__all__ = ["image_job", "run_image_job", "run_mesh_job"]


def image_job(args, products, materials, settings_overrides) -> pipeline.BakeJob:
    """The bake job of ``--heightfield FILE --extent X Y`` (and the direction flags).

    Parameters
    ----------
    args : argparse.Namespace
    products : tuple of str
        Products to bake.
    materials : list of tuple
        ``(albedo, ks, exponent, lobe)`` of the one material.
    settings_overrides : dict
        :class:`~precompute.presets.BakeSettings` fields beyond the direction set.
    """
    settings = presets.BakeSettings().replace(
        directions=args.directions, direction_domain=args.domain, direction_method=args.method,
        **settings_overrides,
    )
    # The memory estimate from the image's header, before its pixels are read.
    rows, cols, _ = heightfields.image_info(args.heightfield)
    pipeline.check_tile_memory(rows, cols, settings, products, any(m[1] > 0 for m in materials), args.max_memory)
    tile = heightfields.from_image(args.heightfield, tuple(args.extent), height_scale=args.height_scale,
                                   periodic=args.periodic)
    return pipeline.BakeJob(
        name=Path(args.out).stem, height=tile.height, extent=tuple(tile.extent), periodic=tile.periodic,
        material_ids=tile.material * 0, materials=materials, settings=settings, products=products,
        source={"heightfield_file": str(Path(args.heightfield).absolute()), "height_scale": args.height_scale},
    )


def run_image_job(job, args) -> int:
    """Bake a job made from a height image and print the summary."""
    path = pipeline.run_job(job, args.out, force=args.force, progress=progress(args),
                            max_memory=args.max_memory, threads=args.threads)
    job_written()
    print_summary(path, args.quiet)
    return 0


def run_mesh_job(args, products, overrides) -> int:
    """Read, check and bake a mesh tile given by --mesh (brdf, btf); print the summary."""
    for flag, v in (("--resolution", args.resolution), ("--rays", args.rays)):
        if v < 1:
            raise InputError(f"{flag} must be at least 1")
    if args.max_edge is not None and not (math.isfinite(args.max_edge) and args.max_edge > 0):
        raise InputError("--max-edge must be a positive number")
    if args.seed < 0:
        raise InputError("--seed must be >= 0")
    bundle.check_output(args.out, args.force)
    mesh = tilefiles.read_mesh(args.mesh, period=tuple(args.period) if args.period is not None else None)
    if mesh.period is None:
        raise InputError(f"{args.mesh}: the file records no period; give --period X Y")
    try:
        mesh, warnings = prepare_mesh(mesh)
    except InputError as exc:  # name the file: the mesh's name is only its stem
        raise InputError(f"{args.mesh}: {exc}") from None
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    if mesh.material_count > 1:
        print(f"warning: the mesh has {mesh.material_count} materials; --albedo/--ks/--exponent apply to all "
              f"of them (per-material micro BRDFs come from a preset)", file=sys.stderr)
    material = (tuple(args.albedo), args.ks, args.exponent, args.lobe)
    settings = presets.BakeSettings().replace(
        directions=args.directions, direction_domain=args.domain, direction_method=args.method,
        bounces=args.bounces, seed=args.seed, **overrides,
    )
    job = pipeline.MeshBakeJob(
        name=Path(args.out).stem, mesh=mesh, materials=[material] * max(1, mesh.material_count),
        settings=settings, products=tuple(products), discretization=args.discretization,
        resolution=args.resolution, max_edge=args.max_edge, sampling=args.sampling, sphere=args.sphere,
        rays=args.rays,
        source={"mesh_file": str(Path(args.mesh).absolute())}, surface_products=bool(args.products),
    )
    path = pipeline.run_mesh_job(job, args.out, force=args.force, progress=progress(args),
                                 max_memory=args.max_memory, threads=args.threads)
    job_written()
    print_mesh_summary(path, args.quiet)
    return 0

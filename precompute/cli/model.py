"""The ``model`` and ``preview`` commands of ``python -m precompute``.

``model PRESET --out TILE.ply|TILE.obj [--strands TILE.json] [--heightfield FILE.exr --res N] [--force]``
    builds the preset's geometry and writes the mesh (with its period, see
    ``docs/tile-files.md``), optionally the strands as JSON and the
    rasterized heightfield as a float EXR (channels ``height`` and
    ``material``). Every output is built first and then written together:
    an error leaves nothing, and existing files are refused without
    ``--force``.

``preview PRESET --out TILE.png [--size 256] [--samples 16] [--force]``
    renders a 3 × 3 patch of the tile with Cycles (:mod:`precompute.cli.preview`,
    needs ``bpy``).

Registered by :func:`add_commands`, which :mod:`precompute.cli` calls.
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from ..core.errors import InputError

__all__ = ["add_commands", "cmd_model", "cmd_preview", "RES_DEFAULT"]

#: Default heightfield texels along x for ``model --heightfield``.
RES_DEFAULT = 256
_RES_MIN, _RES_MAX = 4, 4096


def add_commands(sub) -> dict:
    """Add the ``model`` and ``preview`` parsers to ``sub`` (argparse subparsers).

    Returns
    -------
    dict
        ``{"model": cmd_model, "preview": cmd_preview}``.
    """
    p = sub.add_parser("model", help="write a preset's tile geometry: mesh (PLY/OBJ), strands (JSON), heightfield (EXR)")
    p.add_argument("preset", metavar="PRESET.toml", help="preset file or bundled preset name")
    p.add_argument("--out", required=True, metavar="TILE.ply|TILE.obj", help="mesh file to write (OBJ adds TILE.obj.json)")
    p.add_argument("--strands", metavar="TILE.json", help="also write the strands as JSON (weave and knit presets)")
    p.add_argument("--heightfield", metavar="FILE.exr", help="also write the rasterized heightfield (float EXR)")
    p.add_argument("--res", type=int, metavar="N",
                   help=f"heightfield texels along x (default {RES_DEFAULT}; rows follow the period's aspect)")
    p.add_argument("--force", action="store_true", help="replace existing outputs")

    p = sub.add_parser("preview", help="render a 3x3 patch of a preset's tile with Cycles (needs bpy)")
    p.add_argument("preset", metavar="PRESET.toml", help="preset file or bundled preset name")
    p.add_argument("--out", required=True, metavar="TILE.png", help="PNG to write")
    p.add_argument("--size", type=int, default=256, help="picture width and height in pixels (default 256)")
    p.add_argument("--samples", type=int, default=16, help="Cycles samples per pixel (default 16)")
    p.add_argument("--force", action="store_true", help="replace an existing picture")
    return {"model": cmd_model, "preview": cmd_preview}


@contextmanager
def _quiet():
    """Send what C code writes to stdout and stderr to the null device (Python exceptions still propagate)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved + [null]:
            os.close(fd)


def _refuse_existing(paths, force: bool) -> None:
    if force:
        return
    existing = [str(p) for p in paths if p.exists()]
    if existing:
        raise InputError(f"{', '.join(existing)} already exist{'s' if len(existing) == 1 else ''}; "
                         f"use --force to replace")


def _check_outputs(args):
    """(mesh path, [every output path]) after checking suffixes and collisions."""
    from ..tilefiles import MESH_SUFFIXES, sidecar_path

    out = Path(args.out)
    if out.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(f"--out {out}: unknown mesh format {out.suffix or '(no suffix)'!r}; use .ply or .obj")
    paths = [out] + ([sidecar_path(out)] if out.suffix.lower() == ".obj" else [])
    if args.strands:
        if Path(args.strands).suffix.lower() != ".json":
            raise InputError(f"--strands {args.strands}: the strands file must end in .json")
        paths.append(Path(args.strands))
    if args.heightfield:
        if Path(args.heightfield).suffix.lower() != ".exr":
            raise InputError(f"--heightfield {args.heightfield}: the heightfield file must end in .exr")
        paths.append(Path(args.heightfield))
    elif args.res is not None:
        raise InputError("--res needs --heightfield")
    if args.res is not None and not _RES_MIN <= args.res <= _RES_MAX:
        raise InputError(f"--res must be in {_RES_MIN}..{_RES_MAX}, got {args.res}")
    resolved = [p.resolve() for p in paths]
    if len(set(resolved)) != len(resolved):
        raise InputError("--out, --strands and --heightfield must be different files")
    for p in paths:
        if not p.parent.is_dir():
            raise InputError(f"cannot write {p}: no such folder {p.parent}")
    _refuse_existing(paths, args.force)
    return out, paths


def _fmt(x: float) -> str:
    return f"{float(x):.6g}"


def cmd_model(args) -> int:
    """``python -m precompute model``: see the module docstring."""
    from .. import tilefiles as meshio, presets
    from ..core.images import write_image

    out, _ = _check_outputs(args)
    t0 = time.perf_counter()
    preset = presets.load(presets.find(args.preset))
    cloth = None
    if preset.kind == "heightfield":
        if args.strands:
            raise InputError(f"--strands: preset {preset.name!r} is a heightfield preset, it has no strands")
        if args.res is not None:
            res = preset.heightfield.resolution
            raise InputError(f"--res: preset {preset.name!r} is a heightfield preset with its own resolution "
                             f"{res[0]}×{res[1]} (H×W); leave --res out")
        mesh = preset.mesh()
    elif preset.kind == "tile":
        if args.strands:
            raise InputError(f"--strands: preset {preset.name!r} is a mesh-file tile, it has no strands")
        mesh = preset.mesh()
    else:
        cloth = preset.cloth()
        mesh = preset.mesh(cloth)
    files = {}
    if out.suffix.lower() == ".ply":
        files[out] = meshio.ply_bytes(mesh)
    else:
        files[out], files[meshio.sidecar_path(out)] = meshio.obj_bytes(mesh)
    if args.strands:
        files[Path(args.strands)] = meshio.strands_bytes(cloth)
    raster_note = ""
    hf = None
    if args.heightfield:
        if preset.kind == "heightfield":
            hf = preset.tile()
            raster_note = f"{hf.resolution[0]}×{hf.resolution[1]} texels (the preset's own heightfield)"
            multi = 0.0
        else:
            from ..geometry.rasterize import rasterize

            px, py = (float(c) for c in mesh.period)
            w = args.res if args.res is not None else RES_DEFAULT
            h = max(_RES_MIN, int(round(w * py / px)))
            result = rasterize(mesh, (h, w))
            hf, multi = result.tile, float(result.multi_crossing)
            raster_note = (f"{h}×{w} texels, {multi * 100:.1f}% of them crossed more than twice "
                           f"(multi-crossing {multi:.4f})")
    with meshio.Staging() as stage:
        for path, data in files.items():
            stage.write_bytes(path, data)
        if hf is not None:
            import numpy as np

            tmp = stage.temp(Path(args.heightfield))
            data = np.stack([hf.height, hf.material.astype(np.float64)], axis=-1)
            write_image(str(tmp), data, dtype="float", channels=("height", "material"), attributes={
                "loomlight:extent": f"{_fmt(hf.extent[0])} {_fmt(hf.extent[1])}",
                "loomlight:multi_crossing": float(multi),
                "loomlight:materials": ", ".join(preset.material_names),
            })
    elapsed = time.perf_counter() - t0
    n_strands = 0 if cloth is None else len(cloth.strands) or len(cloth.yarns)
    period = "none" if mesh.period is None else f"{_fmt(mesh.period[0])} × {_fmt(mesh.period[1])}"
    strands_note = "" if cloth is None else f"{n_strands} strands, "
    print(f"wrote {out}: {preset.kind} tile {preset.name!r}, {mesh.n_faces} triangles, {mesh.n_vertices} vertices, "
          f"{strands_note}period {period}, {len(preset.materials)} material{'s' if len(preset.materials) != 1 else ''} "
          f"({elapsed:.2f} s)")
    if args.strands:
        print(f"wrote {args.strands}: {n_strands} strands")
    if args.heightfield:
        print(f"wrote {args.heightfield}: {raster_note}")
    return 0


def cmd_preview(args) -> int:
    """``python -m precompute preview``: see the module docstring."""
    from .. import presets
    from . import preview

    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise InputError(f"--out {out}: the preview is a PNG; use a .png file name")
    if not out.parent.is_dir():
        raise InputError(f"cannot write {out}: no such folder {out.parent}")
    if not 16 <= args.size <= 2048:
        raise InputError(f"--size must be in 16..2048, got {args.size}")
    if not 1 <= args.samples <= 4096:
        raise InputError(f"--samples must be in 1..4096, got {args.samples}")
    _refuse_existing([out], args.force)
    t0 = time.perf_counter()
    preset = presets.load(presets.find(args.preset))
    with _quiet():  # Blender logs (colour management, Cycles) would clutter stdout and the one-line errors
        preview._bpy()  # fail before building the mesh when bpy is missing
    mesh = preset.mesh()
    with _quiet():
        preview.render(mesh, preset.materials, out, size=args.size, samples=args.samples, seed=preset.bake.seed)
    print(f"wrote {out}: {args.size}×{args.size} Cycles preview of {preset.name!r}, "
          f"{mesh.n_faces} triangles × {preview.TILES ** 2 if mesh.period is not None else 1} tiles, "
          f"{args.samples} samples ({time.perf_counter() - t0:.2f} s)")
    return 0

"""``model PRESET|DRAFT.wif [--out TILE.ply|TILE.obj] [--strands TILE.json] [--heightfield FILE.exr --res N]
[--report] [--force]``.

Builds the preset's geometry (or the weave of a WIF draft) and writes the
mesh (with its period, see ``docs/tile-files.md``), optionally the strands as
JSON and the rasterized heightfield as a float EXR (channels ``height`` and
``material``). ``--report`` prints the textile figures of a weave or knit
(:meth:`~precompute.presets.Preset.textile_report`: cover factor from above
and at 45°, crimp, yarn aspect ratio, loop length, tightness factor, areal
density); with ``--report`` alone nothing is written. Every
output is built first and then written together, atomically (temporary
siblings flushed and renamed at the end): an error or a full disk leaves
nothing and the old files as they were, and existing files are refused
without ``--force``. An output that is a symlink is written through.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import presets, tilefiles
from ..core import atomic
from ..core.errors import InputError
from ..core.images import write_image
from ..geometry.rasterize import rasterize
from ..geometry.textile import tightness_factor
from ..tilefiles import MESH_SUFFIXES, sidecar_path
from .options import refuse_existing

__all__ = ["add_parser", "run", "RES_DEFAULT"]

#: Default heightfield texels along x for ``model --heightfield``.
RES_DEFAULT = 256
_RES_MIN, _RES_MAX = 4, 4096


def add_parser(sub) -> None:
    """Add the ``model`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("model", help="write a preset's tile geometry: mesh (PLY/OBJ), strands (JSON), heightfield (EXR)")
    p.add_argument("preset", metavar="PRESET.toml", help="preset file, bundled preset name or WIF weaving draft")
    p.add_argument("--out", metavar="TILE.ply|TILE.obj",
                   help="mesh file to write (OBJ adds TILE.obj.json)")
    p.add_argument("--report", action="store_true",
                   help="print the textile figures: cover, crimp, yarn aspect, tightness, areal density")
    p.add_argument("--strands", metavar="TILE.json", help="also write the strands as JSON (weave and knit presets)")
    p.add_argument("--heightfield", metavar="FILE.exr", help="also write the rasterized heightfield (float EXR)")
    p.add_argument("--res", type=int, metavar="N",
                   help=f"heightfield texels along x (default {RES_DEFAULT}; rows follow the period's aspect)")
    p.add_argument("--force", action="store_true", help="replace existing outputs")


def _check_outputs(args):
    """(mesh path or None, [every output path]) after checking suffixes and collisions."""
    if args.out is None:
        if args.strands or args.heightfield:
            raise InputError("--strands and --heightfield need --out")
        if not args.report:
            raise InputError("give --out TILE.ply|TILE.obj, --report, or both")
        if args.res is not None:
            raise InputError("--res needs --heightfield")
        return None, []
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
        atomic.check_file(p)  # a symlink is written through; a dangling one needs its folder
    refuse_existing(paths, args.force)
    return out, paths


def _fmt(x: float) -> str:
    return f"{float(x):.6g}"


def run(args) -> int:
    """Build the preset's geometry and write every output together; returns the exit status."""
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
    if args.report:
        if cloth is None:
            raise InputError(f"--report: preset {preset.name!r} is a {preset.kind} preset; the textile figures "
                             f"need yarns (a weave or knit preset)")
        report = preset.textile_report(cloth)
    if out is None:
        _print_report(preset, report)
        return 0
    files = {}
    if out.suffix.lower() == ".ply":
        files[out] = tilefiles.ply_bytes(mesh)
    else:
        files[out], files[tilefiles.sidecar_path(out)] = tilefiles.obj_bytes(mesh)
    if args.strands:
        files[Path(args.strands)] = tilefiles.strands_bytes(cloth)
    raster_note = ""
    hf = None
    if args.heightfield:
        if preset.kind == "heightfield":
            hf = preset.tile()
            raster_note = f"{hf.resolution[0]}×{hf.resolution[1]} texels (the preset's own heightfield)"
            multi = 0.0
        else:
            px, py = (float(c) for c in mesh.period)
            w = args.res if args.res is not None else RES_DEFAULT
            h = max(_RES_MIN, int(round(w * py / px)))
            result = rasterize(mesh, (h, w))
            hf, multi = result.tile, float(result.multi_crossing)
            raster_note = (f"{h}×{w} texels, {multi * 100:.1f}% of them crossed more than twice "
                           f"(multi-crossing {multi:.4f})")
    with tilefiles.Staging() as stage:
        for path, data in files.items():
            stage.write_bytes(path, data)
        if hf is not None:
            data = np.stack([hf.height, hf.material.astype(np.float64)], axis=-1)
            attributes = {
                "loomlight:extent": f"{_fmt(hf.extent[0])} {_fmt(hf.extent[1])}",
                "loomlight:multi_crossing": float(multi),
                "loomlight:materials": ", ".join(preset.material_names),
            }
            stage.write_with(Path(args.heightfield), lambda tmp: write_image(
                str(tmp), data, dtype="float", channels=("height", "material"), attributes=attributes))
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
    if args.report:
        _print_report(preset, report)
    return 0


def _print_report(preset, report) -> None:
    """The textile figures of ``preset``, one per line."""
    units = "metres (textile units)" if preset.units == "m" else "tile units"
    print(f"{preset.kind} {preset.name!r}, lengths in {units}:")
    for line in report.lines():
        print(f"  {line}")
    knit = None if preset.textile is None else preset.textile.knit
    if knit is not None and knit.loop_length_mm is not None and preset.textile.yarn.tex_value is not None:
        nominal = tightness_factor(preset.textile.yarn.tex_value, knit.loop_length_mm)
        print(f"  given stitch length: {knit.loop_length_mm:g} mm (nominal tightness factor {nominal:.3f})")

"""Command line: ``python -m precompute <command> …``.

Commands: ``bake`` (a preset into a bundle), ``visibility`` and ``brdf`` (a
heightfield image into a bundle; ``brdf --mesh`` and ``btf`` a periodic
mesh tile), ``inspect`` (describe a bundle),
``contact-sheet`` (a PNG of a bundle's maps). User errors print one line
``error: …`` on stderr and exit with status 2, writing nothing; a cancelled
job (SIGINT/SIGTERM) exits with 130, also writing nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import math
import signal
import sys
import time
from pathlib import Path
from typing import Optional

from .. import __version__
from ..core.errors import CancelledError, LoomlightError

EXIT_USER_ERROR = 2
EXIT_CANCELLED = 130


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) instead of usage dumps."""

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(EXIT_USER_ERROR, f"error: {self.prog}: {message}\n")


class ProgressPrinter:
    """The CLI's progress callback: a bar on a terminal, lines in logs, or JSON lines.

    Parameters
    ----------
    mode : {"bar", "json", "none"}
    stream : file
    """

    def __init__(self, mode: str = "bar", stream=None):
        self.mode = mode
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last_t = 0.0
        self._last_f = -1.0
        self._started = time.perf_counter()

    def __call__(self, fraction: float, message: str) -> None:
        if self.mode == "none":
            return
        now = time.perf_counter()
        final = fraction >= 1.0
        if self.mode == "json":
            if final or fraction == 0.0 or now - self._last_t > 0.2:
                self.stream.write(json.dumps({"fraction": round(fraction, 4), "message": message}) + "\n")
                self.stream.flush()
                self._last_t = now
            return
        if self.tty:
            if final or now - self._last_t > 0.1:
                width = 30
                fill = int(round(fraction * width))
                line = f"\r[{'#' * fill}{'.' * (width - fill)}] {fraction * 100:5.1f}%  {message[:50]:<50}"
                self.stream.write(line + ("\n" if final else ""))
                self.stream.flush()
                self._last_t = now
        elif final or fraction - self._last_f >= 0.1:
            self.stream.write(f"[{fraction * 100:5.1f}%] {message} ({now - self._started:.1f} s)\n")
            self.stream.flush()
            self._last_f = fraction


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--progress-format", choices=("bar", "json", "none"), default="bar",
                   help="progress on stderr: a bar, JSON lines (for the Blender add-on), or nothing")
    p.add_argument("--max-memory", type=float, metavar="GIB",
                   help="memory budget in GiB (default: 80%% of the memory available)")
    p.add_argument("--threads", type=int, metavar="N", help="ray tracing threads (default: all CPUs)")


def _add_output(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="NAME.loom", help="bundle directory to write")
    p.add_argument("--force", action="store_true", help="replace an existing bundle")


def _add_heightfield(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument("--heightfield", required=required, metavar="FILE",
                   help="height image (EXR heights in scene units; PNG/TIFF scaled by --height-scale)")
    p.add_argument("--extent", required=required, type=float, nargs=2, metavar=("X", "Y"),
                   help="tile size in scene units")
    p.add_argument("--height-scale", type=float, default=1.0, help="multiply the image values (default 1)")
    p.add_argument("--directions", type=int, default=128, help="number of directions (default 128)")
    p.add_argument("--domain", choices=("sphere", "hemisphere"), default="sphere",
                   help="direction set over the sphere or the upper hemisphere")
    p.add_argument("--method", choices=("fibonacci", "hammersley"), default="fibonacci")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--periodic", dest="periodic", action="store_true", default=True,
                   help="the tile repeats (default)")
    g.add_argument("--no-periodic", dest="periodic", action="store_false", help="an isolated tile")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m precompute``."""
    ap = _Parser(prog="python -m precompute", description="Loomlight's precompute backend (no Blender needed).")
    ap.add_argument("--version", action="version", version=f"loomlight {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("bake", help="bake a preset into a bundle")
    p.add_argument("preset", metavar="PRESET.toml")
    _add_output(p)
    p.add_argument("--contact-sheet", metavar="PNG", help="also write a contact sheet of the baked maps")
    _add_common(p)

    p = sub.add_parser("visibility", help="visibility textures and shadows of a heightfield image")
    _add_heightfield(p)
    _add_output(p)
    _add_common(p)

    p = sub.add_parser("brdf", help="the BRDF (or BSDF) table of a heightfield image or a periodic mesh tile")
    _add_heightfield(p, required=False)
    _add_mesh(p, directions=False)
    p.add_argument("--lights", type=int, default=16, help="light directions of the table (default 16)")
    p.add_argument("--views", type=int, default=16, help="view directions of the table (default 16)")
    _add_micro_brdf(p)
    _add_output(p)
    _add_common(p)

    p = sub.add_parser("btf", help="the BTF of a periodic mesh tile (thesis 7.4.2)")
    _add_mesh(p, directions=True)
    p.add_argument("--views", type=int, default=40, help="view directions (default 40)")
    p.add_argument("--lights", type=int, default=40, help="light directions (default 40)")
    p.add_argument("--res", type=int, default=64, help="pixels per side of each image (default 64)")
    _add_micro_brdf(p)
    _add_output(p)
    _add_common(p)

    p = sub.add_parser("inspect", help="describe a bundle")
    p.add_argument("bundle", metavar="NAME.loom")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("contact-sheet", help="write a PNG contact sheet of a bundle's maps")
    p.add_argument("bundle", metavar="NAME.loom")
    p.add_argument("--out", required=True, metavar="PNG")
    from . import model as cli_model  # the model and preview commands
    COMMANDS.update(cli_model.add_commands(sub))
    return ap


def _progress(args) -> Optional[ProgressPrinter]:
    if getattr(args, "quiet", False):
        return None
    return ProgressPrinter(getattr(args, "progress_format", "bar"))


def _image_job(args, products, materials, settings_overrides):
    from .. import bake as pipeline, presets
    from ..geometry import heightfields

    tile = heightfields.from_image(args.heightfield, tuple(args.extent), height_scale=args.height_scale,
                                   periodic=args.periodic)
    settings = presets.BakeSettings().replace(
        directions=args.directions, direction_domain=args.domain, direction_method=args.method,
        **settings_overrides,
    )
    name = Path(args.out).stem
    return pipeline.BakeJob(
        name=name, height=tile.height, extent=tuple(tile.extent), periodic=tile.periodic,
        material_ids=tile.material * 0, materials=materials, settings=settings, products=products,
        source={"heightfield_file": str(Path(args.heightfield).absolute()), "height_scale": args.height_scale},
    )


def _summary_line(b) -> str:
    path = b.path
    s = b.summary()
    parts = [f"wrote {path}", _tile_words(s), f"{s['directions'].get('count')} directions",
             f"{s['bytes'] / 2**20:.1f} MiB"]
    agree = b.products.get("shadow_ellipses", {}).get("agreement")
    if agree:
        parts.append(f"ellipse vs interpolated shadows disagree on {agree['disagreement'] * 100:.1f}% of tests")
    return "; ".join(parts)


def _tile_words(s: dict) -> str:
    """``"128×128 texels"``, or for a mesh bundle its discretization (``"vertex table of N entries"``)."""
    t = s["tile"]
    rows, cols = t["resolution"][0], t["resolution"][-1]
    if s.get("kind") == "mesh" and t.get("discretization") == "vertices":
        return f"{t.get('faces', '?')} triangles, vertex table of {rows * cols} entries"
    if s.get("kind") == "mesh":
        return f"{t.get('faces', '?')} triangles, {rows}×{cols} atlas texels"
    return f"{rows}×{cols} texels"


def _print_summary(path: Path, quiet: bool) -> None:
    from .. import bundle

    b = bundle.open(path)
    print(_summary_line(b))
    if quiet:
        return
    t = b.manifest["provenance"]["timings"]
    print("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))
    ill = b.products.get("illumination")
    if ill:
        for i, m in enumerate(ill["maps"]):
            d = m["mean_direct"]
            tot = m["mean_total"]
            print(f"light {i} {tuple(round(x, 3) for x in m['light'])}: mean radiance direct "
                  f"{tuple(round(x, 4) for x in d)}, with {ill['bounces']} bounces {tuple(round(x, 4) for x in tot)}")


def cmd_bake(args) -> int:
    from .. import bake as pipeline

    prog = _progress(args)
    path = pipeline.bake_preset(args.preset, args.out, force=args.force, progress=prog,
                                max_memory=args.max_memory, threads=args.threads)
    _job_written()
    _print_summary(path, args.quiet)
    if args.contact_sheet:
        from ..bundle import contact_sheet

        contact_sheet.write(path, args.contact_sheet)
        print(f"wrote {args.contact_sheet}")
    return 0


def cmd_visibility(args) -> int:
    job = _image_job(args, ("visibility", "shadow_ellipses"), [((0.8, 0.8, 0.8), 0.0, 20.0, "phong")], {})
    return _run_image_job(job, args)


def _run_image_job(job, args) -> int:
    """Bake a job made from a height image and print the summary."""
    from .. import bake as pipeline

    path = pipeline.run_job(job, args.out, force=args.force, progress=_progress(args),
                            max_memory=args.max_memory, threads=args.threads)
    _job_written()
    _print_summary(path, args.quiet)
    return 0


def cmd_brdf(args) -> int:
    from ..core.errors import InputError

    if args.lights < 1 or args.views < 1:
        raise InputError("--lights and --views must be at least 1")
    if args.bounces < 0:
        raise InputError("--bounces must be >= 0")
    if not all(math.isfinite(x) for x in (*args.albedo, args.ks, args.exponent)):
        raise InputError("--albedo, --ks and --exponent must be finite numbers")
    if args.mesh is not None and args.heightfield is not None:
        raise InputError("--mesh and --heightfield are mutually exclusive: give one tile")
    if args.mesh is not None:
        return _run_mesh_job(args, ("brdf",), {"brdf_lights": args.lights, "brdf_views": args.views})
    if args.heightfield is None or args.extent is None:
        raise InputError("give a tile: --heightfield FILE --extent X Y, or --mesh TILE.ply --period X Y")
    if args.sphere:
        raise InputError("--sphere (a BSDF) needs a mesh tile: a heightfield has no transmission")
    materials = [(tuple(args.albedo), args.ks, args.exponent, args.lobe)]
    job = _image_job(args, ("visibility", "shadow_ellipses", "brdf"), materials,
                     {"brdf_lights": args.lights, "brdf_views": args.views, "bounces": args.bounces})
    return _run_image_job(job, args)


# ------------------------------------------------------------ mesh tiles (brdf --mesh, btf)
def _add_micro_brdf(p: argparse.ArgumentParser) -> None:
    p.add_argument("--albedo", type=float, nargs=3, default=(0.8, 0.8, 0.8), metavar=("R", "G", "B"))
    p.add_argument("--ks", type=float, default=0.0, help="specular coefficient of the micro BRDF")
    p.add_argument("--exponent", type=float, default=20.0, help="lobe exponent")
    p.add_argument("--lobe", choices=("phong", "blinn-phong"), default="phong")
    p.add_argument("--bounces", type=int, default=2, help="scattering bounces (default 2)")


def _add_mesh(p: argparse.ArgumentParser, directions: bool) -> None:
    required = directions  # btf: the mesh is the only tile; brdf: --mesh or --heightfield
    p.add_argument("--mesh", required=required, metavar="TILE.ply|TILE.obj",
                   help="periodic tile mesh (PLY or OBJ, see docs/tile-files.md)")
    p.add_argument("--period", type=float, nargs=2, metavar=("X", "Y"),
                   help="tile period in scene units (default: the one recorded in the file)")
    p.add_argument("--discretization", choices=("vertices", "atlas"), default="vertices",
                   help="surface samples of the indirect light: vertex table (default) or UV atlas")
    p.add_argument("--resolution", type=int, default=64, help="atlas texels per side (default 64)")
    p.add_argument("--max-edge", type=float, metavar="L",
                   help="vertex table: split mesh edges longer than L first")
    p.add_argument("--rays", type=int, default=64,
                   help="brdf: rays per side of the grid over one period per view (default 64)")
    p.add_argument("--sphere", action="store_true",
                   help="lights and views over the whole sphere: a BSDF with transmission")
    p.add_argument("--seed", type=int, default=0, help="jitter of the ray grid (default 0)")
    p.add_argument("--products", action="store_true",
                   help="also store the surface samples, their visibility and shadow fractions (bake always does)")
    if directions:
        p.add_argument("--directions", type=int, default=128, help="transport directions (default 128)")
        p.add_argument("--domain", choices=("sphere", "hemisphere"), default="sphere",
                       help="transport direction set over the sphere or the upper hemisphere")
        p.add_argument("--method", choices=("fibonacci", "hammersley"), default="fibonacci")


def _run_mesh_job(args, products, overrides) -> int:
    """Read, check and bake a mesh tile given by --mesh (brdf, btf); print the summary."""
    from .. import tilefiles as meshio, bake as pipeline, presets
    from ..core.errors import InputError
    from ..surfaces import prepare_mesh

    for flag, v in (("--resolution", args.resolution), ("--rays", args.rays)):
        if v < 1:
            raise InputError(f"{flag} must be at least 1")
    if args.max_edge is not None and not (math.isfinite(args.max_edge) and args.max_edge > 0):
        raise InputError("--max-edge must be a positive number")
    if args.seed < 0:
        raise InputError("--seed must be >= 0")
    pipeline.check_output(args.out, args.force)
    mesh = meshio.read_mesh(args.mesh, period=tuple(args.period) if args.period is not None else None)
    if mesh.period is None:
        raise InputError(f"{args.mesh}: the file records no period; give --period X Y")
    mesh, warnings = prepare_mesh(mesh)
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
        resolution=args.resolution, max_edge=args.max_edge, sphere=args.sphere, rays=args.rays,
        source={"mesh_file": str(Path(args.mesh).absolute())}, surface_products=bool(args.products),
    )
    path = pipeline.run_mesh_job(job, args.out, force=args.force, progress=_progress(args),
                                 max_memory=args.max_memory, threads=args.threads)
    _job_written()
    _print_mesh_summary(path, args.quiet)
    return 0


def _print_mesh_summary(path: Path, quiet: bool) -> None:
    from .. import bundle

    b = bundle.open(path)
    t = b.tile
    parts = [f"wrote {path}", f"mesh of {t['faces']} triangles, period {t['extent'][0]:g}×{t['extent'][1]:g}"]
    if "brdf" in b.products:
        p = b.products["brdf"]
        parts.append(f"{'BSDF' if p.get('sphere') else 'BRDF'} {len(p['lights'])}×{len(p['views'])}, "
                     f"transparency {min(p['transparency']):.3f}…{max(p['transparency']):.3f}")
    if "btf" in b.products:
        p = b.products["btf"]
        parts.append(f"BTF {len(p['views'])} views × {len(p['lights'])} lights at {p['resolution']}², "
                     f"mean coverage {p['mean_alpha']:.3f}")
    parts.append(f"{b.summary()['bytes'] / 2**20:.1f} MiB")
    print("; ".join(parts))
    if not quiet:
        tm = b.manifest["provenance"]["timings"]
        print("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in tm.items()))


def cmd_btf(args) -> int:
    from ..core.errors import InputError

    if args.lights < 1 or args.views < 1 or args.res < 1:
        raise InputError("--lights, --views and --res must be at least 1")
    if args.bounces < 0:
        raise InputError("--bounces must be >= 0")
    if not all(math.isfinite(x) for x in (*args.albedo, args.ks, args.exponent)):
        raise InputError("--albedo, --ks and --exponent must be finite numbers")
    return _run_mesh_job(args, ("btf",), {"btf_views": args.views, "btf_lights": args.lights,
                                          "btf_resolution": args.res})


def _short(v):
    """Long lists as their range, dicts of numbers rounded, for one readable line."""
    if isinstance(v, list) and len(v) > 4 and all(isinstance(x, (int, float)) for x in v):
        return f"[{len(v)} values, {min(v):g}…{max(v):g}]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {round(x, 4) if isinstance(x, float) else x}" for k, x in v.items()) + "}"
    return v


def cmd_inspect(args) -> int:
    from .. import bundle

    b = bundle.open(args.bundle)
    b.verify()
    s = b.summary()
    if args.json:
        print(json.dumps(s, indent=2, sort_keys=True))
        return 0
    print(f"{s['name']} ({s['kind']}, schema {s['schema']}) at {s['path']}")
    t = s["tile"]
    print(f"  tile: {_tile_words(s)}, extent {t['extent']}, "
          f"{'periodic' if t['periodic'] else 'not periodic'}")
    d = s["directions"]
    print(f"  directions: {d.get('count')} over the {d.get('domain')} ({d.get('method')})")
    if s["kind"] == "mesh":
        _print_mesh_inspect(b)
    for name, p in s["products"].items():
        extra = ", ".join(f"{k}={_short(v)}" for k, v in p.items() if k not in ("file", "files", "lobe_file", "materials"))
        print(f"  {name}" + (f": {extra}" if extra else ""))
    print(f"  size: {s['bytes'] / 2**20:.2f} MiB; made by loomlight {s['provenance'].get('version')}")
    return 0


def _print_mesh_inspect(b) -> None:
    """The mesh-specific lines of ``inspect``: mesh, surface samples, materials, shadow statistics."""
    t = b.tile
    print(f"  mesh: {t.get('vertices')} vertices, {t.get('faces')} triangles, z {_short(t.get('z_range'))}")
    p = b.products.get("surface")
    if p is not None:
        if p["kind"] == "atlas":
            print(f"  surface: atlas {p['shape'][0]}×{p['shape'][1]} texels, {p['samples']} samples")
        else:
            print(f"  surface: vertex table of {p['shape'][0]} entries "
                  f"(table images {p['layout']['table_width']} wide)")
    m = b.material
    print("  materials: " + ", ".join(
        f"{n} (albedo {', '.join(f'{x:.2f}' for x in a)}, ks {k:g}, n {e:g} {lobe})"
        for n, a, k, e, lobe in zip(m["names"], m["albedo"], m["specular"], m["exponent"], m["lobe"])))
    if "visibility" in b.products:
        st = b.manifest.get("statistics", {})
        v = b.products["visibility"]
        print(f"  visibility: {len(b.directions)} directions per sample, mean blocked fraction "
              f"{st.get('blocked_fraction_mean', float('nan')):.3f}, {v.get('capped', 0)} rays capped "
              f"at {v.get('max_reentries')} re-entries")


def cmd_contact_sheet(args) -> int:
    from ..bundle import contact_sheet

    contact_sheet.write(args.bundle, args.out)
    print(f"wrote {args.out}")
    return 0


COMMANDS = {
    "bake": cmd_bake, "visibility": cmd_visibility, "brdf": cmd_brdf, "btf": cmd_btf,
    "inspect": cmd_inspect, "contact-sheet": cmd_contact_sheet,
}


def _raise_cancel(signum, frame):
    raise CancelledError("cancelled")


def _job_written() -> None:
    """The bundle is in place: from now on SIGTERM just ends the process (no "cancelled" message)."""
    for s in (signal.SIGTERM,) + ((signal.SIGBREAK,) if hasattr(signal, "SIGBREAK") else ()):
        signal.signal(s, signal.SIG_DFL)


def main(argv=None) -> int:
    """Run the CLI; returns the exit status."""
    args = build_parser().parse_args(argv)
    # SIGTERM (and CTRL_BREAK on Windows, which the add-on sends) cancel the job.
    cancel_signals = [signal.SIGTERM] + ([signal.SIGBREAK] if hasattr(signal, "SIGBREAK") else [])
    old = {s: signal.signal(s, _raise_cancel) for s in cancel_signals}
    try:
        return COMMANDS[args.command](args)
    except CancelledError:
        print("cancelled; nothing written", file=sys.stderr)
        return EXIT_CANCELLED
    except KeyboardInterrupt:
        print("cancelled; nothing written", file=sys.stderr)
        return EXIT_CANCELLED
    except BrokenPipeError:
        # The reader went away (e.g. `inspect --json | head`): not an error.
        # Point stdout at /dev/null so the interpreter's final flush is quiet.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except LoomlightError as e:
        # One line, whatever the message holds (OpenImageIO errors span several).
        line = "; ".join(part.strip() for part in str(e).splitlines() if part.strip())
        print(f"error: {line}", file=sys.stderr)
        return EXIT_USER_ERROR
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)

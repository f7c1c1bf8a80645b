"""What several commands share: the one-line-error parser, common flags, the progress printer.

Also the exit statuses and :func:`job_written`, which every bake command
calls once its bundle is in place.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from typing import Optional

from ..core.errors import InputError
from ..core.signals import CANCEL_SIGNALS
from ..core.limits import MAX_BOUNCES, MAX_EXPONENT, memory_gib

__all__ = ["EXIT_USER_ERROR", "EXIT_CANCELLED", "OneLineParser", "ProgressPrinter", "progress",
           "budget_gib", "add_common", "add_output", "add_heightfield", "add_micro_brdf", "add_mesh",
           "check_micro_brdf", "refuse_existing", "job_written"]

EXIT_USER_ERROR = 2
EXIT_CANCELLED = 130


class OneLineParser(argparse.ArgumentParser):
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


def progress(args) -> Optional[ProgressPrinter]:
    """The progress callback the flags ask for (None with ``--quiet``)."""
    if getattr(args, "quiet", False):
        return None
    return ProgressPrinter(getattr(args, "progress_format", "bar"))


def budget_gib(text: str) -> float:
    """argparse type of ``--max-memory``: a finite number of GiB in ``(0, MAX_MEMORY_GIB]``."""
    try:
        return memory_gib(text, "the budget")
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_common(p: argparse.ArgumentParser) -> None:
    """``--quiet``, ``--progress-format``, ``--max-memory``, ``--threads`` of every bake command."""
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--progress-format", choices=("bar", "json", "none"), default="bar",
                   help="progress on stderr: a bar, JSON lines (for the Blender add-on), or nothing")
    p.add_argument("--max-memory", type=budget_gib, metavar="GIB",
                   help="memory budget in GiB (default: 80%% of the memory available)")
    p.add_argument("--threads", type=int, metavar="N", help="ray tracing threads (default: all CPUs)")


def add_output(p: argparse.ArgumentParser) -> None:
    """``--out NAME.loom`` and ``--force``."""
    p.add_argument("--out", required=True, metavar="NAME.loom", help="bundle directory to write")
    p.add_argument("--force", action="store_true", help="replace an existing bundle")


def add_heightfield(p: argparse.ArgumentParser, required: bool = True) -> None:
    """A tile from a height image and its direction set (``visibility``, ``brdf``)."""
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


def add_micro_brdf(p: argparse.ArgumentParser) -> None:
    """The one micro BRDF of an image or mesh tile given on the command line, and the bounces."""
    p.add_argument("--albedo", type=float, nargs=3, default=(0.8, 0.8, 0.8), metavar=("R", "G", "B"))
    p.add_argument("--ks", type=float, default=0.0, help="specular coefficient of the micro BRDF")
    p.add_argument("--exponent", type=float, default=20.0, help="lobe exponent")
    p.add_argument("--lobe", choices=("phong", "blinn-phong"), default="phong")
    p.add_argument("--bounces", type=int, default=2, help="scattering bounces (default 2)")


def add_mesh(p: argparse.ArgumentParser, directions: bool) -> None:
    """A periodic mesh tile and its surface samples (``brdf --mesh``, ``btf``).

    ``directions`` adds the transport direction set (``btf``; ``brdf`` has
    it from :func:`add_heightfield`) and makes ``--mesh`` required.
    """
    required = directions  # btf: the mesh is the only tile; brdf: --mesh or --heightfield
    p.add_argument("--mesh", required=required, metavar="TILE.ply|TILE.obj",
                   help="periodic tile mesh (PLY or OBJ, see docs/tile-files.md)")
    p.add_argument("--period", type=float, nargs=2, metavar=("X", "Y"),
                   help="tile period in scene units (default: the one recorded in the file)")
    p.add_argument("--discretization", choices=("vertices", "atlas"), default="vertices",
                   help="surface samples of the indirect light: vertex table (default) or UV atlas")
    p.add_argument("--resolution", type=int, default=64, help="atlas texels per side (default 64)")
    p.add_argument("--max-edge", type=float, metavar="L",
                   help="vertex table: split mesh edges longer than L first (replaces --sampling)")
    p.add_argument("--sampling", choices=("auto", "mesh"), default="auto",
                   help="surface samples: auto (default) splits edges whose normals turn > 30° and grows an atlas "
                        "that holds too few samples; mesh keeps the mesh's vertices and the asked atlas")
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


def check_micro_brdf(args) -> None:
    """Refuse ``--bounces`` outside 0..MAX_BOUNCES, non-finite micro BRDF numbers and an ``--exponent``
    over :data:`~precompute.core.limits.MAX_EXPONENT` (:class:`InputError`)."""
    if not 0 <= args.bounces <= MAX_BOUNCES:
        raise InputError(f"--bounces must be in 0..{MAX_BOUNCES}, got {args.bounces}")
    if not all(math.isfinite(x) for x in (*args.albedo, args.ks, args.exponent)):
        raise InputError("--albedo, --ks and --exponent must be finite numbers")
    if args.exponent > MAX_EXPONENT:
        raise InputError(f"--exponent must be at most {MAX_EXPONENT:g}, got {args.exponent:g}")


def refuse_existing(paths, force: bool) -> None:
    """Raise :class:`InputError` naming every path of ``paths`` that exists, unless ``force``."""
    if force:
        return
    existing = [str(p) for p in paths if p.exists()]
    if existing:
        raise InputError(f"{', '.join(existing)} already exist{'s' if len(existing) == 1 else ''}; "
                         f"use --force to replace")


def job_written() -> None:
    """The output is in place: a cancel is too late to undo it, so from now on SIGINT/SIGTERM are ignored.

    What is left (the summary, a contact sheet) is short; the command then
    exits 0 with every output whole, never 130 or killed with a bundle written.
    """
    for s in CANCEL_SIGNALS:
        signal.signal(s, signal.SIG_IGN)

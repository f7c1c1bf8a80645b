"""The parser of ``python -m precompute`` and :func:`main`, which runs one command and maps errors to exit statuses.

Each command is a module of this package with ``add_parser(sub)`` and
``run(args)``; :data:`COMMANDS` lists them in ``--help`` order.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from .. import __version__
from ..core.errors import CancelledError, LoomlightError
from ..core.signals import cancel_by_exception
from . import batch as batch_command
from . import assets, bake, brdf, btf, contact_sheet, inspect, model, preview, svbrdf, visibility, volume
from .options import EXIT_CANCELLED, EXIT_USER_ERROR, OneLineParser

__all__ = ["build_parser", "main", "COMMANDS"]

#: Command name → its module (``add_parser``, ``run``), in ``--help`` order.
COMMANDS = {
    "bake": bake, "visibility": visibility, "brdf": brdf, "btf": btf, "svbrdf": svbrdf, "inspect": inspect,
    "contact-sheet": contact_sheet, "model": model, "preview": preview, "volume": volume,
    "batch": batch_command, "assets": assets,
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m precompute``."""
    ap = OneLineParser(prog="python -m precompute", description="Loomlight's precompute backend (no Blender needed).")
    ap.add_argument("--version", action="version", version=f"loomlight {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for command in COMMANDS.values():
        command.add_parser(sub)
    return ap


def main(argv=None) -> int:
    """Run the CLI; returns the exit status.

    User errors (:class:`~precompute.core.errors.LoomlightError`) print one
    line ``error: …`` on stderr and give 2, and so does running out of
    memory despite the limits; SIGINT/SIGTERM cancel the job
    (``cancelled; nothing written``, 130).
    """
    args = build_parser().parse_args(argv)
    # SIGINT, SIGTERM (and CTRL_BREAK on Windows, which the add-on sends) cancel the job, all as
    # CancelledError; once the bundle is in place they are ignored (too late to undo it).
    old = cancel_by_exception()
    try:
        return COMMANDS[args.command].run(args)
    except (CancelledError, KeyboardInterrupt):
        print("cancelled; nothing written", file=sys.stderr)
        return EXIT_CANCELLED
    except BrokenPipeError:
        # The reader went away (e.g. `inspect --json | head`): not an error.
        # Point stdout at /dev/null so the interpreter's final flush is quiet.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except MemoryError:
        # The limits (precompute.core.limits) and the memory estimate should stop a job first; if the machine
        # still runs out, say so in one line: the bundle is written atomically, so nothing was left behind.
        print(f"error: {args.command}: ran out of memory; nothing written (lower the sizes, or see --max-memory)",
              file=sys.stderr)
        return EXIT_USER_ERROR
    except LoomlightError as e:
        # One line, whatever the message holds (OpenImageIO errors span several).
        line = "; ".join(part.strip() for part in str(e).splitlines() if part.strip())
        print(f"error: {line}", file=sys.stderr)
        return EXIT_USER_ERROR
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)

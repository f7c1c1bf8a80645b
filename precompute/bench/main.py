"""``python -m precompute.bench``: run one benchmark suite, print its report, optionally write JSON.

Each figure is the best of ``--repeat`` runs (default 3) to damp the noise of
a shared machine.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys

from ..core import atomic
from ..core.errors import CancelledError
from ..core.signals import cancel_by_exception
from . import geometry, heightfield, mesh

__all__ = ["main", "SUITES"]

#: Suite name → (run(repeat) -> dict, print(dict)).
SUITES = {
    "heightfield": (heightfield.run_heightfield, heightfield.print_heightfield),
    "geometry": (geometry.run_geometry, geometry.print_geometry),
    "mesh": (mesh.run_mesh, mesh.print_mesh),
}


def main(argv=None) -> int:
    """Parse ``argv``, run the chosen suite and print it; returns the exit status."""
    ap = argparse.ArgumentParser(prog="python -m precompute.bench",
                                 description="Benchmarks: ``python -m precompute.bench heightfield`` (``make bench``).")
    ap.add_argument("suite", choices=tuple(SUITES), nargs="?", default="heightfield")
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure; the best is reported")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    run, report = SUITES[args.suite]
    # As the CLI: SIGINT/SIGTERM (forwarded to a Cycles worker while one runs) end the run with 130.
    old = cancel_by_exception()
    try:
        res = run(args.repeat)
    except (CancelledError, KeyboardInterrupt):
        print("cancelled; nothing written", file=sys.stderr)
        return 130
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    report(res)
    if args.json:
        atomic.write_bytes(args.json, json.dumps(res, indent=2).encode("utf-8"))
    return 0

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
from . import batch as batch_suite
from . import fitting, geometry, heightfield, mesh, relax, sampling, shading, slicing, volume

__all__ = ["main", "SUITES", "OPTIONS"]

#: Suite name → (run(repeat) -> dict, print(dict)).
SUITES = {
    "heightfield": (heightfield.run_heightfield, heightfield.print_heightfield),
    "geometry": (geometry.run_geometry, geometry.print_geometry),
    "mesh": (mesh.run_mesh, mesh.print_mesh),
    "sampling": (sampling.run_sampling, sampling.print_sampling),
    "relax": (relax.run_relax, relax.print_relax),
    "shading": (shading.run_shading, shading.print_shading),
    "volume": (volume.run_volume, volume.print_volume),
    "slicing": (slicing.run_slicing, slicing.print_slicing),
    "fitting": (fitting.run_fitting, fitting.print_fitting),
    "fitting-quality": (fitting.run_quality, fitting.print_quality),
    "batch": (batch_suite.run_batch_bench, batch_suite.print_batch),
}
#: Suite name → add_options(parser) for suites with their own options; their run takes (repeat, options).
OPTIONS = {"fitting-quality": fitting.add_quality_options, "shading": shading.add_options}


def main(argv=None) -> int:
    """Parse ``argv``, run the chosen suite and print it; returns the exit status."""
    ap = argparse.ArgumentParser(prog="python -m precompute.bench",
                                 description="Benchmarks: ``python -m precompute.bench heightfield`` (``make bench``).")
    ap.add_argument("suite", choices=tuple(SUITES), nargs="?", default="heightfield")
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure; the best is reported")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    for add in OPTIONS.values():
        add(ap)
    args = ap.parse_args(argv)
    run, report = SUITES[args.suite]
    # As the CLI: SIGINT/SIGTERM (forwarded to a Cycles worker while one runs) end the run with 130.
    old = cancel_by_exception()
    try:
        res = run(args.repeat, args) if args.suite in OPTIONS else run(args.repeat)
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

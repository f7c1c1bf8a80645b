"""``batch PRESETS… --out-dir DIR [--local N | --scheduler URL] [--resume] [--force] [--volume]``: many bakes on dask.

Each preset is split into blocks that run on a ``LocalCluster`` of N worker
processes or on a farm's running ``dask scheduler`` (docs/farm.md); progress
per preset and overall goes to stderr (``--progress-format json`` for
machines), a table of what was made to stdout. Exit 0 when every preset was
baked or up to date, 2 when any failed (each with its one-line error).
"""

from __future__ import annotations

import json
import sys

from ..batch import DEFAULT_WORKERS, VISIBILITY_BLOCK, run_batch
from ..core.errors import CancelledError
from .options import EXIT_CANCELLED, EXIT_USER_ERROR, budget_gib

__all__ = ["add_parser", "run", "summary_table"]


def add_parser(sub) -> None:
    """Add the ``batch`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("batch", help="bake many presets on dask.distributed (a local cluster or a farm)")
    p.add_argument("presets", nargs="+", metavar="PRESET.toml")
    p.add_argument("--out-dir", required=True, metavar="DIR", help="folder of the bundles (NAME.loom each)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--local", type=int, metavar="N",
                       help=f"local cluster of N worker processes (default {DEFAULT_WORKERS})")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a running dask scheduler (a farm)")
    p.add_argument("--resume", action="store_true",
                   help="skip bundles made from the same presets and blocks finished by an earlier run")
    p.add_argument("--force", action="store_true", help="replace existing bundles and start every block afresh")
    p.add_argument("--threads", type=int, metavar="N",
                   help="ray tracing threads per task (default: the CPUs over the local workers)")
    p.add_argument("--visibility-block", type=int, default=VISIBILITY_BLOCK, metavar="N",
                   help=f"directions per visibility task of a heightfield preset (default {VISIBILITY_BLOCK})")
    p.add_argument("--volume", action="store_true",
                   help="each preset's knit volume alone, the bundle the volume command makes (knit or weave presets)")
    p.add_argument("--timeout", type=float, metavar="S", help="seconds the whole batch may take")
    p.add_argument("--max-memory", type=budget_gib, metavar="GIB", help="memory budget of each bundle's estimate")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--progress-format", choices=("bar", "json", "none"), default="bar",
                   help="progress on stderr: lines, JSON lines, or nothing")


def printer(mode: str, stream=None):
    """The progress callback of ``--progress-format``: a line (or a JSON line) per event, or None."""
    stream = stream or sys.stderr
    if mode == "none":
        return None

    def show(event: dict) -> None:
        if mode == "json":
            stream.write(json.dumps(event) + "\n")
        else:
            who = f"{event['preset']}: " if event["preset"] else ""
            stream.write(f"[{event['overall'] * 100:5.1f}%] {who}{event['message']} "
                         f"({event['fraction'] * 100:.0f}% of it)\n")
        stream.flush()

    return show


def summary_table(outcomes) -> str:
    """The batch's outcomes as a text table: preset, status, bundle, seconds, workers (errors below)."""
    rows = [("preset", "status", "bundle", "seconds", "worker")]
    for o in outcomes:
        rows.append((o.preset, o.status, o.bundle.name if o.bundle else "-", f"{o.seconds:.1f}",
                     ", ".join(o.workers) or "-"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines += [f"error: {o.error if o.error.startswith(o.preset) else f'{o.preset}: {o.error}'}"
              for o in outcomes if o.status == "failed"]
    return "\n".join(lines)


def run(args) -> int:
    """Run the batch and print the table; 0 when every preset is baked or up to date, else 2."""
    events = None if args.quiet else printer(args.progress_format)
    try:
        outcomes = run_batch(args.presets, args.out_dir, workers=args.local, scheduler=args.scheduler,
                             resume=args.resume, force=args.force, events=events, max_memory=args.max_memory,
                             threads=args.threads, timeout=args.timeout, visibility_block=args.visibility_block,
                             volume_only=args.volume)
    except (CancelledError, KeyboardInterrupt):
        print("cancelled; bundles written before are whole, no other was written (--resume goes on)",
              file=sys.stderr)
        return EXIT_CANCELLED
    print(summary_table(outcomes))
    return 0 if all(o.status in ("baked", "skipped") for o in outcomes) else EXIT_USER_ERROR

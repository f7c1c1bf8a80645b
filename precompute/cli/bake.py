"""``bake PRESET.toml --out NAME.loom [--contact-sheet PNG]``: bake a preset into a bundle."""

from __future__ import annotations

from .. import bake as pipeline
from ..bundle import contact_sheet
from .options import add_common, add_output, job_written, progress
from .reports import print_summary

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``bake`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("bake", help="bake a preset into a bundle")
    p.add_argument("preset", metavar="PRESET.toml")
    add_output(p)
    p.add_argument("--contact-sheet", metavar="PNG", help="also write a contact sheet of the baked maps")
    add_common(p)


def run(args) -> int:
    """Bake, print the summary (and write the contact sheet); returns the exit status."""
    if args.contact_sheet:
        contact_sheet.check_output(args.contact_sheet)  # refuse a bad sheet path before the bake
    path = pipeline.bake_preset(args.preset, args.out, force=args.force, progress=progress(args),
                                max_memory=args.max_memory, threads=args.threads)
    job_written()
    print_summary(path, args.quiet)
    if args.contact_sheet:
        contact_sheet.write(path, args.contact_sheet)
        print(f"wrote {args.contact_sheet}")
    return 0

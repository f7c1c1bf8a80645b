"""``contact-sheet NAME.loom --out PNG``: a PNG contact sheet of a bundle's maps."""

from __future__ import annotations

from ..bundle import contact_sheet as sheet

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``contact-sheet`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("contact-sheet", help="write a PNG contact sheet of a bundle's maps")
    p.add_argument("bundle", metavar="NAME.loom")
    p.add_argument("--out", required=True, metavar="PNG")


def run(args) -> int:
    """Write the sheet; returns the exit status."""
    sheet.write(args.bundle, args.out)
    print(f"wrote {args.out}")
    return 0

"""``inspect NAME.loom [--json] [--deep]``: describe a bundle (checked against its manifest first).

A mesh bundle of a weave or knit also shows its textile figures
(``statistics.textile``: cover factor, crimp, yarn aspect, loop length,
tightness factor, areal density) and the tile's units.

Opening the bundle checks ``bundle.json`` against the documented schema and
every file's header; ``--deep`` also reads every pixel (see
:mod:`precompute.bundle.deep_check`) and exits 2 on any problem, one
``error:`` line each on stderr.
"""

from __future__ import annotations

import json
import math
import os
import sys

from .. import bundle
from ..bundle.deep_check import deep_check
from ..core import atomic
from ..geometry.textile import TextileReport
from .options import EXIT_USER_ERROR
from .reports import short, tile_words

__all__ = ["add_parser", "run"]

#: Product entries that name files, left out of the one-line description.
_FILE_KEYS = ("file", "files", "lobe_file", "materials")


def add_parser(sub) -> None:
    """Add the ``inspect`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("inspect", help="describe a bundle")
    p.add_argument("bundle", metavar="NAME.loom")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--deep", action="store_true",
                   help="read every pixel: find truncated files, NaN/inf and values outside the documented ranges")


def run(args) -> int:
    """Verify the bundle and print its summary (as JSON with ``--json``); returns the exit status."""
    # Debris of killed runs on this bundle: removed, and said on stderr (stdout may be JSON).
    atomic.remove_stale(os.path.realpath(args.bundle), on_removed=lambda p: print(
        f"note: stale temporary {p} left by a killed run; removed", file=sys.stderr))
    b = bundle.open(args.bundle)
    b.verify()
    s = b.summary()
    textile = b.manifest.get("statistics", {}).get("textile")
    if textile is not None:  # the figures of a weave or knit (``statistics.textile``), in the JSON too
        s["textile"] = textile
    report = deep_check(b) if args.deep else None
    if report is not None:
        s["deep"] = {"files": report.files, "pixels": report.pixels, "problems": report.problems}
    if args.json:
        print(json.dumps(s, indent=2, sort_keys=True))
    else:
        _print_text(b, s)
    if report is None:
        return 0
    for line in report.problems:
        print(f"error: {line}", file=sys.stderr)
    return EXIT_USER_ERROR if report.problems else 0


def _print_text(b, s: dict) -> None:
    """The text form of the summary ``s`` of bundle ``b``."""
    print(f"{s['name']} ({s['kind']}, schema {s['schema']}) at {s['path']}")
    t = s["tile"]
    units = b.tile.get("units")
    # A bundle of `python -m precompute volume` holds the knit volume alone: no surface, no direction set.
    volume_only = s["kind"] == "mesh" and not b.tile.get("faces") and "volume" in s["products"]
    words = "knit volume only (no surface samples)" if volume_only else tile_words(s)
    print(f"  tile: {words}, extent {t['extent']}{' ' + units if units else ''}, "
          f"{'periodic' if t['periodic'] else 'not periodic'}")
    d = s["directions"]
    if d.get("count") is not None:
        print(f"  directions: {d.get('count')} over the {d.get('domain')} ({d.get('method')})")
    if s["kind"] == "mesh" and not volume_only:
        _print_mesh_lines(b)
        _print_textile_lines(b)
    for name, p in s["products"].items():
        extra = ", ".join(f"{k}={short(v)}" for k, v in p.items() if k not in _FILE_KEYS)
        print(f"  {name}" + (f": {extra}" if extra else ""))
    print(f"  size: {s['bytes'] / 2**20:.2f} MiB; made by loomlight {s['provenance'].get('version')}")
    deep = s.get("deep")
    if deep is not None:
        verdict = f"{len(deep['problems'])} problems" if deep["problems"] else "all finite and in range"
        print(f"  deep check: {deep['files']} files, {deep['pixels']} pixels read; {verdict}")


def _number(v) -> float:
    """A statistics figure as a float (NaN when the manifest holds something else)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _print_mesh_lines(b) -> None:
    """The mesh-specific lines: mesh, surface samples, materials, shadow statistics."""
    t = b.tile
    print(f"  mesh: {t.get('vertices')} vertices, {t.get('faces')} triangles, z {short(t.get('z_range'))}")
    p = b.products.get("surface")
    if p is not None:
        if p["kind"] == "atlas":
            print(f"  surface: atlas {'×'.join(map(str, p['shape']))} texels, {p['samples']} samples")
        else:
            print(f"  surface: vertex table of {p['shape'][0]} entries "
                  f"(table images {p['layout'].get('table_width')} wide)")
    if "mesh_materials" in b.products:
        m = b.material
        print("  materials: " + ", ".join(
            f"{n} (albedo {', '.join(f'{x:.2f}' for x in a)}, ks {k:g}, n {e:g} {lobe})"
            for n, a, k, e, lobe in zip(m["names"], m["albedo"], m["specular"], m["exponent"], m["lobe"])))
    if "visibility" in b.products:
        st = b.manifest.get("statistics", {})
        v = b.products["visibility"]
        print(f"  visibility: {len(b.directions)} directions per sample, mean blocked fraction "
              f"{_number(st.get('blocked_fraction_mean')):.3f}, {v.get('capped', 0)} rays capped "
              f"at {v.get('max_reentries')} re-entries")


def _print_textile_lines(b) -> None:
    """The textile figures the bake recorded (``statistics.textile``), one per line."""
    t = b.manifest.get("statistics", {}).get("textile")
    if not isinstance(t, dict):
        return
    try:
        report = TextileReport(**t)
    except TypeError:  # written by another version: show what is there
        print("  textile: " + ", ".join(f"{k}={short(v)}" for k, v in t.items()))
        return
    for line in report.lines():
        print(f"  textile: {line}")

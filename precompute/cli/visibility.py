"""``visibility --heightfield FILE --extent X Y --out NAME.loom``: visibility textures and shadows of a height image."""

from __future__ import annotations

from .options import add_common, add_heightfield, add_output
from .tile_jobs import image_job, run_image_job

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``visibility`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("visibility", help="visibility textures and shadows of a heightfield image")
    add_heightfield(p)
    add_output(p)
    add_common(p)


def run(args) -> int:
    """Bake visibility and shadow ellipses of the image (one grey Phong material); returns the exit status."""
    job = image_job(args, ("visibility", "shadow_ellipses"), [((0.8, 0.8, 0.8), 0.0, 20.0, "phong")], {})
    return run_image_job(job, args)

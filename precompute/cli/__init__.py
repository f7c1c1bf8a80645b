"""Command line: ``python -m precompute <command> …``.

Commands, one module each (``add_parser(sub)`` and ``run(args)``):
``bake`` (a preset into a bundle), ``visibility`` and ``brdf`` (a heightfield
image into a bundle; ``brdf --mesh`` and ``btf`` a periodic mesh tile),
``inspect`` (describe a bundle), ``contact-sheet`` (a PNG of a bundle's
maps), ``model`` (a preset's tile geometry as files) and ``preview`` (a
Cycles picture, through a Blender worker). :mod:`.app` builds the parser and
runs them; :mod:`.options` holds the shared flags and the progress printer,
:mod:`.reports` the summary lines, :mod:`.tile_jobs` the jobs made from a
height image or a mesh file.

User errors print one line ``error: …`` on stderr and exit with status 2,
writing nothing; a cancelled job (SIGINT/SIGTERM) exits with 130, also
writing nothing.
"""

from .app import build_parser, main

__all__ = ["build_parser", "main"]

"""``python -m workers NAME JOB_DIR``: run one Blender-side job (see :mod:`workers`).

``bpy`` is imported before any worker module, so an interpreter without it
answers with one ``bpy-missing`` result (exit 2) instead of a traceback.
SIGINT and SIGTERM get their default actions back: a cancelled job ends at
once, even inside a render, and leaves no result.
"""

import signal
import sys

from .jobfiles import JobError, write_error

signal.signal(signal.SIGINT, signal.SIG_DFL)
signal.signal(signal.SIGTERM, signal.SIG_DFL)

if len(sys.argv) != 3:
    sys.exit("usage: python -m workers {preview,btf-render,shading_bench,slicing_bench,asset_library} JOB_DIR")
_NAME, _FOLDER = sys.argv[1], sys.argv[2]

try:
    import bpy  # noqa: F401  (checked here, used by the worker modules)
except ImportError as exc:
    sys.exit(write_error(_FOLDER, "bpy-missing", str(exc)))

from . import asset_library, btf_render, preview, shading_bench, slicing_bench  # noqa: E402  (after the bpy check above)

WORKERS = {"preview": preview.run, "btf-render": btf_render.run, "shading_bench": shading_bench.run,
           "slicing_bench": slicing_bench.run, "asset_library": asset_library.run}

if _NAME not in WORKERS:
    sys.exit(f"unknown worker {_NAME!r}; one of {', '.join(WORKERS)}")
try:
    sys.exit(WORKERS[_NAME](_FOLDER))
except JobError as exc:
    sys.exit(write_error(_FOLDER, "input", str(exc)))

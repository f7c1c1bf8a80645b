"""The CLI run in this process with its output captured (shared by the textile and WIF tests)."""

from __future__ import annotations

import contextlib
import io

from precompute.cli.app import main


def run_main(*argv) -> tuple:
    """``(exit status, stdout, stderr)`` of :func:`precompute.cli.app.main` (argparse's SystemExit: its status)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()

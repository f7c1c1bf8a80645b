"""The job folder a worker reads and the ``result.json`` it writes.

A job folder holds ``job.json`` (plain parameters) and one ``NAME.npy`` per
array the backend sends. The worker answers with ``result.json`` and its
exit status:

* 0 — ``{"status": "ok", …worker's fields}``;
* 2 — ``{"status": "error", "kind": "bpy-missing" | "input", "message": …}``:
  ``bpy`` cannot be imported, or the job cannot be done as asked; the
  backend turns it into its one-line user error;
* killed by SIGINT/SIGTERM — cancelled (the default signal actions are
  restored, so a signal ends even a running render at once), no result.

Only the standard library and numpy are imported here, so the ``bpy-missing``
answer can be given by an interpreter without ``bpy``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

__all__ = ["JobError", "read_job", "write_result", "write_error", "EXIT_OK", "EXIT_ERROR"]

EXIT_OK = 0
EXIT_ERROR = 2


class JobError(Exception):
    """A job the worker cannot do as asked; its message is one readable line."""


def read_job(folder) -> tuple[dict, dict]:
    """The parameters and arrays of a job folder.

    Parameters
    ----------
    folder : str or os.PathLike
        Holds ``job.json`` and ``NAME.npy`` files.

    Returns
    -------
    params : dict
        The decoded ``job.json``.
    arrays : dict of str to numpy.ndarray
        ``NAME`` → the array of ``NAME.npy`` (dtype and shape as saved).
    """
    folder = Path(folder)
    params = json.loads((folder / "job.json").read_text(encoding="utf-8"))
    arrays = {p.stem: np.load(p, allow_pickle=False) for p in sorted(folder.glob("*.npy"))}
    return params, arrays


def write_result(folder, **fields) -> None:
    """Write ``result.json`` into the job folder (``fields`` must be JSON values).

    Written to ``result.json.tmp`` and renamed, so the backend never reads
    half a result (a full disk leaves none, which it reports as a failure).
    """
    final = Path(folder) / "result.json"
    tmp = final.with_name("result.json.tmp")
    tmp.write_text(json.dumps(fields), encoding="utf-8")
    os.replace(tmp, final)


def write_error(folder, kind: str, message: str) -> int:
    """Answer a job with an error of ``kind`` (``"bpy-missing"`` or ``"input"``); returns the exit status."""
    write_result(folder, status="error", kind=kind, message=" ".join(str(message).split()))
    return EXIT_ERROR

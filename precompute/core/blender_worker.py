"""Run a Blender-side worker (the extension's ``workers`` package) in a subprocess.

The backend never imports ``bpy``. Where it needs Cycles it writes a job
folder — ``job.json`` with the plain parameters and one ``NAME.npy`` per
array — and starts ``python -m workers NAME JOB_DIR`` with this same
interpreter, the extension root as working directory and first
``PYTHONPATH`` entry (as the add-on starts ``python -m precompute``). The
worker answers with ``result.json`` (protocol: ``workers/jobfiles.py``).
Blender's own output (colour management, Cycles logs) goes to
``worker.log`` in the job folder, so it never clutters the CLI's output.

SIGINT and SIGTERM that reach this process while the worker runs are
forwarded to it; the worker ends at once and :func:`run_worker` raises
:class:`~precompute.core.errors.CancelledError`.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Mapping, Optional

import numpy as np

from .atomic import WriteError, reason
from .errors import CancelledError, InputError

__all__ = ["run_worker", "EXTENSION_ROOT", "BPY_HINT"]

#: The extension's root directory: holds ``precompute/`` and ``workers/``.
EXTENSION_ROOT = Path(__file__).resolve().parents[2]
#: How to get ``bpy``, for the one-line error where it is missing.
BPY_HINT = "pip install bpy, or run inside Blender"
_FORWARDED = (signal.SIGINT, signal.SIGTERM)


def run_worker(name: str, folder, params: Mapping, arrays: Mapping[str, np.ndarray], *,
               what: str, timeout: Optional[float] = None) -> dict:
    """Write a job into ``folder``, run worker ``name`` on it and return its result.

    Parameters
    ----------
    name : str
        Worker name, e.g. ``"preview"``, ``"btf-render"`` (``workers/__main__.py``).
    folder : str or os.PathLike
        An existing, empty folder for the job (the caller removes it).
    params : mapping
        JSON-serializable parameters, written to ``job.json``.
    arrays : mapping of str to numpy.ndarray
        Written as ``NAME.npy`` (dtype and shape kept; no object arrays).
    what : str
        The feature, for messages (``"preview"`` → ``"preview needs Blender's Python module bpy …"``).
    timeout : float, optional
        Seconds before the worker is killed (default: no limit).

    Returns
    -------
    dict
        The worker's ``result.json`` (``status`` is ``"ok"``).

    Raises
    ------
    InputError
        ``bpy`` cannot be imported by this interpreter, or the worker refused the job.
    WriteError
        The job folder cannot be written (a full disk).
    CancelledError
        SIGINT or SIGTERM arrived while the worker ran (it was forwarded).
    RuntimeError
        The worker crashed or ran past ``timeout`` (the end of its log is in the message).
    """
    folder = Path(folder)
    try:
        (folder / "job.json").write_text(json.dumps(dict(params)), encoding="utf-8")
        for key, array in arrays.items():
            np.save(folder / f"{key}.npy", np.asarray(array), allow_pickle=False)
        (folder / "tmp").mkdir(exist_ok=True)  # the worker's temporary folder (see _worker_env)
    except OSError as exc:  # a full disk in the job folder
        raise WriteError(folder, f"{reason(exc)} (the {what} job folder)") from None
    log_path, temp = folder / "worker.log", folder / "tmp"
    # The handlers are in place before the worker starts: a cancel that came
    # between its start and the wait would leave it running, writing, alone.
    with open(log_path, "wb") as log, _SignalForwarder() as forward:
        proc = subprocess.Popen([sys.executable, "-m", "workers", name, str(folder)], cwd=str(EXTENSION_ROOT),
                                env=_worker_env(temp), stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        forward.attach(proc)
        timed_out = _wait(proc, timeout)
    if forward.arrived:
        raise CancelledError("cancelled")
    if timed_out:
        raise RuntimeError(f"{what}: the Blender worker ran longer than {timeout:g} s; {_tail(log_path)}")
    result = _read_result(folder / "result.json")
    if result is not None and result.get("status") == "error":
        if result.get("kind") == "bpy-missing":
            raise InputError(f"{what} needs Blender's Python module bpy ({BPY_HINT}): {result['message']}")
        raise InputError(result["message"])
    if proc.returncode != 0 or result is None:
        raise RuntimeError(f"{what}: the Blender worker failed (exit status {proc.returncode}); {_tail(log_path)}")
    return result


def _read_result(path: Path) -> Optional[dict]:
    """The worker's ``result.json``, or None where it is missing or cut short (a full disk, a crash)."""
    try:
        result = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return result if isinstance(result, dict) else None


def _worker_env(temp: Path) -> dict:
    """This process's environment with the extension root first on ``PYTHONPATH`` and ``temp`` as temporary folder.

    The ``PYTHONPATH`` entries already there stay after it (they may hold
    ``bpy`` or the extension's wheels). Blender makes a ``blender_*`` folder
    in the temporary folder and removes it only on a clean exit: inside the
    job folder it goes with the job even when a signal ends the worker.
    """
    env = dict(os.environ)
    env.update(TMPDIR=str(temp), TEMP=str(temp), TMP=str(temp))
    root = str(EXTENSION_ROOT)
    rest = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p and p != root]
    env["PYTHONPATH"] = os.pathsep.join([root] + rest)
    return env


class _SignalForwarder:
    """Passes SIGINT/SIGTERM on to the worker while the ``with`` block runs.

    A signal that arrives before :meth:`attach` is passed on as soon as the
    worker exists. Handlers can only be set in the main thread; elsewhere
    nothing is forwarded. ``arrived`` lists the signals seen.
    """

    def __init__(self):
        self.arrived: list[int] = []
        self._proc: Optional[subprocess.Popen] = None
        self._old: dict = {}

    def __enter__(self) -> "_SignalForwarder":
        if threading.current_thread() is threading.main_thread():
            for s in _FORWARDED:
                if signal.getsignal(s) is not None:  # None: a handler not set from Python, left alone
                    self._old[s] = signal.signal(s, self._forward)
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)

    def attach(self, proc: subprocess.Popen) -> None:
        """Forward to ``proc`` from now on, starting with what arrived while it was being started."""
        self._proc = proc
        for s in dict.fromkeys(self.arrived):
            self._send(s)

    def _forward(self, signum, frame) -> None:
        self.arrived.append(signum)
        self._send(signum)

    def _send(self, signum: int) -> None:
        if self._proc is not None and self._proc.poll() is None:
            self._proc.send_signal(signum)


def _wait(proc: subprocess.Popen, timeout: Optional[float]) -> bool:
    """Wait for ``proc``; past ``timeout`` seconds kill it and return True."""
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return True
    return False


def _tail(log_path: Path, lines: int = 5) -> str:
    """The last ``lines`` non-empty lines of the worker's log, joined by `` | ``."""
    try:
        text = log_path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return "no log"
    tail = [ln.strip() for ln in text.splitlines() if ln.strip()][-lines:]
    return " | ".join(tail) or "empty log"

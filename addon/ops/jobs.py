"""Long jobs: a backend worker process polled by a modal operator, or a blocking call.

Any long bake is a :class:`Job`: the backend command line that does the work
(``python -m precompute …``) plus the same work as an in-process callable.
An operator mixes in :class:`JobOperatorMixin` and calls
:meth:`JobOperatorMixin.run_job`:

* invoked from the UI, the job runs in a worker subprocess started with
  Blender's own Python (:func:`backend_argv`, :func:`backend_env`; the worker
  never imports bpy). A window-manager timer polls it; a reader thread turns
  its stderr into :class:`ProgressEvent` / :class:`ErrorEvent` /
  :class:`TextEvent` (see :class:`ProtocolParser`), progress goes to the
  window manager's progress indicator and the status bar, ESC cancels;
* in background mode (``bpy.app.background``) or when executed rather than
  invoked (scripts, ``bpy.ops.…()``), it runs blocking in this process.

Worker protocol, spoken by ``python -m precompute … --progress-format json``:
one JSON object per stderr line, ``{"fraction": 0.42, "message": "visibility 54/128"}``;
a user error is one line ``error: <message>`` and exit status 2; success is
exit status 0; on SIGTERM/SIGINT the worker removes its temporary output and
exits nonzero without writing anything.
"""

from __future__ import annotations

import codecs
import json
import math
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional, Union

import bpy

from ...precompute.core.errors import LoomlightError
from .safety import guarded

#: The extension's root directory (holds ``precompute/``; this file is ``addon/ops/jobs.py``); on the worker's PYTHONPATH.
ROOT = Path(__file__).resolve().parents[2]

#: Seconds between polls of a running worker.
POLL_INTERVAL = 0.1
#: Seconds a cancelled worker gets to clean up before it is killed.
CANCEL_GRACE = 5.0

Progress = Optional[Callable[[float, str], None]]


# ---------------------------------------------------------------------------
# Protocol


@dataclass(frozen=True)
class ProgressEvent:
    """A progress line: ``fraction`` in [0, 1] and a short message."""

    fraction: float
    message: str


@dataclass(frozen=True)
class ErrorEvent:
    """An ``error: <message>`` line: a user error, ``message`` without the prefix."""

    message: str


@dataclass(frozen=True)
class TextEvent:
    """Any other non-blank line (warnings, a traceback): kept for the failure report."""

    text: str


Event = Union[ProgressEvent, ErrorEvent, TextEvent]


def parse_line(line: str) -> Event | None:
    """The event of one stderr line of the worker, None for a blank line.

    Lines that are not protocol (bad JSON, JSON without a finite numeric
    ``fraction``) become :class:`TextEvent`; fractions are clamped to [0, 1].
    """
    text = line.strip()
    if not text:
        return None
    if text.startswith("error:"):
        return ErrorEvent(text[len("error:"):].strip())
    if text.startswith("{"):
        try:
            obj = json.loads(text)
        except ValueError:
            return TextEvent(text)
        fraction = obj.get("fraction") if isinstance(obj, dict) else None
        if isinstance(fraction, (int, float)) and not isinstance(fraction, bool) and math.isfinite(fraction):
            message = obj.get("message", "")
            return ProgressEvent(min(1.0, max(0.0, float(fraction))), message if isinstance(message, str) else str(message))
    return TextEvent(text)


class ProtocolParser:
    """Incremental parser of the worker's stderr bytes.

    :meth:`feed` takes chunks as they come from the pipe (a chunk may end in
    the middle of a line or of a UTF-8 character) and returns the events of
    the lines it completed; :meth:`close` flushes a last line without newline.
    """

    def __init__(self) -> None:
        self._decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        self._pending = ""

    def feed(self, data: bytes) -> list[Event]:
        """Events of the lines completed by ``data``."""
        self._pending += self._decoder.decode(data)
        *lines, self._pending = self._pending.split("\n")
        return [ev for ev in map(parse_line, lines) if ev is not None]

    def close(self) -> list[Event]:
        """Events of what is left at end of stream."""
        rest, self._pending = self._pending + self._decoder.decode(b"", final=True), ""
        return [ev for ev in map(parse_line, rest.split("\n")) if ev is not None]


# ---------------------------------------------------------------------------
# Worker process


def backend_argv(*args: str) -> list[str]:
    """Command line running the backend CLI with Blender's own Python.

    ``sys.executable`` is Blender's bundled Python inside Blender and the
    venv's interpreter with the PyPI ``bpy`` module.
    """
    return [sys.executable, "-m", "precompute", *args]


def backend_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment of a worker: ``base`` (default ``os.environ``) with PYTHONPATH set.

    PYTHONPATH is the extension's root (so ``-m precompute`` is the package
    inside the extension) followed by the site-packages directories on this
    process's ``sys.path`` (among them the one Blender unpacked the
    extension's wheels into). User site-packages not on ``sys.path`` stay
    out, as they do for Blender's own Python.
    """
    env = dict(os.environ if base is None else base)
    paths = [str(ROOT)]
    for entry in sys.path:
        if Path(entry).name in ("site-packages", "dist-packages") and os.path.isdir(entry) and entry not in paths:
            paths.append(entry)
    env["PYTHONPATH"] = os.pathsep.join(paths)
    env["PYTHONNOUSERSITE"] = "1"
    return env


class Worker:
    """A subprocess whose stderr speaks the progress protocol.

    Parameters
    ----------
    argv : list of str
        Command line (see :func:`backend_argv`).
    cwd : path-like
        Working directory (a job's temporary directory).
    env : dict, optional
        Environment (see :func:`backend_env`); default: inherited.

    Notes
    -----
    A daemon thread reads stderr so polling never blocks; :meth:`poll` drains
    its events on the caller's thread and updates :attr:`fraction`,
    :attr:`message`, :attr:`error` and :attr:`tail`. Stdout is discarded.
    """

    def __init__(self, argv: list[str], *, cwd: os.PathLike | str, env: dict[str, str] | None = None):
        self.argv = list(argv)
        self.cwd = str(cwd)
        self.env = env
        self.fraction = 0.0
        self.message = ""
        self.error: str | None = None
        self.tail: deque[str] = deque(maxlen=20)
        self.cancelled = False  # cancel() signalled a running worker
        self.killed = False  # it had to be killed after the grace period
        self._events: queue.SimpleQueue[Event] = queue.SimpleQueue()
        self._proc: subprocess.Popen | None = None
        self._reader: threading.Thread | None = None

    def start(self) -> None:
        """Start the process and its reader thread (raises OSError if it cannot start)."""
        kwargs: dict[str, Any] = {}
        if os.name == "nt":
            # Its own process group, so cancel() can send CTRL_BREAK to it alone.
            kwargs["creationflags"] = subprocess.CREATE_NEW_PROCESS_GROUP
        self._proc = subprocess.Popen(
            self.argv, cwd=self.cwd, env=self.env,
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, **kwargs,
        )
        self._reader = threading.Thread(target=self._read, args=(self._proc.stderr,), name="loomlight-worker-stderr", daemon=True)
        self._reader.start()

    def _read(self, pipe) -> None:
        parser = ProtocolParser()
        try:
            while chunk := pipe.read1(65536):
                for event in parser.feed(chunk):
                    self._events.put(event)
            for event in parser.close():
                self._events.put(event)
        finally:
            pipe.close()

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def returncode(self) -> int | None:
        """Exit status, None while running (or not started)."""
        return None if self._proc is None else self._proc.poll()

    @property
    def finished(self) -> bool:
        """True once the process exited and all of its output was read."""
        return self.returncode is not None and not (self._reader and self._reader.is_alive())

    def poll(self) -> list[Event]:
        """Events that arrived since the last call (never blocks); updates the state."""
        events: list[Event] = []
        while True:
            try:
                event = self._events.get_nowait()
            except queue.Empty:
                break
            events.append(event)
            if isinstance(event, ProgressEvent):
                self.fraction, self.message = event.fraction, event.message
            elif isinstance(event, ErrorEvent):
                self.error = event.message
            else:
                self.tail.append(event.text)
        return events

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the exit and the end of output; return the exit status."""
        assert self._proc is not None, "worker not started"
        self._proc.wait(timeout)
        if self._reader is not None:
            self._reader.join(timeout)
        self.poll()
        return self._proc.returncode

    def cancel(self, grace: float = CANCEL_GRACE) -> None:
        """Ask a running worker to stop, wait ``grace`` seconds for it, then kill it.

        The request is SIGTERM (CTRL_BREAK on Windows, where SIGTERM cannot be
        caught): the worker removes its temporary output and exits. Returns
        once the process is gone.
        """
        if self._proc is None:
            return
        if self._proc.poll() is None:
            self.cancelled = True
            try:
                if os.name == "nt":
                    self._proc.send_signal(signal.CTRL_BREAK_EVENT)
                else:
                    self._proc.terminate()
                self._proc.wait(grace)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self.killed = True
            except ProcessLookupError:  # exited between poll() and the signal
                pass
        self.wait()


# ---------------------------------------------------------------------------
# Jobs and the operator mixin


@dataclass(frozen=True)
class Job:
    """One long piece of backend work, runnable in a worker or in-process.

    Parameters
    ----------
    title : str
        Shown in the status bar and reports, e.g. ``"Baking heightfield"``.
    cli_args : tuple of str
        Backend CLI arguments after ``python -m precompute`` (the worker adds
        nothing: include ``--progress-format json``).
    run_inline : callable
        ``run_inline(progress)`` does the same work in this process, with
        ``progress(fraction, message)``; raises LoomlightError on user errors.
    workdir : Path, optional
        Temporary directory of the job (worker's working directory), removed
        when the job ends, whatever the outcome.
    output : Path, optional
        The product (e.g. a bundle directory). After a worker had to be
        killed, its temporary sibling ``.<output name>.tmp-<worker pid>-*``
        (the backend's naming, see ``precompute.bundle.BundleWriter``) is removed, since
        the worker had no chance to.
    """

    title: str
    cli_args: tuple[str, ...]
    run_inline: Callable[[Progress], Any]
    workdir: Path | None = None
    output: Path | None = None

    def cleanup(self, *, killed_pid: int | None = None) -> None:
        """Remove the work directory; after worker ``killed_pid`` was killed, also its leftovers."""
        if self.workdir is not None:
            # Best effort: a temporary directory that cannot be removed is not worth an error.
            shutil.rmtree(self.workdir, ignore_errors=True)
        if killed_pid is not None and self.output is not None and self.output.parent.is_dir():
            for leftover in self.output.parent.glob(f".{self.output.name}.tmp-{killed_pid}-*"):
                shutil.rmtree(leftover, ignore_errors=True)


# Operators with a running worker, so unregister() can stop them.
_running: set = set()


def cancel_all() -> None:
    """Stop every running worker and release its timer, progress and status text (on unregister)."""
    for op in list(_running):
        op._stop_worker()
        op._finish()


def _status_text(title: str, fraction: float, message: str) -> str:
    detail = f"{message} " if message else ""
    return f"{title}: {detail}({fraction * 100:.0f}%) - Esc to cancel"


class JobOperatorMixin:
    """Mixin running a :class:`Job` for a ``bpy.types.Operator`` (list it first in the bases).

    Subclasses implement :meth:`make_job` and may override :meth:`job_done`;
    ``invoke`` runs the job as a modal worker, ``execute`` blocking (both
    through :meth:`run_job`; an ``invoke`` of a subclass calls :meth:`run_job`
    itself). Also provides ``modal``
    and ``cancel`` (called by Blender when it aborts the modal operator, e.g.
    on file load); each exit path removes the timer, ends the progress
    indicator, clears the status text and removes the job's temporary files.
    """

    _job: Job | None = None
    _worker: Worker | None = None
    _timer = None
    _wm = None
    _workspace = None

    # -- to implement -------------------------------------------------------

    def make_job(self, context) -> Job:
        """The job to run; raise LoomlightError for user mistakes (clean up what you made)."""
        raise NotImplementedError

    def job_done(self, context, job: Job) -> None:
        """Called after success (in-process or worker); reports by default."""
        self.report({'INFO'}, f"{job.title}: done" + (f", wrote {job.output}" if job.output else ""))

    # -- entry --------------------------------------------------------------

    def invoke(self, context, event):
        return self.run_job(context, invoked=True)

    def execute(self, context):
        return self.run_job(context, invoked=False)

    @guarded
    def run_job(self, context, *, invoked: bool) -> set[str]:
        """Make the job and run it: modal worker when invoked in the UI, else blocking."""
        try:
            job = self.make_job(context)
        except LoomlightError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        if invoked and not bpy.app.background and context.window is not None:
            return self._start_worker(context, job)
        return self._run_blocking(context, job)

    def _run_blocking(self, context, job: Job) -> set[str]:
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        try:
            job.run_inline(lambda fraction, _message: wm.progress_update(fraction))
        except LoomlightError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        finally:
            wm.progress_end()
            job.cleanup()
        self.job_done(context, job)
        return {'FINISHED'}

    def _start_worker(self, context, job: Job) -> set[str]:
        worker = Worker(backend_argv(*job.cli_args), cwd=job.workdir or ROOT, env=backend_env())
        try:
            worker.start()
        except OSError as ex:
            job.cleanup()
            self.report({'ERROR'}, f"{job.title}: could not start the worker ({ex})")
            return {'CANCELLED'}
        self._job, self._worker = job, worker
        wm = self._wm = context.window_manager
        self._timer = wm.event_timer_add(POLL_INTERVAL, window=context.window)
        wm.progress_begin(0.0, 1.0)
        self._workspace = context.workspace
        self._set_status(_status_text(job.title, 0.0, "starting"))
        wm.modal_handler_add(self)
        _running.add(self)
        return {'RUNNING_MODAL'}

    # -- modal --------------------------------------------------------------

    def modal(self, context, event) -> set[str]:
        worker, job = self._worker, self._job
        if worker is None or job is None:  # already stopped by cancel_all()
            return {'CANCELLED'}
        if event.type == 'ESC' and event.value == 'PRESS':
            self._stop_worker()
            self._finish(context)
            self.report({'WARNING'}, f"{job.title}: cancelled, nothing written")
            return {'CANCELLED'}
        if event.type == 'TIMER':
            if worker.poll():
                context.window_manager.progress_update(worker.fraction)
                self._set_status(_status_text(job.title, worker.fraction, worker.message))
            if worker.finished:
                return self._complete(context, worker, job)
        return {'PASS_THROUGH'}

    def cancel(self, context) -> None:
        self._stop_worker()
        self._finish(context)

    def _complete(self, context, worker: Worker, job: Job) -> set[str]:
        status = worker.wait()
        # Lines that arrived between the last poll and the exit: show the final progress too.
        context.window_manager.progress_update(worker.fraction)
        self._finish(context)
        if status == 0:
            self.job_done(context, job)
            return {'FINISHED'}
        if worker.error:
            self.report({'ERROR'}, worker.error)
        else:
            last = worker.tail[-1] if worker.tail else "no output"
            self.report({'ERROR'}, f"{job.title} failed (worker exit status {status}): {last}")
        return {'CANCELLED'}

    # -- cleanup ------------------------------------------------------------

    def _stop_worker(self) -> None:
        if self._worker is not None:
            self._worker.cancel()

    def _finish(self, context=None) -> None:
        """Release everything the modal run holds; safe to call more than once."""
        _running.discard(self)
        wm = context.window_manager if context is not None else self._wm
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
            wm.progress_end()
        self._set_status(None)
        self._workspace = self._wm = None
        if self._job is not None:
            killed = self._worker is not None and self._worker.killed
            self._job.cleanup(killed_pid=self._worker.pid if killed else None)
        self._job = self._worker = None

    def _set_status(self, text: str | None) -> None:
        if self._workspace is None:
            return
        try:
            self._workspace.status_text_set(text)
        except ReferenceError:  # the workspace went away with a file load
            self._workspace = None

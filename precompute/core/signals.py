"""Holding a cancel (SIGINT, SIGTERM) back over code that an exception must not split.

The command line turns SIGINT and SIGTERM into exceptions raised wherever
the main thread happens to be. A few steps must not be split that way:

* the import of a compiled extension: nanobind aborts the whole process
  (SIGABRT, no clean-up) when an exception is raised while it creates its
  types, which is what OpenImageIO's import does for a few milliseconds;
* the two renames that swap a bundle into place.

After that swap a cancel is too late to undo the job: the writer calls
:func:`mark_output_in_place`, and the command line's handler ignores a
cancel from then on (:func:`output_in_place`), so the command ends with
exit 0 and its output, never "cancelled" with a bundle written.

Blocking the signals (``pthread_sigmask``) does not help here: numpy's
BLAS threads do not block them, the kernel hands the signal to one of them
and CPython still runs the Python handler in the main thread at once. So
:func:`deferred_cancel` swaps the Python handlers for one that only notes
the signal, and delivers (or drops) what arrived when the block ends.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Iterator

from .errors import CancelledError

__all__ = ["CANCEL_SIGNALS", "cancel_by_exception", "raise_cancel", "deferred_cancel", "mark_output_in_place",
           "output_in_place", "clear_output_in_place"]

#: The signals that cancel a job: SIGINT, SIGTERM and, on Windows, SIGBREAK (CTRL_BREAK, which the add-on sends).
CANCEL_SIGNALS = tuple(s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGBREAK", None)) if s is not None)


def raise_cancel(signum, frame) -> None:
    """Signal handler: raise :class:`~precompute.core.errors.CancelledError`, unless the output is in place.

    Once :func:`mark_output_in_place` was called a cancel is too late to
    undo the job, and the signal is ignored.
    """
    if not _in_place:
        raise CancelledError("cancelled")


def cancel_by_exception() -> dict:
    """Start a command: :data:`CANCEL_SIGNALS` raise :class:`~precompute.core.errors.CancelledError` from now on.

    Call in the main thread. Also :func:`clear_output_in_place`.

    Returns
    -------
    dict
        Signal → the handler it replaced, to put back when the command ends.
    """
    clear_output_in_place()
    return {s: signal.signal(s, raise_cancel) for s in CANCEL_SIGNALS}


@contextmanager
def deferred_cancel(*, drop: bool = False) -> Iterator[None]:
    """Run the block with :data:`CANCEL_SIGNALS` noted instead of handled; handle them after it.

    Parameters
    ----------
    drop : bool
        Forget a signal that arrived during the block instead of delivering
        it at its end (for a step after which a cancel is too late, such as
        moving a finished bundle into place).

    Notes
    -----
    Only the main thread can change signal handlers; elsewhere the block
    runs as it is (signals are handled in the main thread anyway). Only
    Python handlers are swapped: ``SIG_DFL``, ``SIG_IGN`` and a handler not
    set from Python (``signal.getsignal`` gives ``None``, e.g. one Blender
    installed) stay in place. A signal delivered at the end goes to the
    handler that was there before, so it raises its exception out of the
    ``with`` statement.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived: list = []

    def note(signum, frame):
        arrived.append(signum)

    # Only Python handlers raise; SIG_DFL, SIG_IGN and handlers not set from
    # Python (None: e.g. Blender's own) are left exactly as they are.
    before = {s: signal.getsignal(s) for s in CANCEL_SIGNALS}
    before = {s: handler for s, handler in before.items() if callable(handler)}
    try:
        for s in before:
            signal.signal(s, note)
        yield
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
        if not drop:
            for s in dict.fromkeys(arrived):
                signal.raise_signal(s)


_in_place = False


def mark_output_in_place() -> None:
    """Note that this process's output (a bundle) has been moved into place: a cancel is now too late."""
    global _in_place
    _in_place = True


def output_in_place() -> bool:
    """Whether :func:`mark_output_in_place` was called since :func:`clear_output_in_place`."""
    return _in_place


def clear_output_in_place() -> None:
    """Start a new command: no output of it is in place yet."""
    global _in_place
    _in_place = False

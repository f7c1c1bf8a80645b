"""Progress reporting for long work.

Long functions take ``progress``: a callable ``(fraction, message)`` with
``fraction`` in [0, 1], or None. :func:`scaled` maps a sub-step into a part of
the parent's range; a callback may raise :class:`~precompute.core.errors.CancelledError`
to stop the work (the add-on's worker does so when the user presses ESC).
"""

from __future__ import annotations

from typing import Callable, Optional

Progress = Optional[Callable[[float, str], None]]


def report(progress: Progress, fraction: float, message: str) -> None:
    """Call ``progress`` if given, with ``fraction`` clamped to [0, 1]."""
    if progress is not None:
        progress(min(1.0, max(0.0, float(fraction))), message)


def scaled(progress: Progress, start: float, stop: float) -> Progress:
    """A callback mapping [0, 1] of a sub-step onto [start, stop] of ``progress``."""
    if progress is None:
        return None

    def sub(fraction: float, message: str) -> None:
        report(progress, start + (stop - start) * fraction, message)

    return sub

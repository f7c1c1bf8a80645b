"""What every bake driver shares: progress shares of its stages, stage timings, the direction set.

A driver lists its stages with a rough cost (:func:`stages`), times each
with a :class:`StageClock` and builds its direction set with
:func:`direction_set` before reporting any progress.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Callable, Iterator, Optional, Sequence

import numpy as np

from .. import directions as dirmod
from ..core.errors import InputError
from ..core.progress import Progress, scaled


def stages(progress: Progress, plan: Sequence[tuple], wanted, always=()) -> Callable[[str], Progress]:
    """``stage(name)``: a progress callback for stage ``name`` over its share of the whole job.

    Parameters
    ----------
    progress : callable or None
        ``(fraction, message)`` of the whole job.
    plan : sequence of (str, float)
        (stage, rough cost) in order.
    wanted, always : collections of str
        Stages neither ``wanted`` nor in ``always`` are left out; the others
        share [0, 1] by cost.

    Returns
    -------
    callable
        ``stage(name) -> progress`` for the stages kept.
    """
    plan = [(k, w) for k, w in plan if k in wanted or k in always]
    total_w = sum(w for _, w in plan)
    spans, acc = {}, 0.0
    for k, w in plan:
        spans[k] = (acc / total_w, (acc + w) / total_w)
        acc += w

    def stage(name):
        return scaled(progress, *spans[name])

    return stage


class StageClock:
    """Wall-clock seconds of each stage, in the order they ran (``timings``: dict str → float)."""

    def __init__(self) -> None:
        self.timings: dict[str, float] = {}

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        """Time the ``with`` body as stage ``name`` (recorded only when it finishes)."""
        t0 = time.perf_counter()
        yield
        self.timings[name] = time.perf_counter() - t0


def check_threads(threads: Optional[int]) -> None:
    """Raise :class:`InputError` unless ``threads`` is None or a whole number >= 1."""
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
                                or threads < 1):
        raise InputError(f"threads must be a whole number >= 1, got {threads!r}")


def direction_set(settings) -> dirmod.DirectionSet:
    """The direction set of the bake settings (``directions``, ``direction_domain``, ``direction_method``).

    Built before any progress is reported: a count the domain cannot take
    (a sphere needs 4) is an input error, not a failure of a started bake.
    """
    return dirmod.make(int(settings.directions), settings.direction_domain, settings.direction_method)

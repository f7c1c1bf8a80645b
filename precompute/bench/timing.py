"""Timing, memory and report helpers shared by every benchmark suite."""

from __future__ import annotations

import resource
import time
from typing import Callable, TypeVar

T = TypeVar("T")

__all__ = ["best_of", "peak_rss_bytes", "memory_line", "targets_line"]


def best_of(fn: Callable[[], T], repeat: int) -> tuple[float, T]:
    """(best wall-clock seconds, last result) of ``repeat`` calls of ``fn`` (at least one)."""
    best, out = float("inf"), None
    for _ in range(max(1, int(repeat))):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def peak_rss_bytes() -> int:
    """Peak resident memory of this process so far, in bytes (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def memory_line(peak_bytes: int) -> str:
    """``peak memory (RSS) of this run: N MiB``."""
    return f"peak memory (RSS) of this run: {peak_bytes / 2**20:.0f} MiB"


def targets_line(targets: dict) -> str:
    """``targets: name: met, name: MISSED, …`` of a suite's ``{name: bool}``."""
    return "targets: " + ", ".join(f"{k}: {'met' if v else 'MISSED'}" for k, v in targets.items())

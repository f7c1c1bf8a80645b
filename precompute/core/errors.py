"""Exceptions the user can cause.

Everything raised because of bad input derives from :class:`LoomlightError`.
Its message is one readable line; the CLI prints it and exits with status 2,
operators in Blender report it. Anything else escaping the backend is a bug.
"""

from __future__ import annotations


class LoomlightError(Exception):
    """Base class of every error caused by user input or the user's machine."""


class InputError(LoomlightError):
    """A file, array or parameter that cannot be used (missing, NaN, out of range)."""


class PresetError(LoomlightError):
    """A preset that fails validation; ``problems`` lists every problem found.

    Parameters
    ----------
    path : str
        The preset file (or ``"<preset>"`` for in-memory data).
    problems : list of str
        One line per problem, all collected before raising.
    """

    def __init__(self, path: str, problems: list[str]):
        self.path = path
        self.problems = list(problems)
        n = len(self.problems)
        super().__init__(f"{path}: {n} problem{'s' if n != 1 else ''}: " + "; ".join(self.problems))


class MemoryBudgetError(LoomlightError):
    """A job whose memory estimate exceeds the budget.

    Parameters
    ----------
    estimate : int
        Estimated peak bytes of the job.
    budget : int
        Bytes allowed.
    what : str
        The job, for the message.
    """

    def __init__(self, estimate: int, budget: int, what: str = "job"):
        self.estimate = int(estimate)
        self.budget = int(budget)
        super().__init__(
            f"{what} needs about {format_bytes(estimate)} of memory, more than the budget of "
            f"{format_bytes(budget)}; lower the resolution or the number of directions, "
            f"or raise the budget with --max-memory"
        )


class BundleError(LoomlightError):
    """A bundle that cannot be read (missing, corrupt, wrong schema)."""


class BundleExistsError(LoomlightError):
    """The output bundle exists and replacing it was not asked for."""


class CancelledError(LoomlightError):
    """The job was cancelled by the user; nothing was written."""


def format_bytes(n: float) -> str:
    """Human-readable byte count, e.g. ``'1.5 GiB'``."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024.0 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024.0
    return f"{n:.1f} TiB"  # pragma: no cover

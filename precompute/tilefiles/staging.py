"""Atomic writes: a file, or several files at once, appear whole or not at all.

Built on :mod:`precompute.core.atomic`: temporary siblings
``.NAME.tmp-PID-TAG.SUFFIX`` in the target's folder, flushed to the disk and
renamed over their targets only once every one of them is complete.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from ..core import atomic
from ..core.atomic import WriteError

__all__ = ["Staging", "write_atomic"]


class Staging:
    """Write several files so that either all of them appear or none.

    Use :meth:`temp` for a temporary sibling of each final path (same folder,
    same suffix, so format detection by extension still works), write into
    it, and leave the ``with`` block: on success every temporary file is
    flushed and renamed over its target, on an exception every one is removed.
    Targets that are symlinks are written through (their targets replaced).

    Examples
    --------
    >>> with Staging() as stage:                            # doctest: +SKIP
    ...     stage.temp("tile.ply").write_bytes(data)
    """

    def __init__(self):
        self._pairs: list = []

    def temp(self, final) -> Path:
        """A fresh temporary path next to ``final`` (or its symlink target), renamed to it on commit."""
        shown = Path(final)
        target = atomic.output_target(shown)
        atomic.remove_stale(target)
        tmp = atomic.temp_sibling(target)
        self._pairs.append((tmp, target, shown))
        return tmp

    def write_bytes(self, final, data: bytes) -> None:
        """Stage ``data`` for ``final``."""
        self.write_with(final, lambda tmp: atomic.write_all(tmp, data))

    def write_with(self, final, write: Callable[[Path], None]) -> None:
        """Stage ``final`` by calling ``write(tmp)``; errors name ``final``, not ``tmp``.

        Parameters
        ----------
        final : str or os.PathLike
        write : callable
            Writes the whole file at the path it is given.

        Raises
        ------
        WriteError
            ``write`` failed with an ``OSError`` or a :class:`WriteError`.
        """
        tmp = self.temp(final)
        try:
            write(tmp)
        except WriteError as exc:
            raise WriteError(final, exc.why) from None
        except OSError as exc:
            raise WriteError(final, atomic.reason(exc)) from None

    def commit(self) -> None:
        """Flush every temporary file and rename it over its target."""
        shown = None
        try:
            for tmp, _, shown in self._pairs:
                if not tmp.exists():
                    raise WriteError(shown, "nothing was written")
                atomic.fsync_file(tmp)
            with atomic.cancel_deferred():  # all of them or none, even on a SIGTERM
                for tmp, target, shown in self._pairs:
                    os.replace(tmp, target)
            for folder in {target.parent for _, target, _ in self._pairs}:
                atomic.fsync_dir(folder)
        except OSError as exc:
            self.abort()
            raise WriteError(shown, atomic.reason(exc)) from None
        except WriteError:
            self.abort()
            raise
        self._pairs = []

    def abort(self) -> None:
        """Remove every temporary file (targets are left as they were)."""
        for tmp, _, _ in self._pairs:
            try:
                tmp.unlink()
            except FileNotFoundError:
                pass
        self._pairs = []

    def __enter__(self) -> "Staging":
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.abort()
        return False


def write_atomic(files: dict) -> None:
    """Write every ``{path: bytes}`` of ``files`` through one :class:`Staging` (all or none).

    Raises
    ------
    WriteError
        A file cannot be written (``cannot write PATH: REASON``); none of
        them is then left behind.
    """
    with Staging() as stage:
        for path, data in files.items():
            stage.write_bytes(path, data)

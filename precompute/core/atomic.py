"""Outputs that appear whole or not at all, and the debris of killed runs.

Every file the project writes goes to a temporary sibling in the same
folder (``.NAME.tmp-PID-TAG[.SUFFIX]``), is flushed to the disk (the file,
then its folder) and renamed over ``NAME`` at the end: a full disk, an error
or a signal leaves the old ``NAME`` as it was. A bundle directory does the
same with a temporary directory, and moves the old bundle aside as
``.NAME.old-PID-TAG`` for the instant of the swap.

A run killed with SIGKILL cannot clean up, so its temporary siblings stay.
:func:`remove_stale` (called by every writer before it starts, and by
``inspect``) removes those whose process ``PID`` is no longer alive; those of
a live process (a concurrent run on the same output) are left alone.

Symlinked outputs (``docs/reliability.md``): a path that is a symlink is
written through it — the link stays, its target gets the new contents (a
dangling link creates its target). A link whose target's folder does not
exist is refused before any work (:func:`output_target`).
"""

from __future__ import annotations

import ctypes
import errno
import os
import re
import shutil
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from .errors import InputError
from .signals import deferred_cancel

try:
    import fcntl
except ImportError:  # Windows: no flock
    fcntl = None

__all__ = ["WriteError", "output_target", "check_file", "temp_sibling", "old_sibling", "fsync_file", "fsync_tree",
           "fsync_dir", "replacing", "write_bytes", "write_all", "stale_siblings", "remove_stale", "cancel_deferred", "folder_lock",
           "reason"]

# .NAME.tmp-PID-TAG[SUFFIX] and .NAME.old-PID-TAG; the PID names the process that made it.
_SIBLING = re.compile(r"^\.(?P<name>.+)\.(?P<kind>tmp|old)-(?P<pid>\d+)-[0-9a-f]{8}(?P<suffix>\.[^.]*)?$")
# Bundles moved aside before PIDs were in the name.
_LEGACY_OLD = re.compile(r"^\.(?P<name>.+)\.old-[0-9a-f]{8}$")


class WriteError(InputError):
    """An output that cannot be written; the message is ``cannot write PATH: REASON``.

    Parameters
    ----------
    path : str or os.PathLike
        The output as the user named it (not a temporary sibling).
    why : str
        What went wrong, e.g. ``"File too large"``.
    """

    def __init__(self, path, why: str):
        self.path = str(path)
        self.why = " ".join(str(why).split()) or "unknown error"
        super().__init__(f"cannot write {self.path}: {self.why}")


def reason(exc: OSError) -> str:
    """The readable reason of an ``OSError`` (its ``strerror``, else its text).

    Parameters
    ----------
    exc : OSError

    Returns
    -------
    str
    """
    return exc.strerror or str(exc) or type(exc).__name__


def output_target(path) -> Path:
    """The absolute path a write to ``path`` must replace: through a symlink, its target.

    Parameters
    ----------
    path : str or os.PathLike
        An output path as given by the user.

    Returns
    -------
    Path
        ``path`` made absolute; where ``path`` is a symlink (dangling or not),
        the file or directory it finally points to.

    Raises
    ------
    WriteError
        ``path`` is a symlink whose target's folder does not exist, or a
        symlink loop.
    """
    p = Path(path).expanduser().absolute()
    if not p.is_symlink():
        return p
    try:
        target = Path(os.path.realpath(p, strict=False))
    except OSError as exc:  # pragma: no cover - realpath(strict=False) rarely raises
        raise WriteError(p, reason(exc)) from None
    if target.is_symlink():
        raise WriteError(p, "symlink loop")
    if not target.parent.is_dir():
        raise WriteError(p, f"it is a symlink to {target}, whose folder does not exist")
    return target


def check_file(path) -> Path:
    """Check, before any work, that the file ``path`` can be written; remove its stale siblings.

    Parameters
    ----------
    path : str or os.PathLike
        An output file; a symlink is written through (its target replaced).

    Returns
    -------
    Path
        The absolute path that will be replaced (a symlink's target).

    Raises
    ------
    WriteError
        The folder does not exist, the path is a directory (``--force``
        does not replace directories either) or a symlink to a missing folder.
    """
    target = output_target(path)
    if not target.parent.is_dir():
        raise WriteError(path, f"no such folder {target.parent}")
    if target.is_dir():
        raise WriteError(path, "it is a directory; not replacing it, even with --force")
    remove_stale(target)
    return target


def temp_sibling(final, *, keep_suffix: bool = True) -> Path:
    """A fresh temporary path next to ``final``: ``.NAME.tmp-PID-TAG`` (plus ``final``'s suffix).

    Parameters
    ----------
    final : str or os.PathLike
    keep_suffix : bool
        Append ``final``'s suffix, so writers that choose the format by
        extension (OpenImageIO) still do.

    Returns
    -------
    Path
    """
    final = Path(final)
    suffix = final.suffix if keep_suffix else ""
    return final.with_name(f".{final.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}{suffix}")


def old_sibling(final) -> Path:
    """Where an existing directory ``final`` waits while its replacement moves in: ``.NAME.old-PID-TAG``."""
    final = Path(final)
    return final.with_name(f".{final.name}.old-{os.getpid()}-{uuid.uuid4().hex[:8]}")


def fsync_file(path) -> None:
    """Flush a written file's data to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(folder) -> None:
    """Flush a folder's entries (a rename into it) to the disk, where the system allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return  # e.g. Windows: folders cannot be opened
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.EBADF):  # file systems without directory fsync
            raise
    finally:
        os.close(fd)


def fsync_tree(folder) -> None:
    """:func:`fsync_file` every file under ``folder``, then :func:`fsync_dir` every folder."""
    for root, _, names in os.walk(folder):
        for name in names:
            fsync_file(os.path.join(root, name))
        fsync_dir(root)


@contextmanager
def replacing(final, *, shown=None) -> Iterator[Path]:
    """Yield a temporary sibling of ``final``; on success it is flushed and renamed over ``final``.

    Parameters
    ----------
    final : str or os.PathLike
        The file to replace (see :func:`output_target` for symlinks).
    shown : str or os.PathLike, optional
        The path named in errors (default ``final``).

    Raises
    ------
    WriteError
        An ``OSError`` while writing, flushing or renaming (the temporary
        file is removed and ``final`` is left as it was).
    """
    final = Path(final)
    tmp = temp_sibling(final)
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, final)
        fsync_dir(final.parent)
    except OSError as exc:
        raise WriteError(shown or final, reason(exc)) from None
    finally:
        _unlink(tmp)


def write_bytes(final, data: bytes, *, shown=None) -> None:
    """Write ``data`` to ``final`` atomically (see :func:`replacing`).

    Parameters
    ----------
    final : str or os.PathLike
    data : bytes
    shown : str or os.PathLike, optional
        The path named in errors.
    """
    with replacing(final, shown=shown) as tmp:
        write_all(tmp, data)


def write_all(path, data: bytes) -> None:
    """Create ``path`` with ``data``; a short write (a full disk) raises ``OSError``.

    Parameters
    ----------
    path : str or os.PathLike
    data : bytes
    """
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_BINARY", 0), 0o666)
    try:
        view = memoryview(data)
        while view:
            n = os.write(fd, view)
            view = view[n:]
    finally:
        os.close(fd)


def stale_siblings(final) -> list[Path]:
    """The temporary and moved-aside siblings of ``final`` left by runs that are no longer alive.

    Parameters
    ----------
    final : str or os.PathLike
        An output path (file or bundle directory).

    Returns
    -------
    list of Path
        Sorted; siblings of this process and of other live processes are not listed.
    """
    final = Path(final)
    folder = final.parent
    if not folder.is_dir():
        return []
    out = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return []
    for entry in entries:
        m = _SIBLING.match(entry.name)
        if m is not None and m["name"] == final.name and not _alive(int(m["pid"])):
            out.append(Path(entry.path))
            continue
        m = _LEGACY_OLD.match(entry.name)
        if m is not None and m["name"] == final.name:
            out.append(Path(entry.path))
    return sorted(out)


def remove_stale(final, on_removed: Callable[[Path], None] | None = None) -> list[Path]:
    """Remove :func:`stale_siblings` of ``final``; returns those removed.

    Parameters
    ----------
    final : str or os.PathLike
    on_removed : callable, optional
        Called with each path removed (e.g. to report it).

    Returns
    -------
    list of Path
    """
    removed = []
    for p in stale_siblings(final):
        try:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
        except FileNotFoundError:
            continue  # another run removed it first
        except OSError:
            continue  # not ours to remove (permissions): left for the user
        removed.append(p)
        if on_removed is not None:
            on_removed(p)
    return removed


@contextmanager
def cancel_deferred() -> Iterator[None]:
    """Hold SIGTERM and SIGINT back for the block (renames that must not be split by a cancel).

    A cancel that arrives meanwhile is dropped: the output is in place, the
    cancel came too late. Blocking the signals is not enough while numpy's
    threads run (:func:`precompute.core.signals.deferred_cancel` says why).
    """
    with deferred_cancel(drop=True):
        yield


@contextmanager
def folder_lock(folder) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``folder`` (serializes swaps of outputs in it between processes)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)) if fcntl is not None else None
    except OSError:
        fd = None
    if fd is None:
        yield  # Windows: folders cannot be opened or locked
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists (this process counts)."""
    if pid == os.getpid():
        return True
    if pid <= 0:
        return False
    if os.name == "nt":
        return _alive_windows(pid)
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    except OSError:
        return False
    return True


def _alive_windows(pid: int) -> bool:
    """:func:`_alive` on Windows, where ``os.kill`` would end the process instead of asking."""
    kernel32 = ctypes.WinDLL("kernel32", use_last_error=True)
    handle = kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
    if not handle:
        return ctypes.get_last_error() == 5  # ERROR_ACCESS_DENIED: exists, not ours
    try:
        code = ctypes.c_ulong()
        return bool(kernel32.GetExitCodeProcess(handle, ctypes.byref(code))) and code.value == 259  # STILL_ACTIVE
    finally:
        kernel32.CloseHandle(handle)


def _unlink(path: Path) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass

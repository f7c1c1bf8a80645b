"""Reading a tile file's bytes: its size checked against a limit first, one line for every failure."""

from __future__ import annotations

from pathlib import Path

from ..core.errors import InputError
from ..core.limits import check_file_size

__all__ = ["read_limited"]


def read_limited(path, limit: int, what: str) -> bytes:
    """The bytes of ``path``, refused before reading when the file is larger than ``limit``.

    Parameters
    ----------
    path : str or os.PathLike
    limit : int
        Bytes (a constant of :mod:`precompute.core.limits`).
    what : str
        The kind of file, for the message (``"mesh file"``).

    Raises
    ------
    InputError
        ``PATH: no such file``, ``PATH: cannot read the file: …`` or the size limit.
    """
    path = Path(path)
    check_file_size(path, limit, what)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, not a {what}") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the file: {exc.strerror}") from None

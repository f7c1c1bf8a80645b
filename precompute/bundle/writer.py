"""Writing bundles atomically: a temporary sibling, flushed and renamed into place at the end.

A failed or cancelled bake leaves nothing half-written, and an existing
bundle is only replaced when asked (``force``). Products are written by the
codec registered under their name (:mod:`precompute.bundle.products`).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from ..core import atomic
from ..core.errors import BundleExistsError, InputError
from ..core.images import write_image
from ..core.signals import mark_output_in_place
from . import products as codecs
from .layout import FORMAT, MANIFEST, SCHEMA, SUFFIX


def check_output(out, force: bool = False) -> Path:
    """Check that a bundle can be written at ``out`` before any work starts.

    Also removes the stale temporary and moved-aside siblings of ``out``
    left by killed runs (:func:`precompute.core.atomic.remove_stale`).

    Parameters
    ----------
    out : path-like
        The bundle directory, ``NAME.loom``; a symlink is followed (its
        target is what gets written, the link stays).
    force : bool
        Whether an existing bundle may be replaced.

    Returns
    -------
    Path
        The absolute path that will be written (a symlink's target).

    Raises
    ------
    InputError
        Wrong suffix, not a directory, not a bundle, a symlink to a missing
        folder, or an unwritable folder.
    BundleExistsError
        The bundle exists and ``force`` is false.
    """
    given = Path(out).expanduser().absolute()
    if given.suffix != SUFFIX:
        raise InputError(f"bundle path must end in {SUFFIX}: {given}")
    p = atomic.output_target(given)
    via = f" (the target of the symlink {given})" if p != given else ""
    if p.suffix != SUFFIX:
        raise InputError(f"{given} is a symlink to {p}, which does not end in {SUFFIX}; not writing through it")
    # Say what --force would do before suggesting it: some paths it refuses too.
    if p.exists() and not p.is_dir():
        raise InputError(f"{p}{via} exists and is not a bundle directory; not replacing it, even with --force")
    if p.exists() and not (p / MANIFEST).is_file() and any(p.iterdir()):
        raise InputError(f"{p}{via} exists and is not a Loomlight bundle; not replacing it, even with --force")
    if p.exists() and not force:
        raise BundleExistsError(f"{p}{via} exists; use --force to replace it")
    parent = p.parent
    if not parent.is_dir():
        raise InputError(f"output folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"output folder {parent} is not writable")
    atomic.remove_stale(p)
    return p


class BundleWriter:
    """Collects files in a temporary sibling and moves them into place on commit.

    Use as a context manager; leaving the block without :meth:`commit` (an
    exception, a cancel) removes the temporary directory. Its name,
    ``.NAME.loom.tmp-PID-TAG``, lets a later run remove it should this
    process be killed (SIGKILL) before it could.

    Parameters
    ----------
    out : path-like
        Final bundle directory ``NAME.loom``.
    force : bool
        Replace an existing bundle.
    """

    def __init__(self, out, force: bool = False):
        self.out = check_output(out, force)
        self.force = force
        # What is at ``out`` now: at commit, a different bundle there means a
        # concurrent run got there first, and this one does not replace it.
        self._found = _identity(self.out)
        self.tmp = atomic.temp_sibling(self.out, keep_suffix=False)
        self.files: dict[str, dict] = {}
        self._committed = False

    def __enter__(self) -> "BundleWriter":
        try:
            self.tmp.mkdir()
        except OSError as exc:
            raise atomic.WriteError(self.out, atomic.reason(exc)) from None
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self._committed:
            shutil.rmtree(self.tmp, ignore_errors=True)

    def image(self, filename: str, array: np.ndarray, *, dtype: str = "half",
              channels=None) -> str:
        """Write one EXR into the bundle and record it in the manifest's ``files``.

        Parameters
        ----------
        filename : str
            Name inside the bundle.
        array : (H,W) or (H,W,C) array
        dtype : {"half", "float"}
        channels : sequence of str, optional
            EXR channel names.

        Returns
        -------
        str
            ``filename``, for the product's manifest entry.

        Raises
        ------
        WriteError
            The file cannot be written (a full disk): ``cannot write NAME.loom: REASON (FILE)``.
        """
        a = np.asarray(array)
        try:
            write_image(str(self.tmp / filename), a, dtype=dtype, channels=channels)
        except atomic.WriteError as exc:
            raise atomic.WriteError(self.out, f"{exc.why} (writing {filename})") from None
        self.files[filename] = {
            "shape": list(a.shape), "dtype": dtype,
            "channels": list(channels) if channels else None,
        }
        return filename

    def product(self, name: str, value, **options) -> dict:
        """Write a product with the codec registered under ``name``.

        Parameters
        ----------
        name : str
            Product name (a key of :data:`precompute.bundle.products.CODECS`).
        value
            What the codec writes (see its ``write``).
        **options
            Passed to the codec's ``write``.

        Returns
        -------
        dict
            The product's manifest entry.
        """
        return codecs.codec(name).write(self, value, **options)

    def commit(self, manifest: dict) -> Path:
        """Write ``bundle.json``, flush everything to the disk and move the bundle into place.

        Parameters
        ----------
        manifest : dict
            Everything but ``format``, ``schema`` and ``files``, which are added here.

        Returns
        -------
        Path
            The bundle directory.

        Raises
        ------
        WriteError
            ``bundle.json`` or a flush failed (a full disk), or the swap failed.
        BundleExistsError
            Another run wrote ``out`` while this one worked.
        """
        doc = dict(manifest)
        doc["format"] = FORMAT
        doc["schema"] = SCHEMA
        doc["files"] = self.files
        text = json.dumps(jsonable(doc), indent=2, sort_keys=True) + "\n"
        try:
            atomic.write_all(self.tmp / MANIFEST, text.encode("utf-8"))
            atomic.fsync_tree(self.tmp)
        except OSError as exc:
            raise atomic.WriteError(self.out, f"{atomic.reason(exc)} (writing {MANIFEST})") from None
        # The two renames below must not be split by a cancel (SIGTERM),
        # which could leave the old bundle moved aside and no new one; the
        # folder lock keeps a concurrent run's swap from interleaving.
        try:
            with atomic.cancel_deferred(), atomic.folder_lock(self.out.parent):
                return self._move_into_place()
        except OSError as exc:
            raise atomic.WriteError(self.out, atomic.reason(exc)) from None

    def _move_into_place(self) -> Path:
        old = None
        if _identity(self.out) != self._found:
            raise BundleExistsError(f"{self.out} was written by another run while this one worked; "
                                    f"not replacing it (nothing written)")
        if self.out.exists():
            if not self.force:
                raise BundleExistsError(f"{self.out} exists; use --force to replace it")
            old = atomic.old_sibling(self.out)
            os.rename(self.out, old)
        try:
            os.rename(self.tmp, self.out)
        except BaseException:
            if old is not None:
                os.rename(old, self.out)
            raise
        self._committed = True
        mark_output_in_place()  # a cancel from now on is too late (the command line ignores it)
        atomic.fsync_dir(self.out.parent)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.out


def _identity(path: Path):
    """(device, inode, change time) of ``path``, or None where nothing is there."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_ctime_ns)


def jsonable(x):
    """Numpy scalars and arrays, tuples and paths → plain JSON types (floats kept exactly).

    Parameters
    ----------
    x : object
        A manifest or part of one.

    Returns
    -------
    object
        The same structure of dicts (str keys), lists, str, int, float, bool, None.
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    return x

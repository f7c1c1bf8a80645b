"""Bundle paths inside Blender: stored relative to the .blend, resolved back, checked as outputs.

A bundle is a directory ``NAME.loom`` (``docs/bundle-format.md``). Scene and
material settings store its path relative to the .blend file where they can
(``//…``, :func:`stored`); :func:`absolute` resolves a stored path, and
:func:`resolve_output` checks the path an operator is asked to write.
"""

import os
from pathlib import Path

import bpy

from ...precompute import bundle as bundlemod
from ...precompute.core.errors import BundleError, BundleExistsError, InputError

#: Suffix of a bundle directory, added to an output path without it.
BUNDLE_SUFFIX = ".loom"


def absolute(path: str) -> Path:
    """Absolute, normalized path of a stored bundle path (``//`` = the .blend's folder; ``..`` resolved)."""
    if path.startswith("//") and not bpy.data.filepath:
        raise BundleError(f"bundle path {path!r} is relative to the .blend file, which is not saved")
    return Path(os.path.normpath(Path(bpy.path.abspath(path)).absolute()))


def stored(path: os.PathLike | str) -> str:
    """How to store ``path``: relative to the .blend (``//…``) when it is saved and on the same drive."""
    p = str(Path(path).absolute())
    if bpy.data.filepath:
        try:
            return bpy.path.relpath(p)
        except ValueError:  # another drive (Windows)
            return p
    return p


def open_bundle(path: str):
    """Open a bundle from a stored or absolute path (BundleError with one line if it is not one)."""
    return bundlemod.open(absolute(path))


def resolve_output(raw: str, *, overwrite: bool) -> Path:
    """Absolute bundle directory for an operator's ``output`` property (``//`` = next to the .blend).

    A missing ``.loom`` suffix is added.

    Raises
    ------
    InputError
        No path, a relative path in an unsaved file, a missing folder, or a
        file (not a directory) in the way.
    BundleExistsError
        The bundle exists and ``overwrite`` is off.
    """
    raw = raw.strip()
    if not raw:
        raise InputError("choose an output bundle path")
    if raw.startswith("//") and not bpy.data.filepath:
        raise InputError(f"output {raw!r} is relative to the .blend file, which is not saved yet; save it or choose an absolute path")
    path = Path(bpy.path.abspath(raw)).absolute()
    if path.suffix != BUNDLE_SUFFIX:
        path = path.with_name(path.name + BUNDLE_SUFFIX)
    if not path.parent.is_dir():
        raise InputError(f"output folder {path.parent} does not exist")
    if path.exists():
        if not path.is_dir():
            raise InputError(f"output {path} exists and is not a bundle directory")
        if not overwrite:
            raise BundleExistsError(f"bundle {path} exists; enable Overwrite to replace it")
    return path

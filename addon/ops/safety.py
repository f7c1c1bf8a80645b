"""Operators that fail leave the file as it was: one error line, nothing added, settings restored.

:func:`guarded` wraps an operator's ``execute`` (or a method it calls). Before the
body runs it takes a :class:`Snapshot`: the data-blocks of the collections
in :data:`COLLECTIONS` (by ``session_uid``) and the values of the scene's
``Scene.loomlight`` settings. When the body raises, or returns
``{'CANCELLED'}``, every data-block it added is removed and the settings
are set back; an exception becomes one ``ERROR`` report (a
:class:`~precompute.core.errors.LoomlightError` as its message; anything
else, a bug, with its type and the traceback printed to the console) and
the operator returns ``{'CANCELLED'}``.

What this cannot take back: edits to data-blocks that existed before (a
material's tree rebuilt before a later one failed). The builders read and
check a bundle completely before they change anything, so a bad bundle fails
before that point (``docs/reliability.md``, "In Blender").
"""

from __future__ import annotations

import functools
import traceback
from dataclasses import dataclass

import bpy

from ...precompute.core.errors import LoomlightError

#: ``bpy.data`` collections an operator of the extension may add to, in the order
#: their additions are removed (users before what they use).
COLLECTIONS = ("objects", "collections", "meshes", "curves", "materials", "node_groups", "images", "texts",
               "lights", "worlds")
#: Longest error line reported (a message naming a huge value is cut).
MAX_MESSAGE = 400


def one_line(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` on one line: runs of whitespace (newlines too) become one space, cut to ``limit`` characters.

    Parameters
    ----------
    text : str
        A message, possibly several lines long.
    limit : int
        Longest result; a longer message ends in ``…``.

    Returns
    -------
    str
    """
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 1] + "…"


def settings_values(settings) -> dict:
    """Values of every property of a property group (``Scene.loomlight``), as comparable Python values.

    Parameters
    ----------
    settings : bpy.types.PropertyGroup or None

    Returns
    -------
    dict
        property name → value (arrays as tuples, pointers as the ID or None);
        empty for None.
    """
    if settings is None:
        return {}
    values = {}
    for prop in settings.bl_rna.properties:
        name = prop.identifier
        if name == "rna_type" or prop.is_readonly:
            continue
        value = getattr(settings, name)
        if prop.type in {'BOOLEAN', 'INT', 'FLOAT'} and getattr(prop, "is_array", False):
            value = tuple(value)
        values[name] = value
    return values


@dataclass
class Snapshot:
    """What :func:`restore` sets back: data-block ids per collection and the scene's settings.

    Attributes
    ----------
    ids : dict of str to frozenset of int
        ``bpy.data`` collection name → ``session_uid`` of each data-block in it.
    scene : bpy.types.Scene or None
        The scene whose ``loomlight`` settings were saved.
    settings : dict
        :func:`settings_values` of ``scene.loomlight``.
    """

    ids: dict
    scene: object
    settings: dict


def take(scene) -> Snapshot:
    """A :class:`Snapshot` of ``bpy.data`` and of ``scene.loomlight`` (``scene`` may be None)."""
    ids = {name: frozenset(block.session_uid for block in getattr(bpy.data, name)) for name in COLLECTIONS}
    return Snapshot(ids, scene, settings_values(getattr(scene, "loomlight", None)))


def restore(snapshot: Snapshot) -> None:
    """Set the scene's settings back and remove every data-block added since ``snapshot``.

    Settings first: a pointer setting may hold an object that is about to go.
    """
    settings = getattr(snapshot.scene, "loomlight", None)
    if settings is not None:
        for name, value in snapshot.settings.items():
            if settings_values_equal(getattr(settings, name), value):
                continue
            try:
                setattr(settings, name, value)
            except (TypeError, ValueError, ReferenceError):
                pass  # an enum item or pointer target that no longer exists: leave the current value
    added = []
    for name in COLLECTIONS:
        before = snapshot.ids[name]
        added.extend(block for block in getattr(bpy.data, name) if block.session_uid not in before)
    if added:
        bpy.data.batch_remove(added)


def settings_values_equal(current, saved) -> bool:
    """Whether a setting's current value equals its saved one (arrays compared as tuples)."""
    if hasattr(current, "__len__") and not isinstance(current, str):
        return tuple(current) == tuple(saved)
    return current == saved


def failure_message(op, ex: BaseException) -> str:
    """The one-line report of exception ``ex`` in operator ``op``."""
    if isinstance(ex, LoomlightError):
        return one_line(str(ex))
    label = getattr(op, "bl_label", type(op).__name__)
    return one_line(f"{label} failed: {type(ex).__name__}: {ex} (a bug: the console has the details)")


def guarded(method):
    """Decorate an operator's ``execute(self, context)``, or a method it or ``invoke`` calls.

    Not ``invoke`` itself: Blender passes a registered method as many
    arguments as its code names, and the wrapper names two (``self, context``).

    On an exception or a ``{'CANCELLED'}`` result, what the method added to
    ``bpy.data`` is removed and ``context.scene.loomlight`` set back; an
    exception is reported as one ``ERROR`` line (:func:`failure_message`) and
    the operator returns ``{'CANCELLED'}``. ``KeyboardInterrupt`` and
    ``SystemExit`` still propagate (after the restore).
    """

    @functools.wraps(method)
    def wrapper(self, context, *args, **kwargs):
        snapshot = take(getattr(context, "scene", None))
        try:
            result = method(self, context, *args, **kwargs)
        except Exception as ex:  # noqa: BLE001 - reported (with the traceback for a bug), never silent
            restore(snapshot)
            if not isinstance(ex, LoomlightError):
                traceback.print_exc()
            self.report({'ERROR'}, failure_message(self, ex))
            return {'CANCELLED'}
        except BaseException:
            restore(snapshot)
            raise
        if 'CANCELLED' in result:
            restore(snapshot)
        return result

    return wrapper

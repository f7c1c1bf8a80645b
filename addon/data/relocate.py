"""Moved bundles: find them by name and repair the materials and images that point at the old place.

A Loomlight material stores its bundle's path (``Material.loomlight.bundle_path``)
and its images the absolute path of their files (:data:`.bundle_images.FILE_KEY`).
When only the bundle directory moved, :func:`relocate_missing` looks for a
directory of the same name (``NAME.loom``) next to the .blend file and in the
scene's *Bundle Search Path* (``Scene.loomlight.bundle_search_path``, folders
separated by ``;``), and points the materials, their images (reloaded in
place: no ``*.001`` copies, no broken images left) and the scene's bundle at
it. :func:`relocate_to` does the same for a bundle the user loaded from its
new place. Bundles found nowhere are returned, one per stored path, so the
caller can warn once per bundle.
"""

import sys
from dataclasses import dataclass, field
from pathlib import Path

import bpy
from bpy.app.handlers import persistent

from ...precompute import bundle as bundlemod
from ...precompute.core.errors import LoomlightError
from .bundle_images import FILE_KEY
from .bundles import absolute, stored

#: Separator of the folders of the bundle search path (``;`` works on every system, unlike ``os.pathsep``).
SEARCH_PATH_SEPARATOR = ";"


@dataclass
class MissingBundle:
    """A bundle some materials use that is not where they say.

    Attributes
    ----------
    path : Path
        Where the materials expect it (absolute).
    materials : list of str
        Names of the materials using it.
    """

    path: Path
    materials: list = field(default_factory=list)

    def message(self) -> str:
        """One warning line: the bundle, the materials that render wrong, and what to do."""
        return (f"Loomlight: bundle {self.path.name} not found at {self.path.parent} "
                f"(materials {', '.join(sorted(self.materials))}); load it from its new place "
                "or add its folder to the Bundle Search Path")


def missing_bundles() -> list[MissingBundle]:
    """Bundles that Loomlight materials use and that do not exist (or have no manifest), one per path."""
    out: dict[Path, MissingBundle] = {}
    for mat in bpy.data.materials:
        s = getattr(mat, "loomlight", None)
        if s is None or s.kind == 'NONE' or not s.bundle_path or mat.library is not None:
            continue  # a linked material's paths are its library's (read-only, resolved by Blender)
        try:
            path = absolute(s.bundle_path)
        except LoomlightError:  # relative to an unsaved file: nothing to look for
            continue
        if not (path / bundlemod.MANIFEST).is_file():
            out.setdefault(path, MissingBundle(path)).materials.append(mat.name)
    return list(out.values())


def search_folders(scene) -> list[Path]:
    """Folders to look for moved bundles in: the .blend's folder, then the scene's search path."""
    folders = [Path(bpy.path.abspath("//")).absolute()] if bpy.data.filepath else []
    raw = getattr(getattr(scene, "loomlight", None), "bundle_search_path", "") if scene is not None else ""
    for entry in raw.split(SEARCH_PATH_SEPARATOR):
        entry = entry.strip()
        if entry and not (entry.startswith("//") and not bpy.data.filepath):
            folders.append(Path(bpy.path.abspath(entry)).absolute())
    return folders


def find_bundle(name: str, folders) -> Path | None:
    """The first ``folder/name`` that is a bundle directory (holds ``bundle.json``), or None."""
    return next((f / name for f in folders if (f / name / bundlemod.MANIFEST).is_file()), None)


def relocate(old: Path, new: Path) -> int:
    """Point everything that uses the bundle at ``old`` to the bundle at ``new``; returns the materials moved.

    Materials get the new path; images tagged with a file of ``old`` get the
    file at the same place in ``new`` and are reloaded in place (derived,
    packed images keep their pixels and only change tags); a scene whose
    bundle was ``old`` gets ``new``.
    """
    old, new = Path(old), Path(new)
    moved = 0
    for mat in bpy.data.materials:
        s = getattr(mat, "loomlight", None)
        if s is None or s.kind == 'NONE' or not s.bundle_path:
            continue
        try:
            if absolute(s.bundle_path) != old:
                continue
        except LoomlightError:
            continue
        s.bundle_path = stored(new)
        moved += 1
    prefix = str(old) + "/"
    for img in bpy.data.images:
        tag = img.get(FILE_KEY)
        if not isinstance(tag, str) or not (tag.startswith(prefix) or tag.startswith(str(old) + "\\")):
            continue
        rel = tag[len(prefix):]
        img[FILE_KEY] = str(new / rel)  # the stamp stays: the same bundle, moved
        if "#" not in rel:  # a file image (derived ones are packed and keep their pixels)
            img.filepath = stored(new / rel)
            img.reload()
    for scene in bpy.data.scenes:
        s = getattr(scene, "loomlight", None)
        if s is not None and s.bundle_path:
            try:
                if absolute(s.bundle_path) == old:
                    s.bundle_path = stored(new)
            except LoomlightError:
                continue
    return moved


def relocate_missing(scene) -> tuple[int, list[MissingBundle]]:
    """Find every missing bundle by name (:func:`search_folders`) and repair what uses it.

    Returns
    -------
    (int, list of MissingBundle)
        How many bundles were found and relocated, and those still missing.
    """
    folders = search_folders(scene)
    found, still = 0, []
    for missing in missing_bundles():
        new = find_bundle(missing.path.name, folders)
        if new is None:
            still.append(missing)
        else:
            relocate(missing.path, new)
            found += 1
    return found, still


def relocate_to(b) -> int:
    """Point missing bundles of the same directory name as bundle ``b`` (just loaded) at it; returns how many."""
    count = 0
    for missing in missing_bundles():
        if missing.path.name == b.path.name and missing.path != b.path:
            relocate(missing.path, b.path)
            count += 1
    return count


@persistent
def on_load_post(*_args) -> None:
    """``load_post`` handler: relocate moved bundles of the opened file, one warning line per missing one.

    A handler cannot report to the window, so the warnings go to the
    console (stderr); the panel shows missing bundles too.
    """
    _found, still = relocate_missing(getattr(bpy.context, "scene", None))
    for missing in still:
        print(f"WARNING: {missing.message()}", file=sys.stderr)

"""Build the cloth asset library: bake the presets (``batch``), then write the .blend in a Blender worker.

:func:`build_library` runs the whole build (``python -m precompute assets``,
``make assets``):

1. the presets are planned (:func:`.plan.plan_entries`; with ``scale < 1``
   scaled copies go to ``OUT/.assets-work/``);
2. their bundles are baked into ``OUT/bundles/`` by :func:`precompute.batch.run_batch`
   (a local cluster or a farm; ``resume`` keeps bundles and blocks of an
   earlier run) — skipped with ``bake=False``, when the bundles are there;
3. the Blender worker ``workers/asset_library.py`` builds one material per
   bundle with the extension's own operators, renders its preview, marks it
   as an asset in its catalog and saves ``OUT/.Loomlight Cloth.blend.tmp-…``
   (in the library folder, so the paths it stores relative stay right);
4. the catalog file and the .blend are renamed into place.

Outputs are atomic: the .blend and the catalog file are replaced only when
the whole build succeeded; a failure or a cancel removes the temporary files
(and ``OUT`` itself when this build made it and nothing was baked). Bundles
baked before a failure are whole (each is written by the batch's atomic
commit) and are reused by ``resume``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from .. import bundle as bundlemod
from ..batch import run_batch
from ..core import atomic
from ..core.blender_worker import run_worker
from ..core.errors import InputError, LoomlightError
from ..core.progress import report, scaled
from .plan import BLEND_NAME, BUNDLES_DIR, CATALOG_FILE, CATALOGS, catalog_id, catalogs_text, material_level, \
    plan_entries

__all__ = ["LibraryResult", "build_library", "WORK_DIR", "PREVIEW_SIZE"]

#: Work folder of a build inside the library folder (scaled presets), removed when the build succeeds.
WORK_DIR = ".assets-work"
#: Default preview side in pixels (Blender's own asset previews are 256² at most).
PREVIEW_SIZE = 128
#: Seconds the Blender worker may take per material (previews render on software GL here).
WORKER_SECONDS_PER_ASSET = 300.0


@dataclass(frozen=True)
class LibraryResult:
    """What a build wrote.

    Attributes
    ----------
    blend : Path
        ``OUT/Loomlight Cloth.blend``.
    catalogs : Path
        ``OUT/blender_assets.cats.txt``.
    assets : tuple of dict
        Per material: ``name`` (material), ``preset``, ``bundle`` (relative to OUT), ``level``, ``catalog``.
    seconds : float
        Wall-clock seconds of the whole build.
    sheet : Path or None
        The contact sheet of the previews, where one was asked for.
    """

    blend: Path
    catalogs: Path
    assets: tuple
    seconds: float
    sheet: Optional[Path] = None


def build_library(files, out_dir, *, scale: float = 1.0, bake: bool = True, workers: Optional[int] = None,
                  scheduler: Optional[str] = None, resume: bool = False, force: bool = False,
                  preview_size: int = PREVIEW_SIZE, samples: int = 8, sheet=None, threads: Optional[int] = None,
                  progress: Optional[Callable] = None) -> LibraryResult:
    """Bake ``files`` and write the asset library into ``out_dir``.

    Parameters
    ----------
    files : sequence of path-like
        Preset files (or bundled preset names).
    out_dir : path-like
        The library folder (made if missing).
    scale : float
        In (0, 1]: sample counts of every preset × ``scale`` (quick test libraries).
    bake : bool
        Bake the bundles first; False uses those in ``OUT/bundles`` (each must exist).
    workers, scheduler, resume, force, threads
        As :func:`precompute.batch.run_batch`.
    preview_size : int
        Preview side in pixels, 16..512.
    samples : int
        EEVEE samples of each preview, 1..256.
    sheet : path-like, optional
        A PNG to write with every preview side by side (documentation).
    progress : callable, optional
        ``progress(fraction, message)``.

    Returns
    -------
    LibraryResult

    Raises
    ------
    InputError
        Bad arguments, a preset that failed to bake (its one-line error), a
        missing bundle with ``bake=False``, no ``bpy`` for the worker.
    PresetError
        A preset that does not load.
    CancelledError
        SIGINT/SIGTERM (nothing of the .blend or catalog file is left half-written).
    """
    t0 = time.perf_counter()
    if not 16 <= int(preview_size) <= 512:
        raise InputError(f"--preview-size must be in 16..512, got {preview_size}")
    if not 1 <= int(samples) <= 256:
        raise InputError(f"--samples must be in 1..256, got {samples}")
    out = Path(out_dir).expanduser().absolute()
    if out.exists() and not out.is_dir():
        raise InputError(f"library folder {out} exists and is not a folder")
    if not out.parent.is_dir():
        raise InputError(f"folder {out.parent} does not exist")
    sheet_path = None if sheet is None else atomic.check_file(Path(sheet).absolute())
    made_out = not out.exists()
    work = out / WORK_DIR
    try:
        out.mkdir(exist_ok=True)
        if scale < 1.0:
            work.mkdir(exist_ok=True)
        entries = plan_entries(files, work, scale)
        if bake:
            _bake(entries, out / BUNDLES_DIR, scaled(progress, 0.0, 0.7), workers=workers, scheduler=scheduler,
                  resume=resume, force=force, threads=threads)
        report(progress, 0.7, f"writing the library: {len(entries)} materials")
        assets = _write_library(entries, out, preview_size=int(preview_size), samples=int(samples),
                                sheet=sheet_path)
    except BaseException:
        _clean_up(out, work, made_out)
        raise
    shutil.rmtree(work, ignore_errors=True)
    report(progress, 1.0, f"wrote {out / BLEND_NAME}")
    return LibraryResult(out / BLEND_NAME, out / CATALOG_FILE, assets, time.perf_counter() - t0, sheet_path)


def _bake(entries, bundles: Path, progress, **options) -> None:
    """Bake the entries' presets into ``bundles`` with the batch; raise the failures as one line."""
    def events(event):
        who = f"{event['preset']}: " if event["preset"] else ""
        report(progress, float(event["overall"]), f"{who}{event['message']}")

    outcomes = run_batch([e.preset for e in entries], bundles, events=events if progress else None, **options)
    failed = [o for o in outcomes if o.status not in ("baked", "skipped")]
    if failed:
        first = failed[0]
        more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
        raise InputError(f"{len(failed)} of {len(outcomes)} presets did not bake, no library written; "
                         f"{first.preset}: {first.error or first.status}{more}")


def _write_library(entries, out: Path, *, preview_size: int, samples: int, sheet) -> tuple:
    """Run the Blender worker on the baked bundles and move the .blend and the catalog file into place."""
    assets = []
    for e in entries:
        path = out / e.bundle
        try:
            b = bundlemod.open(path)
        except LoomlightError as exc:
            raise InputError(f"{e.name}: no usable bundle at {path} ({exc}); bake it first") from None
        assets.append({"name": e.name, "preset": str(e.source), "bundle": e.bundle, "level": material_level(b.products),
                       "catalog": e.catalog, "catalog_id": catalog_id(e.catalog), "description": e.description})
    blend = out / BLEND_NAME
    cats = out / CATALOG_FILE
    for target in (blend, cats):
        atomic.check_file(target)
    tmp_blend = atomic.temp_sibling(blend)
    tmp_sheet = None if sheet is None else atomic.temp_sibling(sheet)
    try:
        with tempfile.TemporaryDirectory(prefix="loomlight-assets-") as folder:
            params = {"library": str(out), "blend": str(tmp_blend), "assets": assets, "preview_size": preview_size,
                      "samples": samples, "sheet": None if tmp_sheet is None else str(tmp_sheet),
                      "catalogs": {n: catalog_id(n) for n in CATALOGS}}
            result = run_worker("asset_library", folder, params, {}, what="the asset library",
                                timeout=WORKER_SECONDS_PER_ASSET * max(1, len(assets)))
        if not tmp_blend.is_file():
            raise InputError(f"the Blender worker wrote no {blend.name}")
        atomic.write_bytes(cats, catalogs_text().encode("utf-8"))
        atomic.fsync_file(tmp_blend)
        os.replace(tmp_blend, blend)
        if tmp_sheet is not None:
            os.replace(tmp_sheet, sheet)
    finally:
        for t in (tmp_blend, tmp_blend.with_name(tmp_blend.name + "1"), tmp_blend.with_name(tmp_blend.name + "@"),
                  tmp_sheet):
            if t is not None and t.exists():
                t.unlink()
    names = {a["name"]: m for a, m in zip(assets, result.get("materials", []))}
    return tuple({**a, "material": names.get(a["name"], "")} for a in assets)


def _clean_up(out: Path, work: Path, made_out: bool) -> None:
    """After a failed build: the work folder goes; ``out`` too when this build made it and nothing whole is in it."""
    shutil.rmtree(work, ignore_errors=True)
    if made_out and out.is_dir():
        bundles = out / BUNDLES_DIR
        whole = bundles.is_dir() and any((p / bundlemod.MANIFEST).is_file() for p in bundles.glob("*.loom"))
        if not whole:
            shutil.rmtree(out, ignore_errors=True)

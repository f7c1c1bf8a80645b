"""The bake operators of the artist's workflow: ``loomlight.bake`` and ``loomlight.rebake``.

Both run the backend through :mod:`.jobs` (a worker subprocess with a
progress bar and ESC to cancel; blocking in background mode or when
executed from a script). The backend writes bundles atomically, so a failed
or cancelled bake leaves no partial bundle; the .blend changes only after a
successful bake (the scene's bundle path, the bundle's materials rebuilt
with their images reloaded).

Every bake stores the preset it baked (the panel's overrides applied, its
tile or image beside it) in the bundle's ``source/`` folder
(:func:`~..data.job_presets.save_source`); ``rebake`` bakes that copy again,
so it needs neither the temporary job folder nor the extension's own path.
A bundle baked from a tile object is rebaked from the object as it is now:
the object is found by the tag :data:`TILE_BUNDLE_KEY`, not by its name.

No ``from __future__ import annotations``: Blender reads the operators' annotations.
"""

import shutil
import tempfile
from pathlib import Path

import bpy
from bpy.props import BoolProperty

from ...precompute import bake as pipeline
from ...precompute import bundle as bundlemod
from ...precompute import presets
from ...precompute.core.errors import InputError, LoomlightError
from ..data.bundles import open_bundle, resolve_output, stored
from ..data.job_presets import (job_preset, portable_source, preset_path, save_source, stored_source,
                                tile_object_preset)
from ..nodes.materials import refresh_materials
from .jobs import Job, JobOperatorMixin

#: Custom property of a tile object naming the bundle it was baked into (:func:`bundle_tag`).
TILE_BUNDLE_KEY = "loomlight_bundle"
#: Prefix of a job's temporary folder (a ``preset_file`` in one is gone after the bake).
JOB_PREFIX = "loomlight-job-"


def preset_bake_job(title: str, preset: Path, out: Path, *, force: bool, workdir: Path | None = None) -> Job:
    """The :class:`~.jobs.Job` baking the preset file ``preset`` into the bundle ``out``.

    The worker runs ``python -m precompute bake``; in-process, the same bake
    is ``precompute.bake.bake_preset``. ``workdir`` (the job's temporary
    folder, holding ``preset`` when it was written for the job) is removed
    when the job ends.
    """

    def run_inline(progress):
        pipeline.bake_preset(preset, out, force=force, progress=progress)

    cli = ("bake", str(preset), "--out", str(out), *(("--force",) if force else ()), "--progress-format", "json")
    return Job(title=title, cli_args=cli, run_inline=run_inline, workdir=workdir, output=out)


def bundle_tag(b) -> str:
    """What a tile object's :data:`TILE_BUNDLE_KEY` holds for bundle ``b``: ``"NAME.loom/<preset name>"``.

    The folder name survives a move of the bundle, the preset name (the
    tile object's name when it was baked) tells bundles of one folder name apart.
    """
    return f"{b.path.name}/{b.manifest.get('provenance', {}).get('preset', '')}"


def tile_object_of(b):
    """The object tagged as the tile baked into bundle ``b`` (:func:`bundle_tag`), or None."""
    tag = bundle_tag(b)
    return next((o for o in bpy.data.objects if o.get(TILE_BUNDLE_KEY) == tag), None)


def rebake_preset(b, workdir: Path) -> Path:
    """The preset to rebake bundle ``b`` from.

    In order: the copy stored in the bundle (copied into ``workdir``), the
    preset file its provenance names (unless that was a job's temporary
    file), the bundled preset of its provenance's name.

    Raises
    ------
    InputError
        None of these exists.
    """
    source = stored_source(b.path, workdir)
    if source is not None:
        return source
    prov = b.manifest.get("provenance", {})
    file = prov.get("preset_file")
    if file and Path(file).is_file() and not Path(file).parent.name.startswith(JOB_PREFIX):
        return Path(file)
    name = prov.get("preset")
    if name:
        try:
            return presets.find(name)
        except LoomlightError:
            pass
    raise InputError(f"{b.path.name} stores no preset, and its preset {name or '(unnamed)'!r} "
                     "is neither a file nor a bundled preset: bake it again from a preset")


def bake_job(settings, out: Path, *, force: bool, preset: Path | None = None, tile=None,
             workdir: Path | None = None) -> Job:
    """The job baking ``preset``, the tile object ``tile``, or what the scene's ``settings`` name into ``out``.

    ``workdir`` (default: a new temporary folder) holds the job's preset
    and is removed when the job ends (also when making the job fails).
    """
    workdir = workdir or Path(tempfile.mkdtemp(prefix=JOB_PREFIX))
    try:
        if tile is not None or (preset is None and settings.source == 'TILE_OBJECT'):
            job_file = tile_object_preset(settings, workdir, tile)  # InputError without a tile object
            title = f"Baking {(tile or settings.tile_object).name}"
        else:
            preset = preset or preset_path(settings)
            job_file, title = job_preset(settings, preset, workdir), f"Baking {preset.stem}"
    except BaseException:
        shutil.rmtree(workdir, ignore_errors=True)
        raise
    return preset_bake_job(title, job_file, out, force=force, workdir=workdir)


def job_preset_file(job: Job) -> Path:
    """The preset file a job of :func:`preset_bake_job` bakes (``bake PRESET --out …``)."""
    return Path(job.cli_args[1])


class SceneBakeMixin(JobOperatorMixin):
    """A bake whose bundle becomes the scene's: its path stored, its source kept, its materials refreshed.

    Subclasses return their jobs through :meth:`keep_source`, which reads the
    job's preset (and its files) before the job's folder goes away, so that
    :meth:`job_done` can store them in the bundle.
    """

    source_files: dict | None = None
    tile = None

    def keep_source(self, job: Job, tile=None) -> Job:
        """``job``, its preset kept for :meth:`job_done`; ``tile``: the tile object it bakes."""
        try:
            self.source_files = portable_source(job_preset_file(job))
        except BaseException:
            job.cleanup()
            raise
        self.tile = tile
        return job

    def tag_tile(self, b) -> None:
        """Tag the baked tile object with bundle ``b`` (:func:`bundle_tag`), so rebake finds it by tag."""
        if self.tile is None:
            return
        try:
            self.tile[TILE_BUNDLE_KEY] = bundle_tag(b)
        except ReferenceError:  # deleted while the worker baked: nothing to tag
            pass

    def job_done(self, context, job) -> None:
        scene = context.scene
        scene.loomlight.bundle_path = stored(job.output)
        if self.source_files:
            save_source(job.output, self.source_files)
        try:
            b = bundlemod.open(job.output)
            self.tag_tile(b)
            count = refresh_materials(b, scene)
        except LoomlightError as ex:
            self.report({'WARNING'}, f"baked {job.output.name}, but its materials could not be refreshed: {ex}")
            return
        extra = f", refreshed {count} material(s)" if count else ""
        self.report({'INFO'}, f"{job.title}: wrote {job.output}{extra}")


class LOOMLIGHT_OT_bake(SceneBakeMixin, bpy.types.Operator):
    """Bake the chosen preset into a bundle (worker process; Esc cancels)"""

    bl_idname = "loomlight.bake"
    bl_label = "Bake Cloth"
    bl_options = {'REGISTER'}

    def make_job(self, context) -> Job:
        s = context.scene.loomlight
        out = resolve_output(s.output, overwrite=s.overwrite)
        tile = s.tile_object if s.source == 'TILE_OBJECT' else None
        return self.keep_source(bake_job(s, out, force=bool(s.overwrite), tile=tile), tile)


class LOOMLIGHT_OT_rebake(SceneBakeMixin, bpy.types.Operator):
    """Bake the loaded bundle again from its preset (replacing it) and refresh its materials"""

    bl_idname = "loomlight.rebake"
    bl_label = "Rebake"
    bl_options = {'REGISTER'}

    use_panel_settings: BoolProperty(
        name="Panel Settings", default=False,
        description="Bake with the panel's resolution, directions and bounces instead of the preset's")

    def make_job(self, context) -> Job:
        s = context.scene.loomlight
        if not s.bundle_path:
            raise InputError("load or bake a bundle first")
        b = open_bundle(s.bundle_path)
        tile = tile_object_of(b)
        if tile is not None:
            # Baked from this tile object: bake it again as it is now.
            return self.keep_source(bake_job(s, b.path, force=True, tile=tile), tile)
        workdir = Path(tempfile.mkdtemp(prefix=JOB_PREFIX))
        saved = s.use_preset_settings
        try:
            preset = rebake_preset(b, workdir)
            s.use_preset_settings = not self.use_panel_settings
            return self.keep_source(bake_job(s, b.path, force=True, preset=preset, workdir=workdir))
        except BaseException:
            shutil.rmtree(workdir, ignore_errors=True)
            raise
        finally:
            s.use_preset_settings = saved


classes = (LOOMLIGHT_OT_bake, LOOMLIGHT_OT_rebake)

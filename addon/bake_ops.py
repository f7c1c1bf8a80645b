"""The bake operators of the artist's workflow: ``loomlight.bake`` and ``loomlight.rebake``.

Both run the backend through :mod:`addon.jobs` (a worker subprocess with a
progress bar and ESC to cancel; blocking in background mode or when
executed from a script). The backend writes bundles atomically, so a failed
or cancelled bake leaves no partial bundle; the .blend changes only after a
successful bake (the scene's bundle path, the bundle's materials rebuilt
with their images reloaded).

No ``from __future__ import annotations``: Blender reads the operators' annotations.
"""

import json
import shutil
import tempfile
import tomllib
from dataclasses import fields
from pathlib import Path

import bpy
from bpy.props import BoolProperty

from ..precompute.core.errors import InputError, LoomlightError
from . import bundles, jobs
from .operators import resolve_bundle_path, toml_value


def toml_document(data: dict) -> str:
    """TOML text of a preset-like dict (scalars, lists, tables, arrays of tables)."""
    lines: list[str] = []

    def table(prefix: str, d: dict) -> None:
        subs = []
        for k, v in d.items():
            if isinstance(v, dict):
                subs.append((k, v))
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                subs.append((k, v))
            else:
                lines.append(f"{k} = {toml_value(v)}")
        for k, v in subs:
            name = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                lines.extend(("", f"[{name}]"))
                table(name, v)
            else:
                for item in v:
                    lines.extend(("", f"[[{name}]]"))
                    table(name, item)

    table("", data)
    return "\n".join(lines) + "\n"


def _settings_fields() -> set:
    from ..precompute.presets import BakeSettings

    return {f.name for f in fields(BakeSettings)}


def preset_path(settings) -> Path:
    """The preset file the scene's settings name (a file of the user's, or a bundled one)."""
    from ..precompute import presets

    if settings.preset_file.strip():
        p = Path(bpy.path.abspath(settings.preset_file.strip())).absolute()
        if not p.is_file():
            raise InputError(f"preset file {p} not found")
        return p
    if not settings.preset or settings.preset == 'NONE':
        raise InputError("choose a preset")
    return presets.find(settings.preset)


def job_preset(settings, preset: Path, workdir: Path) -> Path:
    """The preset to bake: ``preset`` itself, or a copy in ``workdir`` with the panel's overrides."""
    from ..precompute import presets

    presets.load(preset)  # every problem of the preset, reported before anything starts
    if settings.use_preset_settings:
        return preset
    data = tomllib.loads(preset.read_text(encoding="utf-8"))
    hf = data.get("heightfield")
    if isinstance(hf, dict):
        hf["resolution"] = [int(settings.resolution), int(settings.resolution)]
        image = hf.get("image")
        if isinstance(image, dict) and isinstance(image.get("file"), str):
            image["file"] = str((preset.parent / image["file"]).absolute())
    bake = data.setdefault("bake", {})
    bake["directions"] = int(settings.directions)
    bake["bounces"] = int(settings.bounces)
    known = _settings_fields()
    for name in ("scatter_regions", "shadow_regions", "btf_directions", "btf_resolution"):
        if name in known:  # settings the backend's schema knows (newer backends)
            bake[name] = int(getattr(settings, name))
    out = workdir / preset.name
    out.write_text(toml_document(data), encoding="utf-8")
    presets.load(out)
    return out


def tile_object_preset(settings, workdir: Path) -> Path:
    """A ``[tile]`` preset in ``workdir`` for the scene's tile object, as it is now (hand edits included).

    The object's mesh goes to ``tile.ply`` with its period
    (:func:`tile_objects.mesh_tile_from_object`); its material slots become
    ``[[materials]]`` (:func:`tile_objects.micro_brdf_of`: the current
    colours, the preset's lobes); the panel's directions and bounces, and
    the BTF settings, go to ``[bake]``.
    """
    from ..precompute import tilefiles as meshio, presets
    from . import tile_objects

    obj = settings.tile_object
    if obj is None:
        raise InputError("choose the tile object to bake")
    mesh = tile_objects.mesh_tile_from_object(obj)
    if mesh.period is None:
        raise InputError(f"tile object {obj.name!r} is not periodic: a mesh bake needs a repeating tile")
    slots = [slot.material for slot in obj.material_slots] or [None]
    count = max(mesh.material_count, len(slots))
    materials = []
    for k in range(count):
        mat = slots[k] if k < len(slots) else None
        label = (mat.get(tile_objects.MATERIAL_NAME_PROP) if mat is not None else None) or \
            (mat.name if mat is not None else f"material {k}")
        materials.append(tile_objects.micro_brdf_of(mat, str(label)))
    meshio.write_ply(workdir / "tile.ply", mesh)
    n = int(settings.btf_directions)
    data = {
        "schema": 1,
        "name": _bundle_name(obj.name),
        "description": f"tile object {obj.name!r}",
        "tile": {"file": "tile.ply"},
        "materials": materials,
        "bake": {"directions": int(settings.directions), "bounces": int(settings.bounces),
                 "btf_views": n, "btf_lights": n, "btf_resolution": int(settings.btf_resolution)},
    }
    out = workdir / "tile.toml"
    out.write_text(toml_document(data), encoding="utf-8")
    presets.load(out)  # every problem reported before anything starts
    return out


def _bundle_name(name: str) -> str:
    """A preset name ``[a-z0-9][a-z0-9_-]*`` from an object name."""
    import re

    slug = re.sub(r"[^a-z0-9_-]+", "-", name.lower()).strip("-_")
    return slug if slug and slug[0].isalnum() else f"tile-{slug}".strip("-") or "tile"


def bake_job(settings, out: Path, *, force: bool, preset: Path | None = None) -> jobs.Job:
    """The :class:`jobs.Job` baking the scene's preset (or ``preset``) into ``out``."""
    workdir = Path(tempfile.mkdtemp(prefix="loomlight-job-"))
    try:
        if preset is None and settings.source == 'TILE_OBJECT':
            preset = tile_object_preset(settings, workdir)
            job_file = preset
        else:
            preset = preset or preset_path(settings)
            job_file = job_preset(settings, preset, workdir)
    except BaseException:
        shutil.rmtree(workdir, ignore_errors=True)
        raise

    def run_inline(progress):
        from ..precompute import bake as pipeline  # heavy (embreex): imported when baking only

        pipeline.bake_preset(job_file, out, force=force, progress=progress)

    cli = ("bake", str(job_file), "--out", str(out), *(("--force",) if force else ()), "--progress-format", "json")
    return jobs.Job(title=f"Baking {preset.stem}", cli_args=cli, run_inline=run_inline, workdir=workdir, output=out)


def _after_bake(op, context, job) -> None:
    from ..precompute import bundle as bundlemod
    from . import materials

    scene = context.scene
    scene.loomlight.bundle_path = bundles.stored(job.output)
    try:
        count = materials.refresh_materials(bundlemod.open(job.output), scene)
    except LoomlightError as ex:
        op.report({'WARNING'}, f"baked {job.output.name}, but its materials could not be refreshed: {ex}")
        return
    extra = f", refreshed {count} material(s)" if count else ""
    op.report({'INFO'}, f"{job.title}: wrote {job.output}{extra}")


class LOOMLIGHT_OT_bake(jobs.JobOperatorMixin, bpy.types.Operator):
    """Bake the chosen preset into a bundle (worker process; Esc cancels)"""

    bl_idname = "loomlight.bake"
    bl_label = "Bake Cloth"
    bl_options = {'REGISTER'}

    def invoke(self, context, event):
        return self.run_job(context, invoked=True)

    def execute(self, context):
        return self.run_job(context, invoked=False)

    def make_job(self, context) -> jobs.Job:
        s = context.scene.loomlight
        out = resolve_bundle_path(s.output, overwrite=s.overwrite)
        return bake_job(s, out, force=bool(s.overwrite))

    def job_done(self, context, job) -> None:
        _after_bake(self, context, job)


class LOOMLIGHT_OT_rebake(jobs.JobOperatorMixin, bpy.types.Operator):
    """Bake the loaded bundle again from its preset (replacing it) and refresh its materials"""

    bl_idname = "loomlight.rebake"
    bl_label = "Rebake"
    bl_options = {'REGISTER'}

    use_panel_settings: BoolProperty(
        name="Panel Settings", default=False,
        description="Bake with the panel's resolution, directions and bounces instead of the preset's")

    def invoke(self, context, event):
        return self.run_job(context, invoked=True)

    def execute(self, context):
        return self.run_job(context, invoked=False)

    def make_job(self, context) -> jobs.Job:
        s = context.scene.loomlight
        if not s.bundle_path:
            raise InputError("load or bake a bundle first")
        b = bundles.open_bundle(s.bundle_path)
        tile = s.tile_object
        if (s.source == 'TILE_OBJECT' and tile is not None
                and b.manifest.get("provenance", {}).get("preset") == _bundle_name(tile.name)):
            # Baked from this tile object: bake it again as it is now.
            return bake_job(s, b.path, force=True)
        source = b.manifest.get("provenance", {}).get("preset_file")
        if not source or not Path(source).is_file():
            raise InputError(f"{b.path.name} does not name an existing preset file to rebake from")
        original = json.loads(json.dumps(b.manifest.get("provenance", {})))
        preset = Path(source)
        # A job preset copy lives in a temporary folder: rebake its own source preset then.
        if preset.parent.name.startswith("loomlight-job-") and "preset" in original:
            from ..precompute import presets

            try:
                preset = presets.find(original["preset"])
            except LoomlightError:
                raise InputError(f"the preset {original['preset']!r} of {b.path.name} is gone") from None
        saved = s.use_preset_settings
        try:
            s.use_preset_settings = not self.use_panel_settings
            return bake_job(s, b.path, force=True, preset=preset)
        finally:
            s.use_preset_settings = saved

    def job_done(self, context, job) -> None:
        _after_bake(self, context, job)


classes = (LOOMLIGHT_OT_bake, LOOMLIGHT_OT_rebake)

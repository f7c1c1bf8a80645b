"""The ``shading_bench`` worker: what the cloth materials cost in EEVEE against a Principled BSDF (issue 16).

Job (written by :mod:`precompute.bench.shading`): parameters ``bundles``
(absolute ``NAME.loom`` paths), ``lights`` (1, 2 or 4), ``resolution``
(panel quads per side), ``size_px``, ``samples`` (EEVEE render samples),
``repeat`` (warm renders per material, the best is reported) and ``kinds``
(material kinds to try, or null for every kind ``loomlight.apply_material``
offers). No arrays.

For each material, in a fresh empty file: the draped-garment scene
(:mod:`.garment_scene`), the material put on the garment, one render timed
as *first* (the material's shaders are compiled in it) and ``repeat``
renders timed as *warm*. Before any material a render of the scene with a
Diffuse BSDF is made and not counted: it compiles what every material
shares (world, shadows, the deferred pipeline), so a first render holds
the material's own compilation. The reference materials are a Principled
BSDF with sheen and the same BSDF with an albedo image texture (the
issue's "image texture" row). Loomlight materials are applied with the
extension's own operators, as an artist would: ``loomlight.load_bundle``
then ``loomlight.apply_material(kind=K)`` (timed: *apply*), then once
more on the same garment (timed: *re-apply*). Kinds a bundle cannot make
(the operator reports an error) are listed as skipped with the message, so
every kind the add-on offers is tried and a new one is measured as soon as
it lands.

The extension is enabled as Blender enables it: its root package (the
folder above this one) is loaded as ``loomlight`` and registered — it is
the system measured here, not a dependency of the worker.

Result: ``blender``, ``lights``, ``warmup_s`` and ``materials``, a list of
``{"name", "kind", "bundle", "apply_s", "reapply_s", "first_s", "warm_s",
"first_cpu_s", "warm_cpu_s", "nodes", "image_nodes", "light_nodes", "mean",
"image"}`` (``*_cpu_s``: CPU seconds of the worker process over the same
renders, every thread — the software renderer's work, less disturbed by a
busy machine than the wall seconds; ``nodes``
counts every node of the material with its groups, recursively;
``mean`` is the mean sRGB pixel value of the last render, a check that
something was drawn; ``image`` the PNG written into the job folder), and
``skipped``, a list of ``{"kind", "bundle", "reason"}``.
"""

from __future__ import annotations

import time
from pathlib import Path

import bpy
import numpy as np

from . import extension, garment_scene
from .jobfiles import EXIT_OK, JobError, read_job, write_result

__all__ = ["run", "PRINCIPLED", "reference_material", "node_counts"]

#: The reference: a cloth-like Principled BSDF (albedo, roughness, sheen weight, sheen roughness).
PRINCIPLED = {"Base Color": (0.45, 0.30, 0.22, 1.0), "Roughness": 0.8, "Sheen Weight": 0.5,
              "Sheen Roughness": 0.5}


def run(folder) -> int:
    """Measure every material of the job in ``folder``; returns the exit status."""
    job, _ = read_job(folder)
    folder = Path(folder)
    bundles = [Path(p) for p in job["bundles"]]
    for p in bundles:
        if not (p / "bundle.json").is_file():
            raise JobError(f"{p}: not a bundle (no bundle.json)")
    lights = int(job["lights"])
    if lights not in garment_scene.LIGHT_COUNTS:
        raise JobError(f"lights must be one of {garment_scene.LIGHT_COUNTS}, got {lights}")
    extension.load_extension()
    kinds = job.get("kinds") or _apply_kinds()
    repeat = max(1, int(job["repeat"]))

    def scene():
        bpy.ops.wm.read_homefile(use_empty=True)
        return garment_scene.build_draped_panel(int(job["resolution"]), lights, int(job["size_px"]),
                                                int(job["samples"]))

    objs = scene()
    _assign(objs["garment"], reference_material("warm-up", principled=False))
    warmup = _render(folder / "warmup.png")
    materials, skipped = [], []
    for label, textured in (("Principled BSDF + sheen", False), ("Principled + albedo texture", True)):
        objs = scene()
        _assign(objs["garment"], reference_material(label, principled=True, textured=textured))
        materials.append(_measure(folder, objs, label, "PRINCIPLED", "", None, None, repeat, lights))
    for path in bundles:
        for kind in kinds:
            objs = scene()
            try:
                apply_s, reapply_s = _apply(objs["garment"], path, kind)
            except RuntimeError as exc:  # the operator's error report
                skipped.append({"kind": kind, "bundle": str(path), "reason": " ".join(str(exc).split())})
                continue
            mat = objs["garment"].active_material
            materials.append(_measure(folder, objs, mat.name, kind, str(path), apply_s, reapply_s, repeat, lights))
    write_result(folder, status="ok", blender=bpy.app.version_string, lights=lights, warmup_s=warmup,
                 materials=materials, skipped=skipped, kinds=list(kinds))
    return EXIT_OK


def reference_material(name: str, *, principled: bool = True, textured: bool = False):
    """The Principled BSDF reference (:data:`PRINCIPLED`; ``textured``: albedo from a 512² image), or a Diffuse BSDF."""
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:  # Blender < 5
        mat.use_nodes = True
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    if not principled:
        bsdf = tree.nodes.new("ShaderNodeBsdfDiffuse")
        tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
        return mat
    bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
    for key, value in PRINCIPLED.items():
        bsdf.inputs[key].default_value = value
    if textured:
        tex = tree.nodes.new("ShaderNodeTexImage")
        tex.image = _albedo_image()
        tex.interpolation = 'Linear'
        uv = tree.nodes.new("ShaderNodeTexCoord")
        mapping = tree.nodes.new("ShaderNodeVectorMath")
        mapping.operation = 'SCALE'
        mapping.inputs["Scale"].default_value = 40.0  # a weave-like repeat across the garment
        tree.links.new(uv.outputs["UV"], mapping.inputs[0])
        tree.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
        tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
    return mat


def node_counts(mat) -> dict:
    """Nodes of ``mat`` with its groups counted recursively: ``{"nodes", "image_nodes", "light_nodes"}``."""
    counts = {"nodes": 0, "image_nodes": 0, "light_nodes": 0}

    def walk(tree):
        for node in tree.nodes:
            counts["nodes"] += 1
            if node.bl_idname == "ShaderNodeTexImage":
                counts["image_nodes"] += 1
            elif node.bl_idname == "ShaderNodeLightEvaluation":
                counts["light_nodes"] += 1
            elif node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None:
                walk(node.node_tree)

    walk(mat.node_tree)
    return counts


def _measure(folder: Path, objs, name, kind, bundle, apply_s, reapply_s, repeat: int, lights: int) -> dict:
    stem = "".join(c if c.isalnum() else "_" for c in f"{name}_{kind}")[:60]
    image = folder / f"{stem}_l{lights}.png"
    first, first_cpu = _timed_render(image)
    warm = [_timed_render(image) for _ in range(repeat)]
    return {"name": name, "kind": kind, "bundle": bundle, "apply_s": apply_s, "reapply_s": reapply_s,
            "first_s": first, "warm_s": min(w for w, _ in warm), "first_cpu_s": first_cpu,
            "warm_cpu_s": min(c for _, c in warm), **node_counts(objs["garment"].active_material),
            "mean": _mean(image), "image": str(image)}


def _render(path: Path) -> float:
    return _timed_render(path)[0]


def _timed_render(path: Path) -> tuple[float, float]:
    """Render the scene to ``path``: (wall seconds, CPU seconds of this process, every thread).

    On software GL the renderer's threads are this process's, so the CPU
    time is the work a render takes, far less sensitive than the wall time
    to other processes on a shared machine (on a GPU it misses the GPU's work).
    """
    bpy.context.scene.render.filepath = str(path)
    t0, c0 = time.perf_counter(), time.process_time()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - t0, time.process_time() - c0


def _mean(path: Path) -> float:
    img = bpy.data.images.load(str(path), check_existing=False)
    try:
        px = np.empty(len(img.pixels), dtype=np.float32)
        img.pixels.foreach_get(px)
        return float(px.reshape(-1, 4)[:, :3].mean())
    finally:
        bpy.data.images.remove(img)


def _assign(obj, mat) -> None:
    obj.data.materials.clear()
    obj.data.materials.append(mat)


def _apply(garment, bundle: Path, kind: str) -> tuple[float, float]:
    """Load ``bundle`` and put its ``kind`` material on ``garment``: (apply seconds, re-apply seconds)."""
    bpy.ops.loomlight.load_bundle(filepath=str(bundle))
    for ob in bpy.context.scene.objects:
        ob.select_set(ob == garment)
    bpy.context.view_layer.objects.active = garment
    times = []
    for _ in range(2):
        t0 = time.perf_counter()
        bpy.ops.loomlight.apply_material(kind=kind)
        times.append(time.perf_counter() - t0)
    return times[0], times[1]


def _apply_kinds() -> list:
    """Every material kind ``loomlight.apply_material`` offers, but AUTO."""
    prop = bpy.ops.loomlight.apply_material.get_rna_type().properties["kind"]
    return [item.identifier for item in prop.enum_items if item.identifier != 'AUTO']


def _albedo_image():
    """A 512² float image of a two-colour check (a weave-like albedo), made once per file."""
    img = bpy.data.images.get("bench albedo")
    if img is not None:
        return img
    n = 512
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    check = ((i // 32 + j // 32) % 2).astype(np.float32)[..., None]
    rgba = np.concatenate([0.55 * check + 0.15 * (1 - check), 0.35 * check + 0.2 * (1 - check),
                           0.25 * check + 0.4 * (1 - check), np.ones_like(check)], axis=-1)
    img = bpy.data.images.new("bench albedo", n, n, float_buffer=False)
    img.pixels.foreach_set(rgba.ravel())
    return img

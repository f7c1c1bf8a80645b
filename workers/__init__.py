"""Blender-side workers: the code that drives Cycles for the bpy-free backend.

``precompute`` never imports Blender's modules. Where the backend needs a
Cycles picture (``python -m precompute preview``, the Cycles comparison of
``python -m precompute.bench mesh``) it writes a job folder and starts
``python -m workers <name> JOB_DIR`` with the same interpreter
(:mod:`precompute.core.blender_worker`), which imports ``bpy`` and renders.

Why a top-level folder of the extension and not ``addon/workers``: the
worker is started exactly as the add-on starts ``python -m precompute`` — the
extension root as working directory and first ``PYTHONPATH`` entry — so
``workers`` is a top-level package there. Under ``addon/`` it would be
``addon.workers``, and importing it would run ``addon/__init__.py``: that
imports every operator, panel and node module, whose relative imports of
``..precompute`` need the extension package around them. Putting ``addon/``
itself on the path instead would make its subpackages (``gpu``, ``data``,
``nodes``) top-level names that shadow Blender's own. Here nothing of the
add-on is imported, nothing is registered and no UI is needed (background
``bpy``).

Rules: modules here import only ``bpy`` (and ``mathutils``), ``numpy``, the
standard library and each other — never ``precompute`` or ``addon``: a job
folder (:mod:`workers.jobfiles`) is the whole interface. A benchmark worker
that measures the add-on itself (``shading_bench``) enables the extension
at run time as Blender would (:mod:`workers.extension`), never by import.

Modules
-------
jobfiles
    Reading a job folder, writing ``result.json``, the one error contract.
cycles_scene
    The Cycles scene pieces every worker shares (mesh, materials, tile
    copies, camera, sun, world, render settings).
preview
    The ``preview`` worker: a 3 × 3 patch of a tile seen from 45°, a PNG.
btf_render
    The ``btf-render`` worker of the mesh benchmark: BTF images path traced.
garment_scene
    The draped-garment EEVEE scene of the shading benchmark and the seam tests.
shading_bench
    The ``shading_bench`` worker: cloth materials against a Principled BSDF in EEVEE.
asset_library
    The ``asset_library`` worker: the cloth asset library's .blend (``python -m precompute assets``).
"""

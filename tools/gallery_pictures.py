"""Regenerate the gallery's pictures: every shipped preset's preview and the garment pair (EEVEE vs Cycles).

Run with the venv's Python (PyPI ``bpy``) from the repository root, e.g. when
building a release::

    .venv/bin/python tools/gallery_pictures.py [--force] [--only previews|garments] [PRESET ...]

* **Previews** — ``docs/images/NAME-preview.png`` for every preset in
  ``presets/*.toml`` (or the ``PRESET`` names given), each made by the
  project's own command ``python -m precompute preview NAME --size 256
  --samples 16`` (Cycles, a 3 × 3 patch), one at a time.
* **Garments** — ``docs/images/garment-eevee-vs-cycles.png``: the draped
  panel of ``workers/garment_scene.py`` (folds, one sun) wearing a
  heightfield cloth (the ``plain-weave`` preset baked by ``python -m
  precompute bake``) in the top row and a BTF cloth (the
  ``plain-weave-cotton`` mesh tile, ``python -m precompute btf`` at 16 × 16
  directions, 32²) in the bottom row; EEVEE on the left, Cycles on the right,
  the same scene and material (``loomlight.load_bundle`` then
  ``loomlight.apply_material``, as an artist would). The bundles are baked
  into a temporary folder; the Blender part runs in a subprocess of this
  script (``--render-garments JOB.json``), so a crash there leaves no
  picture behind.

Existing pictures are kept unless ``--force`` is given. Every picture is
written to a temporary sibling and renamed into place.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
IMAGES = REPO / "docs" / "images"
#: The garment picture.
GARMENT_PNG = "garment-eevee-vs-cycles.png"
#: Preview settings, as the existing previews were made.
PREVIEW_SIZE, PREVIEW_SAMPLES = 256, 16
#: Garment cells: pixels per side, EEVEE and Cycles samples, tile repeats per UV unit (1.2 m).
CELL, EEVEE_SAMPLES, CYCLES_SAMPLES, TILING = 160, 8, 16, 8.0
_GAP = 4
_RUN = dict(cwd=REPO, check=True, timeout=900)


def shipped_presets() -> list:
    """Names of the shipped presets (``presets/*.toml``), sorted."""
    return sorted(p.stem for p in (REPO / "presets").glob("*.toml"))


def previews(names, force: bool) -> list:
    """Render the missing (or, with ``force``, every) preview of ``names``; returns the pictures written."""
    written = []
    for name in names:
        out = IMAGES / f"{name}-preview.png"
        if out.exists() and not force:
            print(f"kept {out.relative_to(REPO)}")
            continue
        subprocess.run([sys.executable, "-m", "precompute", "preview", name, "--out", str(out), "--size",
                        str(PREVIEW_SIZE), "--samples", str(PREVIEW_SAMPLES), "--force"], **_RUN)
        written.append(out)
    return written


def bake_garment_bundles(folder: Path) -> dict:
    """Bake the heightfield and the BTF bundle of the garment picture into ``folder``; returns kind → bundle."""
    hf, tile, btf = folder / "plain-weave.loom", folder / "tile.ply", folder / "plain-weave-cotton-btf.loom"
    quiet = ["--quiet"]
    subprocess.run([sys.executable, "-m", "precompute", "bake", str(REPO / "presets" / "plain-weave.toml"), "--out", str(hf), *quiet], **_RUN)
    subprocess.run([sys.executable, "-m", "precompute", "model", str(REPO / "presets" / "plain-weave-cotton.toml"), "--out", str(tile)], **_RUN)
    subprocess.run([sys.executable, "-m", "precompute", "btf", "--mesh", str(tile), "--views", "16", "--lights", "16",
                    "--res", "32", "--bounces", "1", "--directions", "32", "--albedo", "0.8", "0.7", "0.5",
                    "--ks", "0.05", "--out", str(btf), *quiet], **_RUN)
    return {"HEIGHTFIELD": str(hf), "BTF": str(btf)}


def garments(force: bool) -> list:
    """Make ``docs/images/garment-eevee-vs-cycles.png`` unless it exists (or ``force``); returns what was written."""
    out = IMAGES / GARMENT_PNG
    if out.exists() and not force:
        print(f"kept {out.relative_to(REPO)}")
        return []
    with tempfile.TemporaryDirectory(prefix="loomlight-gallery-") as tmp:
        tmp = Path(tmp)
        job = {"bundles": bake_garment_bundles(tmp), "out": str(out), "folder": str(tmp)}
        (tmp / "job.json").write_text(json.dumps(job))
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--render-garments", str(tmp / "job.json")],
                       **_RUN)
    return [out]


def render_garments(job_path: str) -> int:
    """The Blender part (a subprocess): each bundle on the draped panel in EEVEE and Cycles, composed into a grid."""
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="loomlight-gallery-user-"))
    import bpy

    sys.path.insert(0, str(REPO))
    from workers import extension, garment_scene

    job = json.loads(Path(job_path).read_text())
    folder = Path(job["folder"])
    extension.load_extension()
    rows = []
    for kind, bundle in job["bundles"].items():
        row = []
        for engine in ("BLENDER_EEVEE", "CYCLES"):
            t0 = time.perf_counter()
            png = folder / f"{kind.lower()}-{engine.lower()}.png"
            _garment_scene(bpy, garment_scene, bundle, kind, engine)
            bpy.context.scene.render.filepath = str(png)
            bpy.ops.render.render(write_still=True)
            row.append(_read_png(png))
            print(f"rendered {kind.lower()} cloth with {engine.lower()} in {time.perf_counter() - t0:.1f} s")
        rows.append(row)
    grid = compose(rows)
    _write_png(grid, Path(job["out"]))
    print(f"wrote {Path(job['out']).relative_to(REPO)} ({grid.shape[1]}×{grid.shape[0]})")
    return 0


def _garment_scene(bpy, garment_scene, bundle: str, kind: str, engine: str) -> None:
    """A fresh draped panel with ``bundle``'s ``kind`` material, lit by one sun, rendered by ``engine``."""
    bpy.ops.wm.read_homefile(use_empty=True)
    objs = garment_scene.build_draped_panel(48, 1, CELL, EEVEE_SAMPLES)
    objs["world"].node_tree.nodes["Background"].inputs["Strength"].default_value = 0.3
    garment = objs["garment"]
    bpy.ops.loomlight.load_bundle(filepath=bundle)
    for ob in bpy.context.scene.objects:
        ob.select_set(ob == garment)
    bpy.context.view_layer.objects.active = garment
    bpy.ops.loomlight.apply_material(kind=kind)
    mat = garment.active_material
    mat.loomlight.use_real_scale = False
    for node in mat.node_tree.nodes:
        if node.bl_idname == "ShaderNodeGroup" and "Tiling" in node.inputs and not node.inputs["Tiling"].is_linked:
            node.inputs["Tiling"].default_value = (TILING, TILING, 1.0)
    scene = bpy.context.scene
    scene.render.engine = engine
    if engine == "CYCLES":
        scene.cycles.device = "CPU"
        scene.cycles.samples = CYCLES_SAMPLES
        scene.cycles.seed = 0
        scene.cycles.use_denoising = False


def compose(rows):
    """Cells (H, W, 3) float arrays, rows of equal shapes, into one picture with white gaps of ``_GAP`` pixels."""
    import numpy as np

    h, w = rows[0][0].shape[:2]
    n_r, n_c = len(rows), max(len(r) for r in rows)
    grid = np.ones((n_r * h + (n_r - 1) * _GAP, n_c * w + (n_c - 1) * _GAP, 3), dtype=np.float32)
    for i, row in enumerate(rows):
        for j, cell in enumerate(row):
            y, x = i * (h + _GAP), j * (w + _GAP)
            grid[y:y + h, x:x + w] = cell[..., :3]
    return grid


def _read_png(path: Path):
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(path))
    pixels = buf.get_pixels(oiio.FLOAT)
    if pixels is None or buf.has_error:
        raise SystemExit(f"could not read {path}: {buf.geterror()}")
    return pixels


def _write_png(pixels, out: Path) -> None:
    import OpenImageIO as oiio

    tmp = out.with_name(f".{out.name}.tmp.png")
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 3, oiio.UINT8)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(0, pixels.shape[1], 0, pixels.shape[0]), pixels)
    if not buf.write(str(tmp)):
        raise SystemExit(f"could not write {out}: {buf.geterror()}")
    os.replace(tmp, out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", metavar="PRESET", help="presets to preview (default: every shipped one)")
    ap.add_argument("--only", choices=("previews", "garments"), help="make only these pictures")
    ap.add_argument("--force", action="store_true", help="replace existing pictures")
    ap.add_argument("--render-garments", metavar="JOB.json", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.render_garments:
        return render_garments(args.render_garments)
    unknown = sorted(set(args.names) - set(shipped_presets()))
    if unknown:
        print(f"error: no shipped preset {', '.join(unknown)} (presets/*.toml)", file=sys.stderr)
        return 2
    written = []
    try:
        if args.only in (None, "previews"):
            written += previews(args.names or shipped_presets(), args.force)
        if args.only in (None, "garments"):
            written += garments(args.force)
    except subprocess.CalledProcessError as ex:  # the command has printed its own one-line error
        print(f"error: {' '.join(map(str, ex.cmd[1:4]))} … failed (exit {ex.returncode}); "
              f"{len(written)} picture(s) written before", file=sys.stderr)
        return 2
    print(f"{len(written)} picture(s) written")
    return 0


if __name__ == "__main__":
    sys.exit(main())

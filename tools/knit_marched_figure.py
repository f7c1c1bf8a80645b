"""The marched and the shell knit volume side by side on the draped garment: ``docs/images/knit-marched-vs-shells.png``.

Bakes the jersey-wool knit volume (32 × 32 × 8, the shading suite's), puts it on the draped panel of
``workers/garment_scene.py`` at its real size (Real Scale: the stitches are 0.84 mm wide) and renders
an oblique close-up of a fold, 2.5 cm across, with EEVEE (sun + area light, 16 samples): the 8 layers
marched in one surface (*Layers As* = Marched, the default) and as 8 shell meshes (Shells). Prints the
render seconds of each.

Run with the development venv: ``.venv/bin/python tools/knit_marched_figure.py docs/images``.
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402
from mathutils import Vector  # noqa: E402

from workers import extension, garment_scene  # noqa: E402

SIZE = 192


def close_up(parts) -> None:
    """Point the scene camera at a fold of the garment from 4 cm, 35° off its normal."""
    garment = parts["garment"]
    me = garment.data
    verts = np.array([v.co[:] for v in me.vertices])
    normals = np.array([v.normal[:] for v in me.vertices])
    # a vertex low on the panel, near the middle: the folds are deepest toward the hem
    target = np.argmin(np.abs(verts[:, 0] - 0.1) + np.abs(verts[:, 2] - (verts[:, 2].min() + 0.25)))
    p, n = Vector(verts[target]), Vector(normals[target])
    if n.y > 0:  # the panel's front faces the camera at −y
        n = -n
    side = n.cross(Vector((0.0, 0.0, 1.0))).normalized()
    eye = p + 0.04 * (n * np.cos(np.radians(35.0)) + side * np.sin(np.radians(35.0)))
    cam = parts["camera"]
    cam.location = eye
    cam.rotation_euler = (p - eye).to_track_quat('-Z', 'Y').to_euler()
    cam.data.lens = 70.0
    cam.data.sensor_width = 36.0
    cam.data.clip_start = 0.001
    bpy.context.scene.render.resolution_x = bpy.context.scene.render.resolution_y = SIZE


def render(path: Path) -> tuple[np.ndarray, float]:
    import OpenImageIO as oiio

    bpy.context.scene.render.filepath = str(path)
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)[..., :3], time.perf_counter() - t0


def main(out: Path) -> None:
    extension.load_extension()
    from loomlight.precompute.core.images import write_image

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        volume = tmp / "jersey-volume.loom"
        subprocess.run([sys.executable, "-m", "precompute", "volume", str(ROOT / "presets" / "jersey-wool.toml"),
                        "--size", "32", "32", "8", "--shadow-directions", "8", "--shadow-rays", "16",
                        "--out", str(volume), "--quiet"], cwd=ROOT, check=True)
        images = []
        for method in ('MARCH', 'SHELLS'):
            bpy.ops.wm.read_homefile(use_empty=True)
            parts = garment_scene.build_draped_panel(240, 2, SIZE, 16)
            close_up(parts)
            bpy.context.scene.loomlight_knit.method = method
            bpy.ops.loomlight.load_bundle(filepath=str(volume))
            garment = parts["garment"]
            for ob in bpy.context.scene.objects:
                ob.select_set(ob == garment)
            bpy.context.view_layer.objects.active = garment
            bpy.ops.loomlight.apply_material(kind='VOLUME')
            render(tmp / "compile.png")
            rgb, seconds = render(tmp / f"{method}.png")
            print(f"{method}: {seconds:.1f} s")
            images.append(rgb)
    gap = np.ones((SIZE, 4, 3))
    write_image(str(out / "knit-marched-vs-shells.png"), np.concatenate([images[0], gap, images[1]], axis=1),
                dtype="uint8", channels=list("RGB"))
    print(f"wrote {out / 'knit-marched-vs-shells.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/images"))

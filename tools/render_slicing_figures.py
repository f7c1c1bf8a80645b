"""Pictures of docs/slicing.md: the distorted torus of Table 10.1 sliced by each algorithm, and the difference
of the hardware algorithm against the CPU ray-marched reference on a sheet.

Run with the development venv: ``.venv/bin/python tools/render_slicing_figures.py docs/images``.
"""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from workers.extension import PACKAGE, load_extension  # noqa: E402

import importlib  # noqa: E402

import bpy  # noqa: E402,F401  (gpu needs Blender loaded first)
import gpu  # noqa: E402
from mathutils import Matrix, Vector  # noqa: E402


def _view(centre, fwd, half, perspective):
    fwd = Vector(fwd).normalized()
    right = fwd.cross(Vector((0, 0, 1)) if abs(fwd.z) < 0.99 else Vector((0, 1, 0))).normalized()
    up = right.cross(fwd)
    eye = Vector(centre) - fwd * 5
    view = Matrix(((*right, -right.dot(eye)), (*up, -up.dot(eye)), (*(-fwd), fwd.dot(eye)), (0, 0, 0, 1)))
    near, far = 0.5, 12.0
    if perspective:
        f = 5 / half
        proj = Matrix(((f, 0, 0, 0), (0, f, 0, 0), (0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)),
                       (0, 0, -1, 0)))
    else:
        proj = Matrix(((1 / half, 0, 0, 0), (0, 1 / half, 0, 0),
                       (0, 0, -2 / (far - near), -(far + near) / (far - near)), (0, 0, 0, 1)))
    return proj @ view, np.array(fwd), near, far


def _draw(volume, vp, fwd, settings, size):
    off = gpu.types.GPUOffScreen(size, size, format='RGBA32F')
    with off.bind():
        fb = gpu.state.active_framebuffer_get()
        fb.clear(color=(0, 0, 0, 0))
        volume.draw(vp, fwd, settings)
        px = np.array(fb.read_color(0, 0, size, size, 4, 0, 'FLOAT').to_list(), dtype=np.float32)
    off.free()
    return px.reshape(size, size, 4)


def _on_grey(rgba):
    return rgba + (1 - rgba[..., 3:4]) * np.array([0.18, 0.18, 0.2, 1.0], dtype=np.float32)


def main(out: Path) -> None:
    load_extension(register=False)
    slicing = importlib.import_module(f"{PACKAGE}.precompute.slicing")
    reference = importlib.import_module(f"{PACKAGE}.precompute.slicing.reference")
    slicer = importlib.import_module(f"{PACKAGE}.addon.gpu.slicer")
    render = importlib.import_module(f"{PACKAGE}.addon.gpu.render")
    render.ensure_gpu()
    z, y, x = 16, 64, 64
    zz, yy, xx = np.meshgrid((np.arange(z) + .5) / z, (np.arange(y) + .5) / y, (np.arange(x) + .5) / x, indexing="ij")
    alpha = 0.35 * np.clip(np.sin(2 * np.pi * 2 * xx) * np.sin(2 * np.pi * 2 * yy) + 0.4 - zz, 0, 1)
    rgba = np.stack([0.9 - 0.5 * zz, 0.4 + 0.4 * xx, 0.3 + 0.5 * yy, alpha], -1).astype(np.float32)
    verts, faces, normals, uv, thickness = slicing.scenes.torus()
    prisms = slicing.Prisms.from_mesh(verts, faces, normals, thickness * 2, uvs=uv)
    volume = slicer.SlicedVolume(prisms, rgba)
    vp, fwd, _, _ = _view((0, 0, 0), (-0.4, -0.3, -0.85), 1.6, True)
    row = [_on_grey(_draw(volume, vp, fwd, slicer.DrawSettings(planes=400, algorithm=a, shading=s), 256))
           for a, s in (("HARDWARE", 0), ("HARDWARE", 1))]
    render.write_image(out / "slicing-torus.png", np.concatenate(row, axis=1))
    # Sheet: hardware vs the ray-marched reference, and 10× their difference.
    sv, sf = np.meshgrid(np.linspace(0, 1, 7), np.linspace(0, 1, 7), indexing="ij")
    sverts = np.stack([sv.ravel(), sf.ravel(), np.zeros(sv.size)], 1)
    idx = np.arange(49).reshape(7, 7)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    sfaces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    sheet = slicing.Prisms.from_mesh(sverts, sfaces, np.tile([0, 0, 1.0], (49, 1)), 0.2, uvs=sverts[:, :2],
                                     tiling=(2, 2))
    direction = np.array([-0.3, -0.2, -1.0]) / np.linalg.norm([-0.3, -0.2, -1.0])
    vp, _, near, far = _view((0.5, 0.5, 0.1), direction, 0.8, False)
    size = 128
    gpu_img = _draw(slicer.SlicedVolume(sheet, rgba), vp, direction, slicer.DrawSettings(planes=400), size)
    ndc = (np.arange(size) + 0.5) / size * 2 - 1
    nx, ny = np.meshgrid(ndc, ndc)
    pts = np.stack([nx.ravel(), ny.ravel(), -np.ones(size * size), np.ones(size * size)], 1) @ np.array(vp.inverted()).T
    ref = reference.march(rgba.astype(np.float64), reference.sheet_mapping((1, 1), 0.2, (2, 2)), pts[:, :3] / pts[:, 3:4],
                          direction, 0.0, far - near, 2400, 0.2 / z).reshape(size, size, 4).astype(np.float32)
    diff = np.abs(gpu_img - ref)
    print(f"sheet, hardware vs ray-marched reference: mean |diff| {diff.mean() * 255:.2f}/255, "
          f"99th percentile {np.percentile(diff, 99) * 255:.2f}/255")
    diff_img = np.concatenate([np.clip(diff[..., :3] * 10, 0, 1), np.ones((size, size, 1), np.float32)], -1)
    render.write_image(out / "slicing-vs-reference.png",
                       np.concatenate([_on_grey(gpu_img), _on_grey(ref), diff_img], axis=1))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "images")

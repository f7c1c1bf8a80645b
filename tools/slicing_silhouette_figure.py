"""The knitwear silhouette picture and table of docs/slicing.md (thesis Figs. 9.10 vs 10.14).

Bakes the jersey-wool knit volume, draws the sleeve close-up of
``tests/addon/test_slicing_silhouette.py`` with the CPU reference, the
hardware slicer and the add-on's shells and marched layers (EEVEE), writes
``docs/images/slicing-silhouette.png`` and prints the see-through table:
EEVEE shells, slicer, and the CPU shells for several layer counts with and
without the view-angle compensation, at the view's mip level and at a
coarse one.

Run with the development venv: ``.venv/bin/python tools/slicing_silhouette_figure.py docs/images``.
"""

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from workers.extension import load_extension  # noqa: E402

import bpy  # noqa: E402,F401  (gpu needs Blender loaded first)

BACKGROUND = np.array([0.9, 0.25, 0.05])
TU = 8.0


def _coverage(alpha):
    """Coverage as white over an orange background (what shows through is orange)."""
    a = np.clip(alpha, 0.0, 1.0)[..., None]
    rgb = a * 0.92 + (1.0 - a) * BACKGROUND
    return np.concatenate([rgb, np.ones(a.shape)], axis=-1)


def _masks(shells, slicer, inside):
    """See-through pixels: shells red, slicer cyan, both white; the reference's silhouette dark grey."""
    rgb = np.zeros(shells.shape + (3,))
    rgb[inside] = 0.12
    rgb[shells] = (0.95, 0.1, 0.1)
    rgb[slicer] = (0.1, 0.9, 0.95)
    rgb[shells & slicer] = 1.0
    return np.concatenate([rgb, np.ones(shells.shape + (1,))], axis=-1)


def main(out: Path) -> None:
    load_extension(register=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    from loomlight.addon.gpu import render, volume_sources
    from loomlight.precompute import bundle
    from loomlight.precompute.slicing import silhouette
    from workers import slicing_silhouette as scene

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "jersey.loom"
        subprocess.run([sys.executable, "-m", "precompute", "volume", str(ROOT / "presets" / "jersey-wool.toml"),
                        "--out", str(path), "--size", "32", "32", "8", "--shadow-directions", "8",
                        "--shadow-rays", "8", "--quiet"], cwd=ROOT, check=True)
        volume = bundle.open(path).volume
        levels = volume_sources.bundle_levels(path)
        sleeve = silhouette.Sleeve(thickness=float(volume.size[2] / volume.size[0] * 1.6 / TU), tiling=(TU, 10.0))
        view = scene.View(centre=(0.0, 0.45, 0.0), half=0.25, size=128)
        scene.setup_scene(view)
        obj = scene.sleeve_object(sleeve)
        ref = scene.reference_render(path, sleeve, view, steps=900)
        render.ensure_gpu()
        sliced = scene.slicer_render(path, sleeve, view)
        shells, layers = scene.shells_render(path, obj, sleeve)
        marched, _ = scene.shells_render(path, obj, sleeve, marched=True)
    inside = ref[..., 3] > 0.5
    rows = ((np.arange(view.size) + 0.5) / view.size * 2 * view.half + view.centre[1] - view.half)
    rim = np.repeat((rows >= sleeve.radius)[:, None], view.size, axis=1)

    def report(name, alpha):
        r = silhouette.see_through(alpha, ref[..., 3])
        print(f"| {name} | {100 * r.fraction:.1f} % | {100 * r.mask[rim & inside].sum() / (rim & inside).sum():.1f} % "
              f"| {r.mean_alpha_error:.3f} |")
        return r

    print(f"view: {view.size}² px, silhouette {inside.sum()} px, of them {(rim & inside).sum()} beyond the surface")
    print("| method | see-through | at the rim | mean abs coverage error |")
    print("|---|---|---|---|")
    r_shells = report(f"shells, EEVEE, {layers} layers", shells[..., 3])
    report(f"marched, EEVEE, {layers} layers on one surface (default)", marched[..., 3])
    r_slicer = report("slicer, hardware, 250 planes", sliced[..., 3])
    origins, direction = silhouette.ortho_rays(view.centre, view.forward, view.up, view.half, view.size, 2.0)
    lam = max(float(np.log2((2 * view.half / view.size) / (sleeve.length / TU / volume.shape[2]))), 0.0)
    for compensate in (True, False):
        for k in (4, 8, 16, 32):
            for level in (lam, 2.0):
                cov = silhouette.shell_coverage(levels, sleeve, origins, direction, k, compensate=compensate,
                                                lam=level).reshape(view.size, view.size)
                report(f"shells, CPU, {k} layers, {'compensated' if compensate else 'thesis'}, level {level:.2f}",
                       cov)
    panels = [_coverage(ref[..., 3]), _coverage(sliced[..., 3]), _coverage(shells[..., 3]),
              _masks(r_shells.mask, r_slicer.mask, inside)]
    gap = np.ones((view.size, 4, 4))
    image = np.concatenate([x for p in panels for x in (p, gap)][:-1], axis=1)
    image = np.kron(image, np.ones((2, 2, 1)))
    render.write_image(out / "slicing-silhouette.png", image.astype(np.float32))
    print(f"wrote {out / 'slicing-silhouette.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/images"))

"""Where the knit volume's EEVEE render time goes: variants of the material side by side (issue 16).

Usage (the PyPI ``bpy`` of ``.venv``)::

    .venv/bin/python tools/knit_volume_cost.py BUNDLE [--lights 1 4] [--size 256] [--samples 4]
                                               [--repeat 2] [--variant V ...]

``BUNDLE`` is a knit-volume bundle (e.g. ``python -m precompute volume
presets/jersey-wool.toml --size 32 32 8 --shadow-directions 8
--shadow-rays 16 --out jw.loom``, the shading suite's). For each light
count, in one process: the draped garment of ``workers/garment_scene.py``
with a Principled BSDF (the reference) and with each variant of the Knit
Volume material; one render to compile, then the best of ``--repeat``
renders, as wall and CPU seconds (every thread of the process: the
software renderer's work) and the CPU ratio to the Principled BSDF.

Variants (``--variant``, repeatable; default all):

``marched``   the default: one surface, the 8 layers marched in the material
``shells``    the thesis's 8 shell meshes, one layer each
``shells-1``, ``shells-4``  one and four shell meshes
``shells-key``       8 shells, the EEVEE output fed from the Key Light output (no per-light part)
``shells-opaque-shadow``  8 shells without transparent shadows
``principled-shells``     a Blended Principled BSDF on the 8 shell meshes (the pipeline's own cost)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import bpy

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE))

from workers import extension, garment_scene  # noqa: E402  (after the path)
from workers.shading_bench import reference_material  # noqa: E402

VARIANTS = ("marched", "shells", "shells-1", "shells-4", "shells-key", "shells-opaque-shadow", "principled-shells")


def _assign(obj, mat) -> None:
    obj.data.materials.clear()
    obj.data.materials.append(mat)


def _render(path: Path) -> tuple[float, float]:
    bpy.context.scene.render.filepath = str(path)
    t0, c0 = time.perf_counter(), time.process_time()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - t0, time.process_time() - c0


def _apply(garment, bundle: Path, method: str):
    bpy.context.scene.loomlight_knit.method = method
    bpy.ops.loomlight.load_bundle(filepath=str(bundle))
    for ob in bpy.context.scene.objects:
        ob.select_set(ob == garment)
    bpy.context.view_layer.objects.active = garment
    bpy.ops.loomlight.apply_material(kind='VOLUME')
    return garment.active_material


def setup(variant: str, garment, bundle: Path):
    """Put the variant's material (and shells) on ``garment``."""
    from loomlight.addon.nodes import knit_shells

    if variant == "marched":
        return _apply(garment, bundle, 'MARCH')
    mat = _apply(garment, bundle, 'SHELLS')
    if variant.startswith("shells-") and variant[7:].isdigit():
        knit_shells.ensure_modifier(garment, layers=int(variant[7:]))
    elif variant == "shells-key":
        tree = mat.node_tree
        src = tree.nodes["Cycles Output"].inputs["Surface"].links[0].from_socket
        tree.links.new(src, tree.nodes["EEVEE Output"].inputs["Surface"])
    elif variant == "shells-opaque-shadow":
        mat.use_transparent_shadow = False
    elif variant == "principled-shells":
        ref = reference_material("Principled on shells", principled=True)
        ref.surface_render_method = 'BLENDED'
        ref.use_transparency_overlap = True
        _assign(garment, ref)
        mat = ref
    return mat


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("bundle", type=Path)
    ap.add_argument("--lights", type=int, nargs="+", default=[1, 4], choices=garment_scene.LIGHT_COUNTS)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--variant", action="append", choices=VARIANTS)
    ap.add_argument("--out", type=Path, default=Path("/tmp"), help="folder for the renders (default /tmp)")
    args = ap.parse_args(argv)
    if not (args.bundle / "bundle.json").is_file():
        print(f"knit_volume_cost: {args.bundle}: not a bundle", file=sys.stderr)
        return 2
    extension.load_extension()
    variants = args.variant or list(VARIANTS)
    print(f"draped garment 240x240, EEVEE {args.size}^2, {args.samples} samples, best of {args.repeat} "
          f"(seconds; cpu ratio to the Principled BSDF of the same process)")
    for lights in args.lights:
        def scene():
            bpy.ops.wm.read_homefile(use_empty=True)
            return garment_scene.build_draped_panel(240, lights, args.size, args.samples)["garment"]

        garment = scene()
        _assign(garment, reference_material("warm-up", principled=False))
        _render(args.out / "knit_cost_warmup.png")  # compiles what every material shares
        base = None
        print(f"\n{lights} light(s)\n  {'material':28s} {'wall':>7s} {'cpu':>7s} {'ratio':>6s}")
        for variant in ["principled", *variants]:
            garment = scene()
            if variant == "principled":
                _assign(garment, reference_material("Principled", principled=True))
            else:
                setup(variant, garment, args.bundle)
            image = args.out / f"knit_cost_{variant}_l{lights}.png"
            _render(image)  # the first render compiles the material's shaders
            wall, cpu = min((_render(image) for _ in range(max(1, args.repeat))), key=lambda r: r[1])
            base = cpu if base is None else base
            print(f"  {variant:28s} {wall:7.2f} {cpu:7.2f} {cpu / base:6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

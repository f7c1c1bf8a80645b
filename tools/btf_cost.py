"""Where the BTF cloth's and the BRDF level's EEVEE render time goes: variants side by side (issue 16).

Usage (the PyPI ``bpy`` of ``.venv``)::

    .venv/bin/python tools/btf_cost.py --brdf HEIGHTFIELD.loom --btf MESH.loom [--lights 4] [--size 512]
                                       [--samples 4] [--repeat 2]

The bundles are the shading suite's (``precompute.bench.shading.default_bundles``: plain-weave as
shipped for the BRDF level, the jersey-wool SVBRDF bundle, which holds its BTF, for the BTF cloth).
For each light count, in one process: the draped garment of ``workers/garment_scene.py`` with a
Principled BSDF (the reference) and with each material as applied, then with opaque shadows,
*Blended* instead of *Dithered*, and the EEVEE output fed from the Key Light output (no per-light
part); one render to compile, then the best of ``--repeat``, as wall and CPU seconds and the CPU
ratio to the Principled BSDF.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import bpy

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE))

from tools.knit_volume_cost import _assign, _render  # noqa: E402  (after the path)
from workers import extension, garment_scene  # noqa: E402
from workers.shading_bench import reference_material  # noqa: E402

TWEAKS = ("as applied", "opaque shadows", "blended", "key light")


def _apply(garment, bundle: Path, kind: str):
    bpy.ops.loomlight.load_bundle(filepath=str(bundle))
    for ob in bpy.context.scene.objects:
        ob.select_set(ob == garment)
    bpy.context.view_layer.objects.active = garment
    bpy.ops.loomlight.apply_material(kind=kind)
    return garment.active_material


def tweak(mat, how: str) -> None:
    """Change ``mat`` as the variant ``how`` says."""
    if how == "opaque shadows":
        mat.use_transparent_shadow = False
    elif how == "blended":
        mat.surface_render_method = 'BLENDED'
    elif how == "key light":
        tree = mat.node_tree
        src = tree.nodes["Cycles Output"].inputs["Surface"].links[0].from_socket
        tree.links.new(src, tree.nodes["EEVEE Output"].inputs["Surface"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--brdf", type=Path, required=True, help="a bundle whose BRDF level is measured")
    ap.add_argument("--btf", type=Path, required=True, help="a bundle whose BTF cloth is measured")
    ap.add_argument("--lights", type=int, nargs="+", default=[4], choices=garment_scene.LIGHT_COUNTS)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("/tmp"), help="folder for the renders (default /tmp)")
    args = ap.parse_args(argv)
    for path in (args.brdf, args.btf):
        if not (path / "bundle.json").is_file():
            print(f"btf_cost: {path}: not a bundle", file=sys.stderr)
            return 2
    extension.load_extension()
    print(f"draped garment 240x240, EEVEE {args.size}^2, {args.samples} samples, best of {args.repeat} "
          f"(seconds; cpu ratio to the Principled BSDF of the same process)")
    for lights in args.lights:
        def scene():
            bpy.ops.wm.read_homefile(use_empty=True)
            return garment_scene.build_draped_panel(240, lights, args.size, args.samples)["garment"]

        garment = scene()
        _assign(garment, reference_material("warm-up", principled=False))
        _render(args.out / "btf_cost_warmup.png")
        runs = [("Principled BSDF", None, None, None)]
        runs += [(f"{kind} {how}", path, kind, how) for path, kind in ((args.brdf, 'BRDF'), (args.btf, 'BTF'))
                 for how in TWEAKS]
        base = None
        print(f"\n{lights} light(s)\n  {'material':28s} {'wall':>7s} {'cpu':>7s} {'ratio':>6s}")
        for label, path, kind, how in runs:
            garment = scene()
            if path is None:
                _assign(garment, reference_material("Principled", principled=True))
            else:
                tweak(_apply(garment, path, kind), how)
            image = args.out / f"btf_cost_l{lights}.png"
            _render(image)
            wall, cpu = min((_render(image) for _ in range(max(1, args.repeat))), key=lambda r: r[1])
            base = cpu if base is None else base
            print(f"  {label:28s} {wall:7.2f} {cpu:7.2f} {cpu / base:6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

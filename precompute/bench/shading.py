"""The shading suite (issue 16): the cloth materials in EEVEE against a Principled BSDF, on a draped garment.

``python -m precompute.bench shading [--size PX] [--samples N] [--resolution Q] [--lights 1 4]
[--bundle NAME.loom …] [--kind K …] [--repeat N]``.

The measurement itself runs on the Blender side, in the ``shading_bench``
worker (``workers/shading_bench.py``, one process per light count, so each
material's first render compiles its shaders in both): the draped 240×240
panel of ``workers/garment_scene.py``, EEVEE at 512², 16 samples, with a
Principled BSDF + sheen, the same with an albedo image texture, and every
material kind ``loomlight.apply_material`` offers for every bundle (kinds a
bundle cannot make are listed as skipped; Mesa's on-disk shader cache is
off, :data:`WORKER_ENVIRONMENT`). Per material: the apply time
(``loomlight.apply_material`` in a fresh file, and a re-apply), the first
render (shader compilation included) and the best warm render, and their
ratios to the Principled BSDF measured in the same process; also the CPU
seconds of the worker over the warm renders (every thread: on software GL
the renderer's work, much less disturbed than the wall time by other
processes on a shared machine) and their ratio.

Without ``--bundle`` the suite bakes its own into a temporary folder
(:func:`default_bundles`): the ``plain-weave`` heightfield preset as
shipped, and from the ``jersey-wool`` knit tile a reduced BTF with an SVBRDF
fitted to it and a knit volume — one bundle for every kind. Targets
(issue 16): every material's warm render within 2× the Principled BSDF at 1
and at 4 lights; every apply ≤ 2 s.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
from pathlib import Path
from typing import Optional, Sequence

from ..bake import bake_preset
from ..cli import app
from ..core.blender_worker import EXTENSION_ROOT, run_worker
from ..core.errors import InputError
from .timing import targets_line

__all__ = ["add_options", "add_ratios", "run_shading", "print_shading", "default_bundles", "measure", "TARGETS", "BTF_ARGS",
           "HEIGHTFIELD_PRESET", "BTF_PRESET", "WORKER_ENVIRONMENT",
           "SVBRDF_ARGS", "VOLUME_ARGS"]

#: Issue 16: warm render / Principled at most this; apply at most this many seconds.
TARGETS = {"render_ratio": 2.0, "apply_s": 2.0}
HEIGHTFIELD_PRESET = "plain-weave"
BTF_PRESET = "jersey-wool"
#: ``python -m precompute btf`` flags of the suite's own BTF bundle (smaller than the preset's full bake).
BTF_ARGS = ("--views", "16", "--lights", "16", "--res", "32", "--bounces", "1", "--directions", "64")
#: ``python -m precompute svbrdf`` flags of the SVBRDF fitted to that BTF (the bundle keeps the BTF).
SVBRDF_ARGS = ("--resolution", "8", "--lobes", "1")
#: ``python -m precompute volume`` flags of the suite's knit volume.
VOLUME_ARGS = ("--size", "32", "32", "8", "--shadow-directions", "8", "--shadow-rays", "16")
_WORKER_TIMEOUT = 3600.0
#: Environment of the worker: Mesa's on-disk shader cache off, so a first render compiles its shaders
#: (with the cache on, a shader compiled by an earlier run is only loaded and compilation is not measured).
WORKER_ENVIRONMENT = {"MESA_SHADER_CACHE_DISABLE": "true"}


def add_options(ap: argparse.ArgumentParser) -> None:
    """The suite's own options on the benchmark parser (``python -m precompute.bench shading …``)."""
    g = ap.add_argument_group("shading suite")
    g.add_argument("--size", type=int, default=512, help="render width and height in pixels (default 512)")
    g.add_argument("--samples", type=int, default=16, help="EEVEE render samples (default 16)")
    g.add_argument("--resolution", type=int, default=240, help="garment panel quads per side (default 240)")
    g.add_argument("--lights", type=int, nargs="+", default=[1, 4], choices=(1, 2, 4),
                   help="light counts to measure (default 1 4)")
    g.add_argument("--bundle", action="append", default=None, metavar="NAME.loom",
                   help="a bundle to measure (repeatable; default: bake the suite's own)")
    g.add_argument("--kind", action="append", default=None, metavar="KIND",
                   help="material kinds to apply (repeatable; default every kind apply_material offers)")


def default_bundles(folder: Path, quiet: bool = True) -> list[Path]:
    """Bake the suite's bundles into ``folder``; their paths.

    The heightfield preset as shipped (heightfield cloth, BRDF level); the
    knit preset's BTF at :data:`BTF_ARGS` with an SVBRDF fitted to it
    (:data:`SVBRDF_ARGS`; BTF cloth, SVBRDF cloth); the knit preset's volume
    (:data:`VOLUME_ARGS`; knit volume).
    """
    presets = EXTENSION_ROOT / "presets"
    hf = bake_preset(presets / f"{HEIGHTFIELD_PRESET}.toml", folder / f"{HEIGHTFIELD_PRESET}.loom")
    knit = str(presets / f"{BTF_PRESET}.toml")
    mesh, btf = folder / f"{BTF_PRESET}.ply", folder / f"{BTF_PRESET}-btf.loom"
    svbrdf, volume = folder / f"{BTF_PRESET}-svbrdf.loom", folder / f"{BTF_PRESET}-volume.loom"
    q = ["--quiet"] if quiet else []
    steps = (["model", knit, "--out", str(mesh)],
             ["btf", "--mesh", str(mesh), *BTF_ARGS, "--out", str(btf), *q],
             ["svbrdf", str(btf), *SVBRDF_ARGS, "--out", str(svbrdf), *q],
             ["volume", knit, *VOLUME_ARGS, "--out", str(volume), *q])
    for argv in steps:
        if app.main(argv) != 0:
            raise InputError(f"the shading suite's bundle could not be made: python -m precompute {' '.join(argv)}")
    return [hf, svbrdf, volume]


def measure(bundles: Sequence[Path], lights: int, *, size: int, samples: int, resolution: int, repeat: int,
            kinds: Optional[Sequence[str]] = None, workdir: Path) -> dict:
    """One ``shading_bench`` worker run (one light count): its result (see ``workers/shading_bench.py``)."""
    params = {"bundles": [str(Path(b).resolve()) for b in bundles], "lights": int(lights), "size_px": int(size),
              "samples": int(samples), "resolution": int(resolution), "repeat": int(repeat),
              "kinds": list(kinds) if kinds else None}
    with _environment(WORKER_ENVIRONMENT):
        return run_worker("shading_bench", workdir, params, {}, what="the shading benchmark",
                          timeout=_WORKER_TIMEOUT)


@contextlib.contextmanager
def _environment(values: dict):
    """``os.environ`` with ``values`` set inside the block (the worker inherits it), restored after."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_shading(repeat: int, options: Optional[argparse.Namespace] = None) -> dict:
    """Every figure of the suite, as a dict (``options``: from :func:`add_options`, default values if None)."""
    if options is None:
        options = argparse.ArgumentParser()
        add_options(options)
        options = options.parse_args([])
    for name in ("size", "samples", "resolution"):
        if getattr(options, name) < 1:
            raise InputError(f"--{name} must be at least 1")
    with tempfile.TemporaryDirectory(prefix="loomlight-shading-") as d:
        d = Path(d)
        bundles = [Path(b) for b in options.bundle] if options.bundle else default_bundles(d)
        runs = []
        for n in options.lights:
            work = d / f"lights{n}"
            work.mkdir()
            runs.append(measure(bundles, n, size=options.size, samples=options.samples,
                                resolution=options.resolution, repeat=repeat, kinds=options.kind, workdir=work))
    add_ratios(runs)
    cloth = [m for r in runs for m in r["materials"] if m["kind"] != "PRINCIPLED"]
    return {
        "settings": {"size": options.size, "samples": options.samples, "resolution": options.resolution,
                     "repeat": repeat, "bundles": [str(b) for b in bundles]},
        "runs": runs,
        "targets": {
            f"warm render <= {TARGETS['render_ratio']:g}x Principled": all(
                m["warm_ratio"] <= TARGETS["render_ratio"] for m in cloth),
            f"apply <= {TARGETS['apply_s']:g} s": all(m["apply_s"] <= TARGETS["apply_s"] for m in cloth),
        },
    }


def add_ratios(runs: Sequence[dict]) -> None:
    """Give every material of each worker result in ``runs`` its ratios to that run's Principled BSDF.

    ``warm_ratio``, ``first_ratio`` (wall seconds) and ``warm_cpu_ratio``, ``first_cpu_ratio`` (CPU
    seconds): each against the first PRINCIPLED material of the same run (the same process).
    """
    for r in runs:
        base = next(m for m in r["materials"] if m["kind"] == "PRINCIPLED")
        for m in r["materials"]:
            for key in ("warm", "first", "warm_cpu", "first_cpu"):
                m[f"{key}_ratio"] = m[f"{key}_s"] / base[f"{key}_s"]


def print_shading(res: dict, out=sys.stdout) -> None:
    """Human-readable report of :func:`run_shading`."""
    s = res["settings"]
    print(f"draped garment {s['resolution']}x{s['resolution']} quads, EEVEE {s['size']}^2, {s['samples']} samples, "
          f"best of {s['repeat']} warm renders (seconds; ratio to Principled BSDF + sheen in the same run)", file=out)
    for r in res["runs"]:
        print("", file=out)
        print(f"{r['lights']} light(s), Blender {r['blender']}; warm-up render {r['warmup_s']:.2f} s", file=out)
        print(f"  {'material':44s} {'kind':11s} {'nodes':>5s} {'img':>4s} {'apply':>6s} {'again':>6s} "
              f"{'first':>7s} {'ratio':>6s} {'warm':>7s} {'ratio':>6s} {'cpu':>7s} {'ratio':>6s}", file=out)
        for m in r["materials"]:
            apply = "" if m["apply_s"] is None else f"{m['apply_s']:6.2f} {m['reapply_s']:6.2f}"
            print(f"  {m['name'][:44]:44s} {m['kind']:11s} {m['nodes']:5d} {m['image_nodes']:4d} {apply:>13s} "
                  f"{m['first_s']:7.2f} {m['first_ratio']:6.2f} {m['warm_s']:7.2f} {m['warm_ratio']:6.2f} "
                  f"{m['warm_cpu_s']:7.2f} {m['warm_cpu_ratio']:6.2f}", file=out)
        skipped = {}
        for k in r["skipped"]:
            skipped.setdefault(Path(k["bundle"]).name, []).append(k["kind"])
        for name, kinds in skipped.items():
            print(f"  not made from {name} (the bundle lacks their products; reasons in --json): "
                  f"{', '.join(kinds)}", file=out)
    print("", file=out)
    print(targets_line(res["targets"]), file=out)

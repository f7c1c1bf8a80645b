"""``preview PRESET --out TILE.png [--size 256] [--samples 16] [--force]``: a quick Cycles picture of a tile.

A 3 × 3 patch of the tile seen from 45°, rendered by Cycles. ``precompute``
never imports ``bpy``: :func:`render` sends the mesh and the materials to
the Blender-side worker ``workers/preview.py`` in a subprocess of the same
interpreter (:mod:`precompute.core.blender_worker`), so where that
interpreter has no ``bpy`` the command prints one line
(``error: preview needs Blender's Python module bpy …``, exit 2) and writes
nothing. SIGINT/SIGTERM are passed on to the worker: exit 130, no PNG.
It is a command-line feature for an interpreter with the PyPI ``bpy``
module: Blender's own bundled Python (``sys.executable`` inside Blender)
cannot import ``bpy`` in a subprocess.

The picture is a look at the geometry and the preset colours, not a bake:
materials are Principled BSDFs with the preset albedo as base colour, a
roughness from the Phong exponent and a specular level from ``specular``
(:func:`principled_values`).
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from .. import presets
from ..core import atomic
from ..core.blender_worker import run_worker
from ..core.images import check_written
from ..core.errors import InputError
from ..geometry.tile import MeshTile
from ..tilefiles import Staging
from .options import job_written, refuse_existing

__all__ = ["add_parser", "run", "render", "principled_values"]


def add_parser(sub) -> None:
    """Add the ``preview`` parser to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("preview", help="render a 3x3 patch of a preset's tile with Cycles (needs bpy)")
    p.add_argument("preset", metavar="PRESET.toml", help="preset file or bundled preset name")
    p.add_argument("--out", required=True, metavar="TILE.png", help="PNG to write")
    p.add_argument("--size", type=int, default=256, help="picture width and height in pixels (default 256)")
    p.add_argument("--samples", type=int, default=16, help="Cycles samples per pixel (default 16)")
    p.add_argument("--force", action="store_true", help="replace an existing picture")


def run(args) -> int:
    """Check the flags, render the preset's tile and print one line; returns the exit status."""
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise InputError(f"--out {out}: the preview is a PNG; use a .png file name")
    atomic.check_file(out)  # folder, directory, dangling symlink: refused before any work
    if not 16 <= args.size <= 2048:
        raise InputError(f"--size must be in 16..2048, got {args.size}")
    if not 1 <= args.samples <= 4096:
        raise InputError(f"--samples must be in 1..4096, got {args.samples}")
    refuse_existing([out], args.force)
    t0 = time.perf_counter()
    preset = presets.load(presets.find(args.preset))
    mesh = preset.mesh()
    _, tiles = render_tiles(mesh, preset.materials, out, size=args.size, samples=args.samples,
                            seed=preset.bake.seed)
    job_written()
    print(f"wrote {out}: {args.size}×{args.size} Cycles preview of {preset.name!r}, "
          f"{mesh.n_faces} triangles × {tiles} tiles, "
          f"{args.samples} samples ({time.perf_counter() - t0:.2f} s)")
    return 0


def principled_values(material) -> dict:
    """Principled BSDF inputs approximating a preset material (albedo, ks, Phong exponent n).

    Returns
    -------
    dict
        ``base_color`` (linear RGB), ``roughness`` = ``sqrt(2 / (n + 2))``
        clamped to [0.05, 1] (Beckmann's match of a Phong lobe), and
        ``specular_level`` = ``min(1, 4 ks)`` (0.5 is Blender's default 4 %
        reflectance at normal incidence).
    """
    n = float(material.exponent)
    return {
        "base_color": tuple(float(c) for c in material.albedo),
        "roughness": float(min(1.0, max(0.05, math.sqrt(2.0 / (n + 2.0))))),
        "specular_level": float(min(1.0, 4.0 * float(material.specular))),
    }


def render(mesh: MeshTile, materials: Sequence, out, *, size: int = 256, samples: int = 16,
           seed: int = 0, threads: Optional[int] = None) -> Path:
    """Render a 3 × 3 patch of ``mesh`` with Cycles (in a Blender worker) and write a PNG.

    Parameters
    ----------
    mesh : MeshTile
        One tile; its copies are shifted by the period (a non-periodic mesh
        is shown once).
    materials : sequence of MaterialSpec
        Material id k of the faces is ``materials[k]`` (ids beyond the list
        are grey).
    out : str or os.PathLike
        The PNG to write (atomically: a temporary sibling renamed at the end).
    size : int
        Width and height in pixels, 16..2048.
    samples : int
        Cycles samples per pixel, 1..4096.
    seed : int
        Cycles sampling seed.
    threads : int, optional
        Render threads (default: Blender's automatic choice).

    Returns
    -------
    Path
        ``out``, absolute.

    Raises
    ------
    InputError
        This interpreter has no ``bpy``, bad sizes, or the PNG cannot be written.
    CancelledError
        SIGINT/SIGTERM arrived while rendering (nothing is written).
    """
    return render_tiles(mesh, materials, out, size=size, samples=samples, seed=seed, threads=threads)[0]


def render_tiles(mesh: MeshTile, materials: Sequence, out, *, size: int = 256, samples: int = 16,
                 seed: int = 0, threads: Optional[int] = None) -> tuple[Path, int]:
    """:func:`render`, also returning how many copies of the tile the picture shows (9, or 1)."""
    if not (isinstance(size, int) and 16 <= size <= 2048):
        raise InputError(f"--size must be an integer in 16..2048, got {size!r}")
    if not (isinstance(samples, int) and 1 <= samples <= 4096):
        raise InputError(f"--samples must be an integer in 1..4096, got {samples!r}")
    if mesh.n_faces == 0:
        raise InputError(f"mesh {mesh.name!r} has no faces to preview")
    out = Path(out).absolute()
    atomic.check_file(out)
    period = np.full(2, np.nan) if mesh.period is None else np.asarray(mesh.period, np.float64)
    arrays = {"vertices": np.asarray(mesh.vertices, np.float64), "faces": np.asarray(mesh.faces, np.int64),
              "face_material": np.asarray(mesh.face_material, np.int32), "period": period}
    with Staging() as stage, tempfile.TemporaryDirectory(prefix="loomlight-preview-") as folder:
        tmp = stage.temp(out)
        params = {"out": str(tmp), "shown": str(out), "size": size, "samples": samples, "seed": int(seed),
                  "threads": int(threads or 0), "materials": [principled_values(m) for m in materials]}
        result = run_worker("preview", folder, params, arrays, what="preview")
        check_written(tmp, out)  # Blender may report a PNG cut short by a full disk as saved
    return out, int(result["tiles"])

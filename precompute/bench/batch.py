"""Batch-bake benchmark: ``python -m precompute.bench batch`` (needs dask[distributed]).

Measures, in one run on this machine (best of ``repeat``):

* 8 presets (4 sine heightfields, 4 plain weaves with a BTF) baked one
  after the other in this process (:func:`precompute.bake.bake_preset`)
  and by :func:`precompute.batch.run_batch` on a local cluster of 2 worker
  processes — seconds of each, cluster start included, and their ratio;
* the scaling of one weave's BTF (64 lights: 4 light blocks) over 1 and 2
  workers — seconds and speed-up;
* one knit volume (a fibre-level jersey, 2 plies × 12 fibres, 128 × 128 ×
  8 voxels, 32 shadow directions from 128 traced, the scattering pass with
  16 rays and 2 orders: 4 voxel slabs, 8 shadow blocks, 2 × 4 scattering
  blocks) built in this process (:func:`precompute.bake.bake_volume`) and
  by ``batch --volume`` over 1 and 2 workers — seconds and speed-up.

The presets are written to a temporary folder (generated, so the figures do
not move when the shipped presets change). On a machine with fewer cores
than workers the ratio shows the cost of the split, not a gain.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from ..bake import bake_preset, bake_volume
from ..batch import run_batch
from .timing import best_of

__all__ = ["run_batch_bench", "print_batch", "heightfield_text", "weave_text", "knit_volume_text", "toml_text"]


def toml_text(name: str, tables: dict) -> str:
    """A preset as TOML text: ``schema``, ``name`` and one table per key (a list value: an array of tables).

    Values are numbers, strings, booleans or lists of numbers (written as JSON, which TOML reads the same).
    """
    lines = ["schema = 1", f"name = {json.dumps(name)}"]
    for table, body in tables.items():
        for entry in body if isinstance(body, list) else [body]:
            lines.append(f"[[{table}]]" if isinstance(body, list) else f"[{table}]")
            lines += [f"{k} = {json.dumps(v)}" for k, v in entry.items()]
    return "\n".join(lines) + "\n"


def heightfield_text(name: str, amplitude: float) -> str:
    """A 64² sine heightfield preset with 64 directions (TOML)."""
    return toml_text(name, {
        "heightfield": {"generator": "sine", "resolution": [64, 64], "extent": [1.0, 1.0]},
        "heightfield.sine": {"amplitude": amplitude, "periods": [1, 1]},
        "materials": [{"name": "cloth", "albedo": [0.5, 0.45, 0.4], "specular": 0.1, "exponent": 15.0}],
        "bake": {"directions": 64, "bounces": 2, "brdf_lights": 8, "brdf_views": 8},
    })


def weave_text(name: str, radius: float, btf_lights: int = 16) -> str:
    """A plain-weave mesh preset: 6-sided tubes, 64 transport directions, a 16-view BTF at 16² (TOML)."""
    return toml_text(name, {
        "weave": {"pattern": "plain", "warp_spacing": 0.5, "weft_spacing": 0.5, "warp_radius": radius,
                  "weft_radius": radius, "warp_materials": [0], "weft_materials": [0]},
        "mesh": {"sides": 6},
        "materials": [{"name": "cotton", "albedo": [0.7, 0.6, 0.5]}],
        "bake": {"directions": 64, "bounces": 1, "brdf_lights": 16, "brdf_views": 8, "btf_views": 16,
                 "btf_lights": btf_lights, "btf_resolution": 16},
    })


def knit_volume_text(name: str, resolution: int = 128, layers: int = 8) -> str:
    """A fibre-level jersey (2 plies × 12 fibres): ``[volume]`` of 32 from 128 shadow directions, scattering (TOML)."""
    return toml_text(name, {
        "knit": {"stitch": "jersey", "stitch_width": 1.0, "stitch_height": 0.8, "loop_depth": 0.3,
                 "yarn_radius": 0.12, "rows": 2, "leg_material": 0, "loop_material": 0},
        "yarn": {"plies": 2, "ply_twist": 4.0, "fibres_per_ply": 12, "fibre_twist": 6.0},
        "volume": {"resolution": [resolution, resolution], "layers": layers, "shadow_directions": 32,
                   "shadow_rays": 128, "scatter": True, "scatter_rays": 16, "scatter_bounces": 2},
        "materials": [{"name": "wool", "albedo": [0.5, 0.08, 0.07]}],
    })


def write_presets(folder: Path) -> list:
    """The 8 benchmark presets in ``folder``; returns their paths."""
    paths = []
    for i in range(4):
        for name, text in ((f"hf{i}", heightfield_text(f"hf{i}", 0.05 + 0.02 * i)),
                           (f"weave{i}", weave_text(f"weave{i}", 0.10 + 0.01 * i))):
            p = folder / f"{name}.toml"
            p.write_text(text)
            paths.append(p)
    return paths


def batched(folder: Path, paths, workers: int, name: str, **kw):
    """A function that runs ``run_batch`` of ``paths`` into ``folder/name`` afresh (and fails on a failed preset)."""
    def go():
        out = folder / name
        shutil.rmtree(out, ignore_errors=True)
        done = run_batch(paths, out, workers=workers, **kw)
        bad = [o for o in done if o.status != "baked"]
        if bad:
            raise RuntimeError(f"benchmark preset failed: {bad[0].preset}: {bad[0].error}")
        return done
    return go


def run_batch_bench(repeat: int = 1) -> dict:
    """Batch figures as a dict (seconds, ratios)."""
    with tempfile.TemporaryDirectory(prefix="loomlight-bench-batch-") as tmp:
        folder = Path(tmp)
        presets = write_presets(folder)

        def sequential():
            out = folder / "seq"
            shutil.rmtree(out, ignore_errors=True)
            out.mkdir()
            for p in presets:
                bake_preset(p, out / f"{p.stem}.loom")

        t_seq, _ = best_of(sequential, repeat)
        t_batch, outcomes = best_of(batched(folder, presets, 2, "batch"), repeat)
        btf = folder / "btf.toml"
        btf.write_text(weave_text("btf", 0.12, btf_lights=64))
        t_one, _ = best_of(batched(folder, [btf], 1, "btf1"), repeat)
        t_two, _ = best_of(batched(folder, [btf], 2, "btf2"), repeat)
        knit = folder / "knit.toml"
        knit.write_text(knit_volume_text("knit"))
        t_vol_local, _ = best_of(lambda: bake_volume(knit, folder / "knit-local.loom", force=True), repeat)
        t_vol_one, vol_out = best_of(batched(folder, [knit], 1, "vol1", volume_only=True), repeat)
        t_vol_two, _ = best_of(batched(folder, [knit], 2, "vol2", volume_only=True), repeat)
    return {
        "cpus": os.cpu_count(),
        "presets": len(presets),
        "blocks": sum(o.blocks for o in outcomes),
        "sequential_s": t_seq,
        "batch_2_workers_s": t_batch,
        "batch_speedup": t_seq / t_batch,
        "btf_blocks": 4,
        "btf_1_worker_s": t_one,
        "btf_2_workers_s": t_two,
        "btf_speedup": t_one / t_two,
        "volume_blocks": vol_out[0].blocks,
        "volume_local_s": t_vol_local,
        "volume_1_worker_s": t_vol_one,
        "volume_2_workers_s": t_vol_two,
        "volume_speedup": t_vol_one / t_vol_two,
    }


def print_batch(r: dict) -> None:
    """Print the batch figures."""
    print(f"batch bakes on this machine ({r['cpus']} CPUs), local cluster start included")
    print(f"  {r['presets']} presets ({r['blocks']} blocks): sequential {r['sequential_s']:.1f} s, "
          f"2 workers {r['batch_2_workers_s']:.1f} s, ratio {r['batch_speedup']:.2f}x")
    print(f"  one BTF (64 lights, {r['btf_blocks']} light blocks): 1 worker {r['btf_1_worker_s']:.1f} s, "
          f"2 workers {r['btf_2_workers_s']:.1f} s, speed-up {r['btf_speedup']:.2f}x")
    print(f"  one knit volume (128x128x8 with scattering, {r['volume_blocks']} blocks): "
          f"in-process {r['volume_local_s']:.1f} s, 1 worker {r['volume_1_worker_s']:.1f} s, 2 workers {r['volume_2_workers_s']:.1f} s, "
          f"speed-up {r['volume_speedup']:.2f}x")

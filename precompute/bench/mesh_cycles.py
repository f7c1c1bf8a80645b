"""The Cycles comparison of the mesh benchmark: our BTF images vs Blender's path tracer.

The same BTF images **path traced by Blender's Cycles** (CPU, by the
Blender-side worker ``workers/btf_render.py`` in a subprocess, so the
backend stays bpy-free): the tile 5×5 in a scene, an orthographic camera
along the view whose pixel grid is the BTF's (views in the x–z and y–z
planes, where that is an axis-aligned pixel grid), a sun along the light,
the same Lambert micro BRDF and vertex normals, two diffuse bounces,
transparent film (alpha = coverage), a pixel filter of 0.01 pixels (every
sample through the pixel centre, as our rays with ``jitter=False``, so
sub-pixel aliasing is not part of either error: what remains is the light).
A high-sample Cycles image is the reference; Cycles' error at a few sample
counts gives its noise per sample, extrapolated to the sample count (and
time) at which Cycles' error equals ours against the same reference.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .. import directions
from ..core.blender_worker import run_worker
from ..core.images import read_image
from ..measure import btf as btfmod
from ..measure import meshgonio

__all__ = ["compare_cycles", "print_cycles", "our_images", "run_cycles", "CYCLES_PAIRS", "CYCLES_SAMPLES",
           "CYCLES_REFERENCE", "CYCLES_TILES"]

#: Compared pairs: (view polar °, view azimuth °, light polar °, light azimuth °).
CYCLES_PAIRS = ((0.0, 0.0, 35.0, 30.0), (40.0, 0.0, 30.0, 200.0), (40.0, 90.0, 50.0, 120.0))
CYCLES_SAMPLES = (16, 64, 256)
CYCLES_REFERENCE = 2048
CYCLES_TILES = 5


def _dir(polar: float, azimuth: float) -> np.ndarray:
    """Unit vector (3,) float64 at ``polar``° from +z and ``azimuth``° from +x."""
    t, f = np.radians(polar), np.radians(azimuth)
    return np.array([np.sin(t) * np.cos(f), np.sin(t) * np.sin(f), np.cos(t)])


def _lambert(preset) -> list:
    """The preset's materials as Lambert micro BRDFs (what the Cycles scene renders)."""
    return [(tuple(m.albedo), 0.0, 20.0, "phong") for m in preset.materials]


def our_images(preset, mesh, pairs, *, res: int, bounces: int, n_directions: int) -> tuple:
    """Our BTF images (Lambert micro BRDF) for the comparison pairs: ((P,R,R,4) float array, seconds per image)."""
    g = meshgonio.MeshGonio(mesh, _lambert(preset), bounces=bounces, directions=directions.sphere(n_directions),
                            discretization="vertices")
    out = []
    t0 = time.perf_counter()
    for v, l in pairs:
        # Rays through the pixel centres, as Cycles' 0.01-pixel filter samples them.
        out.append(btfmod.simulate_btf(mesh, None, [v], [l], res=res, jitter=False, gonio=g).images[0, 0])
    return np.stack(out), (time.perf_counter() - t0) / len(pairs)


def run_cycles(preset, mesh, pairs, samples, workdir: Path, *, res: int, bounces: int,
               timeout: float = 1800) -> dict:
    """Render the pairs with Cycles in the ``btf-render`` worker; returns the worker's result.

    Parameters
    ----------
    preset : Preset
        Gives the albedo per material id.
    mesh : MeshTile
        The periodic tile (with vertex normals).
    pairs : sequence of (view, light)
        Unit (3,) vectors.
    samples : sequence of int
        Sample counts; every pair is rendered at each.
    workdir : Path
        Empty folder for the job and the EXR images.
    res : int
        Pixels per side.
    bounces : int
        Diffuse bounces.
    timeout : float
        Seconds before the worker is given up.
    """
    arrays = {
        "vertices": np.asarray(mesh.vertices, np.float64), "faces": np.asarray(mesh.faces, np.int64),
        "normals": np.asarray(mesh.normals, np.float64), "face_material": np.asarray(mesh.face_material, np.int32),
        "period": np.asarray(mesh.period, np.float64),
        "albedo": np.array([m.albedo for m in preset.materials], np.float64),
        "views": np.array([v for v, _ in pairs], np.float64), "lights": np.array([l for _, l in pairs], np.float64),
    }
    params = {"samples": [int(n) for n in samples], "res": int(res), "bounces": int(bounces),
              "tiles": CYCLES_TILES}
    return run_worker("btf-render", workdir, params, arrays, what="the Cycles comparison", timeout=timeout)


def compare_cycles(preset, mesh, per_image_ours: float, *, res: int, bounces: int, n_directions: int,
                   btf_images: int) -> dict:
    """Our BTF images vs Cycles at several sample counts and a high-sample reference.

    Parameters
    ----------
    preset, mesh
        The benchmark's workload.
    per_image_ours : float
        Our seconds per image in the whole BTF.
    res, bounces, n_directions : int
        The BTF's pixels per side, bounces and transport directions.
    btf_images : int
        Images of the whole BTF (views × lights), for the extrapolated Cycles time.
    """
    pairs = [(_dir(a, b), _dir(c, d)) for a, b, c, d in CYCLES_PAIRS]
    ours, ours_s = our_images(preset, mesh, pairs, res=res, bounces=bounces, n_directions=n_directions)
    with tempfile.TemporaryDirectory(prefix="loomlight-cycles-") as d:
        rep = run_cycles(preset, mesh, pairs, tuple(CYCLES_SAMPLES) + (CYCLES_REFERENCE,), Path(d),
                         res=res, bounces=bounces)
        imgs = {(r["pair"], r["samples"]): read_image(r["file"]) for r in rep["renders"]}
    rows = []
    for p, (v, l) in enumerate(pairs):
        ref = imgs[(p, CYCLES_REFERENCE)][..., :4] / abs(l[2])
        ref[..., 3] *= abs(l[2])  # alpha is coverage, not radiance
        scale = float(ref[..., :3].mean())

        def err(img):
            return float(np.sqrt(np.mean((img[..., :3] - ref[..., :3]) ** 2))) / scale

        e_ours = err(ours[p])
        sig2 = []
        fit = []
        for n in CYCLES_SAMPLES:
            img = imgs[(p, n)][..., :4] / abs(l[2])
            e = err(img)
            # e² = σ²(1/n + 1/n_ref): the reference's own noise counted.
            sig2.append(e * e / (1.0 / n + 1.0 / CYCLES_REFERENCE))
            t = next(r["seconds"] for r in rep["renders"] if r["pair"] == p and r["samples"] == n)
            fit.append((n, e, t))
        s2 = float(np.mean(sig2))
        n_equal = s2 / (e_ours * e_ours)
        ns = np.array([f[0] for f in fit], float)
        ts = np.array([f[2] for f in fit], float)
        b, a = np.polyfit(ns, ts, 1)  # t(n) = a + b n
        t_equal = float(a + b * n_equal)
        rows.append({
            "view": v.tolist(), "light": l.tolist(), "ours_rel_rms": e_ours,
            "cycles": [{"samples": n, "rel_rms": e, "seconds": t} for n, e, t in fit],
            "cycles_sigma_per_sqrt_sample": float(np.sqrt(s2)), "cycles_samples_for_equal_error": n_equal,
            "cycles_seconds_for_equal_error": t_equal, "reference_samples": CYCLES_REFERENCE,
            "ours_alpha_mean": float(ours[p][..., 3].mean()), "cycles_alpha_mean": float(ref[..., 3].mean()),
        })
    t_cyc = float(np.mean([r["cycles_seconds_for_equal_error"] for r in rows]))
    return {
        "pairs": rows, "ours_per_image_s": per_image_ours, "ours_subset_per_image_s": ours_s,
        "cycles_per_image_s": t_cyc, "speedup": t_cyc / per_image_ours, "bounces": bounces,
        "btf_images": btf_images, "cycles_version": rep.get("blender"), "cycles_threads": rep.get("threads"),
        "btf_extrapolated_cycles_s": t_cyc * btf_images,
    }


def print_cycles(c: dict, out=sys.stdout) -> None:
    """Human-readable report of :func:`compare_cycles`."""
    print(f"the same BTF images path traced by Cycles {c['cycles_version']} (CPU, {c['cycles_threads'] or 'auto'} "
          f"threads), {len(c['pairs'])} of the {c['btf_images']} pairs, Lambert micro BRDF, {c['bounces']} bounces; "
          f"error = RMS over pixels vs a {CYCLES_REFERENCE}-sample Cycles reference, relative to its mean",
          file=out)
    for p in c["pairs"]:
        cyc = ", ".join(f"{x['samples']} spp {x['rel_rms']:.3f} in {x['seconds']:.2f} s" for x in p["cycles"])
        print(f"  view {np.round(p['view'], 2).tolist()} light {np.round(p['light'], 2).tolist()}: "
              f"ours {p['ours_rel_rms']:.3f}; Cycles {cyc}; equal error at "
              f"{p['cycles_samples_for_equal_error']:.0f} spp = {p['cycles_seconds_for_equal_error']:.2f} s "
              f"(coverage ours {p['ours_alpha_mean']:.3f}, Cycles {p['cycles_alpha_mean']:.3f})", file=out)
    print(f"  per image: ours {c['ours_per_image_s'] * 1e3:.2f} ms (in the 40x40 BTF), Cycles at equal error "
          f"{c['cycles_per_image_s']:.2f} s (extrapolated) -> {c['speedup']:.0f}x; "
          f"the whole BTF by Cycles ~{c['btf_extrapolated_cycles_s'] / 60:.0f} min", file=out)

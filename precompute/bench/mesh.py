"""Benchmarks of mesh tiles (thesis 7.4): ``python -m precompute.bench mesh``.

Measured side by side in one run on the same inputs (never timed unit
tests), on one course of the knit preset ``jersey-wool`` as a vertex table of about 3,600
entries — the thesis's sofa model of Fig. 7.8(c) had about 3,400 vertices
in a 64×64 table:

* thesis **Table 7.1**: scattering textures (surface visibility of 128
  sphere directions and the lookup table of the Method of Dependent Tests)
  and shadow fractions for 32 regions (:mod:`precompute.directions.regions`);
* thesis **Table 7.2**: a BTF of 40 views × 40 lights at 64², two bounces,
  total time (surface visibility, transport set-up, all images);
* the same BTF images **path traced by Blender's Cycles** (CPU, through
  ``bpy`` in a subprocess, so the backend stays bpy-free): the tile 5×5 in
  a scene, an orthographic camera along the view whose pixel grid is the
  BTF's (views in the x–z and y–z planes, where that is an axis-aligned
  pixel grid), a sun along the light, the same Lambert micro BRDF and
  vertex normals, two diffuse bounces, transparent film (alpha =
  coverage), a pixel filter of 0.01 pixels (every sample through the
  pixel centre, as our rays with ``jitter=False``, so sub-pixel aliasing
  is not part of either error: what remains is the light). A high-sample
  Cycles image is the reference; Cycles' error at a few sample counts
  gives its noise per sample, extrapolated to the sample count (and time)
  at which Cycles' error equals ours against the same reference.

The thesis's seconds are from an AMD Athlon 1 GHz with a GeForce3.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .timing import best_of

#: Thesis Table 7.1, model 7.8(c) (64×64, 128 directions, 32 regions): seconds.
THESIS_7_1 = {"model": "7.8(c)", "size": "64x64", "scattering_s": 39.0, "shadows_s": 92.0}
#: Thesis Table 7.2 (40 views × 40 lights): total seconds.
THESIS_7_2 = {"wicker 64x64": 1049.0, "shawl 64x64": 999.0, "skirt 32x32": 297.0}
#: Our targets on 2 cores.
TARGETS = {"scattering_s": 1.0, "shadows_s": 0.5, "btf_s": 20.0, "cycles_speedup": 20.0}

PRESET = "jersey-wool.toml"
N_DIRECTIONS = 128
N_REGIONS = 32
BTF_VIEWS = BTF_LIGHTS = 40
BTF_RES = 64
BOUNCES = 2
#: Cycles comparison: (view polar °, view azimuth °, light polar °, light azimuth °).
CYCLES_PAIRS = ((0.0, 0.0, 35.0, 30.0), (40.0, 0.0, 30.0, 200.0), (40.0, 90.0, 50.0, 120.0))
CYCLES_SAMPLES = (16, 64, 256)
CYCLES_REFERENCE = 2048
CYCLES_TILES = 5




def _workload():
    from .. import presets
    from ..surfaces import prepare_mesh

    from dataclasses import replace

    p = presets.load(str(presets.PRESETS_DIR / PRESET))
    # One course of the preset's stitch (the preset tiles two): about the
    # thesis's workload size (a 64×64 texture; the sofa's ~3,400 vertices).
    p = replace(p, knit=replace(p.knit, rows=1))
    mesh, _ = prepare_mesh(p.mesh())
    return p, mesh


def _dir(polar: float, azimuth: float) -> np.ndarray:
    t, f = np.radians(polar), np.radians(azimuth)
    return np.array([np.sin(t) * np.cos(f), np.sin(t) * np.sin(f), np.cos(t)])


# ------------------------------------------------------------------ ours
def table_7_1(mesh, repeat: int) -> dict:
    """Scattering textures and shadow fractions of the thesis's Table 7.1 workload."""
    from .. import directions
    from ..visibility import mesh as meshvis
    from ..directions import regions
    from ..surfaces import vertex_surface

    surf = vertex_surface(mesh)
    dset = directions.sphere(N_DIRECTIONS)
    scene = meshvis.mesh_scene(surf.mesh)

    def scattering():
        vis = meshvis.surface_visibility(surf, dset, scene=scene)
        return vis, meshvis.surface_lookup(surf, vis)

    t_scat, (vis, table) = best_of(scattering, repeat)
    centres = regions.region_centres(N_REGIONS)
    t_shad, _ = best_of(lambda: regions.ShadowFractions.fit(vis, centres), repeat)
    return {
        "preset": PRESET, "samples": int(surf.n_samples), "faces": int(surf.mesh.n_faces),
        "directions": N_DIRECTIONS, "regions": N_REGIONS,
        "scattering_s": t_scat, "shadows_s": t_shad,
        "active_pairs": int(len(table.pairs)),
        "thesis": THESIS_7_1,
    }


def table_7_2(preset, mesh, repeat: int) -> dict:
    """The thesis's Table 7.2 workload: BTF 40 × 40 at 64², two bounces, total time."""
    from ..measure import btf as btfmod
    from .. import directions
    from ..measure import meshgonio

    def run():
        t0 = time.perf_counter()
        g = meshgonio.MeshGonio(mesh, list(preset.materials), bounces=BOUNCES,
                                directions=directions.sphere(N_DIRECTIONS), discretization="vertices")
        t1 = time.perf_counter()
        b = btfmod.simulate_btf(mesh, None, BTF_VIEWS, BTF_LIGHTS, res=BTF_RES, gonio=g)
        return t1 - t0, b, g

    t_total, (t_setup, b, g) = best_of(run, repeat)
    return {
        "views": BTF_VIEWS, "lights": BTF_LIGHTS, "resolution": BTF_RES, "bounces": BOUNCES,
        "samples": int(g.surface.n_samples), "total_s": t_total, "setup_s": t_setup,
        "per_image_s": (t_total - t_setup) / (BTF_VIEWS * BTF_LIGHTS), "bytes_rgba_float32": int(b.images.nbytes),
        "thesis": THESIS_7_2,
    }


# ------------------------------------------------------------------ Cycles
def _lambert(preset) -> list:
    return [(tuple(m.albedo), 0.0, 20.0, "phong") for m in preset.materials]


def our_images(preset, mesh, pairs) -> tuple:
    """Our BTF images (Lambert micro BRDF) for the comparison pairs: (P,R,R,4), seconds per image."""
    from ..measure import btf as btfmod
    from .. import directions
    from ..measure import meshgonio

    g = meshgonio.MeshGonio(mesh, _lambert(preset), bounces=BOUNCES, directions=directions.sphere(N_DIRECTIONS),
                            discretization="vertices")
    out = []
    t0 = time.perf_counter()
    for v, l in pairs:
        # Rays through the pixel centres, as Cycles' 0.01-pixel filter samples them.
        out.append(btfmod.simulate_btf(mesh, None, [v], [l], res=BTF_RES, jitter=False, gonio=g).images[0, 0])
    return np.stack(out), (time.perf_counter() - t0) / len(pairs)


def run_cycles(preset, mesh, pairs, samples, workdir: Path, timeout: float = 1800) -> dict:
    """Render the pairs with Cycles in a subprocess (``--cycles-worker``); returns the worker's report."""
    np.savez(workdir / "mesh.npz", vertices=mesh.vertices, faces=mesh.faces, normals=mesh.normals,
             face_material=mesh.face_material, period=mesh.period)
    job = {
        "mesh": str(workdir / "mesh.npz"), "out": str(workdir),
        "albedo": [list(map(float, m.albedo)) for m in preset.materials],
        "pairs": [[list(map(float, v)), list(map(float, l))] for v, l in pairs],
        "samples": list(samples), "res": BTF_RES, "bounces": BOUNCES, "tiles": CYCLES_TILES,
    }
    (workdir / "job.json").write_text(json.dumps(job))
    env = dict(os.environ)
    res = subprocess.run([sys.executable, "-m", "precompute.bench.mesh", "--cycles-worker", str(workdir / "job.json")],
                         capture_output=True, text=True, timeout=timeout, env=env,
                         cwd=str(Path(__file__).resolve().parents[2]))
    if res.returncode != 0:
        raise RuntimeError(f"Cycles worker failed: {res.stderr.strip().splitlines()[-5:]}")
    return json.loads((workdir / "report.json").read_text())


def compare_cycles(preset, mesh, per_image_ours: float) -> dict:
    """Our BTF images vs Cycles at several sample counts and a high-sample reference."""
    from ..core.images import read_image

    pairs = [(_dir(a, b), _dir(c, d)) for a, b, c, d in CYCLES_PAIRS]
    ours, ours_s = our_images(preset, mesh, pairs)
    with tempfile.TemporaryDirectory(prefix="loomlight-cycles-") as d:
        wd = Path(d)
        rep = run_cycles(preset, mesh, pairs, tuple(CYCLES_SAMPLES) + (CYCLES_REFERENCE,), wd)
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
        "cycles_per_image_s": t_cyc, "speedup": t_cyc / per_image_ours,
        "cycles_version": rep.get("blender"), "cycles_threads": rep.get("threads"),
        "btf_extrapolated_cycles_s": t_cyc * BTF_VIEWS * BTF_LIGHTS,
    }


# ------------------------------------------------------------------ the worker (bpy)
def _cycles_worker(job_file: str) -> int:
    """Build the 5×5 tile scene once and render every (pair, samples) to EXR; write report.json."""
    import bpy
    from mathutils import Matrix, Vector

    job = json.loads(Path(job_file).read_text())
    data = np.load(job["mesh"])
    verts, faces, normals = data["vertices"], data["faces"], data["normals"]
    fmat, period = data["face_material"], data["period"]
    px, py = float(period[0]), float(period[1])
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    me = bpy.data.meshes.new("tile")
    me.from_pydata(verts.tolist(), [], faces.tolist())
    for k, alb in enumerate(job["albedo"]):
        mat = bpy.data.materials.new(f"m{k}")
        if mat.node_tree is None:
            mat.use_nodes = True
        nt = mat.node_tree
        nt.nodes.clear()
        dif = nt.nodes.new("ShaderNodeBsdfDiffuse")
        dif.inputs["Color"].default_value = (*alb, 1.0)
        dif.inputs["Roughness"].default_value = 0.0
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(dif.outputs[0], out.inputs["Surface"])
        me.materials.append(mat)
    me.polygons.foreach_set("material_index", fmat.astype(np.int32))
    me.shade_smooth()
    me.normals_split_custom_set_from_vertices([tuple(map(float, n)) for n in normals])
    me.update()
    k = int(job["tiles"]) // 2
    for i in range(-k, k + 1):
        for j in range(-k, k + 1):
            ob = bpy.data.objects.new(f"tile{i}_{j}", me)
            ob.location = (i * px, j * py, 0.0)
            # Shadow rays from the true surface, as ours (no terminator offsets).
            for attr in ("shadow_terminator_geometry_offset", "shadow_terminator_normal_offset",
                         "shadow_terminator_shading_offset"):
                if hasattr(ob, attr):
                    setattr(ob, attr, 0.0)
            scene.collection.objects.link(ob)
    z_lo, z_hi = float(verts[:, 2].min()), float(verts[:, 2].max())
    z_ref = 0.5 * (z_lo + z_hi)
    world = bpy.data.worlds.new("black")
    if world.node_tree is None:
        world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    if bg is not None:
        bg.inputs["Strength"].default_value = 0.0
    scene.world = world
    cam_data = bpy.data.cameras.new("cam")
    cam_data.type = "ORTHO"
    cam = bpy.data.objects.new("cam", cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    sun_data = bpy.data.lights.new("sun", "SUN")
    sun_data.energy = 1.0
    sun_data.angle = 0.0
    sun = bpy.data.objects.new("sun", sun_data)
    scene.collection.objects.link(sun)

    r = scene.render
    r.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.max_bounces = int(job["bounces"])
    c.diffuse_bounces = int(job["bounces"])
    c.glossy_bounces = 0
    c.transmission_bounces = 0
    c.transparent_max_bounces = 0
    c.volume_bounces = 0
    c.caustics_reflective = False
    c.caustics_refractive = False
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.filter_width = 0.01  # a box of one pixel: each pixel is the average over its area
    c.seed = 1
    r.film_transparent = True
    r.resolution_x = r.resolution_y = int(job["res"])
    r.resolution_percentage = 100
    r.image_settings.file_format = "OPEN_EXR"
    r.image_settings.color_depth = "32"
    r.image_settings.color_mode = "RGBA"
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0

    renders = []
    for p, (v, l) in enumerate(job["pairs"]):
        v = np.asarray(v, float)
        l = np.asarray(l, float)
        # Image axes whose projections onto the reference plane are +x and +y (views with
        # azimuth 0° or 90°, or along the normal).
        if abs(v[1]) < 1e-9:
            right = np.array([v[2], 0.0, -v[0]])
            up = np.cross(v, right)
        else:
            right = np.array([1.0, 0.0, 0.0])
            up = np.cross(v, right)
        right /= np.linalg.norm(right)
        up /= np.linalg.norm(up)
        # One period of the reference plane seen along v: px·right_x wide, py·up_y high.
        w, h = px * float(right[0]), py * float(up[1])
        centre = np.array([px / 2, py / 2, z_ref])
        dist = 4.0 * max(px, py, z_hi - z_lo)
        rot = np.stack([right, up, v], axis=1)
        m = Matrix(((rot[0, 0], rot[0, 1], rot[0, 2], centre[0] + dist * v[0]),
                    (rot[1, 0], rot[1, 1], rot[1, 2], centre[1] + dist * v[1]),
                    (rot[2, 0], rot[2, 1], rot[2, 2], centre[2] + dist * v[2]),
                    (0, 0, 0, 1)))
        cam.matrix_world = m
        cam_data.ortho_scale = max(w, h)
        cam_data.sensor_fit = "AUTO"
        cam_data.clip_start = dist * 1e-3
        cam_data.clip_end = dist * 10.0
        lo = min(w, h)
        r.pixel_aspect_x = w / lo
        r.pixel_aspect_y = h / lo
        sun.matrix_world = Matrix.Identity(4)
        sun.rotation_mode = "QUATERNION"
        sun.rotation_quaternion = Vector(tuple(l)).to_track_quat("Z", "Y")
        for n in job["samples"]:
            c.samples = int(n)
            f = str(Path(job["out"]) / f"pair{p}_s{n}.exr")
            r.filepath = f
            t0 = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            renders.append({"pair": p, "samples": int(n), "seconds": time.perf_counter() - t0, "file": f})
    report = {"renders": renders, "blender": bpy.app.version_string, "threads": r.threads}
    (Path(job["out"]) / "report.json").write_text(json.dumps(report))
    return 0


# ------------------------------------------------------------------ driver
def run_mesh(repeat: int, cycles: bool = True) -> dict:
    """All mesh figures, as a dict."""
    preset, mesh = _workload()
    t71 = table_7_1(mesh, repeat)
    t72 = table_7_2(preset, mesh, max(1, min(repeat, 2)))
    out = {"table_7_1": t71, "table_7_2": t72}
    if cycles:
        out["cycles"] = compare_cycles(preset, mesh, t72["per_image_s"])
    out["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    out["targets"] = {
        "scattering textures <= 1 s": t71["scattering_s"] <= TARGETS["scattering_s"],
        "shadow fractions <= 0.5 s": t71["shadows_s"] <= TARGETS["shadows_s"],
        "BTF 40x40 at 64^2, 2 bounces <= 20 s": t72["total_s"] <= TARGETS["btf_s"],
    }
    if cycles:
        out["targets"][">= 20x faster than Cycles at equal error"] = \
            out["cycles"]["speedup"] >= TARGETS["cycles_speedup"]
    return out


def print_mesh(res: dict, out=sys.stdout) -> None:
    """Human-readable report of :func:`run_mesh`."""
    a = res["table_7_1"]
    th = a["thesis"]
    print(f"thesis Table 7.1 workload: {a['preset']} as a vertex table of {a['samples']} entries "
          f"({a['faces']} triangles), {a['directions']} sphere directions, {a['regions']} regions "
          f"(seconds; thesis {th['model']} {th['size']} in brackets)", file=out)
    print(f"  scattering textures: {a['scattering_s']:7.3f} [{th['scattering_s']:5.0f}]   "
          f"shadow fractions: {a['shadows_s']:7.3f} [{th['shadows_s']:5.0f}]   "
          f"speed-up {th['scattering_s'] / a['scattering_s']:.0f}x / {th['shadows_s'] / a['shadows_s']:.0f}x",
          file=out)
    b = res["table_7_2"]
    print("", file=out)
    print(f"thesis Table 7.2 workload: BTF {b['views']} views x {b['lights']} lights at {b['resolution']}^2, "
          f"{b['bounces']} bounces, vertex table of {b['samples']} entries", file=out)
    print(f"  total {b['total_s']:.2f} s (set-up {b['setup_s']:.2f} s, {b['per_image_s'] * 1e3:.2f} ms per image); "
          f"thesis: " + ", ".join(f"{k} {v:.0f} s" for k, v in b["thesis"].items())
          + f"; speed-up {b['thesis']['shawl 64x64'] / b['total_s']:.0f}x over the shawl", file=out)
    c = res.get("cycles")
    if c:
        print("", file=out)
        print(f"the same BTF images path traced by Cycles {c['cycles_version']} (CPU, {c['cycles_threads'] or 'auto'} "
              f"threads), {len(c['pairs'])} of the 1600 pairs, Lambert micro BRDF, {BOUNCES} bounces; "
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
    print("", file=out)
    print(f"peak memory (RSS) of this run: {res['peak_rss_bytes'] / 2**20:.0f} MiB", file=out)
    print("targets: " + ", ".join(f"{k}: {'met' if v else 'MISSED'}" for k, v in res["targets"].items()), file=out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m precompute.bench.mesh", description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-cycles", action="store_true", help="skip the Cycles comparison")
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--cycles-worker", metavar="JOB", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.cycles_worker:
        return _cycles_worker(args.cycles_worker)
    res = run_mesh(args.repeat, cycles=not args.no_cycles)
    print_mesh(res)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())

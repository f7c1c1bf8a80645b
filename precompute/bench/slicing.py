"""``python -m precompute.bench slicing``: the thesis's Table 10.1 on this machine.

* CPU: the software slicer (``precompute.slicing.slice``, all prisms of a
  plane at once) on the distorted torus (576 triangles) and the hilly
  terrain (3 200), prisms × planes per second for 250 / 500 / 1 000 planes;
* GPU: frames per second of the hybrid and hardware algorithms (hardware
  with and without the trivial reject in the vertex shader) at 512², drawn
  through Blender's ``gpu`` module by the worker ``workers/slicing_bench.py``
  (a subprocess with bpy; here that is Mesa's software GL, so the GPU
  figures say more about llvmpipe than about a graphics card).
"""

from __future__ import annotations

import tempfile
import time

from .. import slicing
from ..core.blender_worker import run_worker
from ..core.errors import InputError
from .timing import best_of

__all__ = ["run_slicing", "print_slicing", "PLANES"]

#: Plane counts of Table 10.1.
PLANES = (250, 500, 1000)


def _software(planes) -> list:
    rows = []
    for name, make in slicing.scenes.SCENES.items():
        verts, faces, normals, uvs, thickness = make()
        prisms = slicing.Prisms.from_mesh(verts, faces, normals, thickness, uvs=uvs)
        for n in planes:
            stack = slicing.view_planes(prisms, (-0.4, -0.3, -0.85), n)

            def cut(stack=stack):
                for off in stack.offsets:
                    slicing.slice(prisms, stack.normal, off)

            seconds, _ = best_of(cut, 2)
            rows.append({"scene": name, "triangles": len(faces), "planes": n, "seconds": seconds,
                         "prism_planes_per_second": len(faces) * n / seconds})
    return rows


def run_slicing(repeat: int = 3, *, size: int = 512, planes=PLANES) -> dict:
    """Measure the software slicer here and the GPU algorithms in a bpy worker; returns the figures."""
    t0 = time.perf_counter()
    result = {"software": _software(planes), "size": size}
    with tempfile.TemporaryDirectory(prefix="loomlight-slicing-bench-") as folder:
        try:
            gpu = run_worker("slicing_bench", folder, {"planes": list(planes), "size": size, "repeat": repeat},
                             {}, what="the GPU slicing benchmark", timeout=3600)
            result.update(gpu=gpu["rows"], renderer=gpu["renderer"], backend=gpu["backend"])
        except InputError as e:
            result.update(gpu=[], gpu_error=str(e))
    result["seconds"] = time.perf_counter() - t0
    return result


def print_slicing(res: dict) -> None:
    """Print the two tables of :func:`run_slicing`."""
    print("Software slicer (CPU, numpy, one plane of all prisms at a time)")
    print(f"  {'scene':8} {'tris':>5} {'planes':>6} {'s/frame':>8} {'prisms×planes/s':>16}")
    for r in res["software"]:
        print(f"  {r['scene']:8} {r['triangles']:5d} {r['planes']:6d} {r['seconds']:8.3f} "
              f"{r['prism_planes_per_second']:16,.0f}")
    if not res.get("gpu"):
        print(f"GPU algorithms: not measured ({res.get('gpu_error', 'no worker')})")
        return
    print(f"GPU algorithms at {res['size']}² on {res['renderer']} ({res['backend']}), frames per second")
    print(f"  {'scene':8} {'tris':>5} {'planes':>6} {'hybrid':>8} {'hw':>8} {'hw+reject':>10} {'level 0':>8} "
          f"{'mips/L0':>8}")
    table = {}
    for r in res["gpu"]:
        key = (r["scene"], r["triangles"], r["planes"])
        col = r["algorithm"] if r["algorithm"] == "hybrid" else ("hw+reject" if r["reject"] else "hw")
        col = col if r.get("mipmaps", True) else "level 0"
        table.setdefault(key, {})[col] = r["fps"]
    for (scene, tris, planes), fps in table.items():
        ratio = fps.get('hw+reject', 0) / fps['level 0'] if fps.get('level 0') else 0.0
        print(f"  {scene:8} {tris:5d} {planes:6d} {fps.get('hybrid', 0):8.2f} {fps.get('hw', 0):8.2f} "
              f"{fps.get('hw+reject', 0):10.2f} {fps.get('level 0', 0):8.2f} {ratio:8.2f}")

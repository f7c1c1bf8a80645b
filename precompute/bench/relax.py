"""Relaxation benchmark: ``python -m precompute.bench relax``.

Measures (best of ``repeat`` runs, on the cores this process may use):

* relaxing a jersey tile of 2 stitches with flattening elliptical yarns
  (:func:`~precompute.geometry.relax.relax_yarns` through
  :func:`~precompute.geometry.knit.build_knit`) and sweeping 2 plies × 64
  fibres (128 fibres) through the relaxed course; target <= 2 s;
* relaxing one repeat of a 4/4 twill (8 warps, 8 wefts, flattening
  elliptical yarns); target <= 2 s.

Each figure is printed with its ratio to the target, together with the
minimiser's iterations and whether it met its tolerance, and the CPU time
of this process for the same run (best of the repeats): the work is
single-threaded numpy, so on cores shared with other jobs the wall time is
the CPU time stretched by the contention, and the CPU time is what an
unshared core takes.
"""

from __future__ import annotations

import sys
import time

from ..geometry.knit import KnitSpec, build_knit
from ..geometry.weave import WeaveSpec, build_weave
from ..geometry.yarn import YarnSpec
from .timing import best_of, targets_line

#: Targets in seconds (2 cores).
TARGETS = {"jersey_s": 2.0, "twill_s": 2.0}
JERSEY = KnitSpec(stitch="jersey", stitches=2, yarn_radius=0.11, relax=True, section="ellipse", flattening=3.0)
JERSEY_YARN = YarnSpec(plies=2, fibres_per_ply=64, ply_twist=1.0, fibre_twist=2.0)
TWILL = WeaveSpec(pattern="twill 4/4", warp_spacing=1.0, weft_spacing=1.0, warp_radius=0.25, weft_radius=0.25,
                  relax=True, section="ellipse", flattening=3.0)


def _cpu_of(fn, repeat: int) -> float:
    """Best CPU seconds of this process over ``repeat`` calls of ``fn``."""
    best = float("inf")
    for _ in range(max(1, int(repeat))):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def run_relax(repeat: int = 3) -> dict:
    """Relaxation figures as a dict (seconds, CPU seconds, iterations, targets met)."""
    knit_fn, weave_fn = (lambda: build_knit(JERSEY, JERSEY_YARN)), (lambda: build_weave(TWILL))
    t_knit, knit = best_of(knit_fn, repeat)
    t_weave, weave = best_of(weave_fn, repeat)
    return {
        "jersey": {"seconds": t_knit, "cpu_seconds": _cpu_of(knit_fn, repeat),
                   "fibres": JERSEY_YARN.plies * JERSEY_YARN.fibres_per_ply,
                   "strands": len(knit.strands), **knit.params["relax"]},
        "twill": {"seconds": t_weave, "cpu_seconds": _cpu_of(weave_fn, repeat), "yarns": len(weave.yarns),
                  **weave.params["relax"]},
        "targets": {
            "jersey (2 stitches, 128 fibres) <= 2 s": t_knit <= TARGETS["jersey_s"],
            "twill 4/4 repeat <= 2 s": t_weave <= TARGETS["twill_s"],
        },
    }


def print_relax(res: dict, out=sys.stdout) -> None:
    """Human-readable report of :func:`run_relax`."""
    print("relax: yarn-level relaxation with flattening elliptical sections", file=out)
    for key, label, target in (("jersey", "jersey, 2 stitches, 128 fibres", TARGETS["jersey_s"]),
                               ("twill", "twill 4/4 repeat, 16 yarns    ", TARGETS["twill_s"])):
        r = res[key]
        print(f"  {label}: {r['seconds']:7.3f} s (cpu {r['cpu_seconds']:.3f} s)   target {target:.1f} s "
              f"({r['seconds'] / target:.2f} of it); "
              f"{r['nodes']} nodes, {r['iterations']} iterations, converged {r['converged']}, "
              f"aspect up to {max(r['aspect']):.3f}", file=out)
    print(targets_line(res["targets"]), file=out)

"""The lines the bake commands and ``inspect`` print about a bundle."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from .. import bundle
from ..surfaces import SurfaceSampling

__all__ = ["summary_line", "tile_words", "sampling_words", "short", "print_summary", "print_mesh_summary"]


def summary_line(b) -> str:
    """``wrote PATH; 128×128 texels; 128 directions; 1.2 MiB[; ellipse agreement]`` of a heightfield bundle."""
    s = b.summary()
    parts = [f"wrote {b.path}", tile_words(s), f"{s['directions'].get('count')} directions",
             f"{s['bytes'] / 2**20:.1f} MiB"]
    agree = b.products.get("shadow_ellipses", {}).get("agreement")
    if agree:
        parts.append(f"ellipse vs interpolated shadows disagree on {agree['disagreement'] * 100:.1f}% of tests")
    return "; ".join(parts)


def tile_words(s: dict) -> str:
    """``"128×128 texels"``, or for a mesh bundle its discretization (``"vertex table of N entries"``).

    Parameters
    ----------
    s : dict
        A bundle's :meth:`summary`.
    """
    t = s["tile"]
    rows, cols = t["resolution"][0], t["resolution"][-1]
    sampling = sampling_words(s)
    if s.get("kind") == "mesh" and sampling:
        return f"{t.get('faces', '?')} triangles, {sampling}"
    if s.get("kind") == "mesh" and t.get("discretization") == "vertices":
        return f"{t.get('faces', '?')} triangles, vertex table of {rows * cols} entries"
    if s.get("kind") == "mesh":
        return f"{t.get('faces', '?')} triangles, {rows}×{cols} atlas texels"
    return f"{rows}×{cols} texels"


def sampling_words(s: dict) -> str:
    """The surface sampling a mesh bake used (``provenance.surface_sampling``) as one phrase, or ``""``.

    Parameters
    ----------
    s : dict
        A bundle's :meth:`summary` (or its manifest).
    """
    rec = (s.get("provenance") or {}).get("surface_sampling")
    if not isinstance(rec, dict):
        return ""
    names = {f.name for f in fields(SurfaceSampling)}
    try:
        return SurfaceSampling(**{k: v for k, v in rec.items() if k in names}).describe()
    except (TypeError, ValueError):  # a hand-edited entry: say nothing rather than fail the summary
        return ""


def short(v):
    """Long lists as their range, dicts of numbers rounded, for one readable line."""
    if isinstance(v, list) and len(v) > 4 and all(isinstance(x, (int, float)) for x in v):
        return f"[{len(v)} values, {min(v):g}…{max(v):g}]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {round(x, 4) if isinstance(x, float) else x}" for k, x in v.items()) + "}"
    return v


def print_summary(path: Path, quiet: bool) -> None:
    """The summary of a baked heightfield bundle; without ``quiet`` also timings and illumination means."""
    b = bundle.open(path)
    print(summary_line(b))
    if quiet:
        return
    _print_timings(b)
    ill = b.products.get("illumination")
    if ill:
        for i, m in enumerate(ill["maps"]):
            d = m["mean_direct"]
            tot = m["mean_total"]
            print(f"light {i} {tuple(round(x, 3) for x in m['light'])}: mean radiance direct "
                  f"{tuple(round(x, 4) for x in d)}, with {ill['bounces']} bounces {tuple(round(x, 4) for x in tot)}")


def print_mesh_summary(path: Path, quiet: bool) -> None:
    """The summary of a baked mesh bundle (BRDF/BSDF, BTF); without ``quiet`` also the timings."""
    b = bundle.open(path)
    t = b.tile
    parts = [f"wrote {path}", (f"mesh of {t['faces']} triangles, " if t["faces"] else "")
             + f"period {t['extent'][0]:g}×{t['extent'][1]:g}"]
    sampling = sampling_words(b.manifest)
    if sampling:
        parts.append(sampling)
    if "brdf" in b.products:
        p = b.products["brdf"]
        parts.append(f"{'BSDF' if p.get('sphere') else 'BRDF'} {len(p['lights'])}×{len(p['views'])}, "
                     f"transparency {min(p['transparency']):.3f}…{max(p['transparency']):.3f}")
    if "btf" in b.products:
        p = b.products["btf"]
        parts.append(f"BTF {len(p['views'])} views × {len(p['lights'])} lights at {p['resolution']}², "
                     f"mean coverage {p['mean_alpha']:.3f}")
    if "svbrdf" in b.products:
        p = b.products["svbrdf"]
        parts.append(f"SVBRDF {p['resolution']}² in {len(p['levels'])} levels, {p['lobes']} lobes, "
                     f"{len(p['views'])} views × {len(p['lights'])} lights")
    if "volume" in b.products:
        p = b.products["volume"]
        z, y, x = p["levels"][0]["shape"]
        parts.append(f"knit volume {x}×{y}×{z} in {len(p['levels'])} levels, {len(p['directions'])} shadow "
                     f"directions" + (", chart" if p.get("chart") else ""))
    parts.append(f"{b.summary()['bytes'] / 2**20:.1f} MiB")
    print("; ".join(parts))
    if not quiet:
        _print_timings(b)


def _print_timings(b) -> None:
    """The ``timings: stage 1.23 s, …`` line (stages whose figure is not a number are left out)."""
    t = b.manifest.get("provenance", {}).get("timings", {})
    print("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()
                                  if isinstance(v, (int, float)) and not isinstance(v, bool)))

"""What the batch tests share: small presets and a byte-for-byte bundle comparison."""

from __future__ import annotations

import json
from pathlib import Path

from precompute.bench.batch import toml_text
from tests.precompute.tiles import heightfield_preset_text, weave_preset_text


def mesh_preset(folder: Path, name: str = "bw", lights: int = 20, brdf_lights: int = 18) -> Path:
    """A tiny weave preset whose BTF (20 lights) and BRDF (18 lights) each split into two light blocks."""
    text = weave_preset_text(name).replace("btf_lights = 2", f"btf_lights = {lights}")
    path = folder / f"{name}.toml"
    path.write_text(text.replace("brdf_lights = 3", f"brdf_lights = {brdf_lights}"))
    return path


def heightfield_preset(folder: Path, name: str = "bh", directions: int = 40) -> Path:
    """A tiny sine heightfield preset with ``directions`` directions."""
    path = folder / f"{name}.toml"
    path.write_text(heightfield_preset_text(name, directions=directions))
    return path


def bundle_files(path: Path) -> dict:
    """Relative path → bytes of every file of a bundle."""
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def differences(a: Path, b: Path) -> list:
    """What differs between two bundles: files, bytes, and the manifests without ``provenance.timings``."""
    fa, fb = bundle_files(a), bundle_files(b)
    out = [f"only in one: {k}" for k in sorted(set(fa) ^ set(fb))]
    for k in sorted(set(fa) & set(fb)):
        if k == "bundle.json":
            ma, mb = json.loads(fa[k]), json.loads(fb[k])
            ta, tb = ma["provenance"].pop("timings"), mb["provenance"].pop("timings")
            if not (ta and tb):
                out.append("a manifest has no timings")
            out += [f"manifest {key}" for key in sorted(set(ma) | set(mb)) if ma.get(key) != mb.get(key)]
        elif fa[k] != fb[k]:
            out.append(f"bytes of {k}")
    return out


def knit_volume_preset(folder: Path, name: str = "bk", bake_volume: bool = True, scatter: bool = True) -> Path:
    """A small jersey preset whose knit volume splits into 2 voxel slabs, 2 shadow blocks and 2 × 2 scattering blocks.

    ``bake_volume``: ``[bake] volume = true`` (the mesh bake adds the volume); otherwise only the
    ``[volume]`` table (what the ``volume`` command and ``batch --volume`` read).
    """
    path = folder / f"{name}.toml"
    path.write_text(toml_text(name, {
        "knit": {"stitch": "jersey", "stitch_width": 1.0, "stitch_height": 0.8, "loop_depth": 0.3,
                 "yarn_radius": 0.12, "rows": 2, "leg_material": 0, "loop_material": 1},
        "yarn": {"plies": 2, "ply_twist": 4.0},
        "volume": {"resolution": [12, 40], "layers": 3, "shadow_rays": 20, "shadow_directions": 6,
                   "scatter": scatter, "scatter_rays": 4},
        "materials": [{"name": "wool", "albedo": [0.5, 0.1, 0.1]}, {"name": "navy", "albedo": [0.05, 0.05, 0.2]}],
        "bake": {"volume": bake_volume, "directions": 8, "bounces": 0, "brdf_lights": 2, "brdf_views": 2,
                 "btf_views": 1, "btf_lights": 1, "btf_resolution": 4, "shadow_regions": 2},
    }))
    return path

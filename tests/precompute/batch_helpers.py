"""What the batch tests share: small presets and a byte-for-byte bundle comparison."""

from __future__ import annotations

import json
from pathlib import Path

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

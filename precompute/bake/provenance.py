"""What a bundle records about how it was made, and the commit that ends every bake.

Both drivers fill the manifest's ``parameters``, ``materials`` and
``provenance`` entries from here and finish with :func:`commit`, so the two
bundle kinds record the same things the same way (docs/bundle-format.md).
"""

from __future__ import annotations

import platform
from dataclasses import asdict, is_dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..bundle import BundleWriter
from ..core.errors import CancelledError
from ..core.progress import Progress, report


def material_dict(material) -> dict:
    """A material as the manifest stores it.

    Parameters
    ----------
    material : MaterialSpec or (albedo, specular, exponent, lobe)

    Returns
    -------
    dict
        ``albedo`` (3 floats), ``specular``, ``exponent``, ``lobe`` and, for a
        MaterialSpec, ``name``.
    """
    m = material
    if hasattr(m, "albedo"):
        return {"name": getattr(m, "name", ""), "albedo": list(map(float, m.albedo)),
                "specular": float(m.specular), "exponent": float(m.exponent), "lobe": m.lobe}
    alb, ks, n, lobe = m
    return {"albedo": list(map(float, np.broadcast_to(alb, (3,)))), "specular": float(ks),
            "exponent": float(n), "lobe": lobe}


def settings_dict(settings) -> dict:
    """The bake settings as the manifest's ``parameters`` (tuples as lists).

    Mesh-only settings (``settings.MESH_ONLY``: BTF sizes …) at their
    defaults stay out, as they do in the preset digest.
    """
    d = asdict(settings) if is_dataclass(settings) else dict(vars(settings))
    for k, default in getattr(settings, "MESH_ONLY", {}).items():
        if d.get(k) == default:
            del d[k]
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def directions_entry(dset) -> dict:
    """The manifest's ``directions``: domain, method, count and the (N,3) unit vectors of the bake's direction set."""
    return {"domain": dset.domain, "method": dset.method, "count": len(dset), "vectors": dset.vectors.tolist()}


def provenance(seed: int, memory_estimate: int, timings: dict, source: dict) -> dict:
    """The manifest's ``provenance``: tool and library versions, seed, memory estimate, stage timings.

    Parameters
    ----------
    seed : int
    memory_estimate : int
        Bytes (:mod:`.memory`).
    timings : dict of str to float
        Seconds per stage; stored rounded to 0.1 ms.
    source : dict
        Provenance of the inputs (the job's ``source``), merged in last.
    """
    return {
        "tool": "loomlight", "version": __version__, "seed": int(seed),
        "python": platform.python_version(), "numpy": np.__version__,
        "memory_estimate": memory_estimate, "timings": {k: round(v, 4) for k, v in timings.items()},
        **source,
    }


def commit(writer: BundleWriter, manifest: dict, progress: Progress) -> Path:
    """Commit the bundle being written and report the end of the bake; return the bundle's path."""
    path = writer.commit(manifest)
    try:
        report(progress, 1.0, f"wrote {path.name}")
    except CancelledError:
        pass  # the bundle is complete; a cancel now is too late to undo it
    return path

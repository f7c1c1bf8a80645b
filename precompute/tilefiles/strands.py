"""Strands JSON files: ``{"period": [px, py], "strands": [{"points", "radius", "material", "yarn"}, …]}``."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.limits import MAX_COORDINATE, MAX_STRAND_POINTS, MAX_TILE_FILE_BYTES, check_file_size
from ..geometry.bezier import bezier_points
from ..geometry.tile import ClothTile, Strand
from .staging import write_atomic

__all__ = ["CURVE_SAMPLES", "StrandSet", "strands_document", "strands_bytes", "write_strands_json",
           "read_strands_json"]

#: Samples per Bézier segment when a tile without strands is written as strands.
CURVE_SAMPLES = 16


@dataclass(frozen=True, eq=False)
class StrandSet:
    """What a strands JSON file holds.

    Attributes
    ----------
    period : (2,) float64 or None
    strands : tuple of Strand
        Read back as open polylines (``shift`` None): the file does not
        record the periodic continuation.
    """

    period: Optional[np.ndarray]
    strands: tuple


def strands_document(tile: ClothTile, samples: int = CURVE_SAMPLES) -> dict:
    """The strands JSON document of a tile (plain JSON types).

    One entry per strand of ``tile``; a tile without strands gives one entry
    per yarn centreline, sampled at ``samples`` points per Bézier segment,
    with the material of its first segment. The last point of a periodic
    strand is not repeated (as in :class:`~precompute.geometry.tile.Strand`).
    """
    entries = []
    if tile.strands:
        for s in tile.strands:
            entries.append({"points": s.points.tolist(), "radius": float(s.radius),
                            "material": int(s.material), "yarn": int(s.yarn)})
    else:
        for y in tile.yarns:
            pts = bezier_points(y, samples)
            entries.append({"points": pts.tolist(), "radius": float(y.radius),
                            "material": int(y.materials[0]), "yarn": int(y.yarn)})
    return {"period": [float(tile.period[0]), float(tile.period[1])], "strands": entries}


def strands_bytes(tile: ClothTile) -> bytes:
    """The strands JSON file of ``tile`` (compact, deterministic), see :func:`strands_document`."""
    doc = strands_document(tile)
    return (json.dumps(doc, separators=(",", ":"), allow_nan=False) + "\n").encode("utf-8")


def write_strands_json(path, tile: ClothTile) -> Path:
    """Write the strands of ``tile`` as JSON (see :func:`strands_document`), atomically.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    write_atomic({path: strands_bytes(tile)})
    return path


def read_strands_json(path) -> StrandSet:
    """Read a strands JSON file.

    Raises
    ------
    InputError
        Missing or unreadable file, not JSON, or not the schema
        ``{"period": [px, py], "strands": [{"points", "radius", "material", "yarn"}, …]}``,
        or over a limit of :mod:`precompute.core.limits` (file size,
        points, material ids, coordinates) or nested too deeply.
    """
    path = Path(path)
    check_file_size(path, MAX_TILE_FILE_BYTES, "strands file")
    try:
        text = path.read_text(encoding="utf-8")
        doc = json.loads(text)
    except RecursionError:  # the C decoder's own depth check: nothing large was built yet
        raise InputError(f"{path}: arrays are nested too deeply for a strands file") from None
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the file: {exc.strerror}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a JSON file ({exc})") from None
    if not isinstance(doc, dict) or set(doc) != {"period", "strands"} or not isinstance(doc["strands"], list):
        raise InputError(f"{path}: expected {{\"period\": [px, py], \"strands\": [...]}}")
    strands, n_points = [], 0
    for k, s in enumerate(doc["strands"]):
        if not isinstance(s, dict) or set(s) != {"points", "radius", "material", "yarn"}:
            raise InputError(f"{path}: strands[{k}] must have exactly points, radius, material, yarn")
        if not all(isinstance(s[key], int) and not isinstance(s[key], bool) for key in ("material", "yarn")):
            raise InputError(f"{path}: strands[{k}]: material and yarn must be integers")
        n_points += len(s["points"]) if isinstance(s["points"], list) else 0
        if n_points > MAX_STRAND_POINTS:
            raise InputError(f"{path}: more than the limit of {MAX_STRAND_POINTS} strand points")
        try:
            strands.append(Strand(points=np.array(s["points"], dtype=np.float64), radius=s["radius"],
                                  material=s["material"], yarn=s["yarn"]))
        except (InputError, TypeError, ValueError) as exc:
            raise InputError(f"{path}: strands[{k}]: {exc}") from None
    period = doc["period"]
    if period is not None:
        p = np.array(period, dtype=np.float64) if isinstance(period, list) else np.zeros(0)
        if p.shape != (2,) or not np.all(np.isfinite(p)) or np.any(p <= 0) or np.any(p > MAX_COORDINATE):
            raise InputError(f"{path}: period must be two positive numbers, got {period!r}")
        p.setflags(write=False)
        period = p
    return StrandSet(period=period, strands=tuple(strands))

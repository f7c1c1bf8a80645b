"""Strands JSON files: ``{"period": [px, py], "strands": [{"points", "radius", "material", "yarn", …}, …]}``.

Each strand also says how it continues (``docs/tile-files.md``):
``"shift": [sx, sy, 0]`` — a periodic strand that goes on as its copy moved
by a whole number of periods (``sx / px`` and ``sy / py`` integers, not both
0); ``"closed": true`` — a loop that returns to its start; ``"closed":
false`` — an open strand whose ends are capped (a fly-away fibre, one
material's piece of a yarn). A strand with a flattened cross-section adds
``"section": {"shape": "ellipse" | "lenticular", "aspect": e}``, and
``"profile": [e_0, …]`` (one aspect per point) when its width varies along
it (a relaxed yarn). Files
written before these keys existed read as open strands.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.limits import MAX_COORDINATE, MAX_STRAND_POINTS, MAX_TILE_FILE_BYTES
from ..geometry.bezier import bezier_points
from ..geometry.sections import YarnSection
from ..geometry.tile import ClothTile, Strand
from .reading import read_limited
from .staging import write_atomic

__all__ = ["CURVE_SAMPLES", "SHIFT_TOLERANCE", "StrandSet", "strands_document", "strands_bytes", "write_strands_json",
           "read_strands_json"]

#: Samples per Bézier segment when a tile without strands is written as strands.
CURVE_SAMPLES = 16
#: How far (a fraction of the period) a shift may be from whole periods, and a strand's end from its start
#: moved by the shift beyond two of its steps.
SHIFT_TOLERANCE = 1e-6
_KEYS = {"points", "radius", "material", "yarn"}
_OPTIONAL = {"shift", "closed", "section"}


@dataclass(frozen=True, eq=False)
class StrandSet:
    """What a strands JSON file holds.

    Attributes
    ----------
    period : (2,) float64 or None
    strands : tuple of Strand
        With their ``shift`` (zeros for a closed loop, None for an open
        strand) and ``section``.
    """

    period: Optional[np.ndarray]
    strands: tuple


def _continuation(shift) -> dict:
    """The ``shift`` / ``closed`` keys of a strand or yarn with periodic continuation ``shift``."""
    if shift is None:
        return {"closed": False}
    if not np.any(np.asarray(shift)):
        return {"closed": True}
    return {"shift": [float(v) for v in shift]}


def _entry(points, radius, material, yarn, shift, section) -> dict:
    out = {"points": points.tolist(), "radius": float(radius), "material": int(material), "yarn": int(yarn),
           **_continuation(shift)}
    if section is not None:
        out["section"] = {"shape": section.shape, "aspect": float(section.aspect)}
        if section.profile:
            out["section"]["profile"] = [float(v) for v in section.profile]
    return out


def _sampled_section(curve, count: int, samples: int):
    """A yarn's section with its profile read at its ``count`` points, ``samples`` per segment."""
    sec = getattr(curve, "section", None)
    if sec is None or not sec.profile:
        return sec
    return YarnSection.along(sec.shape, sec.aspect_at(np.arange(count) / samples))


def strands_document(tile: ClothTile, samples: int = CURVE_SAMPLES) -> dict:
    """The strands JSON document of a tile (plain JSON types).

    One entry per strand of ``tile``, with its continuation (``shift``, or
    ``closed``; see the module notes) and section; a tile without strands
    gives one entry per yarn centreline, sampled at ``samples`` points per
    Bézier segment, with the material of its first segment. The last point
    of a periodic strand is not repeated (as in
    :class:`~precompute.geometry.tile.Strand`).
    """
    entries = []
    if tile.strands:
        for s in tile.strands:
            entries.append(_entry(s.points, s.radius, s.material, s.yarn, s.shift, getattr(s, "section", None)))
    else:
        for y in tile.yarns:
            pts = bezier_points(y, samples)
            entries.append(_entry(pts, y.radius, y.materials[0], y.yarn, y.shift,
                                  _sampled_section(y, len(pts), samples)))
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
        ``{"period": [px, py], "strands": [{"points", "radius", "material", "yarn"}, …]}``
        (optional ``shift`` — whole periods, continuing the strand —,
        ``closed``, ``section``; see the module notes),
        or over a limit of :mod:`precompute.core.limits` (file size,
        points, material ids, coordinates) or nested too deeply.
    """
    path = Path(path)
    raw = read_limited(path, MAX_TILE_FILE_BYTES, "strands file")
    try:
        doc = json.loads(raw.decode("utf-8"))
    except RecursionError:  # the C decoder's own depth check: nothing large was built yet
        raise InputError(f"{path}: arrays are nested too deeply for a strands file") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a JSON file ({exc})") from None
    if not isinstance(doc, dict) or set(doc) != {"period", "strands"} or not isinstance(doc["strands"], list):
        raise InputError(f"{path}: expected {{\"period\": [px, py], \"strands\": [...]}}")
    period = doc["period"]
    if period is not None:
        p = np.array(period, dtype=np.float64) if _numbers(period, 2) else np.zeros(0)
        if p.shape != (2,) or not np.all(np.isfinite(p)) or np.any(p <= 0) or np.any(p > MAX_COORDINATE):
            raise InputError(f"{path}: period must be two positive numbers, got {period!r}")
        p.setflags(write=False)
        period = p
    strands, n_points = [], 0
    for k, s in enumerate(doc["strands"]):
        if not isinstance(s, dict) or not _KEYS <= set(s) <= _KEYS | _OPTIONAL:
            raise InputError(f"{path}: strands[{k}] must have points, radius, material, yarn "
                             f"(and optionally shift or closed, section), got {_keys(s)}")
        if not all(isinstance(s[key], int) and not isinstance(s[key], bool) for key in ("material", "yarn")):
            raise InputError(f"{path}: strands[{k}]: material and yarn must be integers")
        n_points += len(s["points"]) if isinstance(s["points"], list) else 0
        if n_points > MAX_STRAND_POINTS:
            raise InputError(f"{path}: more than the limit of {MAX_STRAND_POINTS} strand points")
        try:
            points = np.array(s["points"], dtype=np.float64)
            strand = Strand(points=points, radius=s["radius"], material=s["material"], yarn=s["yarn"],
                            shift=_read_shift(s, period), section=_read_section(s.get("section")))
            _check_continuation(strand)
        except (InputError, TypeError, ValueError) as exc:
            raise InputError(f"{path}: strands[{k}]: {exc}") from None
        strands.append(strand)
    return StrandSet(period=period, strands=tuple(strands))


def _numbers(value, n: int) -> bool:
    return isinstance(value, list) and len(value) == n and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)


def _keys(value) -> str:
    return ", ".join(sorted(map(str, value))) if isinstance(value, dict) else type(value).__name__


def _read_shift(s: dict, period):
    """The strand's ``shift`` (zeros when closed, None when open), checked against whole periods."""
    closed = s.get("closed", False if "shift" in s else None)
    if closed is not None and not isinstance(closed, bool):
        raise InputError(f"closed must be true or false, got {closed!r}")
    if "shift" not in s:
        return np.zeros(3) if closed else None
    if closed:
        raise InputError("a strand with a shift continues periodically; it cannot also be closed")
    shift = s["shift"]
    if not _numbers(shift, 3) or not all(np.isfinite(shift)):
        raise InputError(f"shift must be three numbers [sx, sy, 0], got {shift!r}")
    sh = np.array(shift, dtype=np.float64)
    if sh[2] != 0.0:
        raise InputError(f"shift must stay in the tile plane (sz = 0), got {shift!r}")
    if not np.any(sh):
        raise InputError("shift [0, 0, 0] does not move the strand; write \"closed\": true for a loop")
    if period is None:
        raise InputError("a shift needs the file's period")
    n = sh[:2] / period
    if np.any(np.abs(n - np.round(n)) > SHIFT_TOLERANCE * np.maximum(1.0, np.abs(n))):
        raise InputError(f"shift {shift!r} is not a whole number of periods {period.tolist()!r}")
    return sh


def _read_section(value):
    if value is None:
        return None
    if not isinstance(value, dict) or not {"shape", "aspect"} <= set(value) <= {"shape", "aspect", "profile"}:
        raise InputError(f"section must be {{\"shape\": ..., \"aspect\": ...}}, got {value!r}")
    if not isinstance(value["aspect"], (int, float)) or isinstance(value["aspect"], bool):
        raise InputError(f"section aspect must be a number, got {value['aspect']!r}")
    prof = value.get("profile")
    if prof is not None:
        if not isinstance(prof, list) or not prof or \
                any(not isinstance(v, (int, float)) or isinstance(v, bool) for v in prof):
            raise InputError(f"section profile must be a non-empty list of numbers, got {prof!r}")
        return YarnSection.along(value["shape"], prof)
    return YarnSection(shape=value["shape"], aspect=value["aspect"])


def _check_continuation(strand: Strand) -> None:
    """A periodic or closed strand's last point must lead on to its first moved by the shift (within two steps)."""
    if strand.shift is None:
        return
    p = strand.points
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    gap = float(np.linalg.norm(p[0] + strand.shift - p[-1]))
    scale = max(float(np.abs(p).max()), float(np.linalg.norm(strand.shift)), 1e-300)
    if gap > 2.0 * float(steps.max()) + SHIFT_TOLERANCE * scale:
        what = "closed strand" if not np.any(strand.shift) else "strand with this shift"
        raise InputError(f"the {what} does not continue: its last point is {gap:.4g} from its first "
                         f"moved by the shift, more than two of its steps ({steps.max():.4g})")
